"""The paper's §5 proposals: adaptive binning (tracker.adaptive) and the overlapping-patch check (tracker.overlap)."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.adaptive import AdaptiveBinSize
from tracker.config import BinningConfig, ConfigError, build_config
from tracker.events import make_events
from tracker.overlap import inconsistent
from tracker.pipeline import ArrayFrame, ListFrameSource, Tracker, track_events


def _bin_size_at(px_per_event: float, cfg: BinningConfig, frames: int = 60) -> int:
    """Feed AdaptiveBinSize features that move ``px_per_event`` px per event, bin after bin; its last size."""
    est = AdaptiveBinSize(cfg)
    rng = np.random.default_rng(3)
    ids = np.arange(20)
    pos = rng.uniform(20, 200, (20, 2))
    size = est.size
    for _ in range(frames):
        step = np.array([0.8, 0.6]) * px_per_event * size + rng.normal(
            0, 0.02, (20, 2)
        )  # registration jitter
        pos = pos + step
        size = est.update(size, ids, pos)
    return size


def test_adaptive_bin_size_grows_as_motion_slows_within_bounds():
    cfg = BinningConfig(
        mode="adaptive", adaptive_pixels=0.25, adaptive_min_events=300, adaptive_max_events=10000
    )
    fast = _bin_size_at(1 / 2000, cfg)  # 1 px per 2000 events: 0.25 px in 500 events
    slow = _bin_size_at(1 / 8000, cfg)  # four times slower: 2000 events
    assert fast == pytest.approx(500, rel=0.15)
    assert slow == pytest.approx(2000, rel=0.15)
    assert _bin_size_at(1 / 1e6, cfg) == 10000  # a very slow scene: the upper bound
    assert _bin_size_at(1 / 100, cfg) == 300  # a very fast one: the lower bound


def test_adaptive_bin_size_keeps_its_start_while_nothing_moves():
    cfg = BinningConfig(mode="adaptive", events_per_bin=1500)
    est = AdaptiveBinSize(cfg)
    pos = np.full((5, 2), 50.0)
    for _ in range(20):
        assert est.update(1500, np.arange(5), pos) == 1500


def _time_scaled(ev, frames, k: float, noise_rate: float, seed: int = 0):
    """The sequence played ``k`` times slower, with uniform background noise at ``noise_rate`` events/s."""
    rng = np.random.default_rng(seed)
    dur = float(ev["t"][-1]) * k
    n = int(noise_rate * dur)
    x = np.concatenate([ev["x"], rng.integers(0, 240, n)])
    y = np.concatenate([ev["y"], rng.integers(0, 180, n)])
    t = np.concatenate([ev["t"] * k, rng.uniform(0, dur, n)])
    p = np.concatenate([ev["p"], rng.integers(0, 2, n)])
    return make_events(x, y, t, p, sort=True), [ArrayFrame(t0 * k, img) for t0, img in frames]


def test_adaptive_binning_picks_larger_bins_for_a_time_scaled_slower_sequence(rects_40_20):
    ev, frames, _ = rects_40_20
    cfg = build_config("default", overrides={"binning.mode": "adaptive"})
    sizes = {}
    for k in (1.0, 4.0):
        e, f = _time_scaled(ev, frames, k, noise_rate=100_000.0)
        res = track_events(e, ListFrameSource(f), (240, 180), cfg)
        b = res.stats["bin_events"]
        assert cfg.binning.adaptive_min_events <= b["min"] <= b["max"] <= cfg.binning.adaptive_max_events
        sizes[k] = b["median"]
        assert len(res.tracks) > 0
    # ~6000 edge events per pixel of motion at any speed, plus 100k/s of noise over 44.7 px/s (k = 1: ~2200 per
    # px) or over a quarter of that (k = 4: ~9000): bins of 0.25 px are ~2000 and ~3700 events
    assert sizes[4.0] > 1.4 * sizes[1.0]


def test_adaptive_binning_config_bounds():
    with pytest.raises(ConfigError, match="adaptive_min_events"):
        BinningConfig(mode="adaptive", adaptive_min_events=5000, adaptive_max_events=1000)
    with pytest.raises(ConfigError, match="binning.mode"):
        BinningConfig(mode="scene")


def test_overlap_check_drops_the_feature_that_disagrees_with_its_neighbours():
    centers = np.array(
        [[50.0, 50.0], [58.0, 54.0], [62.0, 46.0], [55.0, 60.0], [150.0, 150.0], [200.0, 40.0]]
    )
    d = np.array([[1.0, 0.5], [1.1, 0.4], [-1.5, 2.0], [0.9, 0.6], [4.0, -3.0], [0.0, 0.0]])
    bad = inconsistent(centers, d, patch_size=19, tolerance=1.0)
    # feature 2 moves against its three overlapping neighbours; 4 and 5 overlap nobody and are not judged
    assert bad.tolist() == [False, False, True, False, False, False]
    assert not inconsistent(centers, d, patch_size=19, tolerance=4.0).any()


def test_overlap_check_keeps_a_consistent_group_and_does_not_judge_a_pair():
    centers = np.array([[50.0, 50.0], [58.0, 54.0], [62.0, 46.0], [120.0, 120.0], [125.0, 124.0]])
    d = np.array([[1.0, 0.5], [1.2, 0.4], [0.9, 0.7], [3.0, 0.0], [-3.0, 0.0]])
    assert not inconsistent(centers, d, patch_size=19, tolerance=1.0).any()


@pytest.mark.parametrize("action", ["drop", "follow"])
def test_overlap_check_in_the_tracker(action):
    """A constructed event frame: four features with overlapping patches, one registered against the others."""
    cfg = build_config(
        "default", overrides={"tracking.overlap_check": True, "tracking.overlap_action": action}
    )
    tr = Tracker(cfg, (240, 180), ListFrameSource([]))
    ids = np.arange(4)
    before = np.array([[50.0, 50.0], [58.0, 54.0], [62.0, 46.0], [55.0, 60.0]])
    models = [c + np.array([[-3.0, 0.0], [0.0, 0.0], [0.0, 3.0]]) for c in before]
    tr.bank.add(ids, before, models)
    d = np.array([[1.0, 0.5], [1.1, 0.4], [-1.5, 2.0], [0.9, 0.6]])
    tr.bank.centers = before + d  # what the registration did
    tr._overlap_check(ids, before)
    assert tr.stats.to_dict()["dropped"]["overlap"] == 1
    if action == "drop":
        assert tr.bank.ids.tolist() == [0, 1, 3]
        np.testing.assert_allclose(tr.bank.centers, (before + d)[[0, 1, 3]])
    else:  # moved with the group's median displacement, model and corner alike
        assert tr.bank.ids.tolist() == [0, 1, 2, 3]
        np.testing.assert_allclose(tr.bank.centers[2], before[2] + np.median(d, axis=0))
        np.testing.assert_allclose(tr.bank.A[2][:2, 2], np.median(d, axis=0) - d[2])
