"""/tf and /tf_static of ``eventbot-ros sim`` on the live graph, received by an independent rclpy subscriber.

Needs the [ros] extra and tf2_msgs, which the set-up builds from ros/tf2_msgs (scripts/build-tf2-msgs.sh).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip(
    "tf2_msgs.msg", reason="tf2_msgs is not built: run scripts/build-tf2-msgs.sh (docs/ros.md, TF)"
)

from ros_world import CAMERA_SIZE, stop_process  # noqa: E402

pytestmark = pytest.mark.ros

WAIT = 40.0  # s of wall time at most for the whole tree (start-up included; a loaded machine is slow, never this slow)


def _secs(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _matrix(tf) -> np.ndarray:
    """4x4 of a geometry_msgs/Transform (child coordinates to the parent frame)."""
    from scipy.spatial.transform import Rotation

    q, p = tf.rotation, tf.translation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def _sim_command(world_file) -> list[str]:
    w, h = CAMERA_SIZE
    cmd = [
        sys.executable,
        "-m",
        "behaviors.ros.cli",
        "sim",
        "--world",
        str(world_file),
        "--no-aruco",
        "--quiet",
    ]
    return cmd + ["--camera-size", f"{w}x{h}", "--camera-rate", "5", "--rate", "2", "--max-sim-time", "60"]


class TfListener:
    """A plain rclpy node (not tf2_ros: it has no wheel) that keeps every /tf, /tf_static and /odom message."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile

        from perception.ros.msgs import message_class

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("tf_listener", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.msgs: dict[str, list] = defaultdict(list)
        self.publishers: dict[str, list] = {}  # topic -> the graph's publisher infos, once the tree is seen
        for topic, type_name in (("/tf", "tf2_msgs/msg/TFMessage"), ("/odom", "nav_msgs/msg/Odometry")):
            self._subscribe(message_class(type_name), topic, QoSProfile(depth=200))

    def subscribe_static(self) -> None:
        """/tf_static as tf2's listeners take it: transient local, so a subscriber that joins late still gets it."""
        from rclpy.qos import DurabilityPolicy, QoSProfile

        from perception.ros.msgs import message_class

        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._subscribe(message_class("tf2_msgs/msg/TFMessage"), "/tf_static", qos)

    def _subscribe(self, cls, topic: str, qos) -> None:
        self.node.create_subscription(cls, topic, lambda m, t=topic: self.msgs[t].append(m), qos)

    def transforms(self, topic: str) -> list:
        return [tf for m in self.msgs[topic] for tf in m.transforms]

    def edges(self, topic: str) -> set[tuple[str, str]]:
        return {(tf.header.frame_id, tf.child_frame_id) for tf in self.transforms(topic)}

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture(scope="module")
def tf_seen(world_file, tmp_path_factory):
    """The listener after it has seen every edge of the tree (or the deadline), with the sim still running."""
    from perception.messages import Frames

    f = Frames()
    domain_id = 10 + (os.getpid() + 23) % 90  # not the domains of test_bridge (pid, pid + 45)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = tmp_path_factory.mktemp("tf") / "sim.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(_sim_command(world_file), env=env, stdout=out, stderr=subprocess.STDOUT)
    listener = TfListener(domain_id)
    want_dynamic = {(f.odom, f.base), (f.map, f.odom)}
    want_static = {(f.base, f.camera), (f.base, f.lidar)}

    def spin_until(cond) -> None:
        deadline = time.monotonic() + WAIT
        while not cond() and proc.poll() is None and time.monotonic() < deadline:
            listener.executor.spin_once(timeout_sec=0.05)

    try:
        # /tf_static is published once at start-up: subscribe only after /tf flows, so that it reaches us by
        # transient-local durability alone, as it reaches an rviz2 started after the robot
        spin_until(lambda: listener.msgs["/tf"])
        listener.subscribe_static()
        spin_until(
            lambda: (
                want_dynamic <= listener.edges("/tf")
                and want_static <= listener.edges("/tf_static")
                and len(listener.msgs["/odom"]) >= 20
            )
        )
        listener.publishers = {
            t: listener.node.get_publishers_info_by_topic(t) for t in ("/tf", "/tf_static")
        }
        running = proc.poll() is None
        yield listener, running, log
    finally:
        listener.close()
        stop_process(proc)


def test_tf_tree_is_connected(tf_seen):
    """map -> odom -> base_link -> {camera_optical_frame, laser}, each frame with one parent (a tree)."""
    from perception.messages import Frames

    listener, running, log = tf_seen
    assert running, log.read_text()
    f = Frames()
    edges = listener.edges("/tf") | listener.edges("/tf_static")
    parents = defaultdict(set)
    for parent, child in edges:
        parents[child].add(parent)
    assert all(len(p) == 1 for p in parents.values()), parents
    parent = {child: next(iter(p)) for child, p in parents.items()}
    for leaf in (f.camera, f.lidar):
        chain = [leaf]
        while chain[-1] in parent and len(chain) < 10:
            chain.append(parent[chain[-1]])
        assert chain == [leaf, f.base, f.odom, f.map], (chain, sorted(edges))
    assert not listener.edges("/tf") & listener.edges("/tf_static")  # mounts static, motion dynamic


def test_static_transforms_are_the_sensor_mounts(tf_seen):
    from perception.messages import Frames
    from sim.sensors import CameraConfig, LidarConfig

    listener, _, _ = tf_seen
    f = Frames()
    mounts = {
        (tf.header.frame_id, tf.child_frame_id): _matrix(tf.transform)
        for tf in listener.transforms("/tf_static")
    }
    np.testing.assert_allclose(mounts[(f.base, f.camera)], CameraConfig().T_base_cam, atol=1e-9)
    np.testing.assert_allclose(mounts[(f.base, f.lidar)], LidarConfig().T_base_lidar, atol=1e-9)


def test_odom_to_base_link_is_the_odometry(tf_seen):
    """Every odom -> base_link transform is the /odom pose of the same stamp."""
    from perception.messages import Frames

    listener, _, _ = tf_seen
    f = Frames()
    odom = {_secs(m.header.stamp): m.pose.pose for m in listener.msgs["/odom"]}
    tfs = [
        tf for tf in listener.transforms("/tf") if (tf.header.frame_id, tf.child_frame_id) == (f.odom, f.base)
    ]
    pairs = [(tf, odom[s]) for tf in tfs if (s := _secs(tf.header.stamp)) in odom]
    assert len(pairs) >= 10, (len(tfs), len(odom))
    for tf, pose in pairs:
        t, q = tf.transform.translation, tf.transform.rotation
        got = [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        want = [pose.position.x, pose.position.y, pose.position.z]
        want += [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
        assert got == pytest.approx(want, abs=1e-12)


def test_publishers_use_the_upstream_type_and_latch_tf_static(tf_seen):
    """The type hash on the graph is Jazzy's tf2_msgs/msg/TFMessage (rosbags' Jazzy type store computes it from the
    upstream definition), so tf2_ros, rviz2 and ros2 bag of a ROS installation match it; /tf_static is latched."""
    from rclpy.qos import DurabilityPolicy
    from rosbags.typesys import Stores, get_typestore

    listener, _, _ = tf_seen
    want_hash = get_typestore(Stores.ROS2_JAZZY).hash_rihs01("tf2_msgs/msg/TFMessage")
    for topic, infos in listener.publishers.items():
        assert len(infos) == 1, (topic, infos)
        info = infos[0]
        assert info.node_name == "eventbot_sim" and info.topic_type == "tf2_msgs/msg/TFMessage"
        assert str(info.topic_type_hash) == want_hash, (topic, str(info.topic_type_hash))
    assert listener.publishers["/tf_static"][0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
