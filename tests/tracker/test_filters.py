"""Hot-pixel and flicker filters: known answers from the synthetic camera's effects, and the real DAVIS346."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.event_camera import IDEAL, EventCamera
from tracker.config import ConfigError, FilterConfig
from tracker.filters import apply_filters, dominant_flicker_hz, parse_filter_list

W, H = 40, 30
REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "events_real"


def _record(cfg, scene, duration=0.2, n=81, seed=0):
    cam = EventCamera(W, H, cfg, rng=np.random.default_rng(seed))
    ev = np.concatenate([cam.feed(t, scene(t)) for t in np.linspace(0, duration, n)])
    return cam, ev[np.argsort(ev["t"], kind="stable")]


def _bar(t):
    """A bright bar, 4 px wide, moving right at 37 px/s (anti-aliased: it moves smoothly, not in steps)."""
    x0 = 5 + 37.0 * t
    cols = np.arange(W) + 0.5
    cover = np.clip(np.minimum(cols + 0.5 - x0, x0 + 4 - (cols - 0.5)), 0, 1)
    return np.tile(0.2 + 0.7 * cover, (H, 1))


def _xy_set(mask_xy):
    return {(int(x), int(y)) for x, y in mask_xy}


@pytest.mark.parametrize("hz", [100.0, 120.0])
def test_flicker_filter_finds_exactly_the_lit_pixels_and_their_frequency(hz):
    cfg = replace(IDEAL, flicker_hz=hz, flicker_amplitude=0.3, flicker_fraction=0.2, shot_noise_rate=2.0)
    cam, ev = _record(cfg, _bar)
    assert dominant_flicker_hz(ev) == hz
    res = apply_filters(ev, (W, H), FilterConfig(flicker=True))
    assert res.flicker_hz == hz
    lit = {(int(x), int(y)) for y, x in np.argwhere(cam.flicker_mask)}
    found = _xy_set(res.flicker_pixels)
    assert lit <= found  # every lit pixel is found
    # a few unlit pixels next to the lit rows whose one shot-noise event fell at the lamp's phase, nothing else
    extra = found - lit
    lit_rows = int(cam.flicker_mask.any(axis=1).sum())
    assert len(extra) <= 0.02 * (W * H - len(lit)) and all(y == lit_rows for _, y in extra)
    # the bar's events below the lit rows survive
    below = ev[ev["y"] > lit_rows]
    assert np.isin(below, res.events).all()


def test_a_moving_edge_is_not_taken_for_flicker():
    _, ev = _record(IDEAL, _bar)
    res = apply_filters(ev, (W, H), FilterConfig(flicker=True))
    assert res.removed["flicker"] == 0


def test_hot_pixel_filter_finds_exactly_the_hot_pixels():
    cfg = replace(IDEAL, hot_pixel_fraction=0.005, hot_pixel_rate=3000.0, shot_noise_rate=5.0)
    cam, ev = _record(cfg, _bar)
    res = apply_filters(ev, (W, H), FilterConfig(hot_pixels=True))
    hot = {(int(i % W), int(i // W)) for i in cam.hot_pixels}
    assert len(hot) == 6 and _xy_set(res.hot_pixels) == hot
    idx = ev["y"].astype(int) * W + ev["x"]
    assert res.removed["hot_pixels"] == int(np.isin(idx, cam.hot_pixels).sum())


def test_filter_list_and_config_checks():
    assert parse_filter_list("hot-pixels,flicker") == {"filters.hot_pixels": True, "filters.flicker": True}
    assert parse_filter_list("none") == {}
    with pytest.raises(ConfigError, match="unknown filter 'flickr'"):
        parse_filter_list("flickr")
    with pytest.raises(ConfigError, match="filters.flicker_hz"):
        FilterConfig(flicker_hz=5.0)


@pytest.mark.skipif(
    not (REAL / "davis346_aestream" / "events.txt").is_file(), reason="needs the real recordings"
)
def test_the_davis346_recording_flickers_at_100_hz_and_the_filter_removes_it():
    from tracker.io import load_events

    ev, _ = load_events(REAL / "davis346_aestream" / "events.txt", cache=False)
    assert dominant_flicker_hz(ev) == 100.0
    res = apply_filters(ev, (346, 260), FilterConfig(flicker=True, hot_pixels=True))
    # README: 35 % of the events are on the top 30 rows, where the two ceiling lamps are
    assert (ev["y"] < 30).mean() > 0.3
    assert res.removed["flicker"] > 0.5 * ev.size and (res.events["y"] < 30).mean() < 0.1
