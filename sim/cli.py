"""eventbot-sim: drive a scripted path through a world; write camera frames, a lidar plot, a top-down map, a summary."""

from __future__ import annotations

import argparse
import sys

from eventbot.cli import add_version, run
from sim.sensors import parse_size  # numpy only


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="eventbot-sim", description=__doc__)
    add_version(p)
    p.add_argument(
        "--world",
        default="default",
        help="default | random[:apartment|office|maze|hall] (seeded by --seed) | a world YAML file",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the run (sensor noise, random world)")
    p.add_argument("--out", default="out/sim", help="output folder")
    p.add_argument("--duration", type=float, default=30.0, help="sim seconds to drive (default 30)")
    p.add_argument("--camera-profile", default="sim", choices=["sim", "real-robot"])
    p.add_argument(
        "--camera-size", type=parse_size, default=None, help="WIDTHxHEIGHT (default: the profile's, 640x480)"
    )
    p.add_argument("--camera-rate", type=float, default=None, help="Hz (default: the profile's)")
    p.add_argument(
        "--renderer",
        default="raster",
        choices=["raster", "tiny"],
        help="sim.raster (default, ~10x faster) or pybullet's TinyRenderer",
    )
    p.add_argument("--frames-every", type=float, default=2.0, help="write a camera frame every S sim seconds")
    p.add_argument("--gui", action="store_true", help="open pybullet's window (and run in real time)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.duration <= 0:
        p.error(f"--duration must be positive, got {a.duration}")
    if a.camera_rate is not None and a.camera_rate <= 0:
        p.error(f"--camera-rate must be positive, got {a.camera_rate}")
    if a.frames_every <= 0:
        p.error(f"--frames-every must be positive, got {a.frames_every}")
    return a


def main(argv=None) -> int:
    a = parse_args(argv)
    return run("eventbot-sim", lambda: _simulate(a))


def _simulate(a: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    from tqdm import tqdm

    from sim.scripted import run_scripted
    from sim.sensors import camera_config
    from sim.world import World, world_spec_from_source

    spec = world_spec_from_source(a.world, a.seed)
    cam = camera_config(a.camera_profile, a.camera_size, a.camera_rate)
    cam = dataclasses.replace(cam, renderer=a.renderer)
    bar = tqdm(total=round(a.duration, 1), unit="sim s", disable=a.quiet, file=sys.stderr)

    def progress(t: float) -> None:
        bar.update(round(t, 1) - bar.n)

    with World(spec, seed=a.seed, camera=cam, gui=a.gui) as world:
        summary = run_scripted(world, Path(a.out), a.duration, a.frames_every, progress, realtime=a.gui)
    bar.close()
    print(
        f"{summary['world']}: {summary['sim_time_s']:.1f} sim s in {summary['wall_time_s']:.1f} s "
        f"(real-time factor {summary['real_time_factor']:.2f}), {summary['distance_travelled_m']:.2f} m driven, "
        f"odometry error {summary['odometry_error_m']:.3f} m; wrote {a.out}/summary.json, topdown.png, lidar.png, "
        f"{len(summary['frames_written'])} frames"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
