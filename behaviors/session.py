"""The composition root of a mission: :class:`MissionSession` builds one from a :class:`MissionConfig`.

It builds the robot backend (:class:`SimBackend`: the pybullet world, and the DAVIS rig around it with an event
camera; or a ROS 2 robot handed in, :class:`behaviors.ros.robot.RosBackend`), a :class:`BackendRobot` (the
:class:`~behaviors.interface.RobotInterface` the tree drives), SLAM with its occupancy grid, the ArUco detector and
the tree, and advances them with :meth:`MissionSession.step` on the sim clock: the tree ticks every
``robot.control_dt``, and every reading and perception result goes to the session's sinks
(:class:`perception.messages.MessageSink`: an MCAP recorder, the ROS 2 publishers of the bridge). Without a task
(``task=False``) the tree runs its perception branch alone and :meth:`command` drives the robot.
:meth:`results` gives the summary; :func:`behaviors.run_report.write_run_folder` writes the run folder.

Every front end builds missions here: ``eventbot-mission`` (:func:`behaviors.mission.run_mission`), the ROS 2 sim
bridge (:mod:`behaviors.ros.sim_bridge`), the benchmarks and the tests. This is the only module of :mod:`behaviors`
that imports :mod:`sim`. Ground truth is used for evaluation only.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterable
from typing import NamedTuple

import numpy as np
import py_trees

from behaviors.config import MissionConfig, MissionError
from behaviors.nodes import init_blackboard
from behaviors.run_report import RunLog
from behaviors.tree import active_branch, build_mission_tree
from perception.mapping import OccupancyGrid
from perception.messages import Fanout, MessageSink, recording_detector_factory
from perception.readings import SensorBatch
from perception.slam import ScanMatchingSlam

log = logging.getLogger(__name__)

ARRIVED = "arrived at the standoff in front of the marker"


class BackendRobot:
    """The tree's robot (:class:`~behaviors.interface.RobotInterface`) over a backend: its clock, its velocity
    command, and the readings the backend delivered, waiting here for the next poll."""

    def __init__(self, backend):
        self.backend = backend
        self._batch = SensorBatch()
        self.cmd = (0.0, 0.0)

    def now(self) -> float:
        return float(self.backend.time)

    def send_velocity(self, v: float, w: float) -> None:
        self.cmd = (float(v), float(w))
        self.backend.send_velocity(float(v), float(w))

    def stop(self) -> None:
        self.send_velocity(0.0, 0.0)

    def poll(self) -> SensorBatch:
        b, self._batch = self._batch, SensorBatch()
        return b

    def deliver(self, batch: SensorBatch) -> None:
        self._batch.extend(batch)


class SimBackend:
    """The pybullet world (with the DAVIS rig around it when the config has an event camera) as a mission's
    robot (:class:`~behaviors.interface.RobotBackend`)."""

    def __init__(self, cfg: MissionConfig):
        from sim.faults import fault_config
        from sim.sensors import camera_config
        from sim.world import World, world_spec_from_source

        src = cfg.world.source
        spec = world_spec_from_source(src, cfg.seed)
        self.camera = cam = camera_config(cfg.camera.profile, cfg.camera.size, cfg.camera.rate)
        self.faults = fault_config(cfg.faults.profile, **cfg.faults.rates())
        self.world = World(
            spec,
            seed=cfg.seed,
            camera_profile=cfg.camera.profile,
            gui=cfg.world.gui,
            camera=cam,
            faults=self.faults,
        )
        self.rig = None
        if cfg.events.enabled:  # the DAVIS is polled after every physics step
            from sim.davis import DavisRig

            self.rig = DavisRig(self.world)
        self.sim = self.rig or self.world
        self.markers = self.world.markers
        self.target_marker = self.world.target  # the world's target; its other markers are distractors
        self.bounds = self.world.bounds
        self.T_base_cam = cam.T_base_cam
        self.T_base_lidar = self.world.lidar_config.T_base_lidar
        self.T_base_events = self.rig.davis.T_base_cam if self.rig is not None else None
        self.event_source = self.rig
        self.description = f"world {src!r} seed {cfg.seed}, camera {cfg.camera.profile} {cam.width}x{cam.height} @ {cam.rate_hz:g} Hz"

    @property
    def time(self) -> float:
        return float(self.world.time)

    def resolved(self, cfg: MissionConfig) -> MissionConfig:
        """``cfg`` with the camera's size and rate and the fault rates as simulated."""
        cam = self.camera
        return dataclasses.replace(
            cfg,
            camera=dataclasses.replace(cfg.camera, size=(cam.width, cam.height), rate=cam.rate_hz),
            faults=dataclasses.replace(cfg.faults, **dataclasses.asdict(self.faults)),
        )

    def fault_summary(self) -> dict:
        """What the simulated faults did (sim.faults.Faults.summary), for the run's summary."""
        f = self.world.faults
        return {} if f is None else f.summary()

    def send_velocity(self, v: float, w: float) -> None:
        self.world.robot.cmd_vel(v, w)

    def advance(self, dt: float) -> SensorBatch:
        return self.sim.step(dt)

    def fault(self) -> str | None:
        return None

    def ground_truth_pose(self):
        return self.world.ground_truth_pose()

    def close(self) -> None:
        self.world.robot.cmd_vel(0.0, 0.0)
        self.world.close()


