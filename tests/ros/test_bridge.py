"""The ROS 2 bridge in a subprocess, observed by a test node over loopback (needs the [ros] extra)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_world import CAMERA_RATE, CAMERA_SIZE, stop_process, true_T_cam_marker  # noqa: E402

pytestmark = pytest.mark.ros

TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/aruco/poses": "geometry_msgs/msg/PoseArray",
    "/aruco/markers": "visualization_msgs/msg/MarkerArray",
}
# tf2_msgs has no wheel: the set-up builds it (scripts/build-tf2-msgs.sh); without it the bridge skips /tf and
# test_tf_on_the_graph skips (a failure under make test, EVENTBOT_REQUIRE_ROS=1)
HAVE_TF2 = importlib.util.find_spec("tf2_msgs") is not None
if HAVE_TF2:
    TOPICS.update({"/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage"})
LATCHED = ("/map", "/tf_static")  # transient local: published once (or seldom), received by late subscribers
WAIT = 40.0  # s of wall time at most for any one condition (a loaded machine is slow, never this slow)


def _secs(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


class Probe:
    """A test node (and the ArUco detector node) in this process, on the bridge's domain."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, QoSProfile

        from perception.ros.aruco_node import ArucoNode
        from perception.ros.msgs import message_class

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("probe", context=self.ctx)
        self.aruco = ArucoNode(
            "detector",
            context=self.ctx,
            parameter_overrides=[
                Parameter("marker_size", value=0.2),
                Parameter("dictionary", value="DICT_4X4_50"),
                Parameter("camera_frame", value="cam"),
            ],
        )
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.aruco)
        self.msgs: dict[str, list] = defaultdict(list)
        subs = dict(TOPICS, **{"/detector/poses": "geometry_msgs/msg/PoseArray"})
        for topic, type_name in subs.items():
            qos = QoSProfile(depth=100)
            if topic in LATCHED:
                qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.node.create_subscription(
                message_class(type_name), topic, lambda m, t=topic: self.msgs[t].append(m), qos
            )
        self.cmd = self.node.create_publisher(message_class("geometry_msgs/msg/Twist"), "/cmd_vel", 10)

    @property
    def sim_time(self) -> float:
        c = self.msgs["/clock"]
        return _secs(c[-1].clock) if c else -1.0

    def spin_until(self, cond, what: str, on_spin=None) -> None:
        deadline = time.monotonic() + WAIT
        while not cond():
            if time.monotonic() > deadline:
                counts = {k: len(v) for k, v in self.msgs.items()}
                raise AssertionError(f"timed out waiting for {what}; received {counts}")
            self.executor.spin_once(timeout_sec=0.05)
            if on_spin is not None:
                on_spin()

    def close(self) -> None:
        self.executor.shutdown()
        self.aruco.destroy_node()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture(scope="module")
def bridge(world_file, tmp_path_factory):
    domain_id = 10 + os.getpid() % 90  # one domain per test run: no cross-talk with parallel runs
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    old = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE",)}
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    log = tmp_path_factory.mktemp("bridge") / "sim.log"
    w, h = CAMERA_SIZE
    cmd = [
        sys.executable,
        "-m",
        "behaviors.ros.cli",
        "sim",
        "--world",
        str(world_file),
        "--camera-size",
        f"{w}x{h}",
        "--camera-rate",
        str(CAMERA_RATE),
        "--rate",
        "1.0",
        "--max-sim-time",
        "120",
    ]
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
    probe = Probe(domain_id)
    try:
        yield probe, proc, log
    finally:
        probe.close()
        stop_process(proc)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(scope="module")
def static(bridge):
    """At least three seconds of sim time with the robot standing still, two of them received here (on a loaded
    machine the probe's discovery can take the first 1.7 s of sim time)."""
    probe, proc, log = bridge

    def received() -> float:
        clock = probe.msgs["/clock"]
        return _secs(clock[-1].clock) - _secs(clock[0].clock) if clock else 0.0

    probe.spin_until(
        lambda: (
            proc.poll() is not None
            or probe.sim_time >= 3.0
            and received() >= 2.0
            and probe.msgs["/detector/poses"]
        ),
        "3 s of sim time, 2 s of it received",
    )
    assert proc.poll() is None, log.read_text()
    return probe


def test_topics_and_types(static):
    names = dict(static.node.get_topic_names_and_types())
    for topic, type_name in TOPICS.items():
        assert names.get(topic) == [type_name], topic
        assert static.msgs[topic], f"nothing received on {topic}"
    assert "/cmd_vel" in names  # the bridge subscribes to it


def test_camera_rate_in_sim_time(static):
    clock = [_secs(m.clock) for m in static.msgs["/clock"]]
    t0, t1 = clock[0], clock[-1]
    stamps = [_secs(m.header.stamp) for m in static.msgs["/camera/image_raw"]]
    inside = [s for s in stamps if t0 <= s <= t1]
    assert t1 - t0 > 1.5
    rate = len(inside) / (t1 - t0)
    assert rate >= 0.8 * CAMERA_RATE, (rate, t0, t1, len(stamps))
    img = static.msgs["/camera/image_raw"][-1]
    assert (img.width, img.height, img.encoding) == (*CAMERA_SIZE, "rgb8")
    assert len(static.msgs["/camera/camera_info"]) >= len(inside) - 1
    scan = static.msgs["/scan"][-1]
    assert len(scan.ranges) == 360


