"""A scripted drive through a world: a lidar-reactive wander that records camera frames, scans and paths.

This is a demonstration and smoke test of the simulator (``eventbot-sim``), not the mission: it reacts to the raw
lidar only (cruise, steer towards open space, turn on the spot in front of obstacles).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.readings import LidarScan


@dataclass(frozen=True)
class WanderConfig:
    cruise: float = 0.35  # m/s
    turn_rate: float = 1.2  # rad/s when turning on the spot
    stop_distance: float = 0.55  # m in front of the lidar: turn on the spot
    clear_distance: float = 0.9  # m: the way ahead is clear again
    control_dt: float = 0.1  # s, 10 Hz control loop


class Wander:
    """Reactive controller: (v, w) from the latest lidar scan."""

    def __init__(self, cfg: WanderConfig, rng: np.random.Generator):
        self.cfg, self._rng = cfg, rng
        self._turning = 0.0  # +1 / -1 while turning on the spot
        self._bias = 0.0

    def command(self, scan: LidarScan | None) -> tuple[float, float]:
        c = self.cfg
        if scan is None:
            return 0.0, 0.0
        r = np.where(np.isneginf(scan.ranges), 0.0, np.minimum(scan.ranges, scan.range_max))
        a = scan.angles
        front = r[np.abs(a) < math.radians(35)].min()
        left = r[(a > math.radians(20)) & (a < math.radians(90))].mean()
        right = r[(a < -math.radians(20)) & (a > -math.radians(90))].mean()
        if self._turning:
            if front > c.clear_distance:
                self._turning = 0.0
            else:
                return 0.0, self._turning * c.turn_rate
        if front < c.stop_distance:
            self._turning = 1.0 if left >= right else -1.0
            return 0.0, self._turning * c.turn_rate
        self._bias = 0.9 * self._bias + 0.1 * float(self._rng.normal(0.0, 0.6))
        w = float(np.clip(0.6 * (left - right) + self._bias, -1.0, 1.0))
        v = c.cruise * min(1.0, (front - c.stop_distance) / 0.5 + 0.3)
        return v, w


@dataclass
class _Drive:
    """What a scripted drive recorded."""

    truth: list
    odom: list
    last_scan: object = None
    counts: dict = field(default_factory=lambda: {"camera": 0, "lidar": 0, "odometry": 0})
    latencies: list = field(default_factory=list)
    frames_written: list = field(default_factory=list)
    wall: float = 0.0


def _drive(world, out_dir: Path, duration: float, frames_every: float, progress, cfg, realtime) -> _Drive:
    import cv2

    wander = Wander(cfg, world.rng)
    rec = _Drive([world.ground_truth_pose()], [world.start_pose])
    next_frame = 0.0
    wall0 = time.perf_counter()
    for _ in range(int(round(duration / cfg.control_dt))):
        world.robot.cmd_vel(*wander.command(rec.last_scan))
        batch = world.step(cfg.control_dt)
        if batch.scans:
            rec.last_scan = batch.scans[-1]
        rec.odom += [(r.x, r.y, r.yaw) for r in batch.odometry]
        rec.counts["lidar"] += len(batch.scans)
        rec.counts["odometry"] += len(batch.odometry)
        rec.counts["camera"] += len(batch.images)
        for r in batch.images:
            rec.latencies.append(r.t - r.stamp)
            if r.stamp + 1e-9 >= next_frame:
                name = f"frames/frame_{r.stamp:08.3f}.png"
                cv2.imwrite(str(out_dir / name), cv2.cvtColor(r.rgb, cv2.COLOR_RGB2BGR))
                rec.frames_written.append(name)
                next_frame = r.stamp + frames_every
        rec.truth.append(world.ground_truth_pose())
        if realtime:  # watching in the window: no faster than real time
            time.sleep(max(0.0, world.time - (time.perf_counter() - wall0)))
        if progress is not None:
            progress(world.time)
    rec.wall = time.perf_counter() - wall0
    return rec


def run_scripted(
    world,
    out_dir: Path,
    duration: float,
    frames_every: float = 2.0,
    progress: Callable[[float], None] | None = None,
    cfg: WanderConfig | None = None,
    realtime: bool = False,
) -> dict:
    """Drive ``world`` for ``duration`` sim seconds; write frames, figures and ``summary.json`` to ``out_dir``.

    ``realtime`` paces the run to the wall clock (for ``gui=True``); ``progress(t)`` is called after each step."""
    import yaml

    from sim.world_spec import spec_to_dict

    cfg = cfg or WanderConfig()
    out_dir = Path(out_dir)
    (out_dir / "frames").mkdir(parents=True, exist_ok=True)
    (out_dir / "world.yaml").write_text(yaml.safe_dump(spec_to_dict(world.spec), sort_keys=False))
    rec = _drive(world, out_dir, duration, frames_every, progress, cfg, realtime)
    summary = _summary(world, out_dir, duration, cfg, rec)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _summary(world, out_dir: Path, duration: float, cfg: WanderConfig, rec: _Drive) -> dict:
    from sim.plots import save_lidar, save_topdown

    truth, odom, last_scan, latencies, wall = rec.truth, rec.odom, rec.last_scan, rec.latencies, rec.wall
    truth_a, odom_a = np.asarray(truth), np.asarray(odom)
    save_topdown(
        out_dir / "topdown.png",
        world.spec,
        truth_a[:, :2],
        odom_a[:, :2],
        title=f"{world.spec.name}, seed {world.seed}: {duration:.0f} s scripted drive",
    )
    if last_scan is not None:
        save_lidar(out_dir / "lidar.png", last_scan, world.ground_truth_pose(), world.spec)
    final, final_odom = truth[-1], odom[-1]
    summary = {
        "world": world.spec.name,
        "source": world.spec.source,
        "seed": world.seed,
        "sim_time_s": world.time,
        "wall_time_s": wall,
        "real_time_factor": world.time / wall if wall > 0 else None,
        "distance_travelled_m": float(np.sum(np.hypot(*np.diff(truth_a[:, :2], axis=0).T))),
        "final_pose_truth": list(final),
        "final_pose_odometry": list(final_odom),
        "odometry_error_m": math.dist(final[:2], final_odom[:2]),
        "readings": rec.counts,
        "camera_frames_rendered": world.camera.frames_rendered,
        "camera_frames_dropped": world.camera.frames_dropped,
        "camera_latency_s": {"mean": float(np.mean(latencies)), "max": float(np.max(latencies))}
        if latencies
        else None,
        "frames_written": rec.frames_written,
        "markers": [
            {
                "dictionary": m.dictionary,
                "id": m.id,
                "size": m.size,
                "T_world_marker": m.T_world_marker.tolist(),
            }
            for m in world.markers
        ],
        "config": {
            "camera": dataclasses.asdict(world.camera_config),
            "lidar": dataclasses.asdict(world.lidar_config),
            "odometry": dataclasses.asdict(world.odometry_config),
            "robot": dataclasses.asdict(world.robot.cfg),
            "wander": dataclasses.asdict(cfg),
            "duration_s": duration,
            "physics_hz": world.physics_hz,
        },
    }
    return summary
