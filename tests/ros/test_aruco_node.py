"""eventbot-ros aruco on a live graph: a best-effort camera is received, ids come with the poses, several
dictionaries in one node, parameters changed while it runs."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

SIZE, K = 0.1, np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
T_CAM_MARKER = np.array([[1.0, 0, 0, 0.05], [0, -1.0, 0, -0.02], [0, 0, -1.0, 0.8], [0, 0, 0, 1]])


@pytest.fixture
def graph():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=20 + os.getpid() % 70)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(node):
        nodes.append(node)
        ex.add_node(node)
        return node

    yield ctx, ex, add
    ex.shutdown()
    for n in nodes:
        n.destroy_node()
    ctx.try_shutdown()


def _camera(ctx, add):
    """A best-effort camera (as most drivers publish): a 4X4_50 marker id 9, 0.8 m in front."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    from perception.aruco.synthetic import render_marker_view

    node = add(rclpy.create_node("best_effort_camera", context=ctx))
    img_pub = node.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
    info_pub = node.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
    gray = render_marker_view("DICT_4X4_50", 9, SIZE, K, T_CAM_MARKER, 320, 240)

    def publish():
        info = CameraInfo(width=320, height=240, distortion_model="plumb_bob")
        info.k, info.d = K.ravel().tolist(), [0.0] * 5
        img = Image(width=320, height=240, encoding="mono8", step=320)
        img.data = gray.tobytes()
        img.header.frame_id = info.header.frame_id = "camera"
        info_pub.publish(info)
        img_pub.publish(img)

    return publish


def _run(ex, publish, got, n, what):
    deadline = time.monotonic() + 30
    while len(got) < n:
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        publish()
        for _ in range(10):
            ex.spin_once(timeout_sec=0.02)


def test_best_effort_camera_ids_dictionaries_and_runtime_parameters(graph):
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.parameter import Parameter
    from std_msgs.msg import Int32MultiArray
    from visualization_msgs.msg import MarkerArray

    from perception.ros.aruco_node import ArucoNode

    ctx, ex, add = graph
    publish = _camera(ctx, add)
    params = [
        Parameter("marker_size", value=SIZE),
        Parameter("dictionary", value="DICT_6X6_250, DICT_4X4_50"),
    ]
    aruco = add(ArucoNode("aruco", context=ctx, parameter_overrides=params))
    probe = add(rclpy.create_node("probe", context=ctx))
    poses, ids, markers = [], [], []
    probe.create_subscription(PoseArray, "/aruco/poses", lambda m: poses.append(m) if m.poses else None, 10)
    probe.create_subscription(
        Int32MultiArray, "/aruco/ids", lambda m: ids.append(list(m.data)) if m.data else None, 10
    )
    probe.create_subscription(
        MarkerArray, "/aruco/markers", lambda m: markers.append(m) if m.markers else None, 10
    )
    _run(ex, publish, poses, 2, "poses from a best-effort camera")
    p = poses[-1].poses[0].position
    assert np.allclose([p.x, p.y, p.z], T_CAM_MARKER[:3, 3], atol=0.01)
    assert ids and ids[-1] == [9]
    assert markers[-1].markers[0].ns == "DICT_4X4_50" and markers[-1].markers[0].id == 9

    # parameters while it runs: twice the printed size puts the marker twice as far; a bad one is refused
    result = aruco.set_parameters([Parameter("marker_size", value=2 * SIZE)])[0]
    assert result.successful
    poses.clear()
    _run(ex, publish, poses, 2, "poses after the marker_size change")
    assert poses[-1].poses[0].position.z == pytest.approx(2 * T_CAM_MARKER[2, 3], rel=0.02)
    refused = aruco.set_parameters([Parameter("dictionary", value="DICT_NOPE")])[0]
    assert not refused.successful and "DICT_NOPE" in refused.reason
    fixed = aruco.set_parameters([Parameter("image_topic", value="/other")])[0]
    assert not fixed.successful and "fixed" in fixed.reason


def test_target_ids_parameter_refines_only_those_markers(graph):
    """``target_ids`` reaches the detectors as ArucoConfig.pose_ids, at start and while the node runs; empty is
    every marker, a bad value is refused; the command line checks it before the node starts."""
    from rclpy.parameter import Parameter

    from behaviors.ros.cli import _check_aruco, _parser
    from perception.aruco import ArucoError
    from perception.ros.aruco_node import ArucoNode

    ctx, ex, add = graph
    params = [
        Parameter("dictionary", value="DICT_4X4_50, DICT_6X6_250"),
        Parameter("target_ids", value="9, 4"),
    ]
    aruco = add(ArucoNode("aruco_targets", context=ctx, parameter_overrides=params))
    assert [c.pose_ids for c in aruco.configs] == [(9, 4), (9, 4)]
    assert aruco.set_parameters([Parameter("target_ids", value="")])[0].successful
    assert [c.pose_ids for c in aruco.configs] == [None, None]
    refused = aruco.set_parameters([Parameter("target_ids", value="9,x")])[0]
    assert not refused.successful and "target_ids" in refused.reason
    assert [c.pose_ids for c in aruco.configs] == [None, None]
    with pytest.raises(ArucoError, match="target_ids"):
        _check_aruco(_parser().parse_args(["aruco", "--target-ids", "3;7"]))
