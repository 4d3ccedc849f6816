"""The ``fast`` backend against the reference backends: ICP known answers, exact nearest neighbours, the same
registrations and tracks as open3d (rigid) and numpy (translation), and online chunks equal to offline."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tracker import fast
from tracker.backends import get_backend, get_bank_backend, load_backend
from tracker.binning import event_image
from tracker.config import IcpConfig, TrackingConfig, preset
from tracker.detection import detect_features
from tracker.events import time_slice
from tracker.pipeline import ArrayFrame, ListFrameSource, Tracker, track_events
from tracker.registration import (
    TIE_BREAK_PX,
    FeatureBank,
    apply,
    data_points,
    icp_numpy,
    icp_open3d,
    register_open3d,
)
from tracker.tracks import split_tracks


def _rigid(theta, t):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, t[0]], [s, c, t[1]], [0, 0, 1.0]])


def _scattered(rng, n=14, spacing=4.0):
    """Points in a 19 x 19 patch at least ``spacing`` px apart (unambiguous nearest neighbours)."""
    pts = []
    while len(pts) < n:
        p = rng.uniform(-9, 9, 2)
        if all(np.hypot(*(p - q)) >= spacing for q in pts):
            pts.append(p)
    return np.array(pts)


def _frames(frames):
    return ListFrameSource([ArrayFrame(t, img) for t, img in frames])


def _same_feature_diff(a, b):
    """Position differences of the tracks that start at the same time and corner in both sets, at common times."""

    def by_start(tr):  # the same frame may be detected on again: the n-th track from a start is keyed by n
        out, seen = {}, {}
        for _, v in sorted(split_tracks(tr).items()):
            start = (round(v[0, 0], 9), round(v[0, 1], 6), round(v[0, 2], 6))
            seen[start] = seen.get(start, -1) + 1
            out[start + (seen[start],)] = v
        return out

    sa, sb = by_start(a), by_start(b)
    d = []
    for key in set(sa) & set(sb):
        at = {round(r[0], 9): r[1:] for r in sa[key]}
        d += [np.hypot(*(at[round(r[0], 9)] - r[1:])) for r in sb[key] if round(r[0], 9) in at]
    return len(set(sa) & set(sb)) / max(len(sa), len(sb)), np.array(d)


# ------------------------------------------------------------------------------------------------------------ ICP
@pytest.mark.parametrize("theta,t", [(0.05, (0.7, -0.4)), (-0.03, (-1.2, 0.5)), (0.0, (0.3, 0.3))])
def test_fast_icp_recovers_a_known_rigid_transform(theta, t):
    rng = np.random.default_rng(1)
    target = _scattered(rng)
    T_true = _rigid(theta, t)
    source = apply(np.linalg.inv(T_true), target)
    T, fitness, rmse, mirrored = fast.icp_fast(source, target, IcpConfig(max_iterations=100))
    assert not mirrored and fitness == 1.0 and rmse < 1e-6
    np.testing.assert_allclose(T, T_true, atol=1e-6)
    assert np.abs(apply(T, source) - target).max() < 0.05


def test_fast_icp_translation_mode_recovers_a_shift_without_rotating():
    rng = np.random.default_rng(2)
    target = _scattered(rng)
    source = apply(_rigid(0.0, (-0.8, 0.6)), target)
    T, *_ = fast.icp_fast(source, target, IcpConfig(transform="translation", max_iterations=100))
    np.testing.assert_allclose(T[:2, 2], [0.8, -0.6], atol=1e-9)
    np.testing.assert_array_equal(T[:2, :2], np.eye(2))


@pytest.mark.parametrize("max_iterations", [1, 2, 30])
def test_fast_icp_follows_open3d_iteration_for_iteration(max_iterations):
    """Same correspondences (< max distance), same update, same stopping rule: the same transform, fitness and rmse
    after any number of iterations, including partial matches."""
    rng = np.random.default_rng(7)
    cfg = IcpConfig(max_iterations=max_iterations)
    for _ in range(40):
        target = rng.uniform(-9, 9, (40, 2))
        T_true = _rigid(rng.normal(0, 0.1), rng.normal(0, 1.0, 2))
        source = apply(T_true, target[rng.permutation(40)[:25]]) + rng.normal(0, 0.3, (25, 2))
        T_f, fit_f, rmse_f, mir_f = fast.icp_fast(source, target, cfg)
        T_o, fit_o, rmse_o, mir_o = icp_open3d(source, target, cfg)
        np.testing.assert_allclose(T_f, T_o, atol=1e-9)
        assert fit_f == pytest.approx(fit_o, abs=1e-12) and rmse_f == pytest.approx(rmse_o, abs=1e-9)
        assert mir_f == mir_o


def test_fast_icp_translation_mode_equals_the_numpy_icp():
    rng = np.random.default_rng(8)
    cfg = IcpConfig(transform="translation")
    for _ in range(30):
        target = rng.uniform(-9, 9, (40, 2))
        source = target[rng.permutation(40)[:20]] + rng.normal(0, 0.7, (20, 2))
        T_f, fit_f, rmse_f, _ = fast.icp_fast(source, target, cfg)
        T_n, fit_n, rmse_n, _ = icp_numpy(source, target, cfg)
        np.testing.assert_allclose(T_f, T_n, atol=1e-9)
        assert fit_f == pytest.approx(fit_n) and rmse_f == pytest.approx(rmse_n, abs=1e-9)


def test_fast_icp_reports_a_mirrored_fit_as_open3d_does():
    rng = np.random.default_rng(3)
    y = np.arange(-8, 9, 2.0)
    target = np.column_stack([rng.uniform(0.2, 0.8, len(y)) * rng.choice([-1, 1], len(y)), y])
    source = target * [-1, 1]  # the mirror image: the best orthogonal fit is a reflection
    assert icp_open3d(source, target, IcpConfig())[3]
    T, fitness, rmse, mirrored = fast.icp_fast(source, target, IcpConfig())
    assert mirrored and np.linalg.det(T[:2, :2]) < 0


def test_candidate_grid_finds_the_exact_nearest_model_point():
    rng = np.random.default_rng(4)
    models = [rng.uniform(0, 18, (n, 2)) + off for n, off in ((30, 0.0), (5, 50.0), (60, -20.0))]
    points = np.ascontiguousarray(np.concatenate(models))
    offsets = np.cumsum([0] + [len(m) for m in models]).astype(np.int64)
    radius = 3.0
    origin, dims, cell_base, start, cxy = fast._build_index(points, offsets, radius, fast.CELL)
    for s, m in enumerate(models):
        tree = cKDTree(m)
        q = rng.uniform(m.min(0) - 5, m.max(0) + 5, (3000, 2))
        d_ref, i_ref = tree.query(q, distance_upper_bound=radius)
        for (x, y), d, i in zip(q, d_ref, i_ref, strict=True):
            o = origin[s]
            j, d2 = fast._nearest(
                x, y, o[0], o[1], dims[s, 0], dims[s, 1], cell_base[s], start, cxy, 1 / fast.CELL
            )
            if np.isfinite(d):
                assert j >= 0 and np.sqrt(d2) == pytest.approx(d, abs=1e-12)
                np.testing.assert_array_equal(cxy[j], m[i])
            else:
                assert j < 0 or d2 >= radius**2


# ------------------------------------------------------------------------------------------------ registration
def _bank_on_rects(rects, moved: bool):
    ev, frames, _ = rects
    cfg = preset("paper")
    det = detect_features(frames[0][1], cfg.detection)
    bank = FeatureBank()
    bank.add(np.arange(len(det.corners)), det.corners, det.models)
    if moved:  # an accumulated transform that is not the identity, as after some event frames
        rng = np.random.default_rng(5)
        bank.move(np.array([_rigid(rng.normal(0, 0.01), rng.normal(0, 0.3, 2)) for _ in range(len(bank))]))
    img = event_image(time_slice(ev, 0.05, 0.06), (240, 180))
    return bank, img, cfg


@pytest.mark.parametrize("moved", [False, True])
def test_fast_registers_a_frame_like_open3d_on_the_same_features(rects_40_20, moved):
    """The same data points and transforms; the only disagreements allowed are open3d's mirrored fits that are exactly
    as good as the fast backend's rotation (matched model points on one line: the reflection across it costs the
    same, and open3d's planar Umeyama then returns either, depending on rounding)."""
    bank, img, cfg = _bank_on_rects(rects_40_20, moved)
    half, tr = cfg.detection.half, cfg.tracking
    feats = bank.features()
    ref = register_open3d(img, feats, half, tr, cfg.icp)
    got = get_bank_backend("fast")(img, bank, half, tr, cfg.icp).to_list()
    assert sum(r.ok for r in ref) >= len(ref) // 2
    same = 0
    for f, r, g in zip(feats, ref, got, strict=True):
        assert r.n_data == g.n_data
        if r.ok == g.ok:
            same += 1
            if r.ok:
                np.testing.assert_allclose(g.T, r.T, atol=1e-6)
                assert g.fitness == pytest.approx(r.fitness) and g.rmse == pytest.approx(r.rmse, abs=1e-6)
            continue
        data = data_points(img, f, half, tr.max_model_distance)
        *_, rmse_o, mirrored = icp_open3d(data, f.model, cfg.icp)
        assert mirrored and g.ok and g.rmse == pytest.approx(rmse_o, abs=1e-9)
    assert same >= 0.9 * len(ref)


