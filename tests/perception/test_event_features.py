"""The event tracker as an online module: reprojection ground truth, depth edges, frame source, config errors.

A synthetic DAVIS: dark squares on a white fronto-parallel plane 1 m away, the camera translating along x; frames are
drawn (antialiased) at 1 px steps and fed to the real event camera model, packets built as ``sim.davis`` delivers
them (events every 10 ms, APS frames with depth every 50 ms, the true pose of every sample).
"""

from dataclasses import replace
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from perception.event_features import (
    EventFeaturesConfig,
    EventFeaturesError,
    EventFeatureTracker,
    RecentFrames,
    _Frame,
)
from sim.event_camera import IDEAL, EventCamera
from tracker.config import ConfigError, preset
from tracker.detection import detect_corners

W, H, FX = 240, 180, 199.1
K = np.array([[FX, 0.0, (W - 1) / 2], [0.0, FX, (H - 1) / 2], [0.0, 0.0, 1.0]])
SQUARES = [(40, 30), (110, 40), (170, 95), (60, 110), (130, 120)]  # top-left corners at t = 0, px
SIDE = 32
SPEED = 0.2  # m/s along x: the image moves by FX * 0.2 / 1 m = 39.8 px/s to the left


def _image(shift: float) -> np.ndarray:
    img = np.full((H, W), 230, np.uint8)
    s = 16
    for x, y in SQUARES:
        q = np.array([[x, y], [x + SIDE, y], [x + SIDE, y + SIDE], [x, y + SIDE]], float) - [shift, 0.0]
        cv2.fillPoly(img, [np.round(q * s).astype(np.int32)], 30, lineType=cv2.LINE_AA, shift=4)
    return img


