"""eventbot-mission --record: the run as an MCAP file of ROS 2 topics, readable without ROS."""

from collections import Counter

import pytest

pytest.importorskip("mcap_ros2")

from behaviors.mission import MissionConfig, run_mission  # noqa: E402


def test_a_short_run_is_recorded_even_when_the_budget_runs_out(tmp_path):
    cfg = MissionConfig(seed=1, max_sim_time=4.0).with_overrides(
        {"camera.size": "160x120", "camera.rate": 5.0, "output.record": "run.mcap"}
    )
    summary = run_mission(cfg, tmp_path)
    assert summary["success"] is False  # 4 s is not enough to find the marker
    assert summary["recording"] == "run.mcap"
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    counts, types = Counter(), {}
    with open(tmp_path / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            types[channel.topic] = schema.name
            if channel.topic == "/camera/image_raw":
                assert (decoded.width, decoded.height) == (160, 120)
    assert types["/scan"] == "sensor_msgs/msg/LaserScan"
    assert types["/odom"] == "nav_msgs/msg/Odometry"
    assert types["/map"] == "nav_msgs/msg/OccupancyGrid"
    assert types["/mission/tree"] == "std_msgs/msg/String"
    # 4 s of sim time: lidar at 10 Hz, camera at 5 Hz (first frame at t = 0)
    assert 35 <= counts["/scan"] <= 45
    assert 18 <= counts["/camera/image_raw"] <= 23
    assert counts["/clock"] >= 40 and counts["/map"] >= 2
