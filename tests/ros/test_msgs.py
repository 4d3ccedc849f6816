"""Conversions between the project's data and rclpy messages (needs the [ros] extra)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from perception import messages as recording  # noqa: E402
from perception.ros.msgs import (  # noqa: E402
    RosMessageError,
    camera_model,
    image_to_array,
    image_to_bgr,
    message_class,
    to_ros,
    topic_message,
    twist_to_cmd,
)

pytestmark = pytest.mark.ros


def test_image_round_trip_rgb_and_mono():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (6, 5, 3), dtype=np.uint8)
    m = topic_message("/camera/image_raw", recording.image_msg(rgb, 2.25, "cam"))
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (2, 250_000_000, "cam")
    back, order = image_to_array(m)
    assert order == "rgb" and np.array_equal(back, rgb)
    assert np.array_equal(image_to_bgr(m), rgb[:, :, ::-1])
    gray = rgb[:, :, 0].copy()
    back, order = image_to_array(to_ros("sensor_msgs/msg/Image", recording.image_msg(gray, 0.0, "cam")))
    assert order == "mono" and np.array_equal(back, gray)


def test_image_with_row_padding_and_bad_encodings():
    Image = message_class("sensor_msgs/msg/Image")
    m = Image(height=2, width=3, encoding="mono8", step=4, data=bytes([1, 2, 3, 0, 4, 5, 6, 0]))
    assert image_to_array(m)[0].tolist() == [[1, 2, 3], [4, 5, 6]]
    with pytest.raises(RosMessageError, match="encoding"):
        image_to_array(Image(height=1, width=1, encoding="32FC1", step=4, data=bytes(4)))
    with pytest.raises(RosMessageError, match="too short"):
        image_to_array(Image(height=2, width=3, encoding="rgb8", step=9, data=bytes(9)))


def test_camera_info_round_trip_and_unsupported_model():
    K = np.array([[200.0, 0, 80], [0, 200.0, 60], [0, 0, 1]])
    d = np.array([0.1, -0.05, 0.001, 0.002, 0.0])
    info = topic_message("/camera/camera_info", recording.camera_info_msg(K, d, 160, 120, 0.0, "cam"))
    cam = camera_model(info)
    assert np.allclose(cam.K, K) and np.allclose(cam.dist, d) and cam.size == (160, 120)
    assert np.allclose(np.array(info.p).reshape(3, 4)[:, :3], K)
    info.distortion_model = "equidistant"
    with pytest.raises(RosMessageError, match="equidistant"):
        camera_model(info)


def test_scan_odom_map_and_twist():
    class Scan:
        t, range_min, range_max = 1.0, 0.12, 8.0
        angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
        ranges = np.where(np.arange(360) % 2, 1.5, np.inf)

    s = topic_message("/scan", recording.scan_msg(Scan, "laser"))
    assert len(s.ranges) == 360 and s.ranges[1] == pytest.approx(1.5) and np.isinf(s.ranges[0])
    assert s.angle_increment == pytest.approx(np.pi / 180)

    class Odo:
        t, x, y, yaw, v, w = 0.5, 1.0, -2.0, np.pi / 2, 0.3, 0.1

    o = topic_message("/odom", recording.odom_msg(Odo))
    q = o.pose.pose.orientation
    assert (o.pose.pose.position.x, o.child_frame_id) == (1.0, "base_link")
    assert 2 * np.arctan2(q.z, q.w) == pytest.approx(np.pi / 2) and o.twist.twist.angular.z == 0.1
    from perception.mapping import OccupancyGrid

    grid = OccupancyGrid.around((0.0, 0.0, 1.0, 2.0))
    grid.integrate_scan((0.5, 1.0, 0.0), np.array([0.0]), np.array([0.4]), 8.0)
    g = topic_message("/map", recording.map_msg(grid, 3.0, "map"))
    data = np.array(g.data, dtype=np.int8).reshape(g.info.height, g.info.width)
    assert np.array_equal(data, grid.ternary())
    assert (g.info.origin.position.x, g.info.origin.position.y) == grid.origin
    twist = message_class("geometry_msgs/msg/Twist")()
    twist.linear.x, twist.angular.z = 0.2, -0.4
    assert twist_to_cmd(twist) == (0.2, -0.4)


def test_bad_names_and_fields():
    with pytest.raises(RosMessageError, match="not installed"):
        message_class("nope_msgs/msg/Nothing")
    with pytest.raises(RosMessageError, match="no field"):
        to_ros("std_msgs/msg/String", {"text": "x"})
    with pytest.raises(RosMessageError, match="unknown topic"):
        topic_message("/nope", {})
