"""``eventbot-ros aruco``: an ArUco detector node in the manner of aruco_ros / ros2_aruco.

In: an image topic (``sensor_msgs/Image``, 8-bit) and its ``sensor_msgs/CameraInfo``, subscribed with sensor-data
QoS (best effort: it receives best-effort camera drivers, REP 2003, and reliable ones). Out, relative to the node
(default name ``aruco``, so ``/aruco/...``): ``poses`` (``geometry_msgs/PoseArray`` of ``T_cam_marker``), ``ids``
(``std_msgs/Int32MultiArray``, the marker id of each pose, in the same order), ``markers``
(``visualization_msgs/MarkerArray``, one cube per marker, namespace = dictionary, id = marker id) and
``debug_image`` (the image with outlines, ids and axes), stamped with the image's stamp. Parameters:
``marker_size`` (m), ``dictionary`` (one, or several separated by commas: every image is searched for each),
``pose_points``, ``photometric``, ``camera_frame`` (empty: the image's frame id), ``image_topic``,
``camera_info_topic``. The detector parameters can be changed while the node runs (``ros2 param set``); a value
the detector refuses is rejected with its reason.
"""

from __future__ import annotations

import cv2
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from perception import messages as recording
from perception.aruco import ArucoConfig, ArucoDetector, ArucoError
from perception.aruco.overlay import draw_detections
from perception.ros.msgs import (
    RosMessageError,
    camera_model,
    image_to_bgr,
    message_class,
    ros_environment,
    stamp_seconds,
    to_ros,
)

# Defaults: ros2_aruco's marker_size (0.0625 m) and image topic; the project's (= aruco_ros') dictionary.
DEFAULTS = {
    "marker_size": 0.0625,
    "dictionary": "DICT_ARUCO_ORIGINAL",
    "pose_points": "pattern",  # ArucoConfig.pose_points: "pattern" (every cell edge) or "corners"
    "photometric": True,  # ArucoConfig.photometric: small markers refined on the whole rendered pattern
    # ArucoConfig.pose_ids: the ids whose poses are refined, comma-separated ("" : every marker's); the others keep
    # the pose of their corners (refinement is most of a frame's time: spend it on the markers whose pose is used)
    "target_ids": "",
    "camera_frame": "",
    "image_topic": "/camera/image_raw",
    "camera_info_topic": "/camera/camera_info",
}


#: the parameters a running node takes (``ros2 param set``: the detectors are rebuilt); the topics are fixed
RUNTIME = ("marker_size", "dictionary", "pose_points", "photometric", "target_ids", "camera_frame")


def target_ids(text) -> tuple[int, ...] | None:
    """The ``target_ids`` parameter ("3,7") as ArucoConfig.pose_ids; None (every marker) when empty."""
    items = [v.strip() for v in str(text).split(",") if v.strip()]
    try:
        return tuple(int(v) for v in items) if items else None
    except ValueError:
        raise ArucoError(f"target_ids {str(text)[:80]!r}: expected comma-separated integers") from None


def detector_configs(p: dict) -> list[ArucoConfig]:
    """One detector config per dictionary named in ``p["dictionary"]`` (comma-separated); ArucoError if bad."""
    names = [d.strip() for d in str(p["dictionary"]).split(",") if d.strip()]
    if not names:
        raise ArucoError("dictionary: name at least one dictionary")
    pose_ids = target_ids(p["target_ids"])
    return [
        ArucoConfig(
            dictionary=name,
            marker_size=float(p["marker_size"]),
            pose_points=str(p["pose_points"]),
            photometric=bool(p["photometric"]),
            pose_ids=pose_ids,
        )
        for name in names
    ]


