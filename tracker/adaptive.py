"""Adaptive binning (the paper's §5, future work): the bin size from the scene.

A bin should hold about as many events as the scene fires while its edges move ``binning.adaptive_pixels`` px: too
few and the data points are a thin, noisy band; too many and the edges sweep further than ICP can follow. How many
that is depends on the scene (how much edge there is, its contrast, the noise rate), which a fixed count
(``binning.events_per_bin``, 1000 in §4.1 for shapes_6dof) cannot know. :class:`AdaptiveBinSize` keeps a running
estimate of the events per pixel of apparent motion from the last registrations: the events of the last
``binning.adaptive_window`` event frames over the median distance the features alive through them moved (a net
displacement over several frames: one frame's registration jitter would dominate a small bin's motion and pull the
size down to its bound), smoothed with weight ``binning.adaptive_smoothing``. The next bin gets ``adaptive_pixels``
times that, within ``[adaptive_min_events, adaptive_max_events]``; until features have moved it keeps
``events_per_bin``.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from tracker.config import BinningConfig

MIN_DISPLACEMENT = (
    0.05  # px: a window in which the features moved less than this says nothing about their speed
)


class AdaptiveBinSize:
    """The running estimate of events per pixel of apparent motion, and the bin size it gives."""

    def __init__(self, cfg: BinningConfig) -> None:
        self.cfg = cfg
        self.events_per_pixel: float | None = None
        self.size = int(np.clip(cfg.events_per_bin, cfg.adaptive_min_events, cfg.adaptive_max_events))
        self._history: deque = deque(maxlen=cfg.adaptive_window + 1)  # (events so far, ids, centers)
        self._events = 0

    def update(self, n_events: int, ids: np.ndarray, centers: np.ndarray) -> int:
        """Take one event frame: its ``n_events`` and the live features after it (ids, corners K x 2). Returns the
        size of the next bin (events)."""
        self._events += n_events
        self._history.append((self._events, ids, centers))
        e0, ids0, c0 = self._history[0]
        common, i_now, i_then = np.intersect1d(ids, ids0, assume_unique=True, return_indices=True)
        if len(common) == 0 or self._events == e0:
            return self.size
        moved = float(np.median(np.hypot(*(centers[i_now] - c0[i_then]).T)))
        if moved < MIN_DISPLACEMENT:
            return self.size
        epp = (self._events - e0) / moved
        a = self.cfg.adaptive_smoothing
        self.events_per_pixel = (
            epp
            if self.events_per_pixel is None
            else self.events_per_pixel + a * (epp - self.events_per_pixel)
        )
        want = self.cfg.adaptive_pixels * self.events_per_pixel
        self.size = int(round(min(max(want, self.cfg.adaptive_min_events), self.cfg.adaptive_max_events)))
        return self.size
