"""Readers and writers for event datasets in the RPG Event Camera Dataset layout.

A dataset folder holds::

    events.txt        one event a line: ``t x y p`` (seconds, column, row, polarity 0/1)
    images.txt        one frame a line: ``t images/frame_XXXXXXXX.png``
    images/           the intensity (APS) frames
    calib.txt         ``fx fy cx cy k1 k2 p1 p2 k3`` (the distortion terms may be missing: taken as 0)
    groundtruth.txt   optional, ``t px py pz qx qy qz qw`` (camera poses)

``events.txt`` is parsed once by a compiled parser (chunk by chunk, so the text never sits in memory whole) and cached
as ``events.txt.cache.npy`` beside it (or in ``$XDG_CACHE_HOME/eventbot`` when the folder is read-only); later loads read the cache
while its key (size and SHA-256 of the text) matches. A corrupt cache is named in a warning, discarded and rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numba
import numpy as np

from eventbot.errors import quote
from tracker.errors import TrackerError
from tracker.events import EVENT_DTYPE, EventFormatError, validate_events

CHUNK_BYTES = 8 << 20
_CACHE_VERSION = 2

# parser status codes
_OK, _COLUMNS, _NUMBER, _NEGATIVE_T, _POLARITY, _BACKWARDS, _RANGE, _NONFINITE = 0, 1, 2, 3, 4, 5, 6, 7
_MESSAGES = {
    _COLUMNS: "expected 4 columns 't x y p'",
    _NUMBER: "a field is not a number",
    _NEGATIVE_T: "the timestamp is negative",
    _POLARITY: "the polarity is not 0 or 1",
    _BACKWARDS: "the timestamp goes backwards (events must be sorted by t)",
    _RANGE: "x or y is negative, not an integer, or beyond 65535",
    _NONFINITE: "the timestamp is not a finite number (it overflows a float64, or is inf or NaN)",
}


class DatasetError(TrackerError):
    """A dataset file is missing or malformed. The message names the file and, where it applies, the line."""


@dataclass(frozen=True)
class Calibration:
    """Pinhole intrinsics with OpenCV's radial-tangential distortion (k1, k2, p1, p2, k3)."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.dist, dtype=np.float64)


