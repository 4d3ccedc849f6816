"""A 2-D lidar among wall segments, for the tests of the SLAM and of the tree's fakes."""

from __future__ import annotations

import numpy as np


def raycast(
    segments: np.ndarray, pose, rng: np.random.Generator | None = None, n=360, max_range=8.0, noise=0.01
):
    """(beam angles, ranges) of ``n`` beams from ``pose`` (x, y, yaw) to the nearest of ``segments`` (rows x0, y0,
    x1, y1); ranges past ``max_range`` are inf; Gaussian range noise of ``noise`` m when ``rng`` is given."""
    x, y, yaw = pose
    a = np.linspace(-np.pi, np.pi, n, endpoint=False)
    d = np.stack([np.cos(a + yaw), np.sin(a + yaw)], axis=1)
    p, q = segments[:, :2], segments[:, 2:] - segments[:, :2]
    cross = d[:, None, 0] * q[None, :, 1] - d[:, None, 1] * q[None, :, 0]
    w = p[None] - np.array([x, y])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * q[None, :, 1] - w[..., 1] * q[None, :, 0]) / cross
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / cross
    t = np.where((np.abs(cross) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)
    r = t.min(axis=1)
    if rng is not None:
        r = r + rng.normal(0, noise, n)
    r[r > max_range] = np.inf
    return a, r
