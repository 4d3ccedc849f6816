"""eventbot-mission --record: the run as a ROS 2 bag folder (or, for a name ending in .mcap, one MCAP file) of
ROS 2 topics, readable without ROS."""

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from behaviors.mission import MissionConfig, run_mission
from behaviors.session import MissionSession
from perception.rosbag_recording import DEPTH, RosbagRecorder

# The values rosbag2 (Jazzy, metadata version 9) writes for the QoS policies: rmw_qos_*_policy_to_str.
RMW_POLICY_STRINGS = {
    "history": {"system_default", "keep_last", "keep_all"},
    "reliability": {"system_default", "reliable", "best_effort", "best_available"},
    "durability": {"system_default", "transient_local", "volatile", "best_available"},
    "liveliness": {"system_default", "automatic", "manual_by_topic", "best_available"},
}


def check_rosbag2_v9_metadata(bag: Path) -> dict:
    """metadata.yaml against what rosbag2's reader decodes for version 9 (rosbag2_storage/yaml.hpp, qos.cpp):
    every field it reads, of the type it reads; returns {topic: its topics_with_message_count entry}."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert isinstance(info["duration"]["nanoseconds"], int)
    assert isinstance(info["starting_time"]["nanoseconds_since_epoch"], int)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] is None or all(isinstance(v, str) for v in info["custom_data"].values())
    assert isinstance(info["ros_distro"], str)
    (name,) = info["relative_file_paths"]
    assert (bag / name).is_file() and name.endswith(".mcap")
    (f,) = info["files"]
    assert f["path"] == name and f["message_count"] == info["message_count"]
    assert {"nanoseconds_since_epoch"} == set(f["starting_time"]) and {"nanoseconds"} == set(f["duration"])
    topics = {}
    total = 0
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr" and meta["type_description_hash"].startswith("RIHS01_")
        (qos,) = meta["offered_qos_profiles"]  # version 9: a YAML sequence, not a string
        for policy, allowed in RMW_POLICY_STRINGS.items():
            assert qos[policy] in allowed, (meta["name"], policy, qos[policy])
        for d in ("deadline", "lifespan", "liveliness_lease_duration"):
            assert set(qos[d]) == {"sec", "nsec"}
        assert isinstance(qos["depth"], int) and qos["avoid_ros_namespace_conventions"] is False
        topics[meta["name"]] = entry
        total += entry["message_count"]
    assert total == info["message_count"]
    return topics


def read_bag(bag: Path):
    """{topic: [messages]}, {topic: connection} with rosbags' own reader."""
    from rosbags.rosbag2 import Reader

    from tracker.formats.rosbag import typestore

    store = typestore()
    msgs: dict[str, list] = {}
    with Reader(bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        for conn, _, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    return msgs, conns


def _short(record: str):
    return MissionConfig(seed=1, max_sim_time=4.0).with_overrides(
        {"camera.size": "160x120", "camera.rate": 5.0, "output.record": record}
    )


def test_a_short_run_is_recorded_as_a_ros2_bag(tmp_path):
    summary = run_mission(_short("mission_bag"), tmp_path)
    assert summary["success"] is False and summary["recording"] == "mission_bag"
    bag = tmp_path / "mission_bag"
    topics = check_rosbag2_v9_metadata(bag)
    msgs, conns = read_bag(bag)
    # offered QoS: latched /map and /tf_static, reliable volatile for the rest
    for topic, conn in conns.items():
        (qos,) = conn.ext.offered_qos_profiles
        latched = topic in ("/map", "/tf_static")
        assert qos.reliability.name == "RELIABLE", topic
        assert qos.durability.name == ("TRANSIENT_LOCAL" if latched else "VOLATILE"), topic
        assert (qos.history.name, qos.depth) == ("KEEP_LAST", 1 if latched else DEPTH), topic
        assert conn.msgcount == len(msgs[topic]) == topics[topic]["message_count"] > 0, topic
    assert {
        "/map",
        "/tf_static",
        "/scan",
        "/odom",
        "/tf",
        "/clock",
        "/camera/image_raw",
        "/mission/tree",
    } <= set(conns)
    assert conns["/scan"].msgtype == "sensor_msgs/msg/LaserScan" and conns["/map"].msgtype.endswith(
        "OccupancyGrid"
    )
    n = {topic: len(m) for topic, m in msgs.items()}
    # 4 s of sim time: lidar at 10 Hz, camera at 5 Hz (first frame at t = 0), odometry at 50 Hz
    assert 35 <= n["/scan"] <= 45 and 18 <= n["/camera/image_raw"] <= 23 and 190 <= n["/odom"] <= 215
    assert n["/clock"] >= 40 and n["/map"] >= 2 and n["/tf_static"] == 1
    assert (msgs["/camera/image_raw"][0].width, msgs["/camera/image_raw"][0].height) == (160, 120)
    # conventions: the lidar's period, the odometry's covariances from the noise model
    scan = msgs["/scan"][-1]
    assert scan.scan_time == pytest.approx(0.1) and scan.time_increment == pytest.approx(0.1 / 360)
    odom = msgs["/odom"]
    var = np.array([o.pose.covariance.reshape(6, 6)[5, 5] for o in odom])
    assert np.all(var > 0) and np.all(np.diff(var) >= 0)  # the heading's uncertainty only grows
    travelled = sum(abs(o.twist.twist.linear.x) + abs(o.twist.twist.angular.z) for o in odom)
    assert travelled > 0 and var[-1] > 10 * var[0]  # the robot moved: slip accumulated
    assert all(o.twist.covariance[0] > 0 for o in odom)
    try:  # the storage file is plain MCAP with ROS 2 schemas (Foxglove opens it): decoded by mcap-ros2 too
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        return
    with open(bag / "mission_bag.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = Counter(ch.topic for _, ch, _, _ in reader.iter_decoded_messages())
    assert decoded == Counter(n)


def test_a_name_ending_in_mcap_is_one_mcap_file(tmp_path):
    pytest.importorskip("mcap_ros2")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    summary = run_mission(_short("run.mcap"), tmp_path)
    assert summary["success"] is False  # 4 s is not enough to find the marker
    assert summary["recording"] == "run.mcap"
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


def test_a_session_with_the_event_camera_records_the_events_themselves(tmp_path):
    """1.5 s of the simulated DAVIS on a robot driving forward: every event the tree's event node hands the
    sinks comes back from the bag (decoded by the project's own ROS 2 bag reader), beside the event frames."""
    from tracker.formats.rosbag import read_rosbag

    class Capture(RosbagRecorder):
        def write_events(self, events, width, height, t):
            seen.append(np.array(events))
            super().write_events(events, width, height, t)

    seen: list[np.ndarray] = []
    cfg = MissionConfig(seed=1, task=False, max_sim_time=1.5).with_overrides(
        {"camera.size": "160x120", "camera.rate": 5.0, "events.enabled": True}
    )
    bag = tmp_path / "events_bag"
    with Capture(bag) as rec:
        session = MissionSession(cfg, [rec], report_detections=False)
        try:
            while not session.done:
                session.command(0.25, 0.0)
                session.step(0.02)
        finally:
            session.close()
    topics = check_rosbag2_v9_metadata(bag)
    assert topics["/event_camera/events"]["topic_metadata"]["type"] == "event_camera_msgs/msg/EventPacket"
    msgs, _ = read_bag(bag)
    packets, frames = msgs["/event_camera/events"], msgs["/camera/events"]
    w, h = session.backend.rig.davis.sensor_size
    assert len(packets) == len(frames) == len(seen) >= 5  # one packet per event frame
    assert [p.seq for p in packets] == list(range(len(packets)))
    assert {(p.encoding, p.width, p.height, p.header.frame_id) for p in packets} == {
        ("evt3", w, h, "davis_optical_frame")
    }
    sent = np.concatenate(seen)
    assert sent.size > 1000
    rec_back = read_rosbag(bag)
    got = rec_back.events
    assert got.size == sent.size and rec_back.sensor_size == (w, h)
    assert np.array_equal(got["x"], sent["x"]) and np.array_equal(got["y"], sent["y"])
    assert np.array_equal(got["p"] > 0, sent["p"] > 0)
    sent_us = np.round(sent["t"] * 1e6)
    assert np.allclose(got["t"] * 1e6, sent_us - sent_us[0], atol=0.5)  # the reader starts at the first event
