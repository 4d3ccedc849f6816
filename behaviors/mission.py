"""The composition root of a simulated mission: the pybullet world, perception, the tree, the run folder.

This is the only module of :mod:`behaviors` that imports :mod:`sim`. :func:`run_mission` builds the world, a
:class:`SimRobot` (the :class:`~behaviors.interface.RobotInterface` over ``sim.World``), SLAM with its occupancy
grid, the ArUco detector and the tree; ticks the tree once per control step of the sim clock; and writes the run
folder (summary, map, overlays, tree, tick log, resolved config). Ground truth is used for evaluation only.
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
import py_trees

from behaviors.errors import BehaviorsError
from behaviors.interface import RobotInterface, SensorBatch
from behaviors.nodes import init_blackboard
from behaviors.tree import TreeConfig, active_branch, active_leaf, build_tree, find
from perception.mapping import GridConfig, OccupancyGrid
from perception.slam import ScanMatchingSlam, SlamConfig


class MissionError(BehaviorsError):
    """Bad mission configuration (world, target marker, camera)."""


@dataclass(frozen=True)
class MissionConfig:
    world: str = "default"  # "default", a world YAML file, or "random" (seeded by ``seed``)
    seed: int = 0
    camera_profile: str = "sim"  # sim (30 Hz, no latency) | real-robot (1.7 Hz, latency), the paper §4.7
    # camera overrides (None: the profile's 640x480 at 30 Hz / 1.7 Hz); the mission renders at the camera rate
    camera_size: tuple[int, int] | None = None
    camera_rate: float | None = None
    dictionary: str | None = None  # target marker; None: the world's first marker
    target_id: int | None = None
    marker_size: float | None = None  # m, printed side; None: from the world file (known to the operator)
    max_sim_time: float = 300.0  # s, time budget of the task
    control_dt: float = 0.1  # s, tree tick period on the sim clock (the lidar rate)
    gui: bool = False
    progress_period: float = 10.0  # s of sim time between progress lines
    max_overlays: int = 12
    event_camera: bool = False  # a DAVIS on the robot (sim.davis) and the event-ICP tracker (Event_Features)
    record: str | None = None  # MCAP file name in the run folder (ROS 2 topics, opens in Foxglove), or None
    tree: TreeConfig = field(default_factory=TreeConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)


class SimRobot(RobotInterface):
    """RobotInterface over a ``sim.World``: readings delivered by ``World.step`` wait here for the next poll."""

    def __init__(self, world, on_readings: Callable | None = None):
        self.world = world
        self._batch = SensorBatch()
        self.cmd = (0.0, 0.0)
        self.on_readings = on_readings  # called with each step's readings (e.g. a run recorder)

    def now(self) -> float:
        return float(self.world.time)

    def send_velocity(self, v: float, w: float) -> None:
        self.cmd = (float(v), float(w))
        self.world.robot.cmd_vel(float(v), float(w))

    def poll(self) -> SensorBatch:
        b, self._batch = self._batch, SensorBatch()
        return b

    def step(self, dt: float) -> None:
        readings = self.world.step(dt)
        self._batch.extend(readings)
        if self.on_readings is not None:
            self.on_readings(readings)


def _camera_config(cfg: MissionConfig):
    from sim.sensors import camera_config

    return camera_config(cfg.camera_profile, cfg.camera_size, cfg.camera_rate)


def _load_spec(cfg: MissionConfig):
    from sim.world import load_world_spec, random_world_spec

    if cfg.world == "random":
        return random_world_spec(cfg.seed)
    return load_world_spec(cfg.world)


def _target(cfg: MissionConfig, markers) -> tuple[str, int, float, object]:
    """(dictionary, id, size, ground-truth MarkerInfo or None)."""
    if cfg.target_id is None and cfg.dictionary is None:
        if not markers:
            raise MissionError(f"world {cfg.world!r} has no marker: give --dict and --target-id")
        m = markers[0]
        return m.dictionary, int(m.id), float(cfg.marker_size or m.size), m
    same = [
        m
        for m in markers
        if (cfg.target_id is None or m.id == cfg.target_id)
        and (cfg.dictionary is None or m.dictionary == cfg.dictionary)
    ]
    gt = same[0] if same else None
    dictionary = cfg.dictionary or (gt.dictionary if gt else None)
    target_id = cfg.target_id if cfg.target_id is not None else (gt.id if gt else None)
    size = cfg.marker_size or (gt.size if gt else None)
    if dictionary is None or target_id is None or size is None:
        raise MissionError(
            f"target marker (dict={cfg.dictionary}, id={cfg.target_id}) is not in world {cfg.world!r}: "
            "give --dict, --target-id and the marker size"
        )
    return dictionary, int(target_id), float(size), gt


def _check_target(dictionary: str, target_id: int, size: float) -> None:
    """Refuse a dictionary, id or marker size the detector would refuse (or never find) at the first image."""
    from perception.aruco import ArucoConfig, ArucoError, dictionary_size

    try:
        ArucoConfig(dictionary=dictionary, marker_size=size)
    except ArucoError as exc:
        raise MissionError(f"target marker (dictionary {dictionary!r}, size {size!r} m): {exc}") from exc
    n = dictionary_size(dictionary)
    if not 0 <= target_id < n:
        raise MissionError(f"target marker id {target_id} is not in {dictionary}: expected 0..{n - 1}")


def _detector_factory(dictionary: str, size: float) -> Callable:
    from perception.aruco import ArucoConfig, ArucoDetector
    from perception.camera import CameraModel

    def make(img):
        h, w = img.rgb.shape[:2]
        return ArucoDetector(
            ArucoConfig(dictionary=dictionary, marker_size=size), camera=CameraModel(img.K, img.dist, w, h)
        )

    return make


class _Recorder:
    """Trajectories, tick log and timing of a run."""

    def __init__(self):
        self.gt, self.est, self.odom, self.ticks = [], [], [], []
        self.t_detect = None
        self.t_arrive = None


def run_mission(cfg: MissionConfig, out: str | Path, progress: Callable[[str], None] | None = None) -> dict:
    """Run one mission and write its folder; returns the summary (also in ``out/summary.json``)."""
    from sim.world import World

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    spec = _load_spec(cfg)
    cam_cfg = _camera_config(cfg)
    world = World(spec, seed=cfg.seed, camera_profile=cfg.camera_profile, gui=cfg.gui, camera=cam_cfg)
    mcap = None
    try:
        dictionary, target_id, size, gt_marker = _target(cfg, world.markers)
        _check_target(dictionary, target_id, size)
        tree_cfg = dataclasses.replace(
            cfg.tree, target_id=target_id, max_sim_time=cfg.max_sim_time, event_camera=cfg.event_camera
        )
        resolved = dataclasses.replace(
            cfg,
            dictionary=dictionary,
            target_id=target_id,
            marker_size=size,
            tree=tree_cfg,
            camera_size=(cam_cfg.width, cam_cfg.height),
            camera_rate=cam_cfg.rate_hz,
        )
        rig = None
        if cfg.event_camera:  # the DAVIS is polled after every physics step
            from sim.davis import DavisRig

            rig = DavisRig(world)
        if cfg.record:
            from perception.recording import RunRecorder

            mcap = RunRecorder(out / cfg.record)
            mcap.write_static_tf(cam_cfg.T_base_cam, world.lidar_config.T_base_lidar)
        robot = SimRobot(world if rig is None else rig, on_readings=mcap.write_readings if mcap else None)
        grid = OccupancyGrid.around(world.bounds, cfg.grid, pad=1.0)
        slam = ScanMatchingSlam(cfg.slam, grid=grid, initial_pose=None)
        init_blackboard()
        root = build_tree(tree_cfg)
        tree = py_trees.trees.BehaviourTree(root)
        factory = _detector_factory(dictionary, size)
        if mcap is not None:
            from perception.recording import recording_detector_factory

            factory = recording_detector_factory(factory, mcap)
        tree.setup(robot=robot, slam=slam, detector_factory=factory, event_source=rig)
        _write_tree(root, out)
        rec = _Recorder()
        bb = py_trees.blackboard.Blackboard
        reason = None
        wall0, cpu0 = time.perf_counter(), time.process_time()
        next_progress = 0.0
        say(
            f"world {cfg.world!r} seed {cfg.seed}, camera {cfg.camera_profile} {cam_cfg.width}x{cam_cfg.height} @ {cam_cfg.rate_hz:g} Hz, target {dictionary} id {target_id} ({size:g} m)"
        )
        try:
            while True:
                tree.tick()
                t = robot.now()
                _record(rec, t, root, slam, world, robot, bb)
                if mcap is not None:
                    mcap.tick(
                        t,
                        lambda: py_trees.display.unicode_tree(root, show_status=True),
                        slam.grid,
                        slam.T_map_odom,
                    )
                if t >= next_progress:
                    next_progress += cfg.progress_period
                    say(
                        f"t={t:6.1f} s  explored {grid.explored_area():5.1f} m^2  | {active_branch(root) or root.status.name}"
                    )
                if root.status != py_trees.common.Status.RUNNING:
                    break
                if t > cfg.max_sim_time + 30.0:  # the tree's own budget failed to stop it
                    reason = "time budget exhausted (mission loop)"
                    break
                robot.step(cfg.control_dt)
        except KeyboardInterrupt:
            reason = "interrupted"
        world.robot.cmd_vel(0.0, 0.0)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        success = root.status == py_trees.common.Status.SUCCESS and reason is None
        if reason is None:
            reason = (
                "arrived at the standoff in front of the marker"
                if success
                else (bb.get("/failure_reason") or f"tree ended with {root.status.name}")
            )
        summary = _summary(
            success, reason, rec, slam, world, bb, gt_marker, tree_cfg.standoff, wall, robot.now()
        )
        # on a shared machine the wall clock also measures the neighbours: sim seconds per CPU second too
        summary["cpu_time_s"] = round(cpu, 3)
        summary["real_time_factor_cpu"] = float(robot.now() / cpu) if cpu > 0 else math.inf
        summary.update(
            world=cfg.world,
            seed=cfg.seed,
            camera_profile=cfg.camera_profile,
            target={"dictionary": dictionary, "id": target_id, "size": size},
        )
        if rig is not None:
            from behaviors.event_nodes import event_outputs

            summary["event_camera"] = event_outputs(find(root, "Event_Features"), out)
        if mcap is not None:
            mcap.tick(
                robot.now(),
                py_trees.display.unicode_tree(root, show_status=True),
                slam.grid,
                slam.T_map_odom,
                final=True,
            )
            mcap.close()
            mcap = None
            summary["recording"] = cfg.record
        _write_outputs(out, summary, resolved, rec, grid, bb, gt_marker, root)
        say(
            f"{'SUCCESS' if success else 'FAILURE'}: {reason} (sim {robot.now():.1f} s, real-time factor {summary['real_time_factor']:.2f})"
        )
        return summary
    finally:
        if mcap is not None:  # a failed or interrupted run still closes its recording
            mcap.close()
        world.close()
        py_trees.blackboard.Blackboard.clear()


def _record(rec: _Recorder, t, root, slam, world, robot, bb) -> None:
    gt = np.asarray(world.ground_truth_pose(), dtype=np.float64)
    est = np.asarray(slam.pose, dtype=np.float64) if slam.T_map_odom is not None else np.full(3, np.nan)
    rec.gt.append(gt)
    rec.est.append(est)
    rec.odom.append(slam.odom_at(t) if slam.T_map_odom is not None else np.full(3, np.nan))
    if rec.t_detect is None and bb.get("/marker") is not None:
        rec.t_detect = t
    if rec.t_arrive is None and bb.get("/arrived"):
        rec.t_arrive = t
    rec.ticks.append(
        {
            "t": round(t, 3),
            "branch": active_branch(root),
            "status": root.status.name,
            "pose": np.round(est, 4).tolist(),
            "gt": np.round(gt, 4).tolist(),
            "cmd": [round(c, 4) for c in robot.cmd],
            "msg": leaf.feedback_message if (leaf := active_leaf(root)) is not None else "",
        }
    )


def _summary(success, reason, rec, slam, world, bb, gt_marker, standoff, wall, sim_t) -> dict:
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


def _write_tree(root, out: Path) -> None:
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


def _write_outputs(out: Path, summary, resolved, rec, grid, bb, gt_marker, root) -> None:
    (out / "summary.json").write_text(_json(summary, indent=2) + "\n", encoding="utf-8")
    (out / "config.json").write_text(_json(resolved, indent=2) + "\n", encoding="utf-8")
    with open(out / "ticks.jsonl", "w", encoding="utf-8") as f:
        for row in rec.ticks:
            f.write(_json(row) + "\n")
    (out / "tree_final.txt").write_text(
        py_trees.display.unicode_tree(root, show_status=True) + "\n", encoding="utf-8"
    )
    grid.save_npz(out / "map.npz")
    _plot_map(out / "map.png", grid, rec, bb, gt_marker)
    _write_overlays(out / "overlays", find(root, "Detect_ArUco"), resolved.max_overlays)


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