@dataclass
class Frame:
    """One intensity frame of a dataset: its timestamp and its file (loaded on demand)."""

    t: float
    path: Path

    def load(self) -> np.ndarray:
        img = cv2.imread(str(self.path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise DatasetError(f"{self.path}: cannot read the image (missing or not an image)")
        return img


@dataclass
class MemoryFrame:
    """An intensity frame decoded from a recording (AEDAT 4, a ROS bag): held in memory."""

    t: float
    image: np.ndarray
    path: str = "frame in memory"

    def load(self) -> np.ndarray:
        return self.image


@dataclass
class Dataset:
    """An event dataset in memory: events are loaded, frames are read when asked for."""

    root: Path
    events: np.ndarray
    frames: list[Frame] | list[MemoryFrame]
    calib: Calibration | None
    sensor_size: tuple[int, int]  # (width, height)
    groundtruth: np.ndarray | None = None  # N x 8: t px py pz qx qy qz qw
    repairs: dict[str, int] = field(default_factory=dict)
    imu: np.ndarray | None = None  # N x 7: t ax ay az gx gy gz (imu.txt, or the recording's IMU)
    t0_us: int = 0  # sensor time [us] of t = 0 (t0_us.txt, or the recording's)
    format: str = "rpg"

    @property
    def frame_times(self) -> np.ndarray:
        return np.array([f.t for f in self.frames], dtype=np.float64)

    @property
    def duration(self) -> float:
        return float(self.events["t"][-1] - self.events["t"][0]) if self.events.size else 0.0


# --------------------------------------------------------------------------------------------------- events.txt


@numba.njit(cache=True, nogil=True)
def _parse_number(buf, i, end):
    """Parse a decimal number at buf[i:end]; returns (value, next index, ok, is_integer)."""
    neg = False
    if i < end and (buf[i] == 45 or buf[i] == 43):  # - +
        neg = buf[i] == 45
        i += 1
    mant = 0
    ndig = 0
    scale = 0
    start = i
    while i < end and 48 <= buf[i] <= 57:
        if ndig < 18:
            mant = mant * 10 + (buf[i] - 48)
            ndig += (mant > 0) * 1
        else:
            scale += 1
        i += 1
    is_int = True
    if i < end and buf[i] == 46:  # .
        i += 1
        while i < end and 48 <= buf[i] <= 57:
            if ndig < 18:
                mant = mant * 10 + (buf[i] - 48)
                ndig += (mant > 0) * 1
                scale -= 1
            if buf[i] != 48:
                is_int = False
            i += 1
    if i == start or (i == start + 1 and buf[start] == 46):
        return 0.0, i, False, False
    if i < end and (buf[i] == 101 or buf[i] == 69):  # e E
        i += 1
        eneg = False
        if i < end and (buf[i] == 45 or buf[i] == 43):
            eneg = buf[i] == 45
            i += 1
        e = 0
        es = i
        while i < end and 48 <= buf[i] <= 57:
            e = e * 10 + (buf[i] - 48)
            i += 1
        if i == es:
            return 0.0, i, False, False
        scale += -e if eneg else e
        is_int = False
    v = float(mant)
    if scale > 0:
        v *= 10.0**scale
    elif scale < 0:
        v /= 10.0 ** (-scale)
    return (-v if neg else v), i, True, is_int


@numba.njit(cache=True, nogil=True)
def _parse_events_chunk(
    buf, n_bytes, out_t, out_x, out_y, out_p, k0, line0, t_prev, width, height, allow_unsorted
):
    """Parse whole lines of buf[:n_bytes] into the output columns from index k0.

    Returns (events written, lines consumed, status, offending line number (1-based), bytes consumed, last t,
    unsorted count)."""
    k = k0
    line = line0
    i = 0
    unsorted = 0
    while i < n_bytes:
        # find end of line
        j = i
        while j < n_bytes and buf[j] != 10:
            j += 1
        line += 1
        end = j
        if end > i and buf[end - 1] == 13:
            end -= 1
        v0 = v1 = v2 = v3 = 0.0
        i1 = i2 = True
        nf = 0
        p = i
        while True:
            while p < end and (buf[p] == 32 or buf[p] == 9 or buf[p] == 44):
                p += 1
            if p >= end or (nf == 0 and buf[p] == 35):  # end of line, or a '#' comment line
                break
            if nf == 4:
                return k, line, _COLUMNS, line, i, t_prev, unsorted
            v, p2, ok, is_int = _parse_number(buf, p, end)
            if not ok or (p2 < end and not (buf[p2] == 32 or buf[p2] == 9 or buf[p2] == 44)):
                return k, line, _NUMBER, line, i, t_prev, unsorted
            if nf == 0:
                v0 = v
            elif nf == 1:
                v1, i1 = v, is_int
            elif nf == 2:
                v2, i2 = v, is_int
            else:
                v3 = v
            nf += 1
            p = p2
        if nf == 0:  # blank line
            i = j + 1
            continue
        if nf != 4:
            return k, line, _COLUMNS, line, i, t_prev, unsorted
        t = v0
        if not np.isfinite(t):
            return k, line, _NONFINITE, line, i, t_prev, unsorted
        if t < 0:
            return k, line, _NEGATIVE_T, line, i, t_prev, unsorted
        if t < t_prev:
            if not allow_unsorted:
                return k, line, _BACKWARDS, line, i, t_prev, unsorted
            unsorted += 1
        else:
            t_prev = t
        x = v1
        y = v2
        if not i1 or not i2 or x < 0 or y < 0 or x > 65535 or y > 65535:
            return k, line, _RANGE, line, i, t_prev, unsorted
        if (width > 0 and x >= width) or (height > 0 and y >= height):
            return k, line, -1, line, i, t_prev, unsorted
        pv = v3
        if pv != 0.0 and pv != 1.0 and pv != -1.0:
            return k, line, _POLARITY, line, i, t_prev, unsorted
        out_t[k] = t
        out_x[k] = np.uint16(x)
        out_y[k] = np.uint16(y)
        out_p[k] = np.int8(1) if pv > 0 else np.int8(-1)
        k += 1
        i = j + 1
    return k, line, _OK, 0, i, t_prev, unsorted


def _count_lines(path: Path) -> int:
    n = 0
    last = b"\n"
    with open(path, "rb") as f:
        while chunk := f.read(CHUNK_BYTES):
            n += chunk.count(b"\n")
            last = chunk[-1:]
    return n + (last != b"\n")


def parse_events_txt(
    path: str | os.PathLike, sensor_size: tuple[int, int] | None = None, *, sort: bool = False
) -> tuple[np.ndarray, int]:
    """Parse an RPG ``events.txt``. Returns (events, number of out-of-order events repaired by sorting).

    Raises :class:`DatasetError` naming the file, the line and what was expected on the first malformed line. With
    ``sort=False`` (the default) timestamps that go backwards are an error; with ``sort=True`` they are sorted and counted.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: events file not found")
    n_max = _count_lines(path)
    if n_max == 0:
        raise DatasetError(f"{path}: the events file is empty (expected lines 't x y p')")
    ev = np.empty(n_max, dtype=EVENT_DTYPE)
    w, h = sensor_size if sensor_size else (0, 0)
    k, line, t_prev, unsorted_total = 0, 0, -np.inf, 0
    buf = np.empty(CHUNK_BYTES, dtype=np.uint8)
    carry = 0  # bytes of an unfinished line kept at the start of buf
    with open(path, "rb") as f:
        while True:
            got = f.readinto(memoryview(buf)[carry:])
            nb = carry + got
            eof = got == 0
            if nb == 0:
                break
            if eof:
                cut = nb
            else:
                nl = np.flatnonzero(buf[:nb] == 10)
                if nl.size == 0:
                    if nb >= CHUNK_BYTES:
                        raise DatasetError(f"{path}: line {line + 1}: a line longer than {CHUNK_BYTES} bytes")
                    carry = nb
                    continue
                cut = int(nl[-1]) + 1
            k, line, status, bad_line, _, t_prev, unsorted = _parse_events_chunk(
                buf, cut, ev["t"], ev["x"], ev["y"], ev["p"], k, line, t_prev, w, h, sort
            )
            unsorted_total += unsorted
            if status == -1:
                raise DatasetError(
                    f"{path}: line {bad_line}: event outside the {w}x{h} sensor (expected 0 <= x < {w}, 0 <= y < {h})"
                )
            if status != _OK:
                raise DatasetError(f"{path}: line {bad_line}: {_MESSAGES[status]}")
            if eof:
                break
            carry = nb - cut
            buf[:carry] = buf[cut:nb]
    if k == 0:
        raise DatasetError(f"{path}: the events file has no events (expected lines 't x y p')")
    ev = ev[:k]
    if unsorted_total:
        ev = ev[np.argsort(ev["t"], kind="stable")]
    return ev, unsorted_total


def write_events_txt(path: str | os.PathLike, events: np.ndarray) -> None:
    """Write events as RPG ``t x y p`` lines (polarity 0/1, time with nanosecond digits)."""
    validate_events(events, where=str(path))
    path = Path(path)
    with open(path, "w") as f:
        step = 1_000_000
        for i in range(0, events.size, step):
            e = events[i : i + step]
            cols = np.column_stack([e["x"], e["y"], (e["p"] > 0).astype(np.int64)])
            lines = [
                f"{t:.9f} {x} {y} {p}\n" for t, (x, y, p) in zip(e["t"].tolist(), cols.tolist(), strict=True)
            ]
            f.writelines(lines)


def _cache_dir_for(txt: Path) -> Path:
    if os.access(txt.parent, os.W_OK):
        return txt.parent
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "eventbot"
    digest = hashlib.sha1(str(txt.resolve()).encode()).hexdigest()[:16]
    return base / digest


class CacheWarning(UserWarning):
    """A cache file was unreadable (empty, truncated, not ours): it is named, discarded and rebuilt."""


def content_hash(path: str | os.PathLike) -> str:
    """SHA-256 of the whole file: the part of a cache key that sees an edit which kept size and mtime (``cp -p``).

    The whole file is hashed, not sampled blocks: a sample misses an edit between the blocks. Measured on the real
    6.3 MB Prophesee events.txt of ../shared/data/events_real: SHA-256 (hardware-accelerated) 1,300 MB/s, BLAKE2b
    380 MB/s, the text parser 74 MB/s; a cached load (hash + np.load) took 13 ms against 85 ms to parse."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def cache_key(path: Path, **extra) -> dict:
    st = path.stat()
    return {"version": _CACHE_VERSION, "size": st.st_size, "sha256": content_hash(path), **extra}


def _cache_paths(src: Path) -> tuple[Path, Path]:
    cdir = _cache_dir_for(src)
    return cdir / f"{src.name}.cache.npy", cdir / f"{src.name}.cache.json"


def _discard(files: tuple[Path, ...], why: str) -> None:
    warnings.warn(
        f"{files[0]}: unreadable cache ({why}); discarded, rebuilding it", CacheWarning, stacklevel=3
    )
    for f in files:
        try:
            f.unlink()
        except OSError:
            pass


def read_cache(src: Path, key: dict) -> tuple[np.ndarray, dict] | None:
    """The cached events of ``src`` when the cache matches ``key``; None when there is none or it is stale. A
    corrupt cache is discarded with a :class:`CacheWarning` naming it."""
    npy, meta = _cache_paths(src)
    if not (npy.is_file() and meta.is_file()):
        return None
    try:
        info = json.loads(meta.read_text())
        if not isinstance(info, dict):
            raise ValueError("not a table")
    except (OSError, ValueError) as exc:
        _discard((meta, npy), f"its index {meta.name} does not parse: {exc}")
        return None
    if info.get("key") != key:
        return None  # stale: rebuilt by the caller
    try:
        ev = np.load(npy, allow_pickle=False, mmap_mode=None)
    except (OSError, ValueError, EOFError) as exc:
        _discard((npy, meta), f"{type(exc).__name__}: {str(exc)[:120]}")
        return None
    if not isinstance(ev, np.ndarray) or ev.dtype != EVENT_DTYPE or ev.ndim != 1 or ev.size != info.get("n"):
        got = (
            f"dtype {getattr(ev, 'dtype', '?')}, {getattr(ev, 'size', '?')} events, expected {info.get('n')}"
        )
        _discard((npy, meta), got)
        return None
    return ev, info


def write_cache(src: Path, key: dict, events: np.ndarray, **info) -> None:
    """Write the events cache of ``src`` (atomically: a half-written cache is never read as whole)."""
    npy, meta = _cache_paths(src)
    try:
        npy.parent.mkdir(parents=True, exist_ok=True)
        meta.unlink(missing_ok=True)
        tmp = npy.with_suffix(".tmp.npy")
        np.save(tmp, events)
        os.replace(tmp, npy)
        tmp_meta = meta.with_suffix(".tmp.json")
        tmp_meta.write_text(json.dumps({"key": key, "n": int(events.size), "source": str(src), **info}))
        os.replace(tmp_meta, meta)
    except OSError:
        pass  # a cache we cannot write only costs time


def load_events(
    path: str | os.PathLike,
    sensor_size: tuple[int, int] | None = None,
    *,
    sort: bool = False,
    cache: bool = True,
) -> tuple[np.ndarray, int]:
    """Load events from ``events.txt`` (or a ``.npy`` of :data:`EVENT_DTYPE`), using and refreshing the binary cache.

    The cache key is the file's size and SHA-256 (so an edit that keeps size and mtime is seen); a corrupt cache is
    named in a :class:`CacheWarning`, discarded and rebuilt; ``cache=False`` neither reads nor writes it.
    Returns (events, out-of-order events repaired)."""
    path = Path(path)
    if path.suffix == ".npy":
        try:
            ev = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise DatasetError(f"{path}: not a readable .npy file ({quote(str(exc), 120)})") from None
        validate_events(ev, sensor_size, where=str(path))
        return ev, 0
    if not path.is_file():
        raise DatasetError(f"{path}: events file not found")
    key = cache_key(path, sorted=sort) if cache else None
    hit = read_cache(path, key) if cache else None
    if hit is not None:
        ev, info = hit
        if sensor_size is not None and ev.size:
            w, h = sensor_size
            if ev["x"].max() >= w or ev["y"].max() >= h:
                validate_events(ev, sensor_size, where=str(path))
        return ev, int(info.get("repaired", 0))
    ev, repaired = parse_events_txt(path, sensor_size, sort=sort)
    if cache:
        write_cache(path, key, ev, repaired=repaired)
    return ev, repaired


# --------------------------------------------------------------------------------------------------- other files


def _utf8_lines(f, path: Path):
    """The lines of a binary file object as text; a line that is not UTF-8 is a :class:`DatasetError` naming the
    file and the line (a bare codec error names neither)."""
    for lineno, raw in enumerate(f, 1):
        try:
            yield raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DatasetError(
                f"{path}: line {lineno}: not UTF-8 text (byte {exc.object[exc.start]:#04x}); a binary file?"
            ) from None


def _numeric_rows(path: Path, ncols: tuple[int, ...], what: str) -> list[list[float]]:
    rows = []
    with open(path, "rb") as f:
        for lineno, raw in enumerate(_utf8_lines(f, path), 1):
            s = raw.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.replace(",", " ").split()
            if len(parts) not in ncols:
                raise DatasetError(
                    f"{path}: line {lineno}: expected {' or '.join(map(str, ncols))} columns ({what}), got {len(parts)}"
                )
            try:
                vals = [float(v) for v in parts]
            except ValueError:
                raise DatasetError(f"{path}: line {lineno}: a field is not a number ({what})") from None
            bad = [parts[i] for i, v in enumerate(vals) if not math.isfinite(v)]
            if bad:
                raise DatasetError(f"{path}: line {lineno}: {quote(bad[0])} is not a finite number ({what})")
            rows.append(vals)
    return rows


def read_calib(path: str | os.PathLike) -> Calibration:
    """Read an RPG ``calib.txt``: ``fx fy cx cy [k1 k2 p1 p2 [k3]]`` on one line."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: calibration file not found (expected 'fx fy cx cy k1 k2 p1 p2 k3')")
    rows = _numeric_rows(path, (4, 5, 8, 9), "fx fy cx cy k1 k2 p1 p2 k3")
    if not rows:
        raise DatasetError(f"{path}: the calibration file is empty (expected 'fx fy cx cy k1 k2 p1 p2 k3')")
    v = rows[0] + [0.0] * (9 - len(rows[0]))
    if v[0] <= 0 or v[1] <= 0:
        raise DatasetError(f"{path}: line 1: focal lengths must be positive, got fx={v[0]}, fy={v[1]}")
    return Calibration(v[0], v[1], v[2], v[3], (v[4], v[5], v[6], v[7], v[8]))


def write_calib(path: str | os.PathLike, calib: Calibration) -> None:
    vals = [calib.fx, calib.fy, calib.cx, calib.cy, *calib.dist]
    Path(path).write_text(" ".join(f"{v:.9g}" for v in vals) + "\n")


def read_images_txt(path: str | os.PathLike, *, check_files: bool = True) -> list[Frame]:
    """Read ``images.txt`` lines ``t relative/path.png``; every named file must exist (checked up front)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: images list not found (expected lines 't images/frame_XXXXXXXX.png')")
    frames: list[Frame] = []
    with open(path, "rb") as f:
        for lineno, raw in enumerate(_utf8_lines(f, path), 1):
            s = raw.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) != 2:
                raise DatasetError(
                    f"{path}: line {lineno}: expected 't images/frame_XXXXXXXX.png', got {quote(s, 120)}"
                )
            try:
                t = float(parts[0])
            except ValueError:
                raise DatasetError(
                    f"{path}: line {lineno}: the timestamp {quote(parts[0], 60)} is not a number"
                ) from None
            if not math.isfinite(t):
                raise DatasetError(
                    f"{path}: line {lineno}: the timestamp {quote(parts[0])} is not a finite number"
                )
            if t < 0:
                raise DatasetError(f"{path}: line {lineno}: the timestamp {t} is negative")
            if frames and t < frames[-1].t:
                raise DatasetError(
                    f"{path}: line {lineno}: the timestamp {t} goes backwards (after {frames[-1].t})"
                )
            img = path.parent / parts[1]
            if check_files and not img.is_file():
                raise DatasetError(f"{path}: line {lineno}: the image file {img} is missing")
            frames.append(Frame(t, img))
    return frames


def write_images(root: str | os.PathLike, frames: list[tuple[float, np.ndarray]]) -> None:
    """Write intensity frames as ``images/frame_XXXXXXXX.png`` and their ``images.txt``."""
    root = Path(root)
    (root / "images").mkdir(parents=True, exist_ok=True)
    lines = []
    for i, (t, img) in enumerate(frames):
        rel = f"images/frame_{i:08d}.png"
        if not cv2.imwrite(str(root / rel), img):
            raise DatasetError(f"{root / rel}: could not write the image")
        lines.append(f"{t:.9f} {rel}\n")
    (root / "images.txt").write_text("".join(lines))


def read_groundtruth(path: str | os.PathLike) -> np.ndarray:
    """Read ``groundtruth.txt`` rows ``t px py pz qx qy qz qw`` into an N x 8 array."""
    path = Path(path)
    rows = _numeric_rows(path, (8,), "t px py pz qx qy qz qw")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 8)


