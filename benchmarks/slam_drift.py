"""SLAM drift in corridor worlds: the project's scan matcher with and without loop closure and degeneracy
handling, against a library scan matcher (small_gicp's GICP) on the same scans.

Two worlds built from the world-spec format (``sim.world_spec.spec_from_dict``): ``corridor``, a closed 30 m x
1.6 m corridor with two alcoves, driven to the far end and back; ``loop``, a ring of 1.6 m corridors around a
24 m x 8 m block with a few pillars in the north corridor, driven once round and 5 m on. The robot follows the
scripted waypoints on its true pose (the controller is not under test) with the camera off; the lidar scans and
wheel odometry it records (odometry with ``--wheel-radius-error``, a calibration error, on top of the slip noise)
are replayed through each method:

- ``odometry``: wheel odometry alone;
- ``icp``: ``ScanMatchingSlam`` without degeneracy handling and loop closure (the SLAM as it was);
- ``icp+degeneracy``: the degenerate directions of each scan match from odometry (``degeneracy_remap``);
- ``icp+loop``: loop closure with the edges' information as the matches give it (``degeneracy_threshold`` 0);
- ``icp+loop+degenerate edges`` (the default ``SlamConfig``): loop closure, the graph's keyframe matches
  degeneracy-aware (no information along unconstrained directions), the per-scan match not remapped;
- ``icp+loop+degeneracy``: both;
- ``small_gicp``: scan-to-map GICP (small_gicp, MIT) seeded by odometry, the scans extruded to 3-D walls, a
  keyframe map like the project's (every 0.3 m), the result projected to (x, y, yaw).

Drift: the position error at the end as % of the path length (and the largest error along the path, %), the
mean error along the path as the robot had it online, and the mean error of the keyframes as the last loop
correction left them (the map's trajectory); the median over ``--seeds`` seeds. Both paths end where the robot
has been before, so the SLAM's scan-to-map matching against the map as first seen already takes most of the end
error back; the online and keyframe errors show what the loop closure changes. Simulated, single-threaded; CPU
seconds of the replay per method.

    .venv/bin/python benchmarks/slam_drift.py [--seeds 2] [--worlds corridor loop]

The last line is one JSON object {world: {method: {...}}}.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from perception.slam import (
    ScanMatchingSlam,
    SlamConfig,
    extrude,
    se2_compose,
    se2_from_se3,
    se2_inverse,
    se2_matrix,
    se3_from_se2,
)
from sim.sensors import CameraConfig, OdometryConfig
from sim.world import World
from sim.world_spec import spec_from_dict

WALL = {"thickness": 0.1}


def _box(x0, y0, x1, y1) -> list[dict]:
    return [
        {"from": [x0, y0], "to": [x1, y0], **WALL},
        {"from": [x1, y0], "to": [x1, y1], **WALL},
        {"from": [x1, y1], "to": [x0, y1], **WALL},
        {"from": [x0, y1], "to": [x0, y0], **WALL},
    ]


def corridor_world() -> tuple[dict, list]:
    walls = [
        {"from": [0, 0], "to": [30, 0], **WALL},
        {"from": [30, 0], "to": [30, 1.6], **WALL},
        {"from": [0, 1.6], "to": [0, 0], **WALL},
        # the north wall with two 1 m doorways into 1 m x 1 m alcoves
        {
            "from": [30, 1.6],
            "to": [0, 1.6],
            **WALL,
            "doors": [{"at": 10.0, "width": 1.0}, {"at": 20.0, "width": 1.0}],
        },
    ]
    for x in (10.0, 20.0):  # alcove centres (doors measured from x = 30)
        cx = 30 - x
        walls += [
            {"from": [cx - 0.5, 1.6], "to": [cx - 0.5, 2.6], **WALL},
            {"from": [cx - 0.5, 2.6], "to": [cx + 0.5, 2.6], **WALL},
            {"from": [cx + 0.5, 2.6], "to": [cx + 0.5, 1.6], **WALL},
        ]
    spec = {"name": "slam_corridor", "robot": {"start": [1.0, 0.8], "yaw_deg": 0}, "walls": walls}
    return spec, [(29.0, 0.8), (1.0, 0.8)]


def loop_world() -> tuple[dict, list]:
    L, H = 24.0, 8.0
    walls = _box(0, 0, L, H) + _box(1.6, 1.6, L - 1.6, H - 1.6)
    pillars = [{"shape": "box", "pose": [x, H - 0.25], "size": [0.3, 0.3, 1.0]} for x in (6.0, 12.0, 18.0)]
    spec = {
        "name": "slam_loop",
        "robot": {"start": [0.8, 0.8], "yaw_deg": 0},
        "walls": walls,
        "obstacles": pillars,
    }
    return spec, [(L - 0.8, 0.8), (L - 0.8, H - 0.8), (0.8, H - 0.8), (0.8, 0.8), (5.8, 0.8)]


WORLDS = {"corridor": corridor_world, "loop": loop_world}


# --- driving ---------------------------------------------------------------------------------------------------
def _command(pose, goal, cruise=0.35) -> tuple[float, float]:
    x, y, yaw = pose
    err = math.atan2(
        math.sin(math.atan2(goal[1] - y, goal[0] - x) - yaw),
        math.cos(math.atan2(goal[1] - y, goal[0] - x) - yaw),
    )
    w = max(-1.0, min(1.0, 2.0 * err))
    v = 0.0 if abs(err) > 0.4 else cruise * math.cos(err) ** 2
    return v, w


def drive(spec_dict: dict, waypoints, seed: int, wheel_radius_error: float, max_time: float = 600.0) -> dict:
    """Follow ``waypoints`` on the true pose; the readings in delivery order and the true poses at 20 Hz."""
    spec = spec_from_dict(spec_dict, source=spec_dict["name"])
    odo = OdometryConfig(wheel_radius_error=wheel_radius_error)
    batches, truth = [], []
    with World(spec, seed=seed, camera=CameraConfig(enabled=False), odometry=odo) as world:
        k = 0
        while k < len(waypoints) and world.time < max_time:
            pose = world.ground_truth_pose()
            if math.dist(pose[:2], waypoints[k]) < 0.15:
                k += 1
                continue
            world.robot.cmd_vel(*_command(pose, waypoints[k]))
            b = world.step(0.05)
            batches.append((b.odometry, b.scans))
            truth.append((world.time, *world.ground_truth_pose()))
        world.robot.cmd_vel(0.0, 0.0)
    truth = np.array(truth)
    return {
        "batches": batches,
        "truth": truth,
        "path": float(np.sum(np.hypot(*np.diff(truth[:, 1:3], axis=0).T))),
    }


# --- methods ---------------------------------------------------------------------------------------------------
def _truth_at(truth: np.ndarray, t: float) -> np.ndarray:
    return truth[min(np.searchsorted(truth[:, 0], t - 1e-9), len(truth) - 1), 1:]


def replay_slam(rec: dict, cfg: SlamConfig) -> tuple[np.ndarray, dict]:
    slam = ScanMatchingSlam(cfg, grid=None, initial_pose=tuple(rec["truth"][0, 1:]))
    est = []
    for odoms, scans in rec["batches"]:
        for r in odoms:
            slam.add_odometry(r.t, (r.x, r.y, r.yaw))
        for s in scans:
            if slam.T_map_odom is not None:
                u = slam.process_scan(s.t, s.angles, s.ranges, s.range_max, s.T_base_lidar, s.range_min)
                est.append((s.t, *u.pose))
    extra = {"loops": len(slam.loop_closures), "corrections": slam.corrections}
    extra["degenerate_fraction"] = round(float(np.mean([u.degenerate > 0 for u in slam.history])), 3)
    # the keyframes as the last correction left them (the map's trajectory), against the truth
    kf_err = [math.dist(kf.pose[:2], _truth_at(rec["truth"], kf.t)[:2]) for kf in slam.keyframes]
    extra["keyframe_error_m"] = round(float(np.mean(kf_err)), 4)
    return np.array(est), extra


def replay_odometry(rec: dict) -> tuple[np.ndarray, dict]:
    T = None
    est = []
    for odoms, _ in rec["batches"]:
        for r in odoms:
            if T is None:
                T = se2_compose(rec["truth"][0, 1:], se2_inverse((r.x, r.y, r.yaw)))
            est.append((r.t, *se2_compose(T, (r.x, r.y, r.yaw))))
    return np.array(est), {}


def replay_small_gicp(
    rec: dict, keyframe_distance: float = 0.3, radius: float = 9.0
) -> tuple[np.ndarray, dict]:
    """Scan-to-map GICP seeded by odometry, map points from keyframes (earliest voxel kept, as the project's)."""
    import small_gicp

    helper = ScanMatchingSlam()  # scan_points_base only
    pose, odom_prev, kf_pose, est = None, None, None, []
    map_pts, target, fails = np.zeros((0, 2)), None, 0
    odom_t, odom = [], []
    for odoms, scans in rec["batches"]:
        for r in odoms:
            odom_t.append(r.t)
            odom.append((r.x, r.y, r.yaw))
        for s in scans:
            if not odom:
                continue
            o = np.array(odom[min(np.searchsorted(odom_t, s.t), len(odom) - 1)])
            pts = helper.scan_points_base(s.angles, s.ranges, s.range_max, s.T_base_lidar)
            if pose is None:
                pose = rec["truth"][0, 1:].copy()
            else:
                pose = se2_compose(pose, se2_compose(se2_inverse(odom_prev), o))
            odom_prev = o
            if target is not None and len(pts) >= 30:
                res = _align(small_gicp, target, pts, pose)
                if res is not None:
                    pose = res
                else:
                    fails += 1
            if kf_pose is None or math.dist(pose[:2], kf_pose[:2]) >= keyframe_distance:
                kf_pose = pose.copy()
                new = pts @ se2_matrix(pose)[:2, :2].T + pose[:2]
                map_pts = _keep_earliest(map_pts, new, 0.05)
                near = map_pts[np.hypot(*(map_pts - pose[:2]).T) <= radius]
                target = small_gicp.preprocess_points(
                    extrude(near), downsampling_resolution=0.05, num_neighbors=10
                )
            est.append((s.t, *pose))
    return np.array(est), {"failed_matches": fails}


def _align(small_gicp, target, pts: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
    source, _ = small_gicp.preprocess_points(extrude(pts), downsampling_resolution=0.05, num_neighbors=10)
    res = small_gicp.align(
        target[0],
        source,
        target[1],
        init_T_target_source=se3_from_se2(pose),
        registration_type="GICP",
        max_correspondence_distance=0.3,
        num_threads=1,
        max_iterations=30,
    )
    if not res.converged:
        return None
    T = res.T_target_source
    return se2_from_se3(T)


def _keep_earliest(map_pts: np.ndarray, new: np.ndarray, voxel: float) -> np.ndarray:
    allp = np.concatenate([map_pts, new])
    _, first = np.unique(np.floor(allp / voxel).astype(np.int64), axis=0, return_index=True)
    return allp[np.sort(first)]


# --- evaluation ------------------------------------------------------------------------------------------------
def drift(rec: dict, est: np.ndarray) -> dict:
    truth = rec["truth"]
    err = np.array(
        [math.dist(e[1:3], _truth_at(truth, e[0])[:2]) for e in est]
    )  # online, as the robot had it
    end = math.dist(est[-1, 1:3], _truth_at(truth, est[-1, 0])[:2])
    return {
        "end_error_m": round(end, 4),
        "drift_pct": round(100 * end / rec["path"], 3),
        "max_error_pct": round(100 * float(err.max()) / rec["path"], 3),
        "mean_error_m": round(float(err.mean()), 4),  # online
    }


METHODS = {
    "odometry": replay_odometry,
    "icp": lambda r: replay_slam(r, SlamConfig(loop_closure=False, degeneracy_threshold=0.0)),
    "icp+degeneracy": lambda r: replay_slam(r, SlamConfig(loop_closure=False, degeneracy_remap=True)),
    "icp+loop": lambda r: replay_slam(r, SlamConfig(degeneracy_threshold=0.0)),
    "icp+loop+degenerate edges": lambda r: replay_slam(r, SlamConfig()),
    "icp+loop+degeneracy": lambda r: replay_slam(r, SlamConfig(degeneracy_remap=True)),
    "small_gicp": replay_small_gicp,
}


def run(worlds, seeds, wheel_radius_error: float) -> dict:
    out: dict = {}
    for name in worlds:
        spec, waypoints = WORLDS[name]()
        rows: dict[str, list] = {m: [] for m in METHODS}
        for seed in seeds:
            rec = drive(spec, waypoints, seed, wheel_radius_error)
            for m, fn in METHODS.items():
                c0 = time.process_time()
                est, extra = fn(rec)
                d = (
                    drift(rec, est)
                    | extra
                    | {"cpu_s": round(time.process_time() - c0, 2), "path_m": round(rec["path"], 2)}
                )
                rows[m].append(d)
                print(
                    f"{name:9s} seed {seed}  {m:20s} " + "  ".join(f"{k} {v}" for k, v in d.items()),
                    flush=True,
                )
        out[name] = {m: _median(r) for m, r in rows.items()}
    return out


def _median(rows: list[dict]) -> dict:
    keys = rows[0].keys()
    return {k: float(np.median([r[k] for r in rows])) for k in keys} | {"runs": len(rows)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--worlds", nargs="+", choices=sorted(WORLDS), default=["corridor", "loop"])
    ap.add_argument(
        "--wheel-radius-error", type=float, default=0.01, help="odometry's radius error (relative)"
    )
    a = ap.parse_args()
    res = run(a.worlds, range(a.first_seed, a.first_seed + a.seeds), a.wheel_radius_error)
    print("\nmedian over seeds (simulated): drift = end position error as % of path length")
    for w, per in res.items():
        for m, d in per.items():
            kf = f"  keyframes {d['keyframe_error_m']:.3f} m" if "keyframe_error_m" in d else ""
            print(
                f"{w:9s} {m:26s} drift {d['drift_pct']:.3f} %  max {d['max_error_pct']:.3f} %  "
                f"online mean {d['mean_error_m']:.3f} m{kf}  cpu {d['cpu_s']:.1f} s"
            )
    print(json.dumps({"wheel_radius_error": a.wheel_radius_error, "results": res}))


if __name__ == "__main__":
    main()
