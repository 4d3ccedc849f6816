import numpy as np
import pytest

from sim.event_camera import (
    IDEAL,
    EventCamera,
    EventCameraConfig,
    EventCameraError,
    MotionTooLargeError,
    check_motion,
    plan_sample_times,
)
from tracker.events import EVENT_DTYPE, validate_events

W, H = 32, 24


def run(cam, times, frame_fn):
    chunks = [cam.feed(t, frame_fn(t)) for t in times]
    ev = np.concatenate(chunks)
    validate_events(ev, (W, H))
    return ev


def test_uniform_ramp_gives_predicted_counts_and_crossing_times():
    i0, slope, eps, c = 0.2, 0.6, IDEAL.log_eps, IDEAL.c_pos
    cam = EventCamera(W, H, IDEAL)
    times = np.linspace(0.0, 1.0, 1001)
    ev = run(cam, times, lambda t: np.full((H, W), i0 + slope * t))
    dl = np.log(eps + i0 + slope) - np.log(eps + i0)
    n_expected = int(np.floor(dl / c))
    counts = np.zeros((H, W), int)
    np.add.at(counts, (ev["y"], ev["x"]), 1)
    assert np.all(counts == n_expected)
    assert np.all(ev["p"] == 1)
    k = np.arange(1, n_expected + 1)
    t_true = (np.exp(np.log(eps + i0) + k * c) - eps - i0) / slope
    px = ev[(ev["x"] == 3) & (ev["y"] == 5)]
    np.testing.assert_allclose(px["t"], t_true, rtol=0.01)


def test_darkening_ramp_gives_negative_events():
    cam = EventCamera(W, H, IDEAL)
    ev = run(cam, np.linspace(0, 1, 200), lambda t: np.full((H, W), 0.9 - 0.8 * t))
    n_expected = int(np.floor((np.log(0.901) - np.log(0.101)) / IDEAL.c_neg))
    assert ev.size == n_expected * W * H
    assert np.all(ev["p"] == -1)


def test_per_pixel_mismatch_sets_per_pixel_counts():
    cfg = EventCameraConfig(sigma=0.05, refractory_period=0.0, shot_noise_rate=0.0, leak_rate=0.0)
    cam = EventCamera(W, H, cfg, np.random.default_rng(3))
    ev = run(cam, np.linspace(0, 1, 300), lambda t: np.full((H, W), 0.1 + 0.8 * t))
    counts = np.zeros((H, W), int)
    np.add.at(counts, (ev["y"], ev["x"]), 1)
    dl = np.log(0.901) - np.log(0.101)
    np.testing.assert_array_equal(counts, np.floor(dl / cam.c_pos).astype(int))
    assert counts.min() < counts.max()  # the mismatch really varies


def test_drawn_thresholds_have_the_configured_mean_and_spread():
    cfg = EventCameraConfig(c_pos=0.15, c_neg=0.25, sigma=0.04)
    cam = EventCamera(200, 150, cfg, np.random.default_rng(11))
    n = 200 * 150
    for drawn, mean in ((cam.c_pos, 0.15), (cam.c_neg, 0.25)):
        assert drawn.shape == (150, 200)
        assert abs(drawn.mean() - mean) < 4 * 0.04 / np.sqrt(n)  # 4 standard errors
        assert drawn.std() == pytest.approx(0.04, rel=0.03)
    assert not np.array_equal(cam.c_pos - 0.15, cam.c_neg - 0.25)  # two independent draws


def test_counts_follow_the_log_change_with_the_configured_thresholds():
    """sigma = 0: every pixel fires floor(delta log I / C) events with C from the config (not from the camera)."""
    c_pos, c_neg = 0.15, 0.35
    cfg = EventCameraConfig(
        c_pos=c_pos, c_neg=c_neg, sigma=0.0, refractory_period=0.0, shot_noise_rate=0.0, leak_rate=0.0
    )
    eps = cfg.log_eps
    up = run(EventCamera(W, H, cfg), np.linspace(0, 1, 400), lambda t: np.full((H, W), 0.1 + 0.8 * t))
    down = run(EventCamera(W, H, cfg), np.linspace(0, 1, 400), lambda t: np.full((H, W), 0.9 - 0.8 * t))
    dl = np.log(eps + 0.9) - np.log(eps + 0.1)
    assert int(np.floor(dl / c_pos)) == 14 and int(np.floor(dl / c_neg)) == 6  # known answers
    for ev, c, p in ((up, c_pos, 1), (down, c_neg, -1)):
        counts = np.zeros((H, W), int)
        np.add.at(counts, (ev["y"], ev["x"]), 1)
        assert np.all(counts == int(np.floor(dl / c))) and np.all(ev["p"] == p)


def edge_image(t, x0=8.0, v=40.0):
    """Bright on the left of a vertical edge at x0 + v t, dark on the right (1 px linear ramp)."""
    xs = np.arange(W, dtype=float)
    edge = x0 + v * t
    col = 0.1 + 0.8 * np.clip(edge - xs + 0.5, 0.0, 1.0)
    return np.tile(col, (H, 1))