def test_marker_pose_close_to_truth(static, world_file):
    T_true = true_T_cam_marker(world_file)
    poses = [m.poses[0].position for m in static.msgs["/aruco/poses"] if m.poses]
    assert len(poses) >= 10
    p = np.array([[q.x, q.y, q.z] for q in poses])
    err = np.linalg.norm(p - T_true[:3, 3], axis=1)
    assert np.median(err) < 0.05, (np.median(err), T_true[:3, 3], p[:3])
    ids = {mk.id for m in static.msgs["/aruco/markers"] for mk in m.markers}
    assert ids == {3}


def test_aruco_node_on_the_camera_topics(static):
    """The detector node, fed by the bridge's camera topics, agrees with the bridge's own detections."""
    sim = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in static.msgs["/aruco/poses"] if m.poses}
    node = [m for m in static.msgs["/detector/poses"] if m.poses]
    assert node and all(m.header.frame_id == "cam" for m in node)
    pairs = [(sim[k], m) for m in node if (k := (m.header.stamp.sec, m.header.stamp.nanosec)) in sim]
    assert len(pairs) >= 3
    for a, b in pairs:
        pa, pb = a.poses[0].position, b.poses[0].position
        assert np.hypot(np.hypot(pa.x - pb.x, pa.y - pb.y), pa.z - pb.z) < 0.01


def test_tf_on_the_graph(static):
    """/tf (odom -> base_link, map -> odom) and the latched /tf_static (the sensor mounts) reach a subscriber."""
    if not HAVE_TF2:
        pytest.skip("tf2_msgs is not built: run scripts/build-tf2-msgs.sh (docs/ros.md, TF)")
    want = {
        ("odom", "base_link"): "/tf",
        ("map", "odom"): "/tf",  # with each /map, once a second
        ("base_link", "camera_optical_frame"): "/tf_static",
        ("base_link", "laser"): "/tf_static",
    }

    def edges() -> dict:
        return {
            (tf.header.frame_id, tf.child_frame_id): topic
            for topic in ("/tf", "/tf_static")
            for m in static.msgs[topic]
            for tf in m.transforms
        }

    static.spin_until(lambda: want.keys() <= edges().keys(), "every edge of the TF tree")
    assert {k: edges()[k] for k in want} == want


def test_map_is_latched_and_has_walls(static):
    grid = static.msgs["/map"][-1]
    data = np.array(grid.data, dtype=np.int8)
    assert grid.header.frame_id == "map" and data.size == grid.info.width * grid.info.height
    assert (data == 100).sum() > 50 and (data == 0).sum() > 500


def test_cmd_vel_moves_the_robot(static):
    from perception.ros.msgs import message_class

    probe = static
    x0 = probe.msgs["/odom"][-1].pose.pose.position.x
    t_start = probe.sim_time
    twist = message_class("geometry_msgs/msg/Twist")()
    twist.linear.x = 0.3
    last = [0.0]

    def teleop() -> None:  # 20 Hz, as a joystick teleop node publishes
        if time.monotonic() - last[0] >= 0.05:
            last[0] = time.monotonic()
            probe.cmd.publish(twist)

    probe.spin_until(lambda: probe.sim_time >= t_start + 1.5, "1.5 s of driving", teleop)
    # commands time out after 0.6 s (kobuki_node); then the base decelerates at 0.5 m/s^2
    # the odometry of 3 s after the start (on a loaded machine the probe's topics are taken in at different paces)
    probe.spin_until(
        lambda: _secs(probe.msgs["/odom"][-1].header.stamp) >= t_start + 3.0, "the robot to stop"
    )
    odom = probe.msgs["/odom"][-1]
    dx = odom.pose.pose.position.x - x0
    assert 0.3 < dx < 0.8, dx  # ~0.3 m/s for 1.5 s + the timeout, less the ramps
    assert abs(odom.twist.twist.linear.x) < 0.05  # commands time out: the robot stopped


def test_mission_in_the_node_publishes_the_tree_and_records(world_file, tmp_path):
    """``--mission``: the tree drives to the marker; its state is on /mission/tree; ``--record`` writes MCAP."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from perception.ros.msgs import message_class

    domain_id = 10 + (os.getpid() + 45) % 90  # not the first fixture's domain
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    w, h = CAMERA_SIZE
    mcap = tmp_path / "mission.mcap"
    cmd = [sys.executable, "-m", "behaviors.ros.cli", "sim", "--world", str(world_file), "--mission"]
    cmd += ["--camera-size", f"{w}x{h}", "--rate", "2", "--max-sim-time", "60", "--record", str(mcap)]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("mission_probe", context=ctx)
    trees = []
    node.create_subscription(
        message_class("std_msgs/msg/String"), "/mission/tree", lambda m: trees.append(m.data), 50
    )
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 90.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # the last messages in flight
            executor.spin_once(timeout_sec=0.01)
        out = proc.communicate(timeout=30)[0] if proc.poll() is not None else ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    assert proc.returncode == 0, out
    assert "arrived at the standoff" in out, out
    assert trees and "Detect_ArUco" in trees[-1] and "Approach_Marker" in trees[-1]
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {"/mission/tree", "/camera/image_raw", "/aruco/poses", "/map", "/clock"} <= topics
