"""``eventbot-ros aruco``: an ArUco detector node in the manner of aruco_ros / ros2_aruco.

In: an image topic (``sensor_msgs/Image``, 8-bit) and its ``sensor_msgs/CameraInfo``. Out, relative to the node
(default name ``aruco``, so ``/aruco/...``): ``poses`` (``geometry_msgs/PoseArray`` of ``T_cam_marker``),
``markers`` (``visualization_msgs/MarkerArray``, one cube per marker, id = marker id) and ``debug_image`` (the image
with outlines, ids and axes), stamped with the image's stamp. Parameters: ``marker_size`` (m), ``dictionary``,
``camera_frame`` (empty: the image's frame id), ``image_topic``, ``camera_info_topic``.
"""

from __future__ import annotations

import cv2
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from perception import messages as recording
from perception.aruco import ArucoConfig, ArucoDetector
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
    "camera_frame": "",
    "image_topic": "/camera/image_raw",
    "camera_info_topic": "/camera/camera_info",
}


class ArucoNode(Node):
    """Detects markers in every image once the camera info is known; publishes poses, markers, debug image."""

    def __init__(self, name: str = "aruco", **kwargs):
        super().__init__(name, **kwargs)
        for k, v in DEFAULTS.items():
            self.declare_parameter(k, v)
        p = {k: self.get_parameter(k).value for k in DEFAULTS}
        self.marker_size = float(p["marker_size"])
        self.config = ArucoConfig(
            dictionary=str(p["dictionary"]),
            marker_size=self.marker_size,
            pose_points=str(p["pose_points"]),
            photometric=bool(p["photometric"]),
        )
        self.camera_frame = str(p["camera_frame"])
        self.detector: ArucoDetector | None = None
        self._camera = None
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(
            message_class("sensor_msgs/msg/CameraInfo"), p["camera_info_topic"], self._on_info, qos
        )
        self.create_subscription(
            message_class("sensor_msgs/msg/Image"), p["image_topic"], self._on_image, qos
        )
        self.pub_poses = self.create_publisher(message_class("geometry_msgs/msg/PoseArray"), "~/poses", qos)
        self.pub_markers = self.create_publisher(
            message_class("visualization_msgs/msg/MarkerArray"), "~/markers", qos
        )
        self.pub_debug = self.create_publisher(message_class("sensor_msgs/msg/Image"), "~/debug_image", qos)
        self.images = 0
        self.detections = 0

    def _on_info(self, msg) -> None:
        try:
            cam = camera_model(msg)
        except (RosMessageError, ValueError) as exc:
            self.get_logger().error(f"camera_info rejected: {exc}", throttle_duration_sec=5.0)
            return
        if self._camera is None or not np.array_equal(cam.K, self._camera.K) or cam.size != self._camera.size:
            self._camera = cam
            self.detector = ArucoDetector(self.config, camera=cam)

    def _on_image(self, msg) -> None:
        if self.detector is None:
            self.get_logger().info("waiting for camera_info", throttle_duration_sec=5.0)
            return
        try:
            bgr = image_to_bgr(msg)
        except RosMessageError as exc:
            self.get_logger().error(str(exc), throttle_duration_sec=5.0)
            return
        t = stamp_seconds(msg.header.stamp)
        dets = self.detector.detect(bgr, t=t)
        self.images += 1
        self.detections += len(dets)
        frame = self.camera_frame or msg.header.frame_id
        self.pub_poses.publish(
            to_ros("geometry_msgs/msg/PoseArray", recording.pose_array_msg(dets, t, frame))
        )
        self.pub_markers.publish(
            to_ros(
                "visualization_msgs/msg/MarkerArray",
                recording.marker_array_msg(dets, t, frame, self.marker_size),
            )
        )
        if self.pub_debug.get_subscription_count() > 0:
            over = draw_detections(bgr, dets, camera=self._camera, axis_length=0.75 * self.marker_size)
            rgb = cv2.cvtColor(over, cv2.COLOR_BGR2RGB)
            self.pub_debug.publish(to_ros("sensor_msgs/msg/Image", recording.image_msg(rgb, t, frame)))


def run_aruco_node(name: str = "aruco", args: list[str] | None = None, overrides: dict | None = None) -> int:
    """Spin an :class:`ArucoNode` until Ctrl-C. ``overrides``: parameter values (as ``-p name:=value`` would)."""
    from rclpy.parameter import Parameter

    ros_environment()
    rclpy.init(args=args)
    params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    node = ArucoNode(name, parameter_overrides=params)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C / SIGTERM
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
