"""Prophesee recordings: ``.raw`` in EVT 3.0 or EVT 2.0, and ``.dat`` (CD events).

EVT 3.0 is decoded by the ``evt3`` package (MIT, Rust). EVT 2.0 and ``.dat`` are decoded here, vectorised with
numpy: no maintained permissively licensed decoder for them is on PyPI (expelliarmus is GPL-2.0, OpenEB's Python
bindings are not on PyPI). The writers (EVT 3.0, EVT 2.0, ``.dat``) exist so recordings can be converted back and
the readers tested on known events; the EVT 3.0 writer emits vector words (VECT_12 / VECT_8) for runs of events on
one row, as cameras do.

Word layouts (Prophesee's format descriptions):

- EVT 3.0, 16-bit words, type in the top 4 bits: ADDR_Y 0x0 (y: 11 bits), ADDR_X 0x2 (pol: bit 11, x: 11 bits),
  VECT_BASE_X 0x3 (pol, x), VECT_12 0x4 / VECT_8 0x5 (bit mask of the next 12 / 8 columns), TIME_LOW 0x6 (12 bits),
  TIME_HIGH 0x8 (the next 12 bits of the 24-bit us counter), EXT_TRIGGER 0xA.
- EVT 2.0, 32-bit words, type in the top 4 bits: CD_OFF 0x0, CD_ON 0x1 (t low: 6 bits, x: 11, y: 11), TIME_HIGH 0x8
  (t >> 6: 28 bits), EXT_TRIGGER 0xA.
- ``.dat``: ``%`` header lines, then the event type and size bytes (0x0C, 8), then per event ``uint32 t`` [us] and
  ``uint32`` x (14 bits), y (14 bits), polarity (4 bits).
"""

from __future__ import annotations

import re
from pathlib import Path

import numba
import numpy as np

from tracker.formats import FormatError, Recording, from_microseconds

_DAT_CD = 0x0C


def read_header(data: bytes, where: str) -> tuple[dict[str, str], int]:
    """The ``% key value`` header lines at the start of a Prophesee file, and where the binary data starts."""
    info: dict[str, str] = {}
    pos = 0
    while pos < len(data) and data[pos : pos + 1] == b"%":
        nl = data.find(b"\n", pos)
        if nl < 0:
            raise FormatError(f"{where}: the header line at byte {pos} does not end")
        line = data[pos + 1 : nl].decode("latin-1").strip()
        pos = nl + 1
        if line == "end":
            break
        key, _, value = line.partition(" ")
        info[key.lower()] = value.strip()
    return info, pos


def _geometry(info: dict[str, str]) -> tuple[int, int] | None:
    if "geometry" in info:
        m = re.fullmatch(r"(\d+)\s*x\s*(\d+)", info["geometry"])
        if m:
            return int(m[1]), int(m[2])
    if "format" in info:  # "EVT3;height=720;width=1280"
        kv = dict(part.split("=", 1) for part in info["format"].split(";") if "=" in part)
        if "width" in kv and "height" in kv:
            return int(kv["width"]), int(kv["height"])
    if "width" in info and "height" in info:  # .dat
        return int(info["width"]), int(info["height"])
    return None


def raw_encoding(path: Path) -> str:
    """``evt3`` or ``evt2``, from a ``.raw`` header (``% evt 3.0`` or ``% format EVT3;...``)."""
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    info, _ = read_header(head, str(path))
    text = (info.get("evt", "") + " " + info.get("format", "")).upper()
    if "3.0" in text or "EVT3" in text:
        return "evt3"
    if "2.0" in text or "EVT2" in text:
        return "evt2"
    raise FormatError(
        f"{path}: the .raw header names no EVT encoding ('% evt 3.0' or '% format EVT3;...'); name it with "
        "--format evt3 or --format evt2"
    )