def test_per_feature_signature_equals_the_bank_path(rects_40_20):
    bank, img, cfg = _bank_on_rects(rects_40_20, moved=True)
    assert get_backend("fast") is fast.register_fast
    assert get_bank_backend("fast") is fast.register_fast_bank
    assert load_backend("fast").discard_arrays is fast.move_and_discard_compiled
    a = fast.register_fast(img, bank.features(), cfg.detection.half, cfg.tracking, cfg.icp)
    b = fast.register_fast_bank(img, bank, cfg.detection.half, cfg.tracking, cfg.icp).to_list()
    for ra, rb in zip(a, b, strict=True):
        assert (ra.n_data, ra.ok) == (rb.n_data, rb.ok)
        np.testing.assert_allclose(ra.T, rb.T, atol=1e-9)


def test_collinear_data_fail_a_rigid_registration_but_not_a_translation():
    model = np.column_stack([np.full(9, 10.0), np.arange(6.0, 15.0)])  # a vertical edge
    img = np.zeros((30, 30), np.uint8)
    img[6:15, 11] = 255  # its events, one pixel to the right: collinear data points
    bank = FeatureBank()
    bank.add([0], [[10.0, 10.0]], [model])
    tr = TrackingConfig()
    rigid = fast.register_fast_bank(img, bank, 9, tr, IcpConfig())
    shift = fast.register_fast_bank(img, bank, 9, tr, IcpConfig(transform="translation"))
    ref = register_open3d(img, bank.features(), 9, tr, IcpConfig())
    assert rigid.n_data[0] == 9 and not rigid.ok[0] and not ref[0].ok
    assert shift.ok[0]
    # the lattice model points carry the tie-break offsets (tracker.registration.tie_break)
    np.testing.assert_allclose(shift.T[0][:2, 2], [1.0, 0.0], atol=2 * TIE_BREAK_PX)