class Target(NamedTuple):
    dictionary: str
    id: int | None  # None: no task, detection of every id
    size: float
    truth: object | None  # the world's sim.markers.MarkerInfo (evaluation only)


def resolve_target(cfg: MissionConfig, markers: list, world_target=None) -> Target:
    """The target marker: what the config names, the rest from the world's marker that matches it: the world's
    own target (``world_target``, the marker its spec names; the others are distractors) when it matches, else
    the first that does (the world's target, or its first marker, when the config names none). A task needs a
    dictionary, an id and a size; perception alone needs a dictionary and a size."""
    t = cfg.target
    ordered = list(markers)
    if world_target is not None:
        ordered = [world_target] + [m for m in ordered if m is not world_target]
    same = [
        m
        for m in ordered
        if (t.id is None or m.id == t.id) and (t.dictionary is None or m.dictionary == t.dictionary)
    ]
    m = same[0] if same else None
    dictionary = t.dictionary or (m.dictionary if m else None)
    target_id = t.id if t.id is not None else (m.id if m else None)
    size = t.marker_size or (m.size if m else None)
    if dictionary is None or size is None or (cfg.task and target_id is None):
        raise MissionError(
            f"target marker (dictionary={t.dictionary}, id={t.id}) is not in world {cfg.world.source!r}: give "
            "target.dictionary, target.id and target.marker_size (--dict, --target-id, --marker-size)"
        )
    _check_target(dictionary, target_id, float(size))
    return Target(dictionary, None if target_id is None else int(target_id), float(size), m)


def _check_target(dictionary: str, target_id: int | None, size: float) -> None:
    """Refuse a dictionary, id or marker size the detector would refuse (or never find) at the first image."""
    from perception.aruco import ArucoConfig, ArucoError, dictionary_size

    try:
        ArucoConfig(dictionary=dictionary, marker_size=size)
    except ArucoError as exc:
        raise MissionError(f"target marker (dictionary {dictionary!r}, size {size!r} m): {exc}") from exc
    n = dictionary_size(dictionary)
    if target_id is not None and not 0 <= target_id < n:
        raise MissionError(f"target marker id {target_id} is not in {dictionary}: expected 0..{n - 1}")


def detector_factory(dictionary: str, size: float, target_id: int | None = None) -> Callable:
    """``make(image) -> ArucoDetector`` for the camera of the first image (its intrinsics and size). With
    ``target_id`` only the target's pose is refined (``ArucoConfig.pose_ids``: the tree uses no other marker's
    pose; the others keep the pose of their corners), which is most of a frame's detection time."""
    from perception.aruco import ArucoConfig, ArucoDetector
    from perception.camera import CameraModel

    pose_ids = None if target_id is None else (int(target_id),)
    cfg = ArucoConfig(dictionary=dictionary, marker_size=size, pose_ids=pose_ids)

    def make(img):
        h, w = np.asarray(img.rgb).shape[:2]
        return ArucoDetector(cfg, camera=CameraModel(img.K, img.dist, w, h))

    return make


