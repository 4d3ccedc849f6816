"""Event-camera recordings in the formats cameras and datasets write, read into the project's event array.

Every reader returns a :class:`Recording`: events of :data:`tracker.events.EVENT_DTYPE` (seconds from ``t0_us``, the
sensor's time of the earliest sample, polarity +-1), the sensor size, and the intensity frames and IMU samples where
the format has them. The format is chosen by extension (or named with ``format=``):

========== ======================================= =====================================================
format     files                                   decoded by
========== ======================================= =====================================================
rpg        a folder with events.txt, or events.txt :mod:`tracker.io` (the RPG text layout)
aedat4     ``.aedat4`` (iniVation DV)              the ``aedat`` package (events, frames, IMU)
evt3       ``.raw`` with an EVT 3.0 header         the ``evt3`` package; written by :mod:`.prophesee`
evt2       ``.raw`` with an EVT 2.0 header         :mod:`.prophesee` (no maintained permissive decoder)
dat        ``.dat`` (Prophesee CD events)          :mod:`.prophesee` (no maintained permissive decoder)
hdf5       ``.h5`` / ``.hdf5``, ``events/{t,x,y,p}`` ``h5py``
rosbag     ROS 2 bag folder or ``.db3``, ``.mcap`` ``rosbags``: event_camera_msgs/EventPacket (evt3),
                                                   dvs_msgs/EventArray, sensor_msgs/Image and Imu
npy / npz  NumPy arrays                            numpy
========== ======================================= =====================================================

Events that come out of time order are an error naming the file unless ``sort=True`` (then sorted and counted, as
for events.txt). Decoded events are cached like events.txt (key: size and SHA-256 of the file), except for AEDAT4
(its frames and IMU come from the same decoding pass), NumPy files (binary already) and bag folders.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tracker.events import EVENT_DTYPE, validate_events
from tracker.io import DatasetError, cache_key, read_cache, write_cache

FORMATS = ("rpg", "aedat4", "evt3", "evt2", "dat", "hdf5", "rosbag", "npy", "npz")
EXTENSIONS = {
    ".txt": "rpg",
    ".aedat4": "aedat4",
    ".raw": "raw",  # evt3 or evt2, from the header
    ".dat": "dat",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".db3": "rosbag",
    ".mcap": "rosbag",
    ".npy": "npy",
    ".npz": "npz",
}


class FormatError(DatasetError):
    """A recording is not in the format its extension (or ``--format``) names, or the format is unknown."""


@dataclass
class Recording:
    """A decoded recording: events (s from ``t0_us``), sensor size, and frames / IMU where the format has them."""

    events: np.ndarray
    sensor_size: tuple[int, int] | None  # (width, height); None when the format does not say
    frames: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (t [s], H x W uint8)
    imu: np.ndarray | None = None  # N x 7: t [s], ax ay az [m/s^2], gx gy gz [rad/s]
    t0_us: int = 0  # sensor time [us] of t = 0
    format: str = ""
    repaired: int = 0  # events sorted into time order (sort=True)


def detect_format(path: str | os.PathLike) -> str:
    """The format of ``path`` from its extension (a ``.raw`` from its header; a folder is RPG or a ROS 2 bag)."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file() or any(path.glob("*.db3")) or any(path.glob("*.mcap")):
            return "rosbag"
        return "rpg"
    fmt = EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise FormatError(
            f"{path}: unknown recording extension {path.suffix!r}; expected one of {sorted(EXTENSIONS)} "
            f"or a folder, or name the format ({', '.join(FORMATS)})"
        )
    if fmt == "raw":
        from tracker.formats.prophesee import raw_encoding

        fmt = raw_encoding(path)
    return fmt


def from_microseconds(t_us, x, y, p, t0_us: int | None = None) -> tuple[np.ndarray, int]:
    """Events from integer microsecond times (t0 = the first time unless given), with polarity 0/1 or bool."""
    t_us = np.asarray(t_us, dtype=np.int64)
    if t0_us is None:
        t0_us = int(t_us.min()) if t_us.size else 0
    ev = np.empty(t_us.size, dtype=EVENT_DTYPE)
    ev["t"] = (t_us - t0_us) * 1e-6
    ev["x"] = x
    ev["y"] = y
    ev["p"] = np.where(np.asarray(p) > 0, 1, -1)
    return ev, t0_us


def _check_order(ev: np.ndarray, where: str, sort: bool) -> tuple[np.ndarray, int]:
    back = int(np.count_nonzero(np.diff(ev["t"]) < 0)) if ev.size > 1 else 0
    if back and not sort:
        i = int(np.flatnonzero(np.diff(ev["t"]) < 0)[0]) + 1
        raise DatasetError(
            f"{where}: event {i} goes back in time ({ev['t'][i]:.6f} s after {ev['t'][i - 1]:.6f} s); "
            "pass --sort-events to sort (counted)"
        )
    if back:
        ev = ev[np.argsort(ev["t"], kind="stable")]
    return ev, back


