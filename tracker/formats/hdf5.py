"""HDF5 event files as DSEC and others write them: ``events/{t,x,y,p}`` (``h5py``).

``t`` is microseconds when it is an integer type (plus the root ``t_offset`` where DSEC stores it) and seconds when it
is a float type; ``p`` is 0/1 or -1/+1. The sensor size comes from ``width``/``height`` attributes of the file or of
the ``events`` group when present.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tracker.events import EVENT_DTYPE
from tracker.formats import FormatError, Recording, from_microseconds


def read_hdf5(path: Path) -> Recording:
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise FormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    with f:
        g = f.get("events")
        missing = [k for k in "txyp" if g is None or k not in g]
        if missing:
            raise FormatError(
                f"{path}: expected datasets events/t, events/x, events/y, events/p; missing {missing}"
            )
        t, x, y, p = (np.asarray(g[k]) for k in "txyp")
        if not (t.shape == x.shape == y.shape == p.shape) or t.ndim != 1:
            raise FormatError(
                f"{path}: events/t, x, y, p have shapes {t.shape}, {x.shape}, {y.shape}, {p.shape}"
            )
        attrs = {**dict(f.attrs), **dict(g.attrs)}
        size = (int(attrs["width"]), int(attrs["height"])) if "width" in attrs and "height" in attrs else None
        offset = int(np.asarray(f["t_offset"])) if "t_offset" in f else 0
    if np.issubdtype(t.dtype, np.integer):
        ev, t0 = from_microseconds(t.astype(np.int64) + offset, x, y, p)
    elif np.issubdtype(t.dtype, np.floating):
        if not np.all(np.isfinite(t)):
            i = int(np.flatnonzero(~np.isfinite(t))[0])
            raise FormatError(f"{path}: events/t[{i}] = {t[i]} is not a finite time")
        t0 = int(np.floor(t.min() * 1e6)) if t.size else 0
        ev = np.empty(t.size, dtype=EVENT_DTYPE)
        ev["t"], ev["x"], ev["y"] = t - t0 * 1e-6, x, y
        ev["p"] = np.where(p > 0, 1, -1)
    else:
        raise FormatError(f"{path}: events/t has type {t.dtype}, expected integer us or float seconds")
    for name, col in (("x", x), ("y", y)):
        if col.size and (col.min() < 0 or col.max() > 65535):
            raise FormatError(f"{path}: events/{name} holds values outside 0..65535")
    return Recording(ev, size, t0_us=t0)


def write_hdf5(path: Path, rec: Recording) -> Path:
    """DSEC-style: ``events/t`` int64 us from ``t_offset``, ``x``/``y`` uint16, ``p`` uint8 0/1."""
    import h5py

    ev = rec.events
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        g.create_dataset("t", data=np.round(ev["t"] * 1e6).astype(np.int64))
        g.create_dataset("x", data=ev["x"])
        g.create_dataset("y", data=ev["y"])
        g.create_dataset("p", data=(ev["p"] > 0).astype(np.uint8))
        f.create_dataset("t_offset", data=np.int64(rec.t0_us))
        if rec.sensor_size:
            f.attrs["width"], f.attrs["height"] = rec.sensor_size
    return path