def read_prophesee(path: Path, fmt: str) -> Recording:
    data = path.read_bytes()
    info, start = read_header(data, str(path))
    size = _geometry(info)
    if fmt == "evt3":
        t, x, y, p = decode_evt3(data[start:], size or (1280, 720), str(path))
    elif fmt == "evt2":
        t, x, y, p = decode_evt2(data[start:], str(path))
    else:
        t, x, y, p = decode_dat(data[start:], str(path))
    if t.size == 0:
        raise FormatError(f"{path}: no CD events decoded ({fmt})")
    ev, t0 = from_microseconds(t, x, y, p)
    return Recording(ev, size, t0_us=t0)


def decode_evt3(payload: bytes, size: tuple[int, int], where: str, decoder=None):
    """EVT 3.0 words (no header) to (t [us], x, y, p); ``decoder`` carries state across packets."""
    import evt3

    if len(payload) % 2:
        raise FormatError(
            f"{where}: EVT 3.0 data is {len(payload)} bytes, not a whole number of 16-bit words"
        )
    dec = decoder if decoder is not None else evt3.Decoder(*size)
    out = dec.feed(payload)
    if decoder is None:
        rest = dec.finish()
        if rest is not None and len(rest):
            out = _concat_evt3(out, rest)
    return (
        np.asarray(out.t, dtype=np.int64),
        np.asarray(out.x, dtype=np.uint16),
        np.asarray(out.y, dtype=np.uint16),
        np.asarray(out.p, dtype=np.int8),
    )


def _concat_evt3(a, b):
    import evt3

    return evt3.Events.from_arrays(
        x=np.concatenate([a.x, b.x]),
        y=np.concatenate([a.y, b.y]),
        p=np.concatenate([a.p, b.p]),
        t=np.concatenate([a.t, b.t]),
        geometry=(a.sensor_width, a.sensor_height),
    )


def decode_evt2(payload: bytes, where: str):
    if len(payload) % 4:
        raise FormatError(
            f"{where}: EVT 2.0 data is {len(payload)} bytes, not a whole number of 32-bit words"
        )
    w = np.frombuffer(payload, dtype="<u4")
    kind = w >> 28
    high = np.where(kind == 0x8, np.arange(w.size), -1)
    last_high = np.maximum.accumulate(high) if w.size else high
    cd = ((kind == 0x0) | (kind == 0x1)) & (last_high >= 0)
    words = w[cd]
    t_high = (w[last_high[cd]] & 0x0FFFFFFF).astype(np.int64) << 6
    t = t_high | ((words >> 22) & 0x3F).astype(np.int64)
    x = ((words >> 11) & 0x7FF).astype(np.uint16)
    y = (words & 0x7FF).astype(np.uint16)
    p = (kind[cd] == 0x1).astype(np.int8)
    return t, x, y, p


def decode_dat(payload: bytes, where: str):
    if len(payload) < 2:
        raise FormatError(
            f"{where}: the .dat file ends after its header (expected event type and size bytes)"
        )
    etype, esize = payload[0], payload[1]
    if etype != _DAT_CD or esize != 8:
        raise FormatError(
            f"{where}: .dat event type {etype:#x} of {esize} bytes; only CD events (type 0x0c, 8 bytes) are read"
        )
    body = payload[2:]
    if len(body) % 8:
        raise FormatError(
            f"{where}: the .dat events are {len(body)} bytes, not a whole number of 8-byte events"
        )
    rec = np.frombuffer(body, dtype=[("t", "<u4"), ("d", "<u4")])
    d = rec["d"]
    return (
        rec["t"].astype(np.int64),
        (d & 0x3FFF).astype(np.uint16),
        ((d >> 14) & 0x3FFF).astype(np.uint16),
        ((d >> 28) & 0xF).astype(np.int8),
    )


# ------------------------------------------------------------------------------------------------------ writers