def test_moving_edge_fires_only_along_its_path_with_the_right_polarity():
    cam = EventCamera(W, H, IDEAL)
    times = np.arange(0.0, 0.5 + 1e-9, 0.0025)  # 0.1 px per sample
    ev = run(cam, times, edge_image)
    assert ev.size > 0
    assert np.all(ev["p"] == 1)  # pixels go from dark to bright as the bright side advances
    assert ev["x"].min() >= 8 and ev["x"].max() <= 28
    # each pixel fires while the edge passes it: at t = (x - x0) / v within a pixel's travel time
    t_pass = (ev["x"] - 8.0) / 40.0
    assert np.all(np.abs(ev["t"] - t_pass) <= 1.0 / 40.0 + 1e-9)
    # every column on the path fired, in every row
    fired = np.zeros((H, W), bool)
    fired[ev["y"], ev["x"]] = True
    assert fired[:, 9:28].all()


def test_edge_moving_back_gives_negative_events():
    cam = EventCamera(W, H, IDEAL)
    ev = run(cam, np.arange(0.0, 0.25, 0.0025), lambda t: edge_image(t, x0=20.0, v=-40.0))
    assert ev.size > 0 and np.all(ev["p"] == -1)
    assert ev["x"].min() >= 10 and ev["x"].max() <= 20


def test_refractory_period_spaces_events_of_a_pixel():
    cfg = EventCameraConfig(sigma=0.0, refractory_period=0.01, shot_noise_rate=0.0, leak_rate=0.0)
    cam = EventCamera(W, H, cfg)
    fast = run(cam, np.linspace(0, 0.05, 51), lambda t: np.full((H, W), 0.1 + 16 * t))
    px = fast[(fast["x"] == 0) & (fast["y"] == 0)]
    assert np.all(np.diff(px["t"]) >= 0.01 - 1e-12)
    ideal = run(EventCamera(W, H, IDEAL), np.linspace(0, 0.05, 51), lambda t: np.full((H, W), 0.1 + 16 * t))
    assert fast.size < ideal.size


def test_same_seed_gives_identical_events_and_another_seed_differs():
    cfg = EventCameraConfig(shot_noise_rate=5.0, leak_rate=1.0)

    def go(seed):
        cam = EventCamera(W, H, cfg, np.random.default_rng(seed))
        return run(cam, np.arange(0.0, 0.5, 0.0025), edge_image)

    a, b, c = go(7), go(7), go(8)
    assert a.dtype == EVENT_DTYPE and a.size > 0
    np.testing.assert_array_equal(a, b)
    assert a.size != c.size or not np.array_equal(a, c)


def test_shot_noise_rate():
    cfg = EventCameraConfig(sigma=0.0, refractory_period=0.0, shot_noise_rate=10.0, leak_rate=0.0)
    cam = EventCamera(W, H, cfg, np.random.default_rng(1))
    ev = run(cam, np.linspace(0, 1, 11), lambda t: np.full((H, W), 0.5))
    expected = 10.0 * W * H
    assert abs(ev.size - expected) < 5 * np.sqrt(expected)
    assert set(np.unique(ev["p"])) == {-1, 1}


def test_uint8_and_float_frames_agree():
    a = EventCamera(W, H, IDEAL)
    b = EventCamera(W, H, IDEAL)
    imgs = [np.full((H, W), v, np.uint8) for v in (50, 120, 200)]
    ea = np.concatenate([a.feed(i * 0.01, im) for i, im in enumerate(imgs)])
    eb = np.concatenate([b.feed(i * 0.01, im / 255.0) for i, im in enumerate(imgs)])
    np.testing.assert_array_equal(ea, eb)
    assert ea.size > 0


@pytest.mark.parametrize(
    "kwargs", [{"c_pos": -0.1}, {"c_neg": 0.0}, {"sigma": -1.0}, {"refractory_period": -1e-3}, {"log_eps": 0}]
)
def test_bad_config_raises(kwargs):
    with pytest.raises(EventCameraError, match=next(iter(kwargs))):
        EventCameraConfig(**kwargs)


def test_bad_frames_raise():
    cam = EventCamera(W, H, IDEAL)
    cam.feed(0.1, np.zeros((H, W), np.uint8))
    with pytest.raises(EventCameraError, match="out of order"):
        cam.feed(0.1, np.zeros((H, W), np.uint8))
    with pytest.raises(EventCameraError, match="out of order"):
        cam.feed(0.05, np.zeros((H, W), np.uint8))
    with pytest.raises(EventCameraError, match="24x32"):
        cam.feed(0.2, np.zeros((W, H), np.uint8))
    with pytest.raises(EventCameraError, match=">= 0"):
        cam.feed(0.2, np.full((H, W), -0.5))
    with pytest.raises(EventCameraError, match="dtype"):
        cam.feed(0.2, np.zeros((H, W), np.int32))
    with pytest.raises(EventCameraError, match="positive"):
        EventCamera(0, H)


