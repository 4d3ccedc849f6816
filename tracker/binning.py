"""Event binning (§3.1): events grouped by count or by duration into binary frames, 255 where any event fired; or
by a count the tracker sets bin by bin (``adaptive``, §5: :mod:`tracker.adaptive`)."""

from __future__ import annotations

import numpy as np

from tracker.config import BinningConfig


class EventFrame:
    """One bin of events: ``block[start:start + n_events]``, the events of frames binned together sharing one
    ``block``. ``image`` (H x W uint8, 255 where an event fired, either polarity) is built on first use unless the
    binner filled it already: the ``fast`` backend registers from the events themselves (:mod:`tracker.fast`)."""

    __slots__ = ("block", "start", "n_events", "t_start", "t_end", "t", "index", "sensor_size", "_image")

    def __init__(self, block, start, n_events, t_start, t_end, t, index, sensor_size, image=None) -> None:
        self.block = block  # the structured event array this frame's events are a slice of
        self.start = int(start)
        self.n_events = int(n_events)
        self.t_start = t_start
        self.t_end = t_end
        self.t = t  # the time given to this frame's tracks (BinningConfig.timestamp)
        self.index = index  # running number of the frame
        self.sensor_size = sensor_size
        self._image = image

    @property
    def events(self) -> np.ndarray:
        return self.block[self.start : self.start + self.n_events]

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = event_image(self.events, self.sensor_size)
        return self._image

    def __repr__(self) -> str:
        return (
            f"EventFrame(index={self.index}, t={self.t}, t_start={self.t_start}, t_end={self.t_end}, "
            f"n_events={self.n_events})"
        )


def event_image(events: np.ndarray, sensor_size: tuple[int, int]) -> np.ndarray:
    """Binary frame (H x W uint8): 255 at every pixel where an event fired, either polarity (§3.1)."""
    w, h = sensor_size
    img = np.zeros((h, w), dtype=np.uint8)
    img[events["y"], events["x"]] = 255
    return img


def fill_frames(images: np.ndarray, x: np.ndarray, y: np.ndarray, starts: np.ndarray) -> None:
    """Mark the events of frame j, ``x[starts[j]:starts[j + 1]]`` and ``y[...]``, with 255 in ``images[j]`` (K x H x W
    uint8, zeros), all frames in one vectorised assignment."""
    k, h, w = images.shape
    a, b = starts[0], starts[-1]
    flat = (
        y[a:b].astype(np.intp) * w
        + x[a:b]
        + np.repeat(np.arange(k, dtype=np.intp) * (h * w), np.diff(starts))
    )
    images.reshape(-1)[flat] = 255


class Binner:
    """Streaming binning: feed event chunks of any size, get complete :class:`EventFrame` objects.

    In ``duration`` mode a bin is complete once an event at or after its end has arrived (or at :meth:`flush`); bins
    that would hold no event (a gap in the recording) are skipped.

    The frames completed by one :meth:`push` are built together: their images are the slices of one K x H x W array
    (one allocation per push, not per frame), filled in one pass by ``fill`` (:func:`fill_frames`); an image is the
    same as :func:`event_image` of the frame's events. With ``fill`` None (the tracker's runs of frames registered
    from the events, :func:`tracker.fast.run_frames`) an image is built only when asked for (:class:`EventFrame`)."""

    def __init__(self, cfg: BinningConfig, sensor_size: tuple[int, int], fill=fill_frames) -> None:
        self.cfg = cfg
        self.sensor_size = sensor_size
        self._fill = fill
        self._pending: list[np.ndarray] = []
        self._n_pending = 0
        self._bin_start: float | None = None
        self._index = 0
        # the next bin's count in "adaptive" mode, set by the tracker
        self.events_per_bin = cfg.events_per_bin

    def _make(self, ev: np.ndarray, t_start: float, t_end: float) -> EventFrame:
        t = 0.5 * (t_start + t_end) if self.cfg.timestamp == "mid" else t_end
        frame = EventFrame(ev, 0, ev.size, t_start, t_end, t, self._index, self.sensor_size)
        self._index += 1
        return frame

    def _make_all(self, buf: np.ndarray, starts: list[int], t_start: list[float], t_end: list[float]):
        """The frames of ``buf[starts[j]:starts[j + 1]]``, from t_start[j] to t_end[j]; with a ``fill``, their images
        are filled in one pass."""
        if not t_start:
            return []
        images = None
        if self._fill is not None:
            w, h = self.sensor_size
            images = np.zeros((len(t_start), h, w), dtype=np.uint8)
            self._fill(images, buf["x"], buf["y"], np.asarray(starts, dtype=np.int64))
        mid = self.cfg.timestamp == "mid"
        frames = []
        for j, (a, b) in enumerate(zip(t_start, t_end)):
            t = 0.5 * (a + b) if mid else b
            img = None if images is None else images[j]
            n = starts[j + 1] - starts[j]
            frames.append(EventFrame(buf, starts[j], n, a, b, t, self._index, self.sensor_size, img))
            self._index += 1
        return frames

    def push(self, events: np.ndarray) -> list[EventFrame]:
        if events.size == 0:
            return []
        self._pending.append(events)
        self._n_pending += events.size
        if self.cfg.mode == "adaptive":  # the frames are taken one at a time with next_frame
            return []
        if self.cfg.mode == "count" and self._n_pending < self.cfg.events_per_bin:
            return []
        buf = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        t = buf["t"]
        if self.cfg.mode == "count":
            n = self.cfg.events_per_bin
            k = buf.size // n
            starts = list(range(0, k * n + 1, n))
            frames = self._make_all(buf, starts, t[0 : k * n : n].tolist(), t[n - 1 : k * n : n].tolist())
            rest = buf[k * n :]
        else:
            if self._bin_start is None:
                self._bin_start = float(t[0])
            d = self.cfg.duration
            i0 = 0
            starts, t_start, t_end = [0], [], []
            while t[-1] >= self._bin_start + d:
                if t[i0] >= self._bin_start + d:  # a gap in the events: skip the empty bins, emit none
                    self._bin_start += np.floor((t[i0] - self._bin_start) / d) * d
                    continue
                end = self._bin_start + d
                i1 = int(np.searchsorted(t, end, side="left"))
                starts.append(i1)
                t_start.append(self._bin_start)
                t_end.append(end)
                self._bin_start = end
                i0 = i1
            frames = self._make_all(buf, starts, t_start, t_end)
            rest = buf[i0:]
        self._pending = [rest] if rest.size else []
        self._n_pending = rest.size
        return frames

    def next_frame(self) -> EventFrame | None:
        """``adaptive`` mode: the next bin, of ``self.events_per_bin`` events, if that many are pending (else None),
        so that each bin's size can follow the registrations of the one before."""
        n = self.events_per_bin
        if self._n_pending < n:
            return None
        if len(self._pending) > 1:
            self._pending = [np.concatenate(self._pending)]
        buf = self._pending[0]
        ev, rest = buf[:n], buf[n:]
        self._pending = [rest] if rest.size else []
        self._n_pending = rest.size
        return self._make(ev, float(ev["t"][0]), float(ev["t"][-1]))

    def flush(self) -> list[EventFrame]:
        """The last, incomplete bin (if it holds any event)."""
        if not self._n_pending:
            return []
        buf = np.concatenate(self._pending)
        self._pending, self._n_pending = [], 0
        t0 = float(buf["t"][0]) if self._bin_start is None or self.cfg.mode == "count" else self._bin_start
        return [self._make(buf, t0, float(buf["t"][-1]))]
