"""eventbot-ros mission: the tree drives a robot over a real ROS 2 graph.

Two processes on one ROS domain: ``eventbot-ros sim`` (the robot alone: sensors out, /cmd_vel in, /clock) and
``eventbot-ros mission`` (the tree, on sim time). The mission must arrive, with the same run folder as
``eventbot-mission``; the marker it mapped is checked against the world's ground truth here, since a robot knows
none. A second test is the robot: a node in this process that stops publishing /scan mid-run; the mission must
stop the robot and end with that reason.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_world import stop_process

pytest.importorskip("rclpy")

ROOT = Path(__file__).resolve().parents[2]
RUN_FOLDER = {
    "summary.json",
    "config.json",
    "ticks.jsonl",
    "map.png",
    "map.npz",
    "tree.txt",
    "tree_final.txt",
}


def _env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _mission(out: Path, domain: int, log: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "behaviors.ros.cli", "mission", "--out", str(out), "--quiet", *extra]
    with open(log, "w") as f:
        return subprocess.Popen(cmd, env=_env(domain), stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)


@pytest.mark.slow
@pytest.mark.parametrize("world, seed", [("default", 0), ("random", 2)])
def test_the_mission_arrives_over_the_graph(tmp_path, world, seed):
    from behaviors.config import MissionConfig
    from behaviors.session import SimBackend, resolve_target

    truth = MissionConfig(seed=seed).with_overrides({"world.source": world, "camera.size": "320x240"})
    backend = SimBackend(truth)
    try:
        target = resolve_target(truth, backend.markers)
        p_true = np.asarray(target.truth.T_world_marker)[:3, 3]
    finally:
        backend.close()
    domain = 20 + (os.getpid() + seed) % 70
    sim_cmd = [sys.executable, "-m", "behaviors.ros.cli", "sim", "--world", world, "--seed", str(seed),
               "--camera-size", "320x240", "--rate", "1", "--max-sim-time", "200", "--quiet"]  # fmt: skip
    sim_log = tmp_path / "sim.log"
    with open(sim_log, "w") as f:
        sim = subprocess.Popen(sim_cmd, env=_env(domain), stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)
    out = tmp_path / "run"
    args = ["--dict", target.dictionary, "--target-id", str(target.id), "--marker-size", str(target.size)]
    ros = ["--ros-args", "-p", "use_sim_time:=true", "-p", "stale_timeout:=10.0", "-p", "clock_timeout:=60.0"]
    mission = _mission(out, domain, tmp_path / "mission.log", *args, *ros)
    try:
        rc = mission.wait(timeout=400)
    finally:
        stop_process(mission)
        stop_process(sim)
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and s["success"], (s["reason"], (tmp_path / "mission.log").read_text()[-2000:])
    assert RUN_FOLDER <= {p.name for p in out.iterdir()}
    assert list((out / "overlays").glob("*.png"))
    assert np.linalg.norm(np.asarray(s["marker_estimate"]) - p_true) < 0.05
    assert s["marker_position_error_m"] is None  # no ground truth on a robot: not made up


class FakeRobot:
    """A base in this process: /clock, /odom (standing still) and /scan (a ring of walls at 2 m), on sim time."""

    def __init__(self, domain: int):
        import rclpy
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import LaserScan

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("fake_robot", context=self.ctx)
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.odom = self.node.create_publisher(Odometry, "/odom", 10)
        self.scan = self.node.create_publisher(LaserScan, "/scan", 10)
        self.cmds: list[tuple[float, float]] = []
        self.node.create_subscription(
            Twist, "/cmd_vel", lambda m: self.cmds.append((m.linear.x, m.angular.z)), 10
        )
        self.types = (Clock, Odometry, LaserScan)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)

    def publish(self, t: float, with_scan: bool) -> None:
        Clock, Odometry, LaserScan = self.types
        stamp = Clock().clock
        stamp.sec, stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
        c = Clock()
        c.clock = stamp
        self.clock.publish(c)
        o = Odometry()
        o.header.stamp, o.header.frame_id, o.pose.pose.orientation.w = stamp, "odom", 1.0
        self.odom.publish(o)
        if with_scan and round(t * 50) % 5 == 0:  # 10 Hz
            s = LaserScan()
            s.header.stamp, s.header.frame_id = stamp, "laser"
            s.angle_min, s.angle_increment, s.range_min, s.range_max = -math.pi, 2 * math.pi / 360, 0.12, 8.0
            s.ranges = [2.0] * 360
            self.scan.publish(s)

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.0)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def test_a_scan_that_stops_stops_the_robot_and_ends_the_run(tmp_path):
    domain = 20 + (os.getpid() + 7) % 70
    robot = FakeRobot(domain)
    out = tmp_path / "run"
    mission = _mission(
        out, domain, tmp_path / "mission.log", "--dict", "DICT_4X4_50", "--target-id", "7", "--marker-size", "0.16",
        "--ros-args", "-p", "use_sim_time:=true", "-p", "stale_timeout:=1.5",
    )  # fmt: skip
    t, cut = 0.0, math.inf  # /scan stops 2 s of sim time after the tree's first command
    try:
        deadline = time.monotonic() + 90
        while mission.poll() is None and time.monotonic() < deadline:
            if robot.cmds and cut == math.inf:
                cut = t + 2.0
            robot.publish(t, with_scan=t < cut)
            robot.spin()
            time.sleep(0.02)
            t += 0.02
        rc = mission.wait(timeout=5)
    finally:
        stop_process(mission)
        robot.close()
    log = (tmp_path / "mission.log").read_text()
    assert (out / "summary.json").exists(), (rc, t, log[-3000:])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 1 and s["success"] is False, log[-2000:]
    assert "no /scan" in s["reason"] and "stale_timeout" in s["reason"], s["reason"]
    assert cut + 1.5 - 0.5 <= t <= cut + 1.5 + 5.0  # ended soon after the scan went stale
    assert robot.cmds and robot.cmds[-1] == (0.0, 0.0)  # the last command stopped the robot


def test_scans_and_images_ahead_of_the_odometry_wait_for_it():
    from behaviors.ros.robot import RosBackend
    from perception.readings import CameraImage, LidarScan, Odometry, SensorBatch

    b = RosBackend.__new__(RosBackend)  # the release rule alone: no node

    def scan(t):
        return LidarScan(t, np.zeros(3), np.ones(3), 0.1, 8.0)

    def image(t):  # delivered 50 ms after its capture
        return CameraImage(t + 0.05, t, np.zeros((2, 2, 3), np.uint8), np.eye(3), np.zeros(5), np.eye(4))

    b._stamps = {"odom": 1.0, "scan": 1.2}
    b._batch = SensorBatch([Odometry(1.0, 0, 0, 0)], [scan(0.9), scan(1.1)], [image(0.95), image(1.05)])
    out = b._release()
    assert [s.t for s in out.scans] == [0.9] and [i.stamp for i in out.images] == [0.95]
    b._stamps["odom"] = 1.2  # the odometry caught up: the held readings follow
    out = b._release()
    assert (
        [s.t for s in out.scans] == [1.1] and [i.stamp for i in out.images] == [1.05] and len(b._batch) == 0
    )
