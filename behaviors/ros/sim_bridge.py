"""``eventbot-ros sim``: the simulated robot as a ROS 2 node on the sim clock, around a mission session.

The node is a thin adapter: the :class:`~behaviors.session.MissionSession` that ``eventbot-mission`` runs (built
from the same :class:`~behaviors.config.MissionConfig`), stepped every ``clock_dt`` of sim time, with a
:class:`RosSink` among its sinks: ``/clock`` and the sensor, perception and mission topics of
:data:`perception.messages.TOPICS` out; ``/cmd_vel`` in when the session has no task (``task=False``: the tree's
perception branch runs, an outside command drives).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from behaviors.config import MissionConfig, MissionError
from perception.messages import Frames, MessageSink


@dataclass(frozen=True)
class BridgeConfig:
    """The node's own settings; the mission is ``mission``."""

    mission: MissionConfig = field(default_factory=lambda: MissionConfig(task=False, max_sim_time=None))
    clock_dt: float = 0.02  # s of sim time per step and /clock message (the odometry period, 50 Hz)
    real_time_factor: float = 1.0  # sim seconds per wall second to pace to; 0: as fast as possible
    publish_aruco: bool = True  # False: leave /aruco/* to an ``eventbot-ros aruco`` node

    def __post_init__(self):
        if not (math.isfinite(self.clock_dt) and self.clock_dt > 0):
            raise MissionError(f"clock_dt must be a positive number of seconds, got {self.clock_dt!r}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor >= 0):
            raise MissionError(f"real_time_factor must be >= 0, got {self.real_time_factor!r}")


def _pace(wall0: float, t: float, rtf: float) -> None:
    if rtf > 0:
        ahead = wall0 + t / rtf - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)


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
        from perception.messages import TOPICS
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
        depth = (
            100 if topic == "/tf" else self.depth
        )  # as tf2's broadcaster: bursts of transforms are not lost
        return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def run_sim_node(
    cfg: BridgeConfig,
    record: str | Path | None = None,
    node_name: str = "eventbot_sim",
    args: list[str] | None = None,
    say: Callable[[str], None] | None = None,
) -> str:
    """Run the simulation node until stopped, the time budget is spent or the mission ends; returns why it
    stopped. ``record``: also record the same topics (a rosbag2 bag folder, or one MCAP file for a ``.mcap`` name)."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from behaviors.session import MissionSession
    from perception.ros.msgs import ros_environment, twist_to_cmd
    from perception.rosbag_recording import open_recorder

    say = say or (lambda s: None)
    recorder = open_recorder(record) if record else None
    ros_environment()
    # SIGINT / SIGTERM are the project's (eventbot.cli.run raises them as exceptions in this thread between two
    # steps), not rclpy's, which shut the context down under a running callback (an RCLError)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # the node is the clock: its own stamps are sim time by construction, not from a /clock subscription
    node = rclpy.create_node(node_name, parameter_overrides=[Parameter("use_sim_time", value=False)])
    sinks: list[MessageSink] = [RosSink(node)]
    if recorder is not None:
        sinks.append(recorder)
    session = None
    reason = "interrupted"
    try:
        session = MissionSession(cfg.mission, sinks, say=say, report_detections=cfg.publish_aruco)

        received = [0]

        def on_cmd(msg) -> None:
            received[0] += 1
            if not session.command(*twist_to_cmd(msg)):
                if cfg.mission.task:
                    node.get_logger().warning("/cmd_vel ignored: the mission drives the robot", once=True)
                else:
                    node.get_logger().warning("/cmd_vel with a non-finite velocity rejected")

        node.create_subscription(Twist, "/cmd_vel", on_cmd, 10)
        say(
            f"eventbot-ros sim: {session.backend.description}, "
            f"{'mission' if cfg.mission.task else '/cmd_vel'} drives, real-time factor {cfg.real_time_factor:g}"
        )
        wall0 = time.perf_counter()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not session.done:
            for _ in range(50):  # drain the queued commands: the latest one counts
                before = received[0]
                executor.spin_once(timeout_sec=0.0)
                if received[0] == before:
                    break
            session.step(cfg.clock_dt)
            _pace(wall0, session.time, cfg.real_time_factor)
        reason = session.reason if session.done else "interrupted"  # rclpy's signal handler ended the context
    except (KeyboardInterrupt, ExternalShutdownException) as exc:  # Ctrl-C / SIGTERM (eventbot.signals)
        reason = getattr(exc, "reason", "interrupted")
    finally:
        if session is not None:
            session.close()
        if recorder is not None:
            recorder.close()
        node.destroy_node()
        rclpy.try_shutdown()
    say(f"eventbot-ros sim: {reason} at t = {session.time if session else 0.0:.2f} s")
    return reason