class ArucoNode(Node):
    """Detects markers in every image once the camera info is known; publishes poses, ids, markers, debug image."""

    def __init__(self, name: str = "aruco", **kwargs):
        super().__init__(name, **kwargs)
        for k, v in DEFAULTS.items():
            self.declare_parameter(k, v)
        self.params = {k: self.get_parameter(k).value for k in DEFAULTS}
        self.configs = detector_configs(self.params)
        self.detectors: list[ArucoDetector] = []
        self._camera = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        sensor = (
            qos_profile_sensor_data  # best effort, as camera drivers publish (a reliable one matches too)
        )
        p = self.params
        self.create_subscription(
            message_class("sensor_msgs/msg/CameraInfo"), p["camera_info_topic"], self._on_info, sensor
        )
        self.create_subscription(
            message_class("sensor_msgs/msg/Image"), p["image_topic"], self._on_image, sensor
        )
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        from std_msgs.msg import Int32MultiArray

        self._ids_type = Int32MultiArray
        self.pub_ids = self.create_publisher(Int32MultiArray, "~/ids", qos)
        self.pub_poses = self.create_publisher(message_class("geometry_msgs/msg/PoseArray"), "~/poses", qos)
        self.pub_markers = self.create_publisher(
            message_class("visualization_msgs/msg/MarkerArray"), "~/markers", qos
        )
        self.pub_debug = self.create_publisher(message_class("sensor_msgs/msg/Image"), "~/debug_image", qos)
        self.images = 0
        self.detections = 0

    @property
    def marker_size(self) -> float:
        return float(self.params["marker_size"])

    @property
    def camera_frame(self) -> str:
        return str(self.params["camera_frame"])

    def _on_set_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        new = dict(self.params)
        for prm in params:
            if prm.name in DEFAULTS and prm.name not in RUNTIME:
                return SetParametersResult(successful=False, reason=f"{prm.name} is fixed once the node runs")
            if prm.name in RUNTIME:
                new[prm.name] = prm.value
        try:
            configs = detector_configs(new)
        except ArucoError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.params, self.configs = new, configs
        self.detectors = [ArucoDetector(c, camera=self._camera) for c in configs] if self._camera else []
        return SetParametersResult(successful=True)

    def _on_info(self, msg) -> None:
        try:
            cam = camera_model(msg)
        except (RosMessageError, ValueError) as exc:
            self.get_logger().error(f"camera_info rejected: {exc}", throttle_duration_sec=5.0)
            return
        if self._camera is None or not np.array_equal(cam.K, self._camera.K) or cam.size != self._camera.size:
            self._camera = cam
            self.detectors = [ArucoDetector(c, camera=cam) for c in self.configs]

    def _on_image(self, msg) -> None:
        if not self.detectors:
            self.get_logger().info("waiting for camera_info", throttle_duration_sec=5.0)
            return
        try:
            bgr = image_to_bgr(msg)
        except RosMessageError as exc:
            self.get_logger().error(str(exc), throttle_duration_sec=5.0)
            return
        t = stamp_seconds(msg.header.stamp)
        found = [
            (c.dictionary, d) for c, det in zip(self.configs, self.detectors) for d in det.detect(bgr, t=t)
        ]
        dets = [d for _, d in found]
        self.images += 1
        self.detections += len(dets)
        frame = self.camera_frame or msg.header.frame_id
        posed = [(name, d) for name, d in found if d.T_cam_marker is not None]
        self.pub_ids.publish(self._ids_type(data=[int(d.id) for _, d in posed]))
        self.pub_poses.publish(
            to_ros("geometry_msgs/msg/PoseArray", recording.pose_array_msg(dets, t, frame))
        )
        markers = recording.marker_array_msg(dets, t, frame, self.marker_size)
        for m, (name, _) in zip(markers["markers"], posed):  # the same order: the posed detections
            m["ns"] = name
        self.pub_markers.publish(to_ros("visualization_msgs/msg/MarkerArray", markers))
        if self.pub_debug.get_subscription_count() > 0:
            over = draw_detections(bgr, dets, camera=self._camera, axis_length=0.75 * self.marker_size)
            rgb = cv2.cvtColor(over, cv2.COLOR_BGR2RGB)
            self.pub_debug.publish(to_ros("sensor_msgs/msg/Image", recording.image_msg(rgb, t, frame)))


def run_aruco_node(name: str = "aruco", args: list[str] | None = None, overrides: dict | None = None) -> int:
    """Spin an :class:`ArucoNode` until Ctrl-C or SIGTERM. ``overrides``: parameter values (as ``-p name:=value``
    would)."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    ros_environment()
    # SIGINT / SIGTERM raise in this thread (eventbot.cli.run) between two callbacks, not inside one
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    node = ArucoNode(name, parameter_overrides=params)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)  # returns to Python often, so a signal is taken promptly
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C / SIGTERM
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
