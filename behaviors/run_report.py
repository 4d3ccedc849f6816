"""What a mission leaves: the per-tick log, the summary, and the run folder (summary.json, config.json, ticks.jsonl,
the tree, map.npz and map.png, detection overlays, the event camera's outputs).

The run log is recorded after every tree tick from the session's handles (the SLAM, the world's ground truth,
the robot's command); the run folder is read from the session, never from the tree by node names.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import py_trees

from behaviors.tree import active_branch, active_leaf


class RunLog:
    """Trajectories (ground truth, SLAM, odometry), the tick log and the times of detection and arrival."""

    def __init__(self):
        self.gt, self.est, self.odom, self.ticks = [], [], [], []
        self.t_detect = None
        self.t_arrive = None

    def record(self, t: float, root, slam, backend, robot, t0: float = 0.0) -> None:
        """After a tick at robot time ``t`` (logged as ``t - t0``, the time since the start);
        ``backend.ground_truth_pose()``: the true pose in simulation, None on a real robot."""
        bb = py_trees.blackboard.Blackboard
        truth = backend.ground_truth_pose()
        gt = np.asarray(truth, dtype=np.float64) if truth is not None else np.full(3, np.nan)
        est = np.asarray(slam.pose, dtype=np.float64) if slam.T_map_odom is not None else np.full(3, np.nan)
        self.gt.append(gt)
        self.est.append(est)
        self.odom.append(slam.odom_at(t) if slam.T_map_odom is not None else np.full(3, np.nan))
        if self.t_detect is None and bb.get("/marker") is not None:
            self.t_detect = t - t0
        if self.t_arrive is None and bb.get("/arrived"):
            self.t_arrive = t - t0
        self.ticks.append(
            {
                "t": round(t - t0, 3),
                "branch": active_branch(root),
                "status": root.status.name,
                "pose": np.round(est, 4).tolist(),
                "gt": np.round(gt, 4).tolist(),
                "cmd": [round(c, 4) for c in robot.cmd],
                "msg": leaf.feedback_message if (leaf := active_leaf(root)) is not None else "",
            }
        )


def summarise(session, wall: float, cpu: float) -> dict:
    """The summary of a session that has ended (or been interrupted: ``session.reason``)."""
    cfg, target = session.config, session.target
    bb = py_trees.blackboard.Blackboard
    sim_t = session.elapsed
    s = _summary(
        session.success,
        session.reason or "not finished",
        session.log,
        session.slam,
        bb,
        target.truth,
        cfg.tree.standoff,
        wall,
        sim_t,
    )
    # on a shared machine the wall clock also measures the neighbours: sim seconds per CPU second too
    s["cpu_time_s"] = round(cpu, 3)
    s["real_time_factor_cpu"] = float(sim_t / cpu) if cpu > 0 else math.inf
    s.update(
        world=cfg.world.source,
        seed=cfg.seed,
        camera_profile=cfg.camera.profile,
        target={"dictionary": target.dictionary, "id": target.id, "size": target.size},
    )
    s["faults"] = {"profile": cfg.faults.profile, **getattr(session.backend, "fault_summary", dict)()}
    guard = next((b for b in session.root.iterate() if b.name == "Sensors_Fresh?"), None)
    # the task stopped for stale lidar / odometry
    s["stale_pauses"] = guard.pauses if guard is not None else 0
    sensors = next((b for b in session.root.iterate() if b.name == "Sensors_To_BB"), None)
    s["lidar_speckles_dropped"] = sensors.speckles if sensors is not None else 0
    # target detections too oblique to use (tree.detection.max_view_angle)
    s["oblique_detections_dropped"] = session.tree.detect.oblique
    # ids other than the target's that the detector read (distractors of its dictionary): ignored
    s["other_marker_detections"] = {str(k): v for k, v in sorted(session.tree.detect.others.items())}
    return s


def write_run_folder(session, out: Path, summary: dict, figures: bool = True) -> None:
    """The run folder of an ended session (``summary`` from :func:`summarise`, completed by the caller);
    ``figures``: with ``map.png`` and the detection overlays."""
    root, log = session.root, session.log
    bb = py_trees.blackboard.Blackboard
    truth = session.target.truth
    (out / "summary.json").write_text(_json(summary, indent=2) + "\n", encoding="utf-8")
    (out / "config.json").write_text(_json(session.config, indent=2) + "\n", encoding="utf-8")
    with open(out / "ticks.jsonl", "w", encoding="utf-8") as f:
        for row in log.ticks:
            f.write(_json(row) + "\n")
    (out / "tree_final.txt").write_text(
        py_trees.display.unicode_tree(root, show_status=True) + "\n", encoding="utf-8"
    )
    session.grid.save_npz(out / "map.npz")
    if figures:
        _plot_map(out / "map.png", session.grid, log, bb, truth)
        _write_overlays(out / "overlays", session.tree.detect, session.config.output.max_overlays)


def _summary(success, reason, rec, slam, bb, gt_marker, standoff, wall, sim_t) -> dict:
    gt = np.array(rec.gt)
    est = np.array(rec.est)
    odom = np.array(rec.odom)
    drift = np.hypot(*(est[:, :2] - gt[:, :2]).T)
    odrift = np.hypot(*(odom[:, :2] - gt[:, :2]).T)
    s = {
        "success": bool(success),
        "reason": reason,
        "sim_time_s": round(sim_t, 3),
        "sim_time_to_detection": rec.t_detect,
        "sim_time_to_arrival": rec.t_arrive if success else None,
        "marker_position_error_m": None,
        "standoff_error_m": None,
        "goal_position_error_m": None,
        "heading_error_deg": None,
        "path_length_m": float(np.sum(np.hypot(*np.diff(gt[:, :2], axis=0).T))) if len(gt) > 1 else 0.0,
        "slam_drift_m": float(drift[-1]),
        "slam_drift_max_m": float(np.nanmax(drift)) if np.isfinite(drift).any() else None,
        "odometry_drift_m": float(odrift[-1]),
        "keyframes": len(slam.keyframes),
        "scan_match_rate": float(np.mean([u.matched for u in slam.history])) if slam.history else 0.0,
        # loop closure: verified loop edges, and the optimisations that moved the keyframes (and rebuilt the grid)
        "loop_closures": len(slam.loop_closures),
        "slam_corrections": int(slam.corrections),
        "degenerate_scan_fraction": float(np.mean([u.degenerate > 0 for u in slam.history]))
        if slam.history
        else 0.0,
        "recoveries": int(bb.get("/recoveries") or 0),
        "wall_time_s": round(wall, 3),
        "real_time_factor": float(sim_t / wall) if wall > 0 else math.inf,
    }
    m = bb.get("/marker")
    if m is not None:
        s["marker_estimate"] = np.round(m.position, 4).tolist()
        s["marker_observations"] = int(m.n)
    if gt_marker is not None:
        T = np.asarray(gt_marker.T_world_marker)
        p, n = T[:3, 3], T[:2, 2] / max(np.linalg.norm(T[:2, 2]), 1e-9)
        s["marker_true"] = np.round(p, 4).tolist()
        if m is not None:
            s["marker_position_error_m"] = float(np.linalg.norm(np.asarray(m.position) - p))
        x, y, yaw = gt[-1]
        d = math.hypot(p[0] - x, p[1] - y)
        if success:
            s["standoff_error_m"] = float(d - standoff)
            ideal = p[:2] + standoff * n
            s["goal_position_error_m"] = float(np.hypot(*(ideal - [x, y])))
            bearing = math.atan2(p[1] - y, p[0] - x)
            s["heading_error_deg"] = float(
                abs(math.degrees((bearing - yaw + math.pi) % (2 * math.pi) - math.pi))
            )
    return s


def _jsonable(o):
    """Plain JSON values; NaN and infinities (no SLAM pose yet, a zero CPU time) become None (null)."""
    if dataclasses.is_dataclass(o):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(o).items()}
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _json(o, indent: int | None = None) -> str:
    """Strict JSON (no NaN / Infinity tokens, which most parsers refuse)."""
    return json.dumps(_jsonable(o), indent=indent, allow_nan=False)


def write_tree_files(root, out: Path) -> None:
    import shutil

    (out / "tree.txt").write_text(py_trees.display.unicode_tree(root) + "\n", encoding="utf-8")
    try:
        graph = py_trees.display.dot_tree(root)
        (out / "tree.dot").write_text(graph.to_string(), encoding="utf-8")
        if shutil.which("dot"):
            import subprocess

            subprocess.run(
                ["dot", "-Tpng", str(out / "tree.dot"), "-o", str(out / "tree.png")],
                check=False,
                capture_output=True,
                timeout=30,
            )
    except ImportError:  # pydot missing: the text tree is still there
        pass


def _plot_map(path: Path, grid, rec, bb, gt_marker) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (r, c) = grid.logodds.shape
    x0, y0 = grid.origin
    ext = [x0, x0 + c * grid.resolution, y0, y0 + r * grid.resolution]
    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    ax.imshow(grid.to_image(), cmap="gray", vmin=0, vmax=255, extent=ext, interpolation="nearest")
    gt, est = np.array(rec.gt), np.array(rec.est)
    ax.plot(gt[:, 0], gt[:, 1], "-", color="tab:green", lw=1.2, label="trajectory (ground truth)")
    ax.plot(est[:, 0], est[:, 1], "--", color="tab:blue", lw=1.0, label="trajectory (SLAM)")
    ax.plot(gt[0, 0], gt[0, 1], "o", color="tab:green", ms=6)
    ax.plot(gt[-1, 0], gt[-1, 1], "s", color="tab:green", ms=6)
    path_pts = bb.get("/path")
    if path_pts is not None and len(path_pts):
        ax.plot(
            path_pts[:, 0], path_pts[:, 1], "-", color="tab:red", lw=0.8, alpha=0.7, label="last planned path"
        )
    if gt_marker is not None:
        p = np.asarray(gt_marker.T_world_marker)[:3, 3]
        ax.plot(p[0], p[1], "*", color="gold", mec="k", ms=14, label="marker (true)")
    m = bb.get("/marker")
    if m is not None:
        ax.plot(m.position[0], m.position[1], "x", color="tab:red", ms=10, mew=2, label="marker (estimated)")
    goal = bb.get("/goal")
    if goal is not None:
        ax.arrow(
            goal[0],
            goal[1],
            0.25 * np.cos(goal[2]),
            0.25 * np.sin(goal[2]),
            width=0.02,
            color="tab:purple",
            label="standoff goal",
        )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _write_overlays(folder: Path, detect, max_overlays: int) -> None:
    import cv2

    from perception.aruco.overlay import draw_detections

    frames = detect.frames
    if not frames:
        return
    folder.mkdir(exist_ok=True)
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_overlays, len(frames))).round().astype(int))
    for i in idx:
        img, dets = frames[i]
        cam = getattr(detect.detector, "camera", None)
        bgr = cv2.cvtColor(np.asarray(img.rgb), cv2.COLOR_RGB2BGR)
        size = getattr(getattr(detect.detector, "config", None), "marker_size", None)
        over = draw_detections(
            bgr, dets, camera=cam, axis_length=(size or 0.1) * 0.5, note=f"t = {img.stamp:.2f} s"
        )
        cv2.imwrite(str(folder / f"detection_{i:04d}_t{img.stamp:07.2f}.png"), over)
