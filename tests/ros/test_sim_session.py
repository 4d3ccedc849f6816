"""A mission session without a task, as the ROS bridge runs it: outside velocity commands (no rclpy, no MCAP)."""

from __future__ import annotations

import logging
import math

import pytest
from ros_world import CAMERA_RATE, CAMERA_SIZE

from behaviors.config import MissionConfig
from behaviors.session import MissionSession
from perception.messages import MessageSink


class ListSink(MessageSink):
    """Keeps the topics it is handed (a sink for unit tests)."""

    def __init__(self):
        super().__init__()
        self.topics: list[str] = []

    def emit(self, topic: str, msg: dict, t: float) -> None:
        self.topics.append(topic)


@pytest.fixture
def session(world_file):
    cfg = MissionConfig(task=False, max_sim_time=None).with_overrides(
        {"world.source": str(world_file), "camera.size": CAMERA_SIZE, "camera.rate": CAMERA_RATE}
    )
    s = MissionSession(cfg, [ListSink()], report_detections=False)
    yield s
    s.close()


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)])
def test_non_finite_command_is_rejected_and_the_last_one_stays(session, bad, caplog):
    assert session.command(0.2, 0.0)
    x0 = session.backend.world.robot.pose()[0]
    with caplog.at_level(logging.WARNING, logger="behaviors.session"):
        assert not session.command(*bad)
    assert "non-finite" in caplog.text
    assert session.cmd == (0.2, 0.0)
    for _ in range(10):  # 0.2 s: cmd_vel must not raise, and the robot keeps the last valid command
        session.step(0.02)
    assert session.backend.world.robot.pose()[0] > x0 + 0.01