def _decode(path: Path, fmt: str, sort: bool) -> Recording:
    if fmt == "aedat4":
        from tracker.formats.aedat4 import read_aedat4 as reader
    elif fmt in ("evt3", "evt2", "dat"):
        from tracker.formats.prophesee import read_prophesee as reader
    elif fmt == "hdf5":
        from tracker.formats.hdf5 import read_hdf5 as reader
    elif fmt == "rosbag":
        from tracker.formats.rosbag import read_rosbag as reader
    elif fmt in ("npy", "npz"):
        from tracker.formats.numpy_io import read_numpy as reader
    else:
        raise FormatError(f"{path}: unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")
    rec = reader(path, fmt) if fmt in ("evt3", "evt2", "dat") else reader(path)
    rec.format = fmt
    rec.events, rec.repaired = _check_order(rec.events, str(path), sort)
    return rec


def _cacheable(path: Path, fmt: str) -> bool:
    return path.is_file() and fmt not in ("aedat4", "npy", "npz", "rpg")


def read_recording(
    path: str | os.PathLike,
    format: str | None = None,
    *,
    sensor_size: tuple[int, int] | None = None,
    sort: bool = False,
    cache: bool = True,
) -> Recording:
    """Read a recording of any supported format (see the module doc) into a :class:`Recording`."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: recording not found")
    fmt = format or detect_format(path)
    if fmt not in FORMATS:
        raise FormatError(f"{path}: unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if fmt == "rpg":
        from tracker.io import read_dataset

        ds = read_dataset(
            path if path.is_dir() else path.parent, sort_events=sort, require_calib=False, cache=cache
        )
        frames = [(f.t, f.load()) for f in ds.frames]
        return Recording(
            ds.events, ds.sensor_size, frames, ds.imu, ds.t0_us, "rpg", ds.repairs.get("events_sorted", 0)
        )
    key = cache_key(path, format=fmt, sorted=sort) if cache and _cacheable(path, fmt) else None
    hit = read_cache(path, key) if key is not None else None
    if hit is not None:
        ev, info = hit
        size = tuple(info["sensor_size"]) if info.get("sensor_size") else None
        rec = Recording(ev, size, [], None, int(info.get("t0_us", 0)), fmt, int(info.get("repaired", 0)))
    else:
        rec = _decode(path, fmt, sort)
        if key is not None:
            size = list(rec.sensor_size) if rec.sensor_size else None
            write_cache(path, key, rec.events, repaired=rec.repaired, sensor_size=size, t0_us=rec.t0_us)
    if sensor_size is not None:
        rec.sensor_size = sensor_size
    validate_events(rec.events, rec.sensor_size, where=str(path))
    return rec


def load_dataset(
    path: str | os.PathLike,
    format: str | None = None,
    *,
    sensor_size: tuple[int, int] | None = None,
    sort_events: bool = False,
    require_calib: bool = False,
    cache: bool = True,
):
    """A :class:`tracker.io.Dataset` from an RPG folder (or its events.txt) or a recording of any supported format;
    a ``calib.txt`` beside a recording file is read when present."""
    from tracker.io import Dataset, MemoryFrame, read_calib, read_dataset

    path = Path(path)
    fmt = format or (detect_format(path) if path.exists() else None)
    if fmt in (None, "rpg"):
        root = path.parent if path.is_file() else path
        return read_dataset(
            root, sensor_size=sensor_size, sort_events=sort_events, require_calib=require_calib, cache=cache
        )
    rec = read_recording(path, fmt, sensor_size=sensor_size, sort=sort_events, cache=cache)
    size = rec.sensor_size
    if size is None:
        size = (int(rec.events["x"].max()) + 1, int(rec.events["y"].max()) + 1) if rec.events.size else (0, 0)
    frames = [MemoryFrame(t, img, f"{path} frame {i} (t={t:.6f} s)") for i, (t, img) in enumerate(rec.frames)]
    calib_file = (path if path.is_dir() else path.parent) / "calib.txt"
    calib = read_calib(calib_file) if calib_file.is_file() else None
    repairs = {"events_sorted": rec.repaired} if rec.repaired else {}
    return Dataset(path, rec.events, frames, calib, size, None, repairs, rec.imu, rec.t0_us, rec.format)


def write_recording(path: str | os.PathLike, rec: Recording, format: str | None = None) -> Path:
    """Write ``rec`` as ``format`` (default: from the extension of ``path``; a path without one is an RPG folder)."""
    path = Path(path)
    fmt = format or (EXTENSIONS.get(path.suffix.lower(), "") if path.suffix else "rpg")
    if fmt == "raw":
        fmt = "evt3"
    validate_events(rec.events, rec.sensor_size, where=str(path))
    if fmt == "rpg":
        from tracker.formats.rpg import write_rpg

        return write_rpg(path, rec)
    if fmt in ("evt3", "evt2", "dat"):
        from tracker.formats.prophesee import write_prophesee

        return write_prophesee(path, rec, fmt)
    if fmt == "hdf5":
        from tracker.formats.hdf5 import write_hdf5

        return write_hdf5(path, rec)
    if fmt == "rosbag":
        from tracker.formats.rosbag import write_rosbag

        return write_rosbag(path, rec)
    if fmt in ("npy", "npz"):
        from tracker.formats.numpy_io import write_numpy

        return write_numpy(path, rec, fmt)
    raise FormatError(
        f"{path}: cannot write format {fmt or path.suffix!r}; writable: rpg (a folder), evt3, evt2, dat, hdf5, "
        "rosbag, npy, npz (AEDAT 4 is read only)"
    )


__all__ = [
    "EXTENSIONS",
    "FORMATS",
    "FormatError",
    "Recording",
    "detect_format",
    "read_recording",
    "write_recording",
]
