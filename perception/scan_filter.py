"""A speckle filter for planar lidar scans: short returns that no neighbouring beam confirms are dropped.

A real surface near the lidar is hit by several consecutive beams (at 1 m a 1-degree lidar samples every 1.7 cm),
while a spurious return (dust, a reflection, a mixed pixel; ``faults.lidar_spurious_rate`` in the simulator) is one
beam with a range unrelated to its neighbours'. Such a return inside the obstacle stop's corridor stops the robot,
and in the occupancy grid it marks a cell occupied next to the robot. Like ``laser_filters``'
``LaserScanSpeckleFilter`` (its Euclidean mode), a return is kept if one of the ``window`` beams on either side ends
within ``max_distance`` of it; unlike it, only returns nearer than ``max_range`` are tested, because far apart
beams on a far wall (14 cm at 8 m) or a thin pillar seen by one beam are real and far from the robot's stop zone.
Dropped returns become NaN (an invalid measurement, REP 117), which the SLAM and the grid skip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.errors import PerceptionError


@dataclass(frozen=True)
class ScanFilterConfig:
    max_range: float = 1.0  # m, returns nearer than this need a neighbour to be kept (0: filter off)
    window: int = 2  # beams on each side that can confirm a return (a dropped beam between is skipped over)
    max_distance: float = 0.1  # m between the return's end point and a neighbour's

    def __post_init__(self):
        for name in ("max_range", "max_distance"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise PerceptionError(f"scan_filter.{name} must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise PerceptionError(f"scan_filter.window must be an integer >= 1, got {self.window!r}")


def speckles(angles, ranges, config: ScanFilterConfig) -> np.ndarray:
    """Boolean mask of the returns the filter drops (N beams, in angle order)."""
    a = np.asarray(angles, dtype=np.float64)
    r = np.asarray(ranges, dtype=np.float64)
    if a.shape != r.shape or a.ndim != 1:
        raise PerceptionError(
            f"speckles: angles and ranges must be equal-length 1-D arrays, got {a.shape}, {r.shape}"
        )
    n = len(r)
    valid = np.isfinite(r)
    test = valid & (r < config.max_range)
    if config.max_range <= 0 or n < 2 or not test.any():
        return np.zeros(n, dtype=bool)
    rv = np.where(valid, r, np.nan)  # inf (no return) is not a point either
    x, y = rv * np.cos(a), rv * np.sin(a)
    # a full turn wraps round: the last beam neighbours the first
    span = abs(a[-1] - a[0]) + abs(a[1] - a[0])
    circular = span >= 2 * np.pi - 1e-6
    confirmed = np.zeros(n, dtype=bool)
    for k in range(1, min(config.window, n - 1) + 1):
        for shift in (k, -k):
            if circular:
                xs, ys = np.roll(x, shift), np.roll(y, shift)
            else:
                xs, ys = np.full(n, np.nan), np.full(n, np.nan)
                if shift > 0:
                    xs[shift:], ys[shift:] = x[:-shift], y[:-shift]
                else:
                    xs[:shift], ys[:shift] = x[-shift:], y[-shift:]
            with np.errstate(invalid="ignore"):
                confirmed |= np.hypot(x - xs, y - ys) <= config.max_distance
    return test & ~confirmed


def filter_scan(angles, ranges, config: ScanFilterConfig) -> np.ndarray:
    """The ranges with the speckles set to NaN (a copy; the input unchanged)."""
    r = np.array(ranges, dtype=np.float64)
    r[speckles(angles, r, config)] = np.nan
    return r
