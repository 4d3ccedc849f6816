"""The overlapping-patch check (the paper's §5, future work): features whose patches overlap must move consistently.

Two features whose square patches overlap (centres less than a patch size apart along both axes) see partly the same
events, and over 19 px a scene moves almost rigidly, so their registrations in one event frame should agree. A
feature whose displacement is further than ``tracking.overlap_tolerance`` px from the median displacement of its
group (itself and its overlapping neighbours, component by component) is dropped, counted as ``dropped.overlap`` in
the run's summary. The median needs a majority: a feature with fewer than ``tracking.overlap_min_neighbours``
overlapping neighbours is not judged (of two features that disagree, neither can be told to be the wrong one).
"""

from __future__ import annotations

import numpy as np


def group_offsets(
    centers: np.ndarray, displacements: np.ndarray, patch_size: int, min_neighbours: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """For K features (corners before the frame, K x 2; their displacements in it, K x 2): each one's displacement
    minus the median of its group's (K x 2), and whether it was judged (K bool: at least ``min_neighbours``
    features whose patches overlap its own)."""
    diff = np.abs(centers[:, None, :] - centers[None, :, :])
    near = (diff[:, :, 0] < patch_size) & (diff[:, :, 1] < patch_size)  # includes the feature itself
    judged = near.sum(axis=1) > min_neighbours
    off = np.zeros_like(displacements)
    if judged.any():
        group = np.where(near[judged][:, :, None], displacements[None, :, :], np.nan)
        off[judged] = displacements[judged] - np.nanmedian(group, axis=1)
    return off, judged


def inconsistent(
    centers: np.ndarray,
    displacements: np.ndarray,
    patch_size: int,
    tolerance: float,
    min_neighbours: int = 2,
) -> np.ndarray:
    """Which of K features move inconsistently with the features whose patches overlap theirs (see
    :func:`group_offsets`). Returns a K bool mask, True for the ones further than ``tolerance`` px from their group's
    median."""
    if len(centers) <= min_neighbours:
        return np.zeros(len(centers), dtype=bool)
    off, judged = group_offsets(centers, displacements, patch_size, min_neighbours)
    return judged & (np.hypot(off[:, 0], off[:, 1]) > tolerance)