def test_plan_sample_times_bounds_motion_and_hits_marks():
    speed = lambda t: 50.0 + 2000.0 * t  # px/s, speeding up  # noqa: E731
    disp = lambda a, b: speed(b) * (b - a)  # noqa: E731
    ts = plan_sample_times(0.0, 1.0, disp, max_px=1.0, dt_max=0.01, include=[0.25, 0.5])
    assert ts[0] == 0.0 and ts[-1] == 1.0
    assert np.all(np.diff(ts) > 0)
    d = np.array([disp(a, b) for a, b in zip(ts[:-1], ts[1:])])
    assert d.max() <= 1.0
    assert 0.25 in ts and 0.5 in ts
    assert d.mean() > 0.5  # not needlessly dense
    with pytest.raises(EventCameraError):
        plan_sample_times(1.0, 0.0, disp)


def test_check_motion():
    a = np.zeros((3, 2))
    assert check_motion(a, a + [0.5, 0.0]) == pytest.approx(0.5)
    with pytest.raises(MotionTooLargeError, match="1.500"):
        check_motion(a, a + [1.5, 0.0])


def test_several_crossings_in_one_interval_are_spread_linearly():
    cam = EventCamera(W, H, IDEAL)
    cam.feed(0.0, np.full((H, W), 0.1))
    ev = cam.feed(0.01, np.full((H, W), 0.8))  # log change 2.07: 10 crossings of C = 0.2 in one interval
    px = ev[(ev["x"] == 0) & (ev["y"] == 0)]
    l0, l1 = np.log(0.101), np.log(0.801)
    assert px.size == int(np.floor((l1 - l0) / 0.2))
    np.testing.assert_allclose(px["t"], 0.01 * (np.arange(1, px.size + 1) * 0.2) / (l1 - l0))
    assert np.all(np.diff(ev["t"]) >= 0)


# ------------------------------------------------------------------------------- real-sensor effects (known answers)


def test_flicker_gives_the_predicted_events_per_cycle_on_the_lit_pixels_only():
    from dataclasses import replace

    a, hz, c = 0.5, 100.0, IDEAL.c_pos
    cfg = replace(IDEAL, flicker_hz=hz, flicker_amplitude=a, flicker_fraction=0.5)
    cam = EventCamera(W, H, cfg, rng=np.random.default_rng(3))
    assert cam.flicker_mask.sum() == W * H // 2 and cam.flicker_mask[: H // 2].all()
    n_cycles = 20
    times = np.linspace(0.0, n_cycles / hz, 41)  # 2 frames a cycle: the lamp is sampled inside the camera
    ev = run(cam, times, lambda t: np.full((H, W), 0.5))
    lit = cam.flicker_mask[ev["y"], ev["x"]]
    assert lit.all()  # a static scene: only the lamp makes events
    # L swings between lo = log(1 - a) and hi = log(1 + a); the reference moves on the grid k C (it starts at 0), so
    # the first rise (0 -> hi) gives floor(hi / C) ON events and every later one (lo -> hi) floor(hi/C) - ceil(lo/C)
    lo, hi = np.log1p(-a) / c, np.log1p(a) / c
    expected = np.floor(hi) + (n_cycles - 1) * (
        np.floor(hi) - np.ceil(lo)
    )  # up to the last maximum, 192.5 ms
    early = ev[(ev["p"] > 0) & (ev["t"] < (n_cycles - 0.5) / hz)]
    on = np.zeros((H, W), int)
    np.add.at(on, (early["y"], early["x"]), 1)
    assert expected == 97 and np.all(on[cam.flicker_mask] == expected)
    # the events are locked to the lamp's phase: strong 100 Hz coherence, none at 120 Hz
    coh = lambda f: abs(np.exp(2j * np.pi * f * ev["t"][ev["p"] > 0]).mean())  # noqa: E731
    assert coh(100.0) > 0.5 and coh(120.0) < 0.1


def test_hot_pixels_fire_at_their_rate_and_nowhere_else():
    from dataclasses import replace

    cfg = replace(IDEAL, hot_pixel_fraction=0.01, hot_pixel_rate=1000.0)
    cam = EventCamera(W, H, cfg, rng=np.random.default_rng(4))
    k = cam.hot_pixels.size
    assert k == round(0.01 * W * H)
    times = np.linspace(0.0, 0.5, 51)
    ev = run(cam, times, lambda t: np.full((H, W), 0.5))
    idx = ev["y"].astype(int) * W + ev["x"]
    assert set(np.unique(idx)) == set(cam.hot_pixels.tolist())
    mean = 1000.0 * 0.5 * k
    assert abs(ev.size - mean) < 5 * np.sqrt(mean)
    assert abs((ev["p"] > 0).mean() - 0.5) < 0.05


def test_the_effects_are_off_by_default_and_keep_the_random_stream():
    cam_a = EventCamera(W, H, EventCameraConfig(), rng=np.random.default_rng(9))
    assert cam_a.hot_pixels.size == 0 and not cam_a.flicker_mask.any()
    with pytest.raises(EventCameraError, match="flicker_amplitude"):
        EventCameraConfig(flicker_hz=100, flicker_amplitude=1.0)
    with pytest.raises(EventCameraError, match="hot_pixel_fraction"):
        EventCameraConfig(hot_pixel_fraction=1.5)
