"""eventbot-mission: a simulated autonomous run (explore, detect the ArUco marker in parallel, drive to it).

The mission is one config (behaviors.config.MissionConfig): the defaults, then --config FILE (YAML, TOML or
JSON; a run folder's config.json reproduces that run), then --set KEY=VALUE, then the flags below.
"""

from __future__ import annotations

import argparse
import sys

from eventbot.arguments import image_size, non_negative_int, positive_float
from eventbot.cli import add_version, run

#: flag destination -> config key (also the flags of ``eventbot-ros sim`` and ``eventbot-ros mission``)
FLAG_KEYS = {
    "world": "world.source",
    "seed": "seed",
    "camera_profile": "camera.profile",
    "camera_size": "camera.size",
    "camera_rate": "camera.rate",
    "dictionary": "target.dictionary",
    "target_id": "target.id",
    "marker_size": "target.marker_size",
    "standoff": "tree.standoff",
    "max_sim_time": "max_sim_time",
    "gui": "world.gui",
    "event_camera": "events.enabled",
    "faults": "faults.profile",
    "record": "output.record",
    "video": "output.video",
    "video_speedup": "output.video_speedup",
    "view": "output.view",
    "view_port": "output.view_port",
    "view_hold": "output.view_hold",
}


def watch_arguments(p: argparse.ArgumentParser, d) -> None:
    """--video and --view: the run as a video, and live in the browser."""
    p.add_argument(
        "--video",
        nargs="?",
        const="mission.mp4",
        metavar="FILE",
        help="also write the run as an H.264 MP4 in the run folder (default name mission.mp4): map, camera "
        "with detections, events and tracks, the tree's active branch",
    )
    p.add_argument(
        "--video-speedup",
        type=positive_float,
        help=f"s of sim time per s of video (default: {d.output.video_speedup:g})",
    )
    p.add_argument(
        "--view",
        action="store_const",
        const=True,
        help="watch the run live in the browser (Rerun's web viewer, served locally; the URL is printed) "
        "and save it as mission.rrd in the run folder",
    )
    p.add_argument(
        "--view-port",
        type=non_negative_int,
        help=f"the live view's HTTP port (default: {d.output.view_port})",
    )
    p.add_argument(
        "--view-hold",
        type=float,
        metavar="S",
        help="keep the live view up S s after the run (inf: until Ctrl-C; default: 0)",
    )


def parse_args(argv=None) -> argparse.Namespace:
    from behaviors.config import MissionConfig

    d = MissionConfig()
    p = argparse.ArgumentParser(
        prog="eventbot-mission", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version(p)
    p.add_argument("--config", help="YAML/TOML/JSON file of config keys (e.g. a run folder's config.json)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set one config key, e.g. tree.standoff=0.4",
    )
    p.add_argument(
        "--world",
        help="default | a world YAML file | random[:FAMILY] (seeded by --seed; FAMILY: apartment, the "
        f"default, office, maze, hall) (default: {d.world.source})",
    )
    p.add_argument(
        "--seed",
        type=non_negative_int,
        help=f"seed of the run (sensor noise, random world) (default: {d.seed})",
    )
    p.add_argument("--camera-profile", choices=["sim", "real-robot"], help=f"(default: {d.camera.profile})")
    p.add_argument("--camera-size", type=image_size, help="WIDTHxHEIGHT (default: the profile's, 640x480)")
    p.add_argument("--camera-rate", type=positive_float, help="Hz (default: the profile's, 30 or 1.7)")
    p.add_argument(
        "--dict", dest="dictionary", help="target dictionary, e.g. DICT_4X4_50 (default: the world's marker)"
    )
    p.add_argument("--target-id", type=int, help="target marker id (default: the world's marker)")
    p.add_argument(
        "--marker-size", type=positive_float, help="printed marker side in m (default: from the world)"
    )
    p.add_argument(
        "--standoff",
        type=positive_float,
        help=f"m in front of the marker to stop at (default: {d.tree.standoff})",
    )
    p.add_argument(
        "--max-sim-time", type=positive_float, help=f"time budget in sim seconds (default: {d.max_sim_time})"
    )
    p.add_argument(
        "--faults",
        choices=["none", "mild", "harsh"],
        help="simulated sensor and drive faults (dropped frames, exposure, wheel slip and radius bias, lidar "
        "dropouts and spurious returns, latency jitter, sensor outages); each rate: --set faults.NAME=VALUE "
        f"(default: {d.faults.profile})",
    )
    p.add_argument("--gui", action="store_const", const=True, help="open pybullet's window")
    p.add_argument(
        "--event-camera",
        action="store_const",
        const=True,
        help="a DAVIS on the robot and the event-ICP feature tracker (metrics in summary.json)",
    )
    p.add_argument(
        "--record",
        nargs="?",
        const="mission_bag",
        metavar="NAME",
        help="also write the run's ROS 2 topics into the run folder as a ROS 2 bag folder NAME (default "
        "mission_bag; metadata.yaml, MCAP storage, offered QoS; ros2 bag play, rosbags and Foxglove read it); "
        "a NAME ending in .mcap writes one plain MCAP file instead (needs the [ros] extra's mcap packages)",
    )
    watch_arguments(p, d)
    p.add_argument("--out", default="out/mission", help="run folder (default: out/mission)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace --out even when it is not an earlier eventbot run folder",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p.parse_args(argv)


def mission_config(a: argparse.Namespace):
    """The config the arguments name: defaults, --config, --set, then the flags given."""
    from behaviors.config import load_mission_config
    from eventbot.configs import parse_set

    overrides = parse_set(a.set)
    overrides.update(
        {key: getattr(a, dest) for dest, key in FLAG_KEYS.items() if getattr(a, dest) is not None}
    )
    return load_mission_config(a.config, overrides)


def main(argv=None) -> int:
    a = parse_args(argv)

    def body() -> int:
        from behaviors.mission import run_mission

        cfg = mission_config(a)
        say = None if a.quiet else lambda s: print(s, flush=True)
        summary = run_mission(cfg, a.out, progress=say, overwrite=a.overwrite)
        print(f"run folder: {a.out}")
        return 0 if summary["success"] else 1  # Ctrl-C / SIGTERM: 130 / 143 (eventbot.cli.run)

    return run("eventbot-mission", body)


if __name__ == "__main__":
    sys.exit(main())
