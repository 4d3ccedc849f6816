"""Feature tracks: ``tracks.txt`` with one line ``id t x y`` per live feature per event frame.

This is the layout of the public ground-truth tracks of the RPG sequences. In memory a track set is an N x 4 float64
array with columns (id, t, x, y), sorted by id then t.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from tracker.io import DatasetError, _numeric_rows


def sort_tracks(tracks: np.ndarray) -> np.ndarray:
    tracks = np.asarray(tracks, dtype=np.float64).reshape(-1, 4)
    return tracks[np.lexsort((tracks[:, 1], tracks[:, 0]))]


def write_tracks(path: str | os.PathLike, tracks: np.ndarray) -> None:
    """Write ``id t x y`` lines (id as an integer), sorted by id then time."""
    tr = sort_tracks(tracks)
    with open(path, "w") as f:
        for i, t, x, y in tr.tolist():
            f.write(f"{int(i)} {t:.9f} {x:.4f} {y:.4f}\n")


def read_tracks(path: str | os.PathLike, *, allow_empty: bool = False) -> np.ndarray:
    """Read a tracks file (``id t x y``); raises :class:`DatasetError` naming the line on malformed input.

    An empty file is an error unless ``allow_empty`` (a tracker that found no feature writes one)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: tracks file not found")
    rows = _numeric_rows(path, (4,), "id t x y")
    if rows and not np.all(np.isfinite(rows)):
        bad = int(np.flatnonzero(~np.isfinite(np.asarray(rows)).all(axis=1))[0])
        raise DatasetError(f"{path}: data row {bad + 1}: a field is not finite (expected 'id t x y')")
    if not rows and allow_empty:
        return np.zeros((0, 4))
    if not rows:
        raise DatasetError(f"{path}: the tracks file is empty (expected lines 'id t x y')")
    return sort_tracks(np.asarray(rows))


def split_tracks(tracks: np.ndarray) -> dict[int, np.ndarray]:
    """{id: M x 3 array of (t, x, y)} sorted by time."""
    tr = sort_tracks(tracks)
    ids, starts = np.unique(tr[:, 0], return_index=True)
    out = {}
    bounds = list(starts) + [len(tr)]
    for k, i in enumerate(ids):
        out[int(i)] = tr[bounds[k] : bounds[k + 1], 1:]
    return out
