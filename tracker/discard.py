"""Feature discard (§3.4): which features leave the tracker after an event frame's registration.

A feature is discarded when

- it had too few data points for ICP (§3.4: "features without data points"), on more than
  ``tracking.max_starved_frames`` consecutive event frames (the paper drops it at once: 0);
- its registration moved it further than ``tracking.max_step`` px (0: no limit; not in the paper);
- it came too close to the image border (§3.4): within half a patch plus ``tracking.border_margin`` px of the edge, or
  ``tracking.edge_distance`` px when that is > 0 (its patch is then clipped to the image).

The survivors move with their registration (the identity where it failed), the corner and the accumulated transform
of the model alike (§3.3.2). One rule for every backend: :func:`move_and_discard_arrays` is plain numpy, so the
reference (open3d) path needs no compiler; the ``fast`` backend compiles the same function with numba
(:data:`tracker.fast.move_and_discard_compiled`): for 60 features it takes ~80 us per event frame in numpy and ~10 us
compiled (timeit on this machine), next to ~170 us for the compiled registration of all features (default preset,
simulated shapes_6dof, 2 s, seed 0).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from tracker.config import TrackingConfig
from tracker.registration import BatchRegistration, FeatureBank


class Discarded(NamedTuple):
    """Features discarded by one event frame, by reason."""

    data_points: int  # too few data points for longer than max_starved_frames
    step: int  # moved further than max_step by one registration
    border: int  # too close to the image border


def border_distance(tracking: TrackingConfig, half: int) -> float:
    """px from the image edge below which a feature is discarded (§3.4)."""
    return tracking.edge_distance if tracking.edge_distance > 0 else half + tracking.border_margin


def move_and_discard_arrays(T, ok, centers, A, starved, m, w, h, max_step, max_starved):
    """The rule on arrays (numpy, and compilable by numba as it stands): K registrations ``T`` (K x 3 x 3, the
    identity where ``ok`` is False) applied to the corners (K x 2) and the accumulated transforms ``A`` (K x 3 x 3),
    the consecutive starved frames counted, and which features stay, for a ``w`` x ``h`` sensor, border distance
    ``m``. Returns (centers, A, starved, keep, n_data_points, n_step, n_border).

    The products are written out term by term, in one order, so that numpy and the compiled function give the same
    bits."""
    x0 = centers[:, 0]
    y0 = centers[:, 1]
    x = T[:, 0, 0] * x0 + T[:, 0, 1] * y0 + T[:, 0, 2]
    y = T[:, 1, 0] * x0 + T[:, 1, 1] * y0 + T[:, 1, 2]
    moved = np.empty_like(centers)
    moved[:, 0] = x
    moved[:, 1] = y
    a_new = np.empty_like(A)
    for i in range(3):  # element by element: compiled, this is half the time of one broadcast product
        for j in range(3):
            a_new[:, i, j] = T[:, i, 0] * A[:, 0, j] + T[:, i, 1] * A[:, 1, j] + T[:, i, 2] * A[:, 2, j]
    st = np.where(ok, 0, starved + 1)
    starved_out = ~ok & (st > max_starved)
    if max_step > 0:
        too_far = ok & (np.hypot(x - x0, y - y0) > max_step)
    else:
        too_far = np.zeros_like(ok)
    outside = ok & ~too_far & ((x < m) | (x > w - 1 - m) | (y < m) | (y > h - 1 - m))
    keep = ~(starved_out | too_far | outside)
    return moved, a_new, st, keep, starved_out.sum(), too_far.sum(), outside.sum()


def move_and_discard(
    reg: BatchRegistration,
    bank: FeatureBank,
    tracking: TrackingConfig,
    half: int,
    sensor_size: tuple[int, int],
    arrays: Callable = move_and_discard_arrays,
) -> Discarded:
    """Apply one event frame's registrations to ``bank`` and drop the discarded features (§3.4). The bank's arrays are
    replaced, never changed in place. ``arrays`` is :func:`move_and_discard_arrays` or its compiled twin."""
    out = arrays(
        np.ascontiguousarray(reg.T, dtype=np.float64),
        np.ascontiguousarray(reg.ok, dtype=np.bool_),
        bank.centers,
        bank.A,
        bank.starved,
        *rule_args(tracking, half, sensor_size),
    )
    return apply_discard(bank, out)


def rule_args(tracking: TrackingConfig, half: int, sensor_size: tuple[int, int]) -> tuple:
    """The scalar arguments of :func:`move_and_discard_arrays`: (m, w, h, max_step, max_starved)."""
    w, h = sensor_size
    m = float(border_distance(tracking, half))
    return m, float(w), float(h), float(tracking.max_step), int(tracking.max_starved_frames)


def apply_discard(bank: FeatureBank, out: tuple) -> Discarded:
    """Write what :func:`move_and_discard_arrays` returned (``out``) into ``bank``: moved corners and transforms,
    starved counts, and only the features kept."""
    c, a, st, keep, n_data, n_step, n_border = out
    bank.centers, bank.A, bank.starved = c, a, st
    dropped = Discarded(int(n_data), int(n_step), int(n_border))
    if any(dropped):
        bank.keep(keep)
    return dropped
