"""A ROS 2 robot as a mission backend: ``/scan``, ``/odom`` and a camera in, velocity commands out.

:class:`RosBackend` is the :class:`~behaviors.interface.RobotBackend` of ``eventbot-ros mission``: an rclpy node that
subscribes to the robot's laser scan, wheel odometry, camera image and camera info with sensor-data QoS (best
effort, as most drivers publish, REP 2003; a reliable publisher is received too), turns them into the project's
readings (:mod:`perception.readings`), and publishes ``geometry_msgs/Twist`` (or ``TwistStamped``) velocity
commands. Its clock is the node's: ROS time, or sim time from ``/clock`` with ``use_sim_time``. Camera and laser
mounts come from ``/tf_static`` (when tf2_msgs is installed and the base publishes them) or from parameters.

Every topic name, frame, mount and limit is a declared ROS parameter with a description
(:data:`PARAMETERS`); :data:`PRESETS` holds the values of known robots.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import numpy as np

from behaviors.config import MissionError
from perception.readings import CameraImage, LidarScan, Odometry, SensorBatch

# s of wall time with the robot clock standing still before the base is stopped (the tree, which cannot tick
# without the clock, would stop it after tree.stale.lidar_after = 0.5 s of stale scans)
FROZEN_CLOCK_STOP = 0.5


@dataclass(frozen=True)
class RosRobotConfig:
    scan_topic: str = "/scan"
    odom_topic: str = "/odom"
    image_topic: str = "/camera/image_raw"
    camera_info_topic: str = "/camera/camera_info"
    cmd_vel_topic: str = "/cmd_vel"
    cmd_vel_stamped: bool = (
        False  # geometry_msgs/TwistStamped (Jazzy's Nav2 and the Turtlebot 4) instead of Twist
    )
    base_frame: str = "base_link"
    camera_mount: tuple[float, ...] = (
        0.08,
        0.0,
        0.30,
        0.0,
    )  # x, y, z (m), downward pitch (deg), forward-looking
    laser_mount: tuple[float, ...] = (0.0, 0.0, 0.18, 0.0)  # x, y, z (m), yaw (deg)
    # s of robot clock without a scan or odometry: the run ends (the tree has stopped the robot after 0.5 s,
    # tree.stale.lidar_after / odometry_after, and waits for the data; the same 10 s as tree.stale.timeout)
    stale_timeout: float = 10.0
    clock_timeout: float = (
        30.0  # s of wall time with the robot clock standing still (the robot stopped): the run ends
    )
    map_size: float = 30.0  # m, side of the square occupancy grid around the odometry origin
    robot_radius: float = 0.178  # m, the planner's lethal radius
    max_linear_speed: float = 0.5  # m/s while exploring (the approach uses at most half of it)
    max_angular_speed: float = 2.0  # rad/s

    def __post_init__(self):
        for name in ("stale_timeout", "clock_timeout", "map_size", "robot_radius", "max_linear_speed",
                     "max_angular_speed"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise MissionError(f"ROS parameter {name} must be a positive number, got {v!r}")
        if len(self.camera_mount) != 4 or len(self.laser_mount) != 4:
            raise MissionError(
                "ROS parameters camera_mount and laser_mount take 4 numbers: x, y, z, angle (deg)"
            )


#: parameter name -> description (declared on the node; defaults from RosRobotConfig or the preset)
PARAMETERS = {
    "scan_topic": "sensor_msgs/LaserScan topic of the 2-D lidar (sensor-data QoS)",
    "odom_topic": "nav_msgs/Odometry topic of the wheel odometry (sensor-data QoS)",
    "image_topic": "sensor_msgs/Image topic of the forward camera (rgb8, bgr8 or mono8; sensor-data QoS)",
    "camera_info_topic": "sensor_msgs/CameraInfo topic of that camera (intrinsics and distortion)",
    "cmd_vel_topic": "velocity command topic the base follows",
    "cmd_vel_stamped": "publish geometry_msgs/TwistStamped instead of Twist",
    "base_frame": "the robot's base frame (parent of the camera and laser frames in /tf_static)",
    "camera_mount": "x, y, z (m) and downward pitch (deg) of the camera on the base, used without /tf_static",
    "laser_mount": "x, y, z (m) and yaw (deg) of the laser on the base, used without /tf_static",
    "stale_timeout": "s of robot clock without a scan or odometry before the run ends (the tree stops the robot after 0.5 s)",
    "clock_timeout": "s of wall time with the robot clock standing still (the robot is stopped after 0.5 s of it) "
    "before the run ends",
    "map_size": "m, side of the square occupancy grid around the odometry origin",
    "robot_radius": "m, the robot's radius for planning (cells closer to an obstacle are lethal)",
    "max_linear_speed": "m/s, the highest forward speed commanded while exploring (half of it approaching)",
    "max_angular_speed": "rad/s, the highest yaw rate commanded",
}

PRESETS: dict[str, dict] = {
    # the project's own simulator over ROS: eventbot-ros sim
    "eventbot-sim": {},
    # Turtlebot 2 / Kobuki: kobuki_node, a 2-D lidar, an Astra or RealSense camera
    "turtlebot2": {
        "cmd_vel_topic": "/mobile_base/commands/velocity",
        "image_topic": "/camera/color/image_raw",
        "camera_info_topic": "/camera/color/camera_info",
        "max_linear_speed": 0.4,
    },
    # Turtlebot 4 (ROS 2 Jazzy): Create 3 base, RPLIDAR A1, OAK-D; Nav2-style stamped commands
    "turtlebot4": {
        "cmd_vel_stamped": True,
        "image_topic": "/oakd/rgb/preview/image_raw",
        "camera_info_topic": "/oakd/rgb/preview/camera_info",
        "camera_mount": (0.06, 0.0, 0.24, 0.0),
        "laser_mount": (-0.04, 0.0, 0.19, 0.0),
        "robot_radius": 0.17,
        "max_linear_speed": 0.3,
        "max_angular_speed": 1.9,
    },
}


def preset(name: str) -> RosRobotConfig:
    if name not in PRESETS:
        raise MissionError(f"unknown robot preset {name!r}; expected one of {', '.join(PRESETS)}")
    return replace(RosRobotConfig(), **PRESETS[name])


def _mount(x: float, y: float, z: float, R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (x, y, z)
    return T


def camera_mount(m) -> np.ndarray:
    """OpenCV camera frame on the base, looking forward from m[:3], pitched down by m[3] deg."""
    from perception.camera import forward_camera_mount

    return forward_camera_mount(m[:3], m[3])


def laser_mount(m) -> np.ndarray:
    c, s = math.cos(math.radians(m[3])), math.sin(math.radians(m[3]))
    return _mount(m[0], m[1], m[2], np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]))


def tree_limits(cfg, robot: RosRobotConfig):
    """The mission config with the robot's radius and speed limits in the planner and controllers."""
    tree = cfg.tree
    explore = replace(tree.explore_controller, max_v=robot.max_linear_speed, max_w=robot.max_angular_speed,
                      robot_radius=robot.robot_radius)  # fmt: skip
    approach = replace(tree.approach_controller, max_v=min(tree.approach_controller.max_v, robot.max_linear_speed / 2),
                       max_w=robot.max_angular_speed, robot_radius=robot.robot_radius)  # fmt: skip
    planner = replace(tree.planner, robot_radius=robot.robot_radius,
                      inflation_radius=max(tree.planner.inflation_radius, robot.robot_radius + 0.05))  # fmt: skip
    return replace(
        cfg, tree=replace(tree, explore_controller=explore, approach_controller=approach, planner=planner)
    )


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _rgb(msg) -> np.ndarray:
    from perception.ros.msgs import image_to_array

    img, order = image_to_array(msg)
    if order == "mono":
        return np.repeat(img[:, :, None], 3, axis=2)
    return np.ascontiguousarray(img[:, :, ::-1]) if order == "bgr" else img