class MissionSession:
    """One mission (or, without a task, the robot and its perception), stepped on the sim clock."""

    def __init__(
        self,
        cfg: MissionConfig,
        sinks: Iterable[MessageSink] = (),
        say: Callable[[str], None] | None = None,
        report_detections: bool = True,
        backend=None,
    ):
        """``sinks`` receive every reading and result; ``report_detections=False`` keeps the detections from
        them (another detector publishes them); ``backend``: the robot (default: the simulator the config
        describes, :class:`SimBackend`; a ROS 2 robot: :class:`behaviors.ros.robot.RosBackend`)."""
        self.say = say or (lambda s: None)
        self.out = Fanout(list(sinks))
        self.backend = backend if backend is not None else SimBackend(cfg)
        try:
            self._build(cfg, report_detections)
        except BaseException:
            self.backend.close()
            raise
        self.cmd = (0.0, 0.0)
        self._t_cmd = -math.inf
        self.t0 = self.time  # the robot clock at the start (0 in simulation; ROS time on a robot)
        self._next_tick = self._next_map = self._next_tree = self._next_progress = self.t0
        self.done = False
        self.reason: str | None = None
        self.log = RunLog()
        self._wall0 = self._cpu0 = None
        b = self.backend
        self.out.write_static_tf(b.T_base_cam, b.T_base_lidar, self.time, b.T_base_events)
        self.out.write_clock(self.time)

    def _build(self, cfg: MissionConfig, report_detections: bool) -> None:
        backend = self.backend
        self.target = target = resolve_target(cfg, backend.markers, getattr(backend, "target_marker", None))
        self.out.marker_size = target.size
        tree_cfg = dataclasses.replace(cfg.tree, target_id=-1 if target.id is None else target.id)
        #: the config as run: the target (and in simulation the camera's size and rate) filled in
        #: (``eventbot-mission --config RUN/config.json`` replays the run)
        self.config = backend.resolved(
            dataclasses.replace(
                cfg,
                target=dataclasses.replace(
                    cfg.target, dictionary=target.dictionary, id=target.id, marker_size=target.size
                ),
                tree=tree_cfg,
            )
        )
        self.robot = BackendRobot(backend)
        self.grid = OccupancyGrid.around(backend.bounds, cfg.grid, pad=1.0)
        self.slam = ScanMatchingSlam(cfg.slam, grid=self.grid, initial_pose=None)
        init_blackboard()
        self.tree = build_mission_tree(
            tree_cfg, cfg.max_sim_time or math.inf, task=cfg.task, event_camera=cfg.events.enabled
        )
        self.bt = py_trees.trees.BehaviourTree(self.tree.root)
        factory = detector_factory(target.dictionary, target.size, target.id)
        if self.out.sinks and report_detections:
            factory = recording_detector_factory(factory, self.out)
        self.bt.setup(
            robot=self.robot,
            slam=self.slam,
            detector_factory=factory,
            event_source=backend.event_source,
            sink=self.out,
        )

    # ------------------------------------------------------------------------------------------------ running
    @property
    def cfg(self) -> MissionConfig:
        return self.config

    @property
    def time(self) -> float:
        return float(self.backend.time)

    @property
    def elapsed(self) -> float:
        """Robot-clock seconds since the session started."""
        return self.time - self.t0

    @property
    def root(self) -> py_trees.behaviour.Behaviour:
        return self.tree.root

    def command(self, v: float, w: float) -> bool:
        """A velocity command from outside (``/cmd_vel``): False (ignored) while the task drives, or when not
        finite (logged; the last valid command stays)."""
        if self.config.task:
            return False
        v, w = float(v), float(w)
        if not (math.isfinite(v) and math.isfinite(w)):
            log.warning("velocity command rejected: non-finite (v=%r, w=%r); keeping %r", v, w, self.cmd)
            return False
        self.cmd, self._t_cmd = (v, w), self.time
        return True

    def step(self, dt: float) -> None:
        """Tick the tree when its period is due (ending the session when the task ends), then advance the world
        by ``dt`` of sim time and hand its readings to the robot and the sinks."""
        if self.done:
            return
        if self._wall0 is None:
            self._wall0, self._cpu0 = time.perf_counter(), time.process_time()
        cfg = self.config
        if not cfg.task:
            v, w = self.cmd if self.time - self._t_cmd <= cfg.robot.cmd_timeout else (0.0, 0.0)
            self.backend.send_velocity(v, w)
        if self.time + 1e-9 >= self._next_tick:
            self._next_tick += cfg.robot.control_dt
            self._tick()
            if self.done:
                return
        batch = self.backend.advance(dt)
        self.out.write_readings(batch)
        self.robot.deliver(batch)
        t = self.time
        fault = self.backend.fault()
        if fault is not None:
            self.finish(fault)
            return
        if not cfg.task and cfg.max_sim_time is not None and t - self.t0 >= cfg.max_sim_time - 1e-9:
            self.bt.tick()  # perception takes in the readings delivered since the last tick
            self.finish(f"max sim time {cfg.max_sim_time:g} s reached")
        self.out.write_clock(t)

    def _tick(self) -> None:
        self.bt.tick()
        t, root, cfg = self.time, self.tree.root, self.config
        self.log.record(t, root, self.slam, self.backend, self.robot, self.t0)
        running = root.status == py_trees.common.Status.RUNNING
        if t + 1e-9 >= self._next_map and self.slam.T_map_odom is not None:
            self._next_map = t + cfg.output.map_period
            self.out.write_map(self.grid, t, self.slam.T_map_odom)
        if cfg.task and (t + 1e-9 >= self._next_tree or not running):
            self._next_tree = t + cfg.output.tree_period
            self.out.write_tree(py_trees.display.unicode_tree(root, show_status=True), t)
        if t >= self._next_progress:
            self._next_progress += cfg.output.progress_period
            self.say(self.progress())
        if not running:
            bb = py_trees.blackboard.Blackboard
            ok = root.status == py_trees.common.Status.SUCCESS
            self.finish(
                ARRIVED if ok else (bb.get("/failure_reason") or f"tree ended with {root.status.name}")
            )
        elif (
            cfg.max_sim_time is not None and t - self.t0 > cfg.max_sim_time + 30.0
        ):  # the tree's budget failed
            self.finish("time budget exhausted (mission loop)")
        for sink in self.out.sinks:  # watchers (behaviors.video, behaviors.live_view) read the session
            if hasattr(sink, "on_tick"):
                sink.on_tick(self)

    def progress(self) -> str:
        return f"t={self.elapsed:6.1f} s  explored {self.grid.explored_area():5.1f} m^2  | {active_branch(self.root) or self.root.status.name}"

    def finish(self, reason: str) -> None:
        """End the session with ``reason`` (the robot stopped)."""
        if not self.done:
            self.done, self.reason = True, reason
            self.robot.stop()
            if self.slam.T_map_odom is not None:
                self.out.write_map(self.grid, self.time, self.slam.T_map_odom)

    @property
    def success(self) -> bool:
        return (
            self.done and self.reason == ARRIVED and self.tree.root.status == py_trees.common.Status.SUCCESS
        )

    def results(self) -> dict:
        """The run's summary (success, reason, times, errors against ground truth, drift, speed)."""
        from behaviors.run_report import summarise

        wall = time.perf_counter() - self._wall0 if self._wall0 is not None else 0.0
        cpu = time.process_time() - self._cpu0 if self._cpu0 is not None else 0.0
        return summarise(self, wall, cpu)

    def close(self) -> None:
        self.backend.close()
        py_trees.blackboard.Blackboard.clear()