def write_groundtruth(path: str | os.PathLike, poses: np.ndarray) -> None:
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 8)
    np.savetxt(path, poses, fmt="%.9f")


def read_imu(path: str | os.PathLike) -> np.ndarray:
    """Read ``imu.txt`` rows ``t ax ay az gx gy gz`` into an N x 7 array."""
    rows = _numeric_rows(Path(path), (7,), "t ax ay az gx gy gz")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 7)


def _read_t0(path: Path) -> int:
    try:
        return int(path.read_text().split()[0]) if path.is_file() else 0
    except (ValueError, IndexError):
        raise DatasetError(f"{path}: expected one integer (microseconds)") from None


def read_dataset(
    root: str | os.PathLike,
    *,
    sensor_size: tuple[int, int] | None = None,
    sort_events: bool = False,
    require_calib: bool = True,
    cache: bool = True,
) -> Dataset:
    """Read an RPG-layout dataset folder (recordings in other formats: :func:`tracker.formats.load_dataset`). The
    sensor size is taken from the first frame unless given."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    frames = read_images_txt(root / "images.txt") if (root / "images.txt").is_file() else []
    if sensor_size is None and frames:
        h, w = frames[0].load().shape[:2]
        sensor_size = (w, h)
    calib = None
    if (root / "calib.txt").is_file():
        calib = read_calib(root / "calib.txt")
    elif require_calib:
        raise DatasetError(
            f"{root / 'calib.txt'}: calibration file not found (expected 'fx fy cx cy k1 k2 p1 p2 k3')"
        )
    events, repaired = load_events(root / "events.txt", sensor_size, sort=sort_events, cache=cache)
    if sensor_size is None:
        sensor_size = (int(events["x"].max()) + 1, int(events["y"].max()) + 1)
    gt = read_groundtruth(root / "groundtruth.txt") if (root / "groundtruth.txt").is_file() else None
    imu = read_imu(root / "imu.txt") if (root / "imu.txt").is_file() else None
    repairs = {"events_sorted": repaired} if repaired else {}
    return Dataset(root, events, frames, calib, sensor_size, gt, repairs, imu, _read_t0(root / "t0_us.txt"))


def write_dataset(
    root: str | os.PathLike,
    events: np.ndarray,
    frames: list[tuple[float, np.ndarray]],
    calib: Calibration | None = None,
    groundtruth: np.ndarray | None = None,
) -> Path:
    """Write an RPG-layout dataset folder (events.txt, images.txt + images/, calib.txt, groundtruth.txt)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    write_events_txt(root / "events.txt", events)
    write_images(root, frames)
    if calib is not None:
        write_calib(root / "calib.txt", calib)
    if groundtruth is not None:
        write_groundtruth(root / "groundtruth.txt", groundtruth)
    return root


__all__ = [
    "Calibration",
    "Dataset",
    "DatasetError",
    "EventFormatError",
    "Frame",
    "MemoryFrame",
    "load_events",
    "parse_events_txt",
    "read_calib",
    "read_dataset",
    "read_groundtruth",
    "read_images_txt",
    "read_imu",
    "write_calib",
    "write_dataset",
    "write_events_txt",
    "write_groundtruth",
    "write_images",
]
