"""Filters for effects of real sensors that the paper's recordings do not have: hot pixels and lamp flicker.

- **Hot pixels** fire far more often than the rest of the array whatever the scene does. A pixel is hot when its
  event count exceeds ``hot_pixel_factor`` times the median count of the pixels that fired at all, and
  ``hot_pixel_min_events``.
- **Flicker**: a lamp on mains power modulates its light at twice the mains frequency (100 Hz in 50 Hz countries,
  120 Hz in 60 Hz ones), and the pixels that see it fire ON and OFF events locked to that phase. The frequency is
  ``flicker_hz``, or (0) whichever of 100 and 120 Hz holds more power in the spectrum of the array's event rate. A
  pixel flickers when, for one of its polarities, the events' phases at that frequency are concentrated (the
  Rayleigh statistic R = |mean exp(2 pi i f t)| is above ``flicker_ratio`` and its chance level, n R^2 > 7, i.e.
  p < 1e-3) across at least 3 distinct cycles (a moving edge crossing a pixel once gives a burst within one cycle).

Both act on whole pixels over the recording (or the chunk handed to them) and return what they removed; flicker is
filtered first, since a pixel that sees a lamp also fires often enough to pass for a hot pixel.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from tracker.config import FilterConfig

MAINS_FLICKER_HZ = (100.0, 120.0)
_RAYLEIGH_NR2 = 7.0  # n R^2 above this: p = exp(-n R^2) < 1e-3 for uniform phases
_MIN_CYCLES = 3


class FilterResult(NamedTuple):
    events: np.ndarray  # the events kept
    removed: dict[str, int]  # events removed per filter
    hot_pixels: np.ndarray  # K x 2 (x, y) of the hot pixels
    flicker_pixels: np.ndarray  # M x 2 (x, y) of the flickering pixels
    flicker_hz: float | None  # the flicker frequency used (None: filter off)


def _pixel_index(events: np.ndarray, width: int) -> np.ndarray:
    return events["y"].astype(np.int64) * width + events["x"]


def hot_pixel_mask(
    events: np.ndarray, sensor_size: tuple[int, int], factor: float, min_events: int
) -> np.ndarray:
    """H x W bool: the pixels whose event count is above ``factor`` x the median of the active pixels."""
    w, h = sensor_size
    counts = np.bincount(_pixel_index(events, w), minlength=w * h)
    active = counts[counts > 0]
    if active.size == 0:
        return np.zeros((h, w), bool)
    limit = max(factor * float(np.median(active)), float(min_events))
    return (counts > limit).reshape(h, w)


def dominant_flicker_hz(events: np.ndarray, candidates=MAINS_FLICKER_HZ) -> float:
    """The candidate frequency with the most power in the spectrum of the event rate (1 kHz+ sampling)."""
    t = events["t"]
    span = float(t[-1] - t[0]) if t.size else 0.0
    if span <= 0:
        return float(candidates[0])
    z = [np.abs(np.exp(2j * np.pi * f * t).mean()) for f in candidates]
    return float(candidates[int(np.argmax(z))])


def _box(a: np.ndarray, radius: int) -> np.ndarray:
    """Sum over the (2r+1)^2 neighbourhood of each pixel."""
    if radius == 0:
        return a
    return cv2.boxFilter(
        a, cv2.CV_64F, (2 * radius + 1,) * 2, normalize=False, borderType=cv2.BORDER_CONSTANT
    )


def flicker_mask(
    events: np.ndarray, sensor_size: tuple[int, int], hz: float, ratio: float, radius: int = 1
) -> np.ndarray:
    """H x W bool: pixels whose ON or OFF events are phase-locked to ``hz`` over >= 3 cycles.

    A lamp lights regions, not single pixels, and a pixel of a dimly lit surface fires a few times only: the phase
    statistics are pooled over the (2 radius + 1)^2 neighbourhood, and a pixel is taken when the pooled events are
    locked and its own events lie at the pooled phase (mean cosine to it above ``ratio``)."""
    w, h = sensor_size
    n_pix = w * h
    mask = np.zeros((h, w), bool)
    phase = np.exp(2j * np.pi * hz * events["t"])
    cycle = np.floor(events["t"] * hz).astype(np.int64)
    pix = _pixel_index(events, w)
    for pol in (-1, 1):
        sel = events["p"] == pol
        idx = pix[sel]
        n = np.bincount(idx, minlength=n_pix).reshape(h, w).astype(np.float64)
        re = np.bincount(idx, weights=phase[sel].real, minlength=n_pix).reshape(h, w)
        im = np.bincount(idx, weights=phase[sel].imag, minlength=n_pix).reshape(h, w)
        # the cycles the neighbourhood's events span (an edge passing once fires within one or two)
        t_min = np.full(n_pix, np.inf)
        t_max = np.full(n_pix, -np.inf)
        np.minimum.at(t_min, idx, cycle[sel].astype(np.float64))
        np.maximum.at(t_max, idx, cycle[sel].astype(np.float64))
        k = np.ones((2 * radius + 1,) * 2, np.uint8)
        lo = cv2.erode(t_min.reshape(h, w), k, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
        hi = cv2.dilate(t_max.reshape(h, w), k, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
        pn, pre, pim = (_box(a, radius) for a in (n, re, im))
        pr = np.hypot(pre, pim) / np.maximum(pn, 1)
        locked = (pr > ratio) & (pn * pr**2 > _RAYLEIGH_NR2) & (hi - lo + 1 >= _MIN_CYCLES)
        # the pixel's own events at the pooled phase
        own = (re * pre + im * pim) / np.maximum(n * np.hypot(pre, pim), 1e-12)
        mask |= locked & (n > 0) & (own > ratio)
    return mask


def apply_filters(events: np.ndarray, sensor_size: tuple[int, int], cfg: FilterConfig) -> FilterResult:
    """Remove the events of hot and of flickering pixels (as ``cfg`` asks); returns what was kept and removed."""
    w, h = sensor_size
    keep = np.ones(events.size, bool)
    removed: dict[str, int] = {}
    hot_xy = flick_xy = np.zeros((0, 2), np.int64)
    hz = None
    pix = _pixel_index(events, w)
    # flicker first: a pixel that sees a lamp fires often, and would otherwise pass for a hot pixel
    if cfg.flicker and events.size:
        hz = cfg.flicker_hz or dominant_flicker_hz(events)
        fl = flicker_mask(events, sensor_size, hz, cfg.flicker_ratio, cfg.flicker_radius)
        drop = fl.reshape(-1)[pix]
        removed["flicker"] = int(drop.sum())
        keep &= ~drop
        flick_xy = np.argwhere(fl)[:, ::-1]
    if cfg.hot_pixels and events.size:
        hot = hot_pixel_mask(events[keep], sensor_size, cfg.hot_pixel_factor, cfg.hot_pixel_min_events)
        drop = hot.reshape(-1)[pix] & keep
        removed["hot_pixels"] = int(drop.sum())
        keep &= ~drop
        hot_xy = np.argwhere(hot)[:, ::-1]
    return FilterResult(events[keep], removed, hot_xy, flick_xy, hz)


def parse_filter_list(text: str) -> dict[str, bool]:
    """``hot-pixels,flicker`` -> config overrides ``filters.hot_pixels`` / ``filters.flicker``."""
    from tracker.config import ConfigError

    names = {"hot-pixels": "filters.hot_pixels", "flicker": "filters.flicker"}
    out = {}
    for item in (s.strip() for s in text.split(",")):
        if not item or item == "none":
            continue
        if item not in names:
            raise ConfigError(f"--filter: unknown filter {item!r}; expected a comma list of {sorted(names)}")
        out[names[item]] = True
    return out


__all__ = [
    "FilterResult",
    "apply_filters",
    "dominant_flicker_hz",
    "flicker_mask",
    "hot_pixel_mask",
    "parse_filter_list",
]
