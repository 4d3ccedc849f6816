import json

import numpy as np
import pytest

from tracker.eval_cli import main as eval_main
from tracker.metrics import MetricsError, evaluate_tracks, plot_age_vs_threshold, plot_errors
from tracker.tracks import write_tracks


def line_track(tid, t0, t1, dt, x0=10.0, vx=50.0, y=20.0, dx=lambda t: 0.0 * t, dy=lambda t: 0.0 * t):
    t = np.arange(t0, t1 + 1e-9, dt)
    return np.column_stack([np.full(t.size, tid), t, x0 + vx * t + dx(t), np.full(t.size, y) + dy(t)])


GT = line_track(0, 0.0, 1.0, 0.002)


def test_constant_offset_has_te_equal_to_the_offset_and_full_age():
    est = line_track(7, 0.0, 1.0, 0.01, dx=lambda t: 1.2 + 0 * t, dy=lambda t: 1.6 + 0 * t)  # |offset| = 2 px
    r = evaluate_tracks(est, GT, thresholds=[1, 3, 5, 10])
    s = r.summary()
    assert s["n_matched"] == 1 and r.scores[0].gt_id == 0 and r.scores[0].est_id == 7
    assert s["te_5"] == pytest.approx(2.0, abs=1e-9)
    assert s["age_5"] == pytest.approx(1.0)
    np.testing.assert_allclose(r.inliers, [0, 1, 1, 1])
    np.testing.assert_allclose(r.age, [0, 1, 1, 1])
    assert s["expected_age"] == pytest.approx(0.75)
    assert s["age_mu"] == pytest.approx(0.75)
    assert s["age_5_abs_s"] == pytest.approx(1.0)


def test_linearly_growing_error_ends_the_track_when_it_crosses_the_threshold():
    est = line_track(1, 0.0, 1.0, 0.005, dx=lambda t: 10.0 * t)  # error 10 t px
    r = evaluate_tracks(est, GT)
    k5 = 4
    sc = r.scores[0]
    assert sc.age(k5) == pytest.approx(0.5, abs=0.0021)
    assert sc.rel_age(k5) == pytest.approx(0.5, abs=0.0021)
    assert r.te(5) == pytest.approx(2.5, abs=0.02)  # mean of 10 t over [0, 0.5]
    assert r.summary()["age_5"] == pytest.approx(0.5, abs=0.0021)
    # threshold 1 px: alive until 0.1 s; 31 px: never fails
    assert sc.age(0) == pytest.approx(0.1, abs=0.0021)
    assert sc.rel_age(30) == pytest.approx(1.0)
    # the relative age grows with the threshold as thr / 10 (capped at 1)
    np.testing.assert_allclose(r.age, np.minimum(np.arange(1, 32) / 10.0, 1.0), atol=0.0021)


def test_an_estimate_that_stops_early_or_starts_late():
    short = line_track(2, 0.0, 0.3, 0.01)
    r = evaluate_tracks(short, GT, thresholds=[5])
    assert r.scores[0].age(0) == pytest.approx(0.3, abs=1e-9)
    assert r.summary()["age_5"] == pytest.approx(0.3, abs=1e-9)
    sync = evaluate_tracks(short, GT, thresholds=[5], mode="sync")
    assert sync.summary()["age_5"] == pytest.approx(1.0)  # its own 0.3 s were all within 5 px
    late = line_track(3, 0.5, 1.0, 0.01)
    r = evaluate_tracks(late, GT, thresholds=[5])
    assert r.scores[0].rel_age(0) == pytest.approx(1.0)  # relative to the gt's remaining 0.5 s
    assert r.scores[0].age(0) == pytest.approx(0.5, abs=1e-9)