def test_feature_bank_moves_keeps_and_compacts():
    bank = FeatureBank()
    m0, m1 = np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[5.0, 6.0]])
    bank.add([7, 8], [[2.0, 3.0], [5.0, 6.0]], [m0, m1])
    T = np.array([_rigid(0.1, (1.0, -2.0)), _rigid(-0.2, (0.5, 0.5))])
    bank.move(T)
    tb = 2 * TIE_BREAK_PX  # lattice model points are stored with their tie-break offsets
    np.testing.assert_allclose(bank.model(0), apply(T[0], m0), atol=tb)
    np.testing.assert_allclose(bank.centers[1], apply(T[1], [5.0, 6.0]))
    bank.cache["x"] = 1
    bank.keep(np.array([False, True]))
    assert bank.ids.tolist() == [8] and bank.cache == {"x": 1}  # the storage is unchanged by keep
    bank.add([9], [[0.0, 0.0]], [m0])
    assert bank.ids.tolist() == [8, 9] and bank.cache == {} and len(bank.points) == 3
    np.testing.assert_allclose(bank.model(0), apply(T[1], m1), atol=tb)
    np.testing.assert_allclose(bank.model(1), m0, atol=tb)


# ------------------------------------------------------------------------------------------------------ tracks
@pytest.mark.parametrize("subpixel", [False, True])
def test_fast_and_open3d_give_the_same_tracks_in_rigid_mode(rects_40_20, subpixel):
    ev, frames, _ = rects_40_20
    base = preset("paper")
    cfg = replace(base, detection=replace(base.detection, subpixel_edges=subpixel, subpixel_corners=subpixel))
    a = track_events(ev, _frames(frames), (240, 180), replace(cfg, backend="open3d")).tracks
    b = track_events(ev, _frames(frames), (240, 180), replace(cfg, backend="fast")).tracks
    common, d = _same_feature_diff(a, b)
    assert common >= 0.9 and d.size >= 0.9 * len(a)
    assert d.mean() <= 0.1, f"mean position difference {d.mean():.4f} px"


def test_fast_and_numpy_give_the_same_tracks_in_translation_mode(rects_40_20):
    ev, frames, _ = rects_40_20
    cfg = preset("default")
    a = track_events(ev, _frames(frames), (240, 180), replace(cfg, backend="numpy")).tracks
    b = track_events(ev, _frames(frames), (240, 180), replace(cfg, backend="fast")).tracks
    assert a.shape == b.shape and len(a) > 1000
    np.testing.assert_array_equal(a[:, :2], b[:, :2])
    assert np.abs(a[:, 2:] - b[:, 2:]).max() < 1e-9


@pytest.mark.parametrize("name", ["default", "paper"])
def test_online_chunks_give_the_same_tracks_as_offline_with_the_fast_backend(rects_40_20, name):
    ev, frames, _ = rects_40_20
    cfg = replace(preset(name), backend="fast")
    offline = track_events(ev, _frames(frames), (240, 180), cfg, chunk=ev.size).tracks
    tracker = Tracker(cfg, (240, 180), _frames(frames))
    rng = np.random.default_rng(0)
    i = 0
    while i < ev.size:
        n = int(rng.integers(1, 5000))
        tracker.step(ev[i : i + n])
        i += n
    tracker.flush()
    assert len(offline) > 500
    np.testing.assert_array_equal(tracker.tracks, offline)
