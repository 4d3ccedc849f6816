"""MCAP recordings: a short simulated run written with ROS 2 encodings and read back (no rclpy needed)."""

from __future__ import annotations

import re
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("mcap_ros2")

from ros_world import CAMERA_RATE, CAMERA_SIZE, true_T_cam_marker  # noqa: E402

from behaviors.config import MissionConfig  # noqa: E402
from behaviors.session import MissionSession  # noqa: E402
from perception.message_definitions import DefinitionError  # noqa: E402
from perception.messages import (  # noqa: E402
    TOPICS,
    McapRecorder,
    RecordingError,
    image_msg,
    message_types,
    schema_text,
)

CLOCK_DT = 0.02  # s, the bridge's step (its /clock period)


def _cfg(world_file, task: bool = False, **overrides) -> MissionConfig:
    base = {"world.source": str(world_file), "camera.size": CAMERA_SIZE, "camera.rate": CAMERA_RATE}
    return MissionConfig(task=task, max_sim_time=overrides.pop("max_sim_time")).with_overrides(
        base | overrides
    )


def _read(path: Path):
    """{topic: [decoded messages]}, {topic: (schema name, schema encoding, message encoding)}, log times."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    msgs, kinds, times = defaultdict(list), {}, defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            msgs[channel.topic].append(decoded)
            kinds[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            times[channel.topic].append(message.log_time)
    return msgs, kinds, times


def _run(
    cfg: MissionConfig, path: Path, drive_after: float | None = None, report_detections: bool = True
) -> tuple[MissionSession, Counter]:
    with McapRecorder(path) as rec:
        s = MissionSession(cfg, [rec], report_detections=report_detections)
        try:
            while not s.done:
                if drive_after is not None and s.time >= drive_after:
                    s.command(0.25, 0.0)
                s.step(CLOCK_DT)
        finally:
            s.close()
    return s, Counter(rec.counts)


@pytest.fixture(scope="module")
def run(world_file, tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    session, counts = _run(_cfg(world_file, max_sim_time=2.0), path, drive_after=1.0)
    msgs, kinds, times = _read(path)
    return session, counts, msgs, kinds, times


def test_topics_types_and_counts(run):
    session, counts, msgs, kinds, _ = run
    expected = {
        "/clock",
        "/camera/image_raw",
        "/camera/camera_info",
        "/scan",
        "/odom",
        "/tf",
        "/tf_static",
        "/map",
        "/aruco/poses",
        "/aruco/markers",
    }
    assert set(msgs) == expected
    for topic in expected:
        assert kinds[topic] == (TOPICS[topic], "ros2msg", "cdr"), topic
        assert len(msgs[topic]) == counts[topic], topic
    n = {k: len(v) for k, v in msgs.items()}
    steps = round(2.0 / CLOCK_DT)
    assert n["/clock"] == steps + 1
    assert 20 <= n["/camera/image_raw"] <= 21  # 10 Hz over 2 s of sim time
    assert n["/camera/camera_info"] == n["/camera/image_raw"] == n["/aruco/poses"] == n["/aruco/markers"]
    assert 20 <= n["/scan"] <= 21  # 10 Hz
    assert 100 <= n["/odom"] <= 101  # 50 Hz
    assert 2 <= n["/map"] <= 3  # once per sim second, and when the session ends
    with_pose = sum(1 for m in msgs["/aruco/poses"] if m.poses)
    assert (
        n["/tf"] == n["/odom"] + n["/map"] + with_pose
    )  # odom -> base_link, map -> odom, camera -> aruco_<id>
    marker_tfs = [tf for m in msgs["/tf"] for tf in m.transforms if tf.child_frame_id.startswith("aruco_")]
    assert len(marker_tfs) >= 5 and {tf.child_frame_id for tf in marker_tfs} == {"aruco_3"}
    assert {tf.header.frame_id for tf in marker_tfs} == {"camera_optical_frame"}
    assert n["/tf_static"] == 1


def test_contents(run, world_file):
    _, _, msgs, _, times = run
    img = msgs["/camera/image_raw"][0]
    w, h = CAMERA_SIZE
    assert (img.width, img.height, img.encoding, img.step) == (w, h, "rgb8", 3 * w)
    assert len(img.data) == w * h * 3
    info = msgs["/camera/camera_info"][0]
    K = np.array(info.k).reshape(3, 3)
    assert K[0, 0] > 0 and abs(K[0, 2] - (w - 1) / 2) < 1.0 and info.header.frame_id == img.header.frame_id
    scan = msgs["/scan"][0]
    assert len(scan.ranges) == 360 and scan.range_max == pytest.approx(8.0)
    grid = msgs["/map"][-1]
    assert len(grid.data) == grid.info.width * grid.info.height
    assert {0, 100} <= set(np.unique(np.array(grid.data, dtype=np.int8)).tolist())
    # log times are sim times, non-decreasing per topic
    for topic, ts in times.items():
        assert all(a <= b for a, b in zip(ts, ts[1:])), topic
    # the marker pose while the robot stands still, against the ground truth
    T_true = true_T_cam_marker(world_file)
    static = [m for m in msgs["/aruco/poses"] if m.header.stamp.sec == 0 and m.header.stamp.nanosec < 9e8]
    poses = [m.poses[0] for m in static if m.poses]
    assert len(poses) >= 5
    p = np.array([[q.position.x, q.position.y, q.position.z] for q in poses])
    err = np.linalg.norm(p - T_true[:3, 3], axis=1)
    assert np.median(err) < 0.05, err
    markers = msgs["/aruco/markers"][len(static) - 1].markers
    assert [m.id for m in markers] == [3] and markers[0].ns == "aruco"
    # /cmd-driven motion after 1 s shows in the odometry
    odom = msgs["/odom"]
    assert odom[-1].pose.pose.position.x - odom[0].pose.pose.position.x > 0.1
    tf = msgs["/tf_static"][0].transforms
    assert {t.child_frame_id for t in tf} == {"camera_optical_frame", "laser"}


def test_mission_tree_is_recorded(world_file, tmp_path):
    path = tmp_path / "mission.mcap"
    session, _ = _run(_cfg(world_file, task=True, max_sim_time=1.5), path)
    msgs, kinds, _ = _read(path)
    trees = msgs["/mission/tree"]
    assert kinds["/mission/tree"][0] == "std_msgs/msg/String"
    assert 3 <= len(trees) <= 5  # every 0.5 s of sim time
    assert 2 <= len(msgs["/map"]) <= 3  # every sim second, and when the session ends
    assert "Detect_ArUco" in trees[-1].data and "Task" in trees[-1].data
    # the tree's detector writes the detections: the marker in front of the robot is seen
    assert any(m.poses for m in msgs["/aruco/poses"])
    assert not session.command(0.3, 0.0)  # the mission drives: outside commands are refused


def test_events_topic(world_file, tmp_path):
    path = tmp_path / "events.mcap"
    cfg = _cfg(world_file, max_sim_time=1.0, **{"events.enabled": True})
    session, _ = _run(cfg, path, drive_after=0.0, report_detections=False)
    msgs, _, _ = _read(path)
    assert "/aruco/poses" not in msgs
    davis = session.backend.rig.davis
    w, h = davis.sensor_size
    # rendered adaptively: at most 1 px of apparent motion between samples, many samples per camera frame
    assert (
        0 < davis.max_motion_px <= 1.15 * davis.cfg.max_px
    )  # as tests/sim/test_davis.py (linear prediction)
    assert davis.samples_rendered > 3 * len(msgs["/camera/image_raw"])
    frames = msgs["/camera/events"]
    assert len(frames) == davis.aps_frames - 1  # one per APS frame; the first one only starts the stream
    assert {(f.width, f.height, f.header.frame_id) for f in frames} == {(w, h, "davis_optical_frame")}
    img = np.frombuffer(bytes(frames[-1].data), np.uint8).reshape(h, w, 3)
    coloured = np.any(img != 255, axis=2).mean()
    assert 0.001 < coloured < 0.9  # the moving robot sees edges change, not the whole image
    (static,) = msgs["/tf_static"]
    assert "davis_optical_frame" in {tf.child_frame_id for tf in static.transforms}
    feats = msgs["/tracker/features"]
    assert feats and max(len(f.points) for f in feats) >= 1  # the tracker follows features in the events
    assert all(0 <= p.x < w and 0 <= p.y < h for f in feats for p in f.points)


def test_schemas_parse_and_match_the_installed_definitions():
    from mcap_ros2._dynamic import generate_dynamic

    share = Path(sys.prefix) / "share"
    compared = 0
    for name in message_types():
        assert name in generate_dynamic(name, schema_text(name))
        pkg, _, typ = name.split("/")
        f = share / pkg / "msg" / f"{typ}.msg"
        if not f.exists():  # without the [ros] extra (or tf2_msgs) there is nothing to compare with
            continue
        lines = [re.sub(r"\s+", " ", ln.split("#")[0]).strip() for ln in f.read_text().splitlines()]
        ours = schema_text(name).split("=" * 80)[0].strip().splitlines()
        assert [ln for ln in lines if ln] == ours, name
        compared += 1
    if compared == 0:
        pytest.skip("no installed ROS message definitions to compare with")


def test_bad_inputs(tmp_path):
    with pytest.raises(DefinitionError, match="no message definition"):
        schema_text("nope_msgs/msg/Nothing")
    with pytest.raises(RecordingError, match="uint8"):
        image_msg(np.zeros((4, 4, 3), dtype=np.float32), 0.0, "cam")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecordingError, match="cannot open"):
        McapRecorder(blocker / "sub" / "run.mcap")
    rec = McapRecorder(tmp_path / "a.mcap")
    with pytest.raises(RecordingError, match="unknown topic"):
        rec.emit("/nope", {}, 0.0)
    rec.write_clock(0.5)
    rec.close()
    with pytest.raises(RecordingError, match="closed"):
        rec.write_clock(1.0)
    msgs, _, times = _read(tmp_path / "a.mcap")
    assert times["/clock"] == [500_000_000] and msgs["/clock"][0].clock.nanosec == 500_000_000


def test_camera_info_distortion_model_follows_the_coefficient_count():
    from perception.messages import camera_info_msg

    K = np.array([[200.0, 0, 80], [0, 200.0, 60], [0, 0, 1]])
    cases = {
        0: ("plumb_bob", [0.0] * 5),
        4: ("plumb_bob", [0.1, -0.05, 0.001, 0.002, 0.0]),
        5: ("plumb_bob", [0.1, -0.05, 0.001, 0.002, 0.01]),
        8: ("rational_polynomial", [0.1, -0.05, 0.001, 0.002, 0.01, 0.2, 0.03, 0.004]),
    }
    coeffs = [0.1, -0.05, 0.001, 0.002, 0.01, 0.2, 0.03, 0.004]
    for n, (model, d) in cases.items():
        msg = camera_info_msg(K, coeffs[:n], 160, 120, 0.0, "cam")
        assert (msg["distortion_model"], msg["d"]) == (model, d), n
    for n in (12, 14):  # OpenCV's thin-prism / tilt terms: none of ROS's models, unless they are zero
        msg = camera_info_msg(K, coeffs + [0.0] * (n - 8), 160, 120, 0.0, "cam")
        assert (msg["distortion_model"], msg["d"]) == ("rational_polynomial", coeffs)
        with pytest.raises(RecordingError, match="no ROS distortion model"):
            camera_info_msg(K, coeffs + [0.001] * (n - 8), 160, 120, 0.0, "cam")
    with pytest.raises(RecordingError, match="got 6"):
        camera_info_msg(K, coeffs[:6], 160, 120, 0.0, "cam")