def test_border_ends_gt_tracks_near_the_image_edge():
    # gt runs x = 10 + 50 t over 1 s in a 60 px wide image: with a 9 px border it ends at x = 50 (t = 0.8)
    est = line_track(1, 0.0, 0.8, 0.01)
    full = evaluate_tracks(est, GT, thresholds=[5])
    cropped = evaluate_tracks(est, GT, thresholds=[5], border=9, sensor_size=(60, 40))
    assert full.summary()["age_5"] == pytest.approx(0.8, abs=1e-6)
    assert cropped.summary()["age_5"] == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(MetricsError, match="sensor size"):
        evaluate_tracks(est, GT, border=9)


def test_association_radius_and_one_to_one():
    far = line_track(4, 0.0, 1.0, 0.01, dy=lambda t: 6.0 + 0 * t)
    r = evaluate_tracks(far, GT, radius=4.0)
    assert r.summary()["n_matched"] == 0 and r.n_unmatched == 1
    assert evaluate_tracks(far, GT, radius=8.0).summary()["n_matched"] == 1
    near = line_track(5, 0.0, 1.0, 0.01, dy=lambda t: 0.5 + 0 * t)
    nearer = line_track(6, 0.0, 1.0, 0.01, dy=lambda t: 0.2 + 0 * t)
    gt2 = np.concatenate([GT, line_track(1, 0.0, 1.0, 0.002, y=60.0)])
    r = evaluate_tracks(np.concatenate([near, nearer]), gt2)
    assert [(s.est_id, s.gt_id) for s in r.scores] == [(6, 0)]
    assert r.n_unmatched == 1
    # a later re-detection of the same corner may match the same gt track again
    again = line_track(8, 0.6, 1.0, 0.01)
    r = evaluate_tracks(np.concatenate([nearer, again]), GT)
    assert sorted(s.est_id for s in r.scores) == [6, 8]


def test_json_plots_and_cli(tmp_path):
    est = np.concatenate(
        [line_track(1, 0.0, 1.0, 0.005, dx=lambda t: 10.0 * t), line_track(2, 0.0, 1.0, 0.005, y=60.0)]
    )
    gt = np.concatenate([GT, line_track(1, 0.0, 1.0, 0.002, y=60.0)])
    r = evaluate_tracks(est, gt)
    d = json.loads(r.to_json(tmp_path / "m.json"))
    for key in ("te_5", "age_5", "inliers", "expected_age", "age_mu", "tracks"):
        assert key in d
    assert len(d["tracks"]) == 2 and len(d["age_per_threshold"]) == 31
    for f in (plot_errors(r, tmp_path / "e.png"), plot_age_vs_threshold(r, tmp_path / "a.png")):
        assert f.read_bytes()[:4] == b"\x89PNG"
    write_tracks(tmp_path / "est.txt", est)
    write_tracks(tmp_path / "gt_tracks.txt", gt)
    out = tmp_path / "res" / "metrics.json"
    assert eval_main([str(tmp_path / "est.txt"), "--gt", str(tmp_path), "--out", str(out),
                      "--plots", str(tmp_path / "plots")]) == 0  # fmt: skip
    cli = json.loads(out.read_text())
    assert cli["te_5"] == pytest.approx(d["te_5"], abs=1e-3)
    assert (tmp_path / "plots" / "errors.png").is_file()
    assert eval_main([str(tmp_path / "missing.txt"), "--gt", str(tmp_path), "--out", str(out)]) == 2


def test_bad_inputs_raise():
    with pytest.raises(MetricsError, match="N x 4"):
        evaluate_tracks(np.zeros((3, 3)), GT)
    with pytest.raises(MetricsError, match="thresholds"):
        evaluate_tracks(GT, GT, thresholds=[0, 5])
    with pytest.raises(MetricsError, match="none"):
        evaluate_tracks(GT, np.zeros((0, 4)))
    with pytest.raises(MetricsError, match="mode"):
        evaluate_tracks(GT, GT, mode="async")
    with pytest.raises(MetricsError, match="radius"):
        evaluate_tracks(GT, GT, radius=0)
