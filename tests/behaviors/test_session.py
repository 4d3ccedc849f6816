"""The session's pieces meet the Protocols the tree and the session are written against."""

from __future__ import annotations

import pytest

from behaviors.config import MissionConfig
from behaviors.interface import RobotBackend, RobotInterface
from behaviors.session import BackendRobot, SimBackend


def test_the_simulator_is_a_robot_backend_and_the_tree_gets_a_robot_interface():
    b = SimBackend(MissionConfig().with_overrides({"camera.size": "160x120"}))
    try:
        assert isinstance(b, RobotBackend) and isinstance(BackendRobot(b), RobotInterface)
        batch = b.advance(0.2)
        # odometry at the first physics step, then at 50 Hz; the lidar at 10 Hz
        assert len(batch.odometry) == 11 and len(batch.scans) in (2, 3) and b.time == pytest.approx(0.2)
        assert b.fault() is None and b.ground_truth_pose() is not None
    finally:
        b.close()


def test_the_ros_robot_is_a_robot_backend():
    pytest.importorskip("rclpy")
    from behaviors.ros.robot import RosBackend

    missing = [n for n in ("resolved", "send_velocity", "advance", "fault", "ground_truth_pose", "close", "time")
               if not hasattr(RosBackend, n)]  # fmt: skip
    assert missing == []