def _pose(t: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = SPEED * t
    return T


def _packets(duration: float = 1.0, seed: int = 0):
    cam = EventCamera(
        W, H, IDEAL.__class__(**{**IDEAL.__dict__, "c_pos": 0.15, "c_neg": 0.15}), np.random.default_rng(seed)
    )
    dt = 1.0 / (FX * SPEED)  # 1 px per sample
    times = np.arange(0.0, duration + 1e-9, dt)
    aps_t = np.round(np.arange(0.0, duration + 1e-9, 0.05), 9)
    sample_t = np.unique(np.concatenate([times, aps_t]))
    out, chunk, pose_t, t_start = [], [], [], 0.0
    next_packet = 0.01
    for t in sample_t:
        img = _image(FX * SPEED * t)
        ev = cam.feed(t, img)
        chunk.append(ev)
        pose_t.append(t)
        aps = np.any(np.isclose(aps_t, t, atol=1e-9))
        if aps or t >= next_packet - 1e-9:
            next_packet = t + 0.01
            out.append(
                SimpleNamespace(
                    t=float(t),
                    t_start=t_start,
                    t_events=float(t),
                    events=np.concatenate(chunk),
                    aps_frame=img if aps else None,
                    depth=np.ones((H, W), np.float32) if aps else None,
                    T_world_cam=_pose(t),
                    K=K,
                    pose_times=np.array(pose_t),
                    poses=np.array([_pose(v) for v in pose_t]),
                )
            )
            chunk, pose_t, t_start = [], [], float(t)
    return out


@pytest.fixture(scope="module")
def tracked():
    m = EventFeatureTracker(K, (W, H))
    for p in _packets():
        m.process(p)
    return m, m.metrics()


def test_tracks_follow_the_plane_and_the_ground_truth_is_the_reprojection(tracked):
    m, metrics = tracked
    assert len(m.tracks) > 0 and metrics["features_total"] >= 8
    gt = m.gt_tracks
    assert len(gt) > 0
    for fid in np.unique(gt[:, 0]):
        g = gt[gt[:, 0] == fid]
        # a point of the plane moves left at exactly FX * SPEED / Z px/s, vertically not at all
        np.testing.assert_allclose(g[:, 2] - g[0, 2], -FX * SPEED * (g[:, 1] - g[0, 1]), atol=1e-6)
        np.testing.assert_allclose(g[:, 3], g[0, 3], atol=1e-6)
    assert metrics["n_matched"] == metrics["n_estimated"]  # every feature has its gt (no depth edges here)
    assert metrics["te_5"] <= 1.0
    assert metrics["age_5"] >= 0.5
    assert metrics["events"] > 10_000 and metrics["events_per_second"] > 0


def test_live_tracks_and_keeping_up_are_reported(tracked):
    m, metrics = tracked
    assert len(m.live.ids) > 0 and m.live.positions.shape == (len(m.live.ids), 2)
    assert m.live.t > 0.5
    assert metrics["sim_time_of_events_s"] == pytest.approx(1.0, abs=0.02)
    for k in (
        "processing_time_s",
        "processing_cpu_s",
        "tracker_load",
        "tracker_load_cpu",
        "events_per_second",
    ):
        assert np.isfinite(metrics[k]) and metrics[k] > 0, k
    assert isinstance(metrics["keeps_up"], bool)


def test_keeping_up_is_judged_on_cpu_time_not_wall_time(tracked):
    m, _ = tracked
    wall, cpu = m.processing_s, m.processing_cpu_s
    try:
        m.processing_s, m.processing_cpu_s = 10 * m.sim_span_s, 0.5 * m.sim_span_s  # a busy shared machine
        busy = m.metrics()
        m.processing_s, m.processing_cpu_s = 0.5 * m.sim_span_s, 2 * m.sim_span_s  # a slow tracker
        slow = m.metrics()
    finally:
        m.processing_s, m.processing_cpu_s = wall, cpu
    assert busy["keeps_up"] is True and busy["tracker_load"] == pytest.approx(10.0)
    assert busy["tracker_load_cpu"] == pytest.approx(0.5)
    assert slow["keeps_up"] is False and slow["tracker_load_cpu"] == pytest.approx(2.0)


def test_overlay_video_and_stills(tracked, tmp_path):
    m, _ = tracked
    files = m.write_overlay(tmp_path)
    assert any(p.suffix == ".mp4" for p in files) or len(files) > 3
    png = [p for p in files if p.suffix == ".png"]
    img = cv2.imread(str(png[-1]))
    assert img.shape == (3 * H, 3 * W, 3)
    assert (np.abs(img[:, :, 1].astype(int) - img[:, :, 0]) > 100).any()  # green track circles drawn


def _tracker() -> EventFeatureTracker:
    return EventFeatureTracker(K, (W, H))


def test_corner_depth_on_a_slanted_plane_a_silhouette_vertex_and_a_t_junction():
    m = _tracker()
    rows = np.arange(H, dtype=np.float32)[:, None]
    floor = np.broadcast_to(0.6 + 0.004 * (H - rows), (H, W)).copy()  # depth varies smoothly: no edge
    assert m._corner_depth(floor, 100.0, 50.0) == pytest.approx(floor[50, 100])
    box = np.full((H, W), 5.0, np.float32)
    box[50:, :100] = 2.0  # a near box whose top-right vertex is at (99.5, 49.5)
    assert m._corner_depth(box, 99.6, 49.6) == pytest.approx(2.0)  # the vertex is on the near surface
    assert m.silhouette_corners == 1
    strict = EventFeatureTracker(K, (W, H), EventFeaturesConfig(max_near_fraction=0.45))
    t_junction = np.full((H, W), 5.0, np.float32)
    t_junction[50:, :] = 2.0  # a near edge: half of the window is near
    assert strict._corner_depth(t_junction, 99.6, 49.6) is None
    assert strict.no_gt["depth_edge"] == 1
    far = np.full((H, W), 20.0, np.float32)
    assert m._corner_depth(far, 100.0, 50.0) is None and m.no_gt["far"] == 1


def test_hidden_points_end_their_ground_truth():
    m = _tracker()
    packets = _packets(0.3)
    for p in packets:
        m.process(p)
    n = len(m._gt_ids)
    assert n > 0
    last = packets[-1]
    near = SimpleNamespace(**{**last.__dict__, "depth": np.full((H, W), 0.5, np.float32)})
    m._hide_occluded(near)
    assert m._gt_ids == [] and m.gt_ended["hidden"] == n


def test_frames_are_offered_once_and_in_order():
    f = RecentFrames(3)
    img = np.zeros((H, W), np.uint8)
    for t in (0.0, 0.05, 0.1, 0.15):
        f.add(_Frame(t, img, None, np.eye(4)))
    assert f.at(0.0) is None  # dropped from the window of 3
    assert f.closest(0.06).t == 0.05
    assert f.next_after(0.0).t == 0.1  # 0.05 was offered already
    assert f.closest(0.0).t == 0.15
    assert f.next_after(0.0) is None
    with pytest.raises(EventFeaturesError, match="not after"):
        f.add(_Frame(0.15, img, None, np.eye(4)))


def test_bad_configuration_is_a_clear_error():
    with pytest.raises(EventFeaturesError, match="gt_step"):
        EventFeaturesConfig(gt_step=-1.0)
    with pytest.raises(ConfigError, match="no_such_key"):
        EventFeatureTracker(K, (W, H), EventFeaturesConfig(overrides=(("detection.no_such_key", 1),)))
    with pytest.raises(EventFeaturesError, match="3 x 3"):
        EventFeatureTracker(np.eye(2), (W, H))
    with pytest.raises(ConfigError, match="min_eigen_ratio"):
        replace(preset("default").detection, min_eigen_ratio=1.5)


def test_eigen_ratio_keeps_corners_and_drops_straight_edges():
    img = np.full((H, W), 200, np.uint8)
    edge = np.array([[140, 0], [239, 0], [239, 179], [175, 179]], np.int32)
    cv2.fillPoly(img, [edge], 40)  # a long slanted edge, aliased as the rasteriser draws it
    img[60:120, 40:100] = 40  # a square: four true corners
    cfg = preset("default").detection
    plain = detect_corners(img, cfg, 10)
    strict = detect_corners(img, replace(cfg, min_eigen_ratio=0.2), 10)

    def on_edge(pts):
        return pts[:, 0] > 120

    assert on_edge(plain).sum() >= 5  # Shi-Tomasi's relative threshold picks the edge's steps
    assert not on_edge(strict).any()
    for c in [(39.5, 59.5), (99.5, 59.5), (39.5, 119.5), (99.5, 119.5)]:
        assert np.min(np.hypot(*(strict - c).T)) < 1.0


def test_overlay_keeps_frames_from_the_whole_run_when_full(tmp_path):
    from perception.event_overlay import EventOverlay
    from tracker.events import make_events

    ov = EventOverlay(max_frames=4, max_events=10)
    ev = make_events(np.arange(50) % W, np.arange(50) % H, np.linspace(0, 0.01, 50), np.ones(50))
    for k in range(20):
        ov.add(0.05 * k, _image(k), ev, [1, 2], [[50.0, 60.0], [70.0, 80.0]], [[50.5, 60.0]])
    assert len(ov) <= 4 and ov.stride >= 4
    assert ov.frames[0].t == 0.0 and ov.frames[-1].t >= 0.6
    assert all(len(f.ev_xy) == 10 for f in ov.frames)
    files = ov.write(tmp_path)
    assert files and all(p.stat().st_size > 0 for p in files)
    stills = sorted(p for p in files if p.suffix == ".png")
    if any(p.suffix == ".mp4" for p in files):
        cap = cv2.VideoCapture(str(tmp_path / "event_tracks.mp4"))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(ov)
        cap.release()
        assert [int(p.name.split("_")[2]) for p in stills] == sorted({0, len(ov) // 2, len(ov) - 1})
    for p in stills:
        np.testing.assert_array_equal(cv2.imread(str(p)), ov.draw(int(p.name.split("_")[2])))


def test_repeated_or_old_aps_stamps_are_dropped_and_counted():
    packets = _packets(0.3)
    m = _tracker()
    with_frame = [p for p in packets if p.aps_frame is not None]
    n_frames = 0
    for p in packets:
        m.process(p)
        if p is with_frame[2]:  # the same frame again, then one from the past
            m.process(SimpleNamespace(**{**p.__dict__, "events": p.events[:0]}))
            m.process(SimpleNamespace(**{**with_frame[0].__dict__, "events": p.events[:0]}))
        n_frames += p.aps_frame is not None
    metrics = m.metrics()
    assert metrics["aps_frames_dropped"] == 2
    assert len(m.overlay) == n_frames
    assert len(m.tracks) > 0 and metrics["features_total"] > 0
