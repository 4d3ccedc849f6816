"""The one event array of the project.

An event array is a 1-D structured numpy array of dtype :data:`EVENT_DTYPE`, sorted by time:

- ``x``, ``y``: uint16 pixel column and row (0-based, origin top-left);
- ``t``: float64 timestamp in **seconds**;
- ``p``: int8 polarity in **{-1, +1}** (RPG text files store {0, 1}; readers and writers convert at the edge).
"""

from __future__ import annotations

import numpy as np

from tracker.errors import TrackerError

EVENT_DTYPE = np.dtype([("x", np.uint16), ("y", np.uint16), ("t", np.float64), ("p", np.int8)])


class EventFormatError(TrackerError):
    """Raised when events (in memory or in a file) are not what the project expects. The message says where."""


def make_events(x, y, t, p, *, sort: bool = False) -> np.ndarray:
    """Build an event array from columns. Polarity may be given as {0,1}, {-1,1} or booleans."""
    t = np.asarray(t, dtype=np.float64)
    n = t.shape[0]
    ev = np.empty(n, dtype=EVENT_DTYPE)
    for name, col in (("x", x), ("y", y)):
        c = np.asarray(col)
        if c.shape != (n,):
            raise EventFormatError(f"make_events: {name} has shape {c.shape}, expected ({n},) like t")
        bad = np.flatnonzero((c < 0) | (c > 65535) | (c != np.round(c))) if n else []
        if len(bad):
            raise EventFormatError(
                f"make_events: {name}[{bad[0]}] = {c[bad[0]]} is not a pixel index in 0..65535"
            )
        ev[name] = c
    ev["t"] = t
    pol = np.asarray(p)
    ev["p"] = np.where(pol > 0, 1, -1).astype(np.int8)
    if sort and n > 1 and np.any(np.diff(t) < 0):
        ev = ev[np.argsort(ev["t"], kind="stable")]
    return ev


def all_valid_numpy(events: np.ndarray, sensor_size: tuple[int, int] | None) -> bool:
    """True when every check of :func:`validate_events` passes, with reductions and one comparison of the times (no
    index arrays); False sends it through the checks that name the first offending event. Times sorted with ``>=``
    everywhere (False for NaN) between finite ends are all finite."""
    t, p = events["t"], events["p"]
    if not (np.isfinite(t[0]) and np.isfinite(t[-1]) and bool(np.all(t[1:] >= t[:-1]))):
        return False
    if p.min() < -1 or p.max() > 1 or bool(np.any(p == 0)):
        return False
    if sensor_size is not None:
        w, h = sensor_size
        return bool(events["x"].max() < w and events["y"].max() < h)
    return True


def validate_events(
    events: np.ndarray,
    sensor_size: tuple[int, int] | None = None,
    *,
    where: str = "events",
    all_valid=all_valid_numpy,
) -> np.ndarray:
    """Check an event array: dtype, sorted times, polarity and (optionally) coordinates inside ``(width, height)``.

    Returns the array unchanged; raises :class:`EventFormatError` naming the first offending index otherwise.
    ``all_valid(events, sensor_size)`` is the quick test that all is well (:func:`all_valid_numpy`, or the ``fast``
    backend's one compiled pass, :func:`tracker.fast.events_valid`); when it says no, the checks below find the event
    to name.
    """
    if not isinstance(events, np.ndarray) or events.dtype != EVENT_DTYPE:
        got = getattr(events, "dtype", type(events).__name__)
        raise EventFormatError(f"{where}: expected a numpy array of dtype {EVENT_DTYPE}, got {got}")
    if events.ndim != 1:
        raise EventFormatError(f"{where}: expected a 1-D event array, got shape {events.shape}")
    if events.size == 0:
        return events
    if all_valid(events, sensor_size):
        return events
    t = events["t"]
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise EventFormatError(f"{where}: event {i} has a non-finite timestamp {t[i]}")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise EventFormatError(
            f"{where}: timestamps go backwards at event {i} ({t[i]:.9f} s after {t[i - 1]:.9f} s); events must be sorted by t"
        )
    bad_p = np.flatnonzero((events["p"] != 1) & (events["p"] != -1))
    if bad_p.size:
        i = int(bad_p[0])
        raise EventFormatError(f"{where}: event {i} has polarity {events['p'][i]}, expected -1 or +1")
    if sensor_size is not None:
        w, h = sensor_size
        out = np.flatnonzero((events["x"] >= w) | (events["y"] >= h))
        if out.size:
            i = int(out[0])
            raise EventFormatError(
                f"{where}: event {i} at (x={events['x'][i]}, y={events['y'][i]}) is outside the {w}x{h} sensor"
            )
    return events


def time_slice(events: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Events with ``t0 <= t < t1`` (a view; ``events`` must be sorted)."""
    i0, i1 = np.searchsorted(events["t"], [t0, t1], side="left")
    return events[i0:i1]
