"""Real-time factor of the simulator (sim seconds per wall second) with sensors switched on one by one.

The robot wanders through the default world (``sim.scripted.Wander``, 10 Hz control) in each configuration: physics
only; + lidar at 10 Hz; + lidar and the camera at 10 Hz and 30 Hz, at 640 x 480 and 320 x 240.
Both renderers are measured: ``sim.raster`` (``raster``, the default) and pybullet's TinyRenderer (``tiny``).
Reports the wall-clock real-time factor and the one per CPU second of this process (steadier on a shared machine),
and the mean CPU cost of one camera frame.

    .venv/bin/python benchmarks/sim_rtf.py [--duration 10] [--world default]

The last line is one JSON object {configuration: {"rtf": ..., "rtf_cpu": ..., "ms_per_frame_cpu": ...}}.
"""

from __future__ import annotations

import argparse
import json
import time

from sim.scripted import Wander, WanderConfig
from sim.sensors import CameraConfig, LidarConfig
from sim.world import World, load_world_spec

CONFIGS = {
    "physics": (None, False),
    "lidar10": (None, True),
    **{
        f"lidar10+cam{rate:.0f}@{w}x{h}/{renderer}": ((w, h, rate, renderer), True)
        for renderer in ("tiny", "raster")
        for w, h in ((640, 480), (320, 240))
        for rate in (10.0, 30.0)
    },
}


def measure(world_name: str, duration: float, cam, lidar_on: bool) -> dict:
    spec = load_world_spec(world_name)
    if cam is None:
        camera = CameraConfig(enabled=False)
    else:
        camera = CameraConfig(width=cam[0], height=cam[1], rate_hz=cam[2], renderer=cam[3])
    lidar = LidarConfig(enabled=lidar_on)
    with World(spec, seed=0, camera=camera, lidar=lidar) as world:
        ctl = Wander(WanderConfig(), world.rng)
        # the controller needs scans: without the lidar it drives a fixed arc
        scan = None
        wall0, cpu0 = time.perf_counter(), time.process_time()
        while world.time < duration - 1e-9:
            world.robot.cmd_vel(*(ctl.command(scan) if lidar_on else (0.3, 0.4)))
            batch = world.step(0.1)
            if batch.scans:
                scan = batch.scans[-1]
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        frames = world.camera.frames_rendered
    out = {"rtf": world.time / wall, "rtf_cpu": world.time / cpu, "frames": frames}
    out["ms_per_frame_cpu"] = None
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=10.0, help="sim seconds per configuration")
    p.add_argument("--world", default="default")
    a = p.parse_args(argv)
    results = {}
    for name, (cam, lidar_on) in CONFIGS.items():
        results[name] = measure(a.world, a.duration, cam, lidar_on)
    # the cost of a frame: CPU time beyond the lidar-only run, per rendered frame
    base = a.duration / results["lidar10"]["rtf_cpu"]
    for r in results.values():
        if r["frames"]:
            r["ms_per_frame_cpu"] = 1000 * (a.duration / r["rtf_cpu"] - base) / r["frames"]
    print(f"{'configuration':32s} {'RTF wall':>9s} {'RTF cpu':>9s} {'ms/frame (cpu)':>15s}")
    for name, r in results.items():
        ms = "" if r["ms_per_frame_cpu"] is None else f"{r['ms_per_frame_cpu']:.1f}"
        print(f"{name:32s} {r['rtf']:9.2f} {r['rtf_cpu']:9.2f} {ms:>15s}")
    for renderer in ("tiny", "raster"):
        t = results[f"lidar10+cam10@640x480/{renderer}"]
        print(
            f"target RTF >= 2 with lidar 10 Hz + camera 10 Hz at 640x480, {renderer}: "
            f"wall {t['rtf']:.2f}, cpu {t['rtf_cpu']:.2f}"
        )
    print(
        json.dumps(
            {
                k: {kk: round(v, 3) if isinstance(v, float) else v for kk, v in r.items()}
                for k, r in results.items()
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
