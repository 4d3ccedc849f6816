"""SimSession without ROS: outside velocity commands (no rclpy, no MCAP needed)."""

from __future__ import annotations

import logging
import math

import pytest
from ros_world import CAMERA_RATE, CAMERA_SIZE

from perception.recording import MessageSink
from perception.ros.sim_node import SimBridgeConfig, SimSession


class ListSink(MessageSink):
    """Keeps the topics it is handed (a sink for unit tests)."""

    def __init__(self):
        super().__init__()
        self.topics: list[str] = []

    def emit(self, topic: str, msg: dict, t: float) -> None:
        self.topics.append(topic)


@pytest.fixture
def session(world_file):
    cfg = SimBridgeConfig(
        world=str(world_file),
        camera_size=CAMERA_SIZE,
        camera_rate=CAMERA_RATE,
        real_time_factor=0.0,
        aruco=False,
    )
    s = SimSession(cfg, [ListSink()])
    yield s
    s.close()


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)])
def test_non_finite_command_is_rejected_and_the_last_one_stays(session, bad, caplog):
    assert session.command(0.2, 0.0)
    x0 = session.world.robot.pose()[0]
    with caplog.at_level(logging.WARNING, logger="perception.ros.sim_node"):
        assert not session.command(*bad)
    assert "non-finite" in caplog.text
    assert session.cmd == (0.2, 0.0)
    for _ in range(10):  # 0.2 s: cmd_vel must not raise, and the robot keeps the last valid command
        session.step()
    assert session.world.robot.pose()[0] > x0 + 0.01
