"""``eventbot-ros sim``: the pybullet simulation as a ROS 2 node on the sim clock.

:class:`SimSession` (no rclpy) builds the world, SLAM with its occupancy grid, the ArUco detector and, with
``mission=True``, the mission tree, and advances them in steps of ``clock_dt`` of sim time, handing every reading
and perception result to its sinks (:class:`perception.recording.MessageSink`: the ROS publishers of
:class:`RosSink`, an MCAP recorder, both). :func:`run_sim_node` wraps it in a node: ``/clock`` and the sensor,
perception and mission topics of :data:`perception.recording.TOPICS` out, ``/cmd_vel`` in.

Like :mod:`behaviors.mission`, this is a composition root: it imports :mod:`sim` and :mod:`behaviors`, lazily.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.errors import PerceptionError
from perception.recording import Frames, MessageSink, recording_detector_factory

log = logging.getLogger(__name__)


class BridgeError(PerceptionError):
    """Bad bridge configuration (world, camera, target marker)."""


@dataclass(frozen=True)
class SimBridgeConfig:
    world: str = "default"  # "default", a world YAML file, or "random" (seeded by ``seed``)
    seed: int = 0
    camera_profile: str = "sim"  # sim | real-robot (sim.sensors.CAMERA_PROFILES, the paper §4.7)
    camera_size: tuple[int, int] | None = None  # (width, height); None: the profile's (640x480)
    camera_rate: float | None = None  # Hz; None: the profile's
    clock_dt: float = 0.02  # s of sim time per step and /clock message (the odometry period, 50 Hz)
    control_dt: float = 0.1  # s, tree tick period (the lidar period), as behaviors.mission
    map_period: float = 1.0  # s of sim time between /map messages (map_server-like latched topic)
    tree_period: float = 0.5  # s of sim time between /mission/tree messages
    real_time_factor: float = 1.0  # sim seconds per wall second to pace to; 0: as fast as possible
    max_sim_time: float | None = None  # s; None: run until stopped (or the mission ends)
    mission: bool = False  # run the behaviour tree; /cmd_vel is then ignored
    aruco: bool = True  # publish detections (False: leave /aruco/* to an ``eventbot-ros aruco`` node)
    # events of a simulated DAVIS240 (sim.davis: its own mount, rendered adaptively so that the image moves at most
    # 1 px between samples) as event frames at its APS rate, and the paper's tracker on them
    events: bool = False
    dictionary: str | None = None  # target / detector dictionary; None: the world's first marker
    target_id: int | None = None
    marker_size: float | None = None  # m; None: from the world file
    cmd_timeout: float = 0.6  # s of sim time after which a /cmd_vel stops (kobuki_node's cmd_vel_timeout)
    gui: bool = False

    def __post_init__(self):
        for name in ("clock_dt", "control_dt", "map_period", "tree_period", "cmd_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise BridgeError(f"SimBridgeConfig.{name} must be a positive number of seconds, got {v!r}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0):
            raise BridgeError(f"SimBridgeConfig.real_time_factor must be >= 0, got {self.real_time_factor!r}")
        if self.max_sim_time is not None and not self.max_sim_time > 0:
            raise BridgeError(
                f"SimBridgeConfig.max_sim_time must be positive or None, got {self.max_sim_time!r}"
            )


class Fanout:
    """Calls the same ``write_*`` method on several sinks."""

    def __init__(self, sinks: list[MessageSink]):
        self.sinks = list(sinks)

    @property
    def marker_size(self) -> float:
        return self.sinks[0].marker_size if self.sinks else 0.1

    @marker_size.setter
    def marker_size(self, v: float) -> None:
        for s in self.sinks:
            s.marker_size = v

    def __getattr__(self, name: str) -> Callable:
        if not name.startswith("write_"):
            raise AttributeError(name)

        def call(*args, **kwargs):
            for s in self.sinks:
                getattr(s, name)(*args, **kwargs)

        return call


def _robot_interface():
    from behaviors.interface import RobotInterface, SensorBatch

    class BridgeRobot(RobotInterface):
        """The tree's robot: the world's clock and base, readings handed over by the session."""

        def __init__(self, world):
            self.world = world
            self.batch = SensorBatch()

        def now(self) -> float:
            return float(self.world.time)

        def send_velocity(self, v: float, w: float) -> None:
            self.world.robot.cmd_vel(float(v), float(w))

        def poll(self):
            b, self.batch = self.batch, SensorBatch()
            return b

    return BridgeRobot


class SimSession:
    """The simulated robot and its perception (and mission), stepped on the sim clock, reporting to sinks."""

    def __init__(
        self, cfg: SimBridgeConfig, sinks: list[MessageSink], say: Callable[[str], None] | None = None
    ):
        from perception.mapping import GridConfig, OccupancyGrid
        from perception.slam import ScanMatchingSlam, SlamConfig
        from sim.sensors import camera_config
        from sim.world import World, load_world_spec, random_world_spec

        self.cfg = cfg
        self.out = Fanout(sinks)
        self.say = say or (lambda s: None)
        spec = random_world_spec(cfg.seed) if cfg.world == "random" else load_world_spec(cfg.world)
        cam = self.camera_config = camera_config(cfg.camera_profile, cfg.camera_size, cfg.camera_rate)
        self.world = World(spec, seed=cfg.seed, camera_profile=cfg.camera_profile, gui=cfg.gui, camera=cam)
        self.sim = self.world  # what step() advances: the world, or the DAVIS rig around it
        self.events = None
        try:
            self.dictionary, self.target_id, self.marker_size = self._target()
            self.out.marker_size = self.marker_size
            self.grid = OccupancyGrid.around(self.world.bounds, GridConfig(), pad=1.0)
            self.slam = ScanMatchingSlam(SlamConfig(), grid=self.grid, initial_pose=None)
            self.detector = None
            self.tree = self.root = self.robot = None
            if cfg.events:
                self._build_events()
            if cfg.mission:
                self._build_mission()
        except Exception:
            self.world.close()
            raise
        self.cmd = (0.0, 0.0)
        self._t_cmd = -math.inf
        self._next_map = 0.0
        self._next_tree = 0.0
        self._next_tick = 0.0
        self._wall0: float | None = None
        self.done = False
        self.reason = ""
        T_base_events = self.events.davis.T_base_cam if self.events is not None else None
        self.out.write_static_tf(cam.T_base_cam, self.world.lidar_config.T_base_lidar, 0.0, T_base_events)
        self.out.write_clock(0.0)

    # ------------------------------------------------------------------------------------------------ building
    def _target(self) -> tuple[str, int | None, float]:
        cfg, markers = self.cfg, self.world.markers
        same = [
            m
            for m in markers
            if (cfg.dictionary is None or m.dictionary == cfg.dictionary)
            and (cfg.target_id is None or m.id == cfg.target_id)
        ]
        m = same[0] if same else None
        dictionary = cfg.dictionary or (m.dictionary if m else "DICT_ARUCO_ORIGINAL")
        target = cfg.target_id if cfg.target_id is not None else (m.id if m else None)
        size = cfg.marker_size or (m.size if m else None)
        if size is None:
            raise BridgeError(
                f"world {cfg.world!r} has no marker of dict={cfg.dictionary} id={cfg.target_id}: give the marker size"
            )
        if cfg.mission and target is None:
            raise BridgeError(f"world {cfg.world!r} has no marker: give the target dictionary, id and size")
        return dictionary, target, float(size)

    def _detector_factory(self) -> Callable:
        from perception.aruco import ArucoConfig, ArucoDetector
        from perception.camera import CameraModel

        cfg = ArucoConfig(dictionary=self.dictionary, marker_size=self.marker_size)

        def make(img):
            h, w = np.asarray(img.rgb).shape[:2]
            return ArucoDetector(cfg, camera=CameraModel(img.K, img.dist, w, h))

        return make

    def _build_mission(self) -> None:
        import py_trees

        from behaviors.nodes import init_blackboard
        from behaviors.tree import TreeConfig, build_tree

        max_t = self.cfg.max_sim_time or TreeConfig().max_sim_time
        tree_cfg = TreeConfig(target_id=int(self.target_id), max_sim_time=max_t)
        self.robot = _robot_interface()(self.sim)
        init_blackboard()
        self.root = build_tree(tree_cfg)
        self.tree = py_trees.trees.BehaviourTree(self.root)
        factory = self._detector_factory()
        if self.cfg.aruco:  # the tree's detections on /aruco/*
            factory = recording_detector_factory(factory, self.out)
        self.tree.setup(robot=self.robot, slam=self.slam, detector_factory=factory)

    def _build_events(self) -> None:
        from perception.event_features import EventFeatureTracker
        from sim.davis import DavisRig

        self.sim = self.events = DavisRig(self.world)
        self.event_tracker = EventFeatureTracker(self.events.K, self.events.sensor_size)
        self._event_chunks: list[np.ndarray] = []
        self._aps_seen = False

    # ------------------------------------------------------------------------------------------------ running
    @property
    def time(self) -> float:
        return float(self.world.time)

    def command(self, v: float, w: float) -> bool:
        """A velocity command from outside (``/cmd_vel``); ignored (False) while the mission drives, and
        rejected (False, with a logged warning; the last valid command stays) when not finite."""
        if self.cfg.mission:
            return False
        v, w = float(v), float(w)
        if not (math.isfinite(v) and math.isfinite(w)):
            log.warning("/cmd_vel rejected: non-finite velocity (v=%r, w=%r); keeping %r", v, w, self.cmd)
            return False
        self.cmd = (v, w)
        self._t_cmd = self.time
        return True

    def step(self) -> None:
        """Advance ``clock_dt`` of sim time: readings, perception, the tree at its period, /clock; then pace."""
        if self.done:
            return
        cfg = self.cfg
        if self._wall0 is None:
            self._wall0 = time.perf_counter()
        if not cfg.mission:
            v, w = self.cmd if self.time - self._t_cmd <= cfg.cmd_timeout else (0.0, 0.0)
            self.world.robot.cmd_vel(v, w)
        elif self.time + 1e-9 >= self._next_tick:
            self._next_tick += cfg.control_dt
            self._tick()
        readings = self.sim.step(cfg.clock_dt)
        t = self.time
        self.out.write_readings(readings)
        if self.robot is not None:
            self.robot.batch.extend(readings)
        else:
            self._perceive(readings)
        if self.events is not None:
            for packet in self.events.poll_packets():
                self._events(packet)
        if t + 1e-9 >= self._next_map and self.slam.T_map_odom is not None:
            self._next_map += cfg.map_period
            self.out.write_map(self.grid, t, self.slam.T_map_odom)
        self.out.write_clock(t)
        if cfg.max_sim_time is not None and t >= cfg.max_sim_time - 1e-9 and not self.done:
            self.done, self.reason = True, self.reason or f"max sim time {cfg.max_sim_time:g} s reached"
        self._pace(t)

    def _tick(self) -> None:
        import py_trees

        self.tree.tick()
        t = self.time
        if t + 1e-9 >= self._next_tree or self.root.status != py_trees.common.Status.RUNNING:
            self._next_tree += self.cfg.tree_period
            self.out.write_tree(py_trees.display.unicode_tree(self.root, show_status=True), t)
        if self.root.status != py_trees.common.Status.RUNNING:
            bb = py_trees.blackboard.Blackboard
            self.world.robot.cmd_vel(0.0, 0.0)
            self.done = True
            self.reason = (
                "arrived at the standoff in front of the marker"
                if self.root.status == py_trees.common.Status.SUCCESS
                else (bb.get("/failure_reason") or f"tree ended with {self.root.status.name}")
            )

    def _perceive(self, readings) -> None:
        """SLAM (odometry, scans) and ArUco detection when the tree does not run them."""
        for r in readings:
            if hasattr(r, "yaw"):
                self.slam.add_odometry(r.t, (r.x, r.y, r.yaw))
            elif hasattr(r, "ranges") and self.slam.T_map_odom is not None:
                self.slam.process_scan(r.t, r.angles, r.ranges, r.range_max, r.T_base_lidar, r.range_min)
            elif hasattr(r, "rgb") and self.cfg.aruco:
                if self.detector is None:
                    self.detector = self._detector_factory()(r)
                self.out.write_aruco(self.detector.detect(r.rgb, t=r.stamp), r.t, r.stamp)

    def _events(self, packet) -> None:
        """A DAVIS packet: its events to the tracker; at every APS frame an event frame of the events since the
        previous one (the APS rate, 20 Hz), and the tracked features of each event frame the tracker completes."""
        self._event_chunks.append(packet.events)
        if packet.aps_frame is not None:
            ev = np.concatenate(self._event_chunks)
            self._event_chunks = []
            if self._aps_seen:  # the first APS frame only starts the stream
                w, h = self.events.sensor_size
                self.out.write_events(ev, w, h, packet.t)
            self._aps_seen = True
        for r in self.event_tracker.process(packet):  # the paper's tracker on the DAVIS events
            self.out.write_features(r.positions, r.frame.t)

    def _pace(self, t: float) -> None:
        rtf = self.cfg.real_time_factor
        if rtf > 0:
            ahead = self._wall0 + t / rtf - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)

    def close(self) -> None:
        self.world.robot.cmd_vel(0.0, 0.0)
        self.world.close()


# ---------------------------------------------------------------------------------------------------- ROS
class RosSink(MessageSink):
    """Publishes messages on the bridge's topics from an rclpy node (publishers made on first use; /map and
    /tf_static latched). Topics whose message package is not installed (e.g. tf2_msgs) are skipped."""

    LATCHED = ("/map", "/tf_static")

    def __init__(self, node, frames: Frames | None = None, depth: int = 10):
        super().__init__(frames or Frames())
        self.node = node
        self.depth = depth
        self._pubs: dict[str, object] = {}
        self.skipped: set[str] = set()

    def emit(self, topic: str, msg: dict, t: float) -> None:
        from perception.recording import TOPICS
        from perception.ros.msgs import RosMessageError, message_class, topic_message

        if topic in self.skipped:
            return
        pub = self._pubs.get(topic)
        if pub is None:
            try:
                cls = message_class(TOPICS[topic])
            except RosMessageError as exc:
                self.skipped.add(topic)
                self.node.get_logger().warning(f"not publishing {topic}: {exc}")
                return
            pub = self._pubs[topic] = self.node.create_publisher(cls, topic, self._qos(topic))
        pub.publish(topic_message(topic, msg))

    def _qos(self, topic: str):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        if topic in self.LATCHED:
            return QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
            )
        return QoSProfile(depth=self.depth, reliability=ReliabilityPolicy.RELIABLE)


def run_sim_node(
    cfg: SimBridgeConfig,
    record: str | Path | None = None,
    node_name: str = "eventbot_sim",
    args: list[str] | None = None,
    say: Callable[[str], None] | None = None,
) -> str:
    """Run the simulation node until stopped, the time budget is spent or the mission ends; returns why it
    stopped. ``record``: also write an MCAP file of the same topics."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from perception.recording import McapRecorder
    from perception.ros.msgs import ros_environment, twist_to_cmd

    say = say or (lambda s: None)
    recorder = McapRecorder(record) if record else None
    ros_environment()
    rclpy.init(args=args)
    # the node is the clock: its own stamps are sim time by construction, not from a /clock subscription
    node = rclpy.create_node(node_name, parameter_overrides=[Parameter("use_sim_time", value=False)])
    sinks: list[MessageSink] = [RosSink(node)]
    if recorder is not None:
        sinks.append(recorder)
    session = None
    reason = "interrupted"
    try:
        session = SimSession(cfg, sinks, say=say)

        received = [0]

        def on_cmd(msg) -> None:
            received[0] += 1
            if not session.command(*twist_to_cmd(msg)):
                if cfg.mission:
                    node.get_logger().warning("/cmd_vel ignored: the mission drives the robot", once=True)
                else:
                    node.get_logger().warning("/cmd_vel with a non-finite velocity rejected")

        node.create_subscription(Twist, "/cmd_vel", on_cmd, 10)
        c = session.camera_config
        say(
            f"eventbot-ros sim: world {cfg.world!r}, camera {c.width}x{c.height} @ {c.rate_hz:g} Hz, "
            f"{'mission' if cfg.mission else '/cmd_vel'} drives, real-time factor {cfg.real_time_factor:g}"
        )
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not session.done:
            for _ in range(50):  # drain the queued commands: the latest one counts
                before = received[0]
                executor.spin_once(timeout_sec=0.0)
                if received[0] == before:
                    break
            session.step()
        reason = session.reason if session.done else "interrupted"  # rclpy's signal handler ended the context
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C / SIGTERM
        reason = "interrupted"
    finally:
        if session is not None:
            session.close()
        if recorder is not None:
            recorder.close()
        node.destroy_node()
        rclpy.try_shutdown()
    say(f"eventbot-ros sim: {reason} at t = {session.time if session else 0.0:.2f} s")
    return reason