class RosBackend:
    """An rclpy node driving a ROS 2 robot for a :class:`~behaviors.session.MissionSession`."""

    markers: list = []  # a real robot knows no ground-truth markers: the target comes from the config
    event_source = None
    T_base_events = None

    def __init__(self, node, cfg: RosRobotConfig):
        from rclpy.qos import QoSProfile, qos_profile_sensor_data

        self.node, self.cfg = node, cfg
        half = cfg.map_size / 2
        self.bounds = (-half, -half, half, half)
        self.T_base_cam, self.T_base_lidar = camera_mount(cfg.camera_mount), laser_mount(cfg.laser_mount)
        self._tf_static: dict[str, np.ndarray] = {}
        self._batch = SensorBatch()
        self._info = None
        self._last = {"scan": None, "odom": None}
        self._t_start: float | None = None
        self.counts = {"scan": 0, "odom": 0, "image": 0}
        self._received = 0  # callbacks run (the drain in advance() spins until no more come)
        self._stamps = {"scan": -math.inf, "odom": -math.inf}
        self.dropped = {
            "scan": 0,
            "odom": 0,
        }  # readings stamped before the previous one (reordered, repeated)
        msgs = self._message_types()

        def sensor(
            depth: int,
        ) -> QoSProfile:  # sensor-data QoS, with room for what arrives during a long tick
            return QoSProfile(depth=depth, reliability=qos_profile_sensor_data.reliability,
                              durability=qos_profile_sensor_data.durability)  # fmt: skip

        node.create_subscription(msgs["LaserScan"], cfg.scan_topic, self._on_scan, sensor(50))
        node.create_subscription(msgs["Odometry"], cfg.odom_topic, self._on_odom, sensor(200))
        node.create_subscription(msgs["Image"], cfg.image_topic, self._on_image, sensor(10))
        node.create_subscription(msgs["CameraInfo"], cfg.camera_info_topic, self._on_info, sensor(10))
        self._subscribe_tf_static()
        twist = msgs["TwistStamped"] if cfg.cmd_vel_stamped else msgs["Twist"]
        self._twist_type = twist
        self._cmd = node.create_publisher(twist, cfg.cmd_vel_topic, 10)
        self.description = (
            f"ROS 2 robot: {cfg.scan_topic}, {cfg.odom_topic}, {cfg.image_topic} in; {cfg.cmd_vel_topic} out"
        )

    @staticmethod
    def _message_types() -> dict:
        from geometry_msgs.msg import Twist, TwistStamped
        from nav_msgs.msg import Odometry as OdometryMsg
        from sensor_msgs.msg import CameraInfo, Image, LaserScan

        return {"LaserScan": LaserScan, "Odometry": OdometryMsg, "Image": Image, "CameraInfo": CameraInfo,
                "Twist": Twist, "TwistStamped": TwistStamped}  # fmt: skip

    def _subscribe_tf_static(self) -> None:
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # no tf2_msgs here: the mounts come from the parameters
            return
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        latched = QoSProfile(
            depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
        )
        self.node.create_subscription(TFMessage, "/tf_static", self._on_tf_static, latched)

    # ------------------------------------------------------------------------------------------------ clock
    @property
    def time(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _stamp(self, header) -> float:
        t = float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)
        return t if t > 0 else self.time

    # ------------------------------------------------------------------------------------------------ callbacks
    def _on_tf_static(self, msg) -> None:
        self._received += 1
        from scipy.spatial.transform import Rotation

        for tf in msg.transforms:
            if tf.header.frame_id != self.cfg.base_frame:
                continue
            q, p = tf.transform.rotation, tf.transform.translation
            T = _mount(p.x, p.y, p.z, Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix())
            self._tf_static[tf.child_frame_id] = T

    def _on_scan(self, msg) -> None:
        self._received += 1
        n = len(msg.ranges)
        angles = msg.angle_min + msg.angle_increment * np.arange(n)
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        T = self._tf_static.get(msg.header.frame_id, self.T_base_lidar)
        t = self._stamp(msg.header)
        if not self._in_order("scan", t):
            return
        self._batch.scans.append(LidarScan(t, angles, ranges, float(msg.range_min), float(msg.range_max), T))
        self._last["scan"] = self.time
        self.counts["scan"] += 1

    def _on_odom(self, msg) -> None:
        self._received += 1
        p, tw = msg.pose.pose, msg.twist.twist
        t = self._stamp(msg.header)
        if not self._in_order("odom", t):
            return
        self._batch.odometry.append(
            Odometry(t, p.position.x, p.position.y, _yaw(p.orientation), tw.linear.x, tw.angular.z)
        )
        self._last["odom"] = self.time
        self.counts["odom"] += 1

    def _in_order(self, kind: str, t: float) -> bool:
        """SLAM takes readings in time order: one stamped at or before the previous is dropped (counted)."""
        if t <= self._stamps[kind]:
            self.dropped[kind] += 1
            return False
        self._stamps[kind] = t
        return True

    def _on_info(self, msg) -> None:
        self._received += 1
        self._info = msg

    def _on_image(self, msg) -> None:
        self._received += 1
        if self._info is None:  # intrinsics first
            return
        from perception.ros.msgs import camera_model

        cam = camera_model(self._info)
        T = self._tf_static.get(msg.header.frame_id, self.T_base_cam)
        self._batch.images.append(
            CameraImage(self.time, self._stamp(msg.header), _rgb(msg), cam.K, cam.dist, T)
        )
        self.counts["image"] += 1

    # ------------------------------------------------------------------------------------------------ backend
    def resolved(self, cfg):
        return cfg

    def send_velocity(self, v: float, w: float) -> None:
        msg = self._twist_type()
        twist = msg.twist if self.cfg.cmd_vel_stamped else msg
        if self.cfg.cmd_vel_stamped:
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = self.cfg.base_frame
        twist.linear.x, twist.angular.z = float(v), float(w)
        self._cmd.publish(msg)

    def advance(self, dt: float) -> SensorBatch:
        """Spin until the robot clock has moved ``dt`` on (or the clock stands still for ``clock_timeout``)."""
        from rclpy.executors import SingleThreadedExecutor

        if not hasattr(self, "_executor"):
            self._executor = SingleThreadedExecutor(context=self.node.context)
            self._executor.add_node(self.node)
        t0 = self.time
        wall0 = time.monotonic()
        self._stalled = False
        stopped = False
        while self.time < t0 + dt:
            self._executor.spin_once(timeout_sec=0.01)
            waited = time.monotonic() - wall0
            if waited > FROZEN_CLOCK_STOP and not stopped:  # no clock for a while: stop the base meanwhile
                self.send_velocity(0.0, 0.0)
                stopped = True
            if waited > self.cfg.clock_timeout:
                self._stalled = True
                break
        for _ in range(
            1000
        ):  # then take in what queued meanwhile (a long tick): readings are not judged stale
            before = self._received
            self._executor.spin_once(timeout_sec=0.0)
            if self._received == before:
                break
        if self._t_start is None and self.time > 0:  # sim time reads 0 until the first /clock
            self._t_start = self.time
        return self._release()

    def _release(self) -> SensorBatch:
        """The readings SLAM can place: odometry, and the scans and images stamped no later than the latest
        odometry (topics arrive at their own pace; one ahead of the odometry would be placed at a stale pose).
        The others wait for the next call."""
        b, horizon = self._batch, self._stamps["odom"]
        self._batch = SensorBatch(
            scans=[s for s in b.scans if s.t > horizon], images=[i for i in b.images if i.stamp > horizon]
        )
        return SensorBatch(
            odometry=b.odometry,
            scans=[s for s in b.scans if s.t <= horizon],
            images=[i for i in b.images if i.stamp <= horizon],
        )

    def fault(self) -> str | None:
        """Why the run must end (a sensor went quiet, the clock stopped), or None."""
        if getattr(self, "_stalled", False):
            return f"the robot clock stood still for {self.cfg.clock_timeout:g} s of wall time (is /clock published?)"
        now, limit = self.time, self.cfg.stale_timeout
        for kind, topic in (("scan", self.cfg.scan_topic), ("odom", self.cfg.odom_topic)):
            last = (
                self._last[kind] if self._last[kind] is not None else self._t_start
            )  # never: since the start
            if last is not None and now - last > limit:
                return f"no {topic} for {now - last:.1f} s (stale_timeout {limit:g} s): the robot stopped"
        return None

    def ground_truth_pose(self):
        return None

    def close(self) -> None:
        try:
            self.send_velocity(0.0, 0.0)
        except Exception:  # the context may be shut down already (Ctrl-C): nothing left to command
            pass


def declare_parameters(node, base: RosRobotConfig) -> RosRobotConfig:
    """Declare every parameter (with its description) on ``node``; the config from their values."""
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for f in fields(RosRobotConfig):
        default = getattr(base, f.name)
        if isinstance(default, tuple):
            default = [float(v) for v in default]
        p = node.declare_parameter(f.name, default, ParameterDescriptor(description=PARAMETERS[f.name]))
        v = p.value
        values[f.name] = tuple(float(x) for x in v) if isinstance(default, list) else v
    return replace(base, **values)
