"""NumPy event files: ``.npy`` of a structured array with fields ``t x y p``, or ``.npz`` with arrays ``t x y p``.

``t`` is seconds when it is a float type and microseconds when it is an integer type; ``p`` is 0/1 or -1/+1. An
``.npz`` may carry ``sensor_size`` (width, height) and ``t0_us``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from tracker.events import EVENT_DTYPE, validate_events
from tracker.formats import FormatError, Recording, from_microseconds


def _columns_to_events(cols: dict, where: str) -> tuple[np.ndarray, int]:
    missing = [k for k in "txyp" if k not in cols]
    if missing:
        raise FormatError(f"{where}: expected fields t, x, y, p; missing {missing}")
    t, x, y, p = (np.asarray(cols[k]) for k in "txyp")
    if not (t.shape == x.shape == y.shape == p.shape) or t.ndim != 1:
        raise FormatError(f"{where}: t, x, y, p have shapes {t.shape}, {x.shape}, {y.shape}, {p.shape}")
    for name, col in (("x", x), ("y", y)):
        if col.size and (col.min() < 0 or col.max() > 65535 or not np.issubdtype(col.dtype, np.integer)):
            raise FormatError(f"{where}: {name} must be integers in 0..65535")
    if np.issubdtype(t.dtype, np.integer):
        return from_microseconds(t, x, y, p)
    if not np.issubdtype(t.dtype, np.floating):
        raise FormatError(f"{where}: t has type {t.dtype}, expected float seconds or integer us")
    ev = np.empty(t.size, dtype=EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"] = t, x, y
    ev["p"] = np.where(p > 0, 1, -1)
    return ev, 0


def read_npy_events(path: Path, sensor_size=None) -> np.ndarray:
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # a truncated .npz is a bad zip
        raise FormatError(f"{path}: not a readable .npy file ({exc})") from None
    if arr.dtype != EVENT_DTYPE:
        if arr.dtype.names is None:
            raise FormatError(f"{path}: expected a structured array with fields t, x, y, p; got {arr.dtype}")
        arr, _ = _columns_to_events({k: arr[k] for k in arr.dtype.names}, str(path))
    return validate_events(arr, sensor_size, where=str(path))


def read_numpy(path: Path) -> Recording:
    if path.suffix.lower() == ".npy":
        return Recording(read_npy_events(path), None)
    try:
        with np.load(path, allow_pickle=False) as z:
            cols = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # a truncated .npz is a bad zip
        raise FormatError(f"{path}: not a readable .npz file ({exc})") from None
    ev, t0 = _columns_to_events(cols, str(path))
    if "t0_us" in cols:
        t0 += int(cols["t0_us"])
    size = tuple(int(v) for v in cols["sensor_size"]) if "sensor_size" in cols else None
    return Recording(ev, size, t0_us=t0)


def write_numpy(path: Path, rec: Recording, fmt: str) -> Path:
    if fmt == "npy":
        np.save(path, rec.events)
        return path
    extra = {"sensor_size": np.asarray(rec.sensor_size)} if rec.sensor_size else {}
    ev = rec.events
    np.savez(
        path, t=ev["t"], x=ev["x"], y=ev["y"], p=(ev["p"] > 0).astype(np.uint8), t0_us=rec.t0_us, **extra
    )
    return path