def _us(rec: Recording) -> np.ndarray:
    """Microseconds from the recording's t = 0: the formats' 32-bit (.dat) and 24-bit (EVT 3.0) counters cannot hold
    an epoch-based t0."""
    return np.round(rec.events["t"] * 1e6).astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _encode_evt3(t, x, y, on, out):  # pragma: no cover - compiled
    k = 0
    prev_hi = -1
    prev_lo = -1
    prev_y = -1
    i = 0
    n = t.size
    while i < n:
        ti = t[i]
        hi = ti >> 12
        if hi != prev_hi:
            out[k] = 0x8000 | (hi & 0xFFF)
            k += 1
            prev_hi = hi
            prev_lo = -1
        lo = ti & 0xFFF
        if lo != prev_lo:
            out[k] = 0x6000 | lo
            k += 1
            prev_lo = lo
        if y[i] != prev_y:
            out[k] = y[i]
            k += 1
            prev_y = y[i]
        j = i + 1
        while (
            j < n and t[j] == ti and y[j] == y[i] and on[j] == on[i] and x[j] > x[j - 1] and x[j] - x[i] < 12
        ):
            j += 1
        if j - i >= 2:
            mask = 0
            for m in range(i, j):
                mask |= 1 << (x[m] - x[i])
            out[k] = 0x3000 | (on[i] << 11) | x[i]
            out[k + 1] = 0x4000 | mask
            k += 2
            i = j
        else:
            out[k] = 0x2000 | (on[i] << 11) | x[i]
            k += 1
            i += 1
    return k


def encode_evt3(t_us: np.ndarray, x: np.ndarray, y: np.ndarray, on: np.ndarray) -> bytes:
    """EVT 3.0 words for events sorted by time: TIME_HIGH / TIME_LOW / ADDR_Y when they change, then ADDR_X per
    event, or VECT_BASE_X + VECT_12 for a run of >= 2 events at one time, row and polarity within 12 columns."""
    t_us = np.asarray(t_us, np.int64)
    out = np.empty(4 * t_us.size, dtype=np.int64)
    k = _encode_evt3(t_us, np.asarray(x, np.int64), np.asarray(y, np.int64), np.asarray(on, np.int64), out)
    return out[:k].astype("<u2").tobytes()


def encode_evt2(t_us: np.ndarray, x: np.ndarray, y: np.ndarray, on: np.ndarray) -> bytes:
    t_us = np.asarray(t_us, np.int64)
    hi = t_us >> 6
    new_hi = np.ones(t_us.size, bool)
    new_hi[1:] = hi[1:] != hi[:-1]
    cd = (
        (np.asarray(on, np.uint32) << 28)
        | ((t_us & 0x3F).astype(np.uint32) << 22)
        | (np.asarray(x, np.uint32) << 11)
        | np.asarray(y, np.uint32)
    )
    th = (0x8 << 28) | (hi & 0x0FFFFFFF).astype(np.uint32)
    out = np.empty(t_us.size + int(new_hi.sum()), dtype="<u4")
    pos = np.arange(t_us.size) + np.cumsum(new_hi)
    out[pos] = cd
    out[pos[new_hi] - 1] = th[new_hi]
    return out.tobytes()


def write_prophesee(path: Path, rec: Recording, fmt: str) -> Path:
    ev = rec.events
    w, h = rec.sensor_size or (int(ev["x"].max()) + 1, int(ev["y"].max()) + 1)
    t, on = _us(rec), (ev["p"] > 0).astype(np.int64)
    if fmt == "dat":
        head = f"% Version 2\n% Width {w}\n% Height {h}\n".encode() + bytes([_DAT_CD, 8])
        body = np.empty(ev.size, dtype=[("t", "<u4"), ("d", "<u4")])
        body["t"] = t
        body["d"] = (
            ev["x"].astype(np.uint32) | (ev["y"].astype(np.uint32) << 14) | (on.astype(np.uint32) << 28)
        )
        path.write_bytes(head + body.tobytes())
        return path
    if fmt == "evt3":
        head, data = f"% evt 3.0\n% format EVT3;height={h};width={w}\n", encode_evt3(t, ev["x"], ev["y"], on)
    else:
        head, data = f"% evt 2.0\n% format EVT2;height={h};width={w}\n", encode_evt2(t, ev["x"], ev["y"], on)
    path.write_bytes((head + f"% geometry {w}x{h}\n% end\n").encode() + data)
    return path
