"""Analytic test data: dark rectangles on a bright background moving at a constant velocity, the events their edges
fire (log-intensity threshold crossings on a fine time grid), and intensity frames."""

from __future__ import annotations

import numpy as np

from tracker.events import make_events

RECTS = [(40, 40, 80, 70), (120, 50, 170, 110), (60, 100, 100, 140), (180, 30, 215, 60)]  # x0 y0 x1 y1


def render(shift: tuple[float, float], size=(240, 180), rects=RECTS, ss: int = 4) -> np.ndarray:
    """Float image in [0, 1] of the rectangles shifted by ``shift`` px, area-sampled (``ss`` x ``ss`` supersampling)."""
    w, h = size
    ys = (np.arange(h * ss) + 0.5) / ss - 0.5
    xs = (np.arange(w * ss) + 0.5) / ss - 0.5
    img = np.ones((h * ss, w * ss))
    for x0, y0, x1, y1 in rects:
        mx = (xs >= x0 + shift[0]) & (xs < x1 + shift[0])
        my = (ys >= y0 + shift[1]) & (ys < y1 + shift[1])
        img[np.ix_(my, mx)] = 0.1
    return img.reshape(h, ss, w, ss).mean(axis=(1, 3))


def moving_rects(
    velocity=(40.0, 20.0), duration=0.5, size=(240, 180), threshold=0.15, frame_rate=20.0, seed=0
):
    """Events (tracker dtype), frames [(t, uint8)], and the true shift function t -> (dx, dy)."""
    rng = np.random.default_rng(seed)
    v = np.asarray(velocity, dtype=float)
    speed = float(np.hypot(*v))
    dt = 0.2 / max(speed, 1e-9)
    times = np.arange(0.0, duration + 1e-12, dt)
    ref = np.log(0.02 + render((0.0, 0.0), size))
    cols = []
    prev_l = ref.copy()
    for k in range(1, len(times)):
        t = times[k]
        lum = np.log(0.02 + render(tuple(v * t), size))
        diff = lum - ref
        n = np.floor(np.abs(diff) / threshold).astype(int)
        ys, xs = np.nonzero(n)
        for y, x in zip(ys, xs, strict=True):
            pol = 1 if diff[y, x] > 0 else -1
            for j in range(1, n[y, x] + 1):
                level = ref[y, x] + pol * j * threshold
                a = (level - prev_l[y, x]) / (lum[y, x] - prev_l[y, x]) if lum[y, x] != prev_l[y, x] else 1.0
                te = times[k - 1] + np.clip(a, 0, 1) * dt
                cols.append((x, y, te, pol))
            ref[y, x] += pol * n[y, x] * threshold
        prev_l = lum
    arr = np.array(cols, dtype=float)
    arr[:, 2] += rng.uniform(0, 1e-7, len(arr))  # break ties reproducibly
    ev = make_events(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], sort=True)
    frames = []
    for t in np.arange(0.0, duration + 1e-12, 1.0 / frame_rate):
        frames.append((float(t), (render(tuple(v * t), size) * 255).round().astype(np.uint8)))
    return ev, frames, lambda t: v * t
