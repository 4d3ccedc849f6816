"""eventbot-mission: a simulated autonomous run (explore, detect the ArUco marker in parallel, drive to it)."""

from __future__ import annotations

import argparse
import math
import sys


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 320x240, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"camera size must be positive, got {text!r}")
    return w, h


def _positive(text: str) -> float:
    """A finite number > 0 (NaN and infinity pass ``x <= 0`` checks; they are refused here)."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return x


def _seed(text: str) -> int:
    try:
        x = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return x


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="eventbot-mission", description=__doc__)
    p.add_argument(
        "--world", default="default", help="default | a world YAML file | random (seeded by --seed)"
    )
    p.add_argument("--seed", type=_seed, default=0, help="seed of the run (sensor noise, random world)")
    p.add_argument("--camera-profile", default="sim", choices=["sim", "real-robot"])
    p.add_argument(
        "--camera-size",
        type=_size,
        default=None,
        help="WIDTHxHEIGHT (default: the profile's, 640x480)",
    )
    p.add_argument(
        "--camera-rate", type=_positive, default=None, help="Hz (default: the profile's, 30 or 1.7)"
    )
    p.add_argument(
        "--dict",
        dest="dictionary",
        default=None,
        help="target dictionary, e.g. DICT_4X4_50 (default: the world's marker)",
    )
    p.add_argument(
        "--target-id", type=int, default=None, help="target marker id (default: the world's marker)"
    )
    p.add_argument(
        "--marker-size",
        type=_positive,
        default=None,
        help="printed marker side in m (default: from the world)",
    )
    p.add_argument("--standoff", type=_positive, default=0.5, help="m in front of the marker to stop at")
    p.add_argument("--max-sim-time", type=_positive, default=300.0, help="time budget in sim seconds")
    p.add_argument("--gui", action="store_true", help="open pybullet's window")
    p.add_argument(
        "--event-camera",
        action="store_true",
        help="a DAVIS on the robot and the event-ICP feature tracker (metrics in summary.json)",
    )
    p.add_argument(
        "--record",
        nargs="?",
        const="mission.mcap",
        default=None,
        metavar="FILE",
        help="also write the run as an MCAP file of ROS 2 topics in the run folder (default name mission.mcap; "
        "opens in Foxglove; needs the mcap packages of the [ros] extra, not ROS itself)",
    )
    p.add_argument("--out", default="out/mission", help="run folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p.parse_args(argv)


def main(argv=None) -> int:
    a = parse_args(argv)
    import dataclasses

    from behaviors.mission import MissionConfig, MissionError, run_mission
    from behaviors.tree import TreeConfig

    cfg = MissionConfig(
        world=a.world,
        seed=a.seed,
        camera_profile=a.camera_profile,
        camera_size=a.camera_size,
        camera_rate=a.camera_rate,
        dictionary=a.dictionary,
        target_id=a.target_id,
        marker_size=a.marker_size,
        max_sim_time=a.max_sim_time,
        gui=a.gui,
        event_camera=a.event_camera,
        record=a.record,
        tree=dataclasses.replace(TreeConfig(), standoff=a.standoff),
    )
    try:
        summary = run_mission(cfg, a.out, progress=None if a.quiet else lambda s: print(s, flush=True))
    except (MissionError, ValueError, OSError) as exc:
        print(f"eventbot-mission: error: {exc}", file=sys.stderr)
        return 2
    print(f"run folder: {a.out}")
    return 0 if summary["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
