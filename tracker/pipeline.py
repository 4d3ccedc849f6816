"""The DAVIS feature tracker of the paper (Algorithm 1), offline and online.

:class:`Tracker` takes events in chunks of any size (``step``) and asks its :class:`FrameSource` for an intensity frame
when it must (re)initialise features (§3.4: frames are obtained as required). :func:`track_dataset` runs it over an
RPG-layout dataset.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from tracker.adaptive import AdaptiveBinSize
from tracker.backends import load_backend
from tracker.binning import Binner, EventFrame
from tracker.config import TrackerConfig
from tracker.detection import detect_features
from tracker.errors import TrackerError
from tracker.events import EventFormatError, validate_events
from tracker.overlap import group_offsets
from tracker.registration import Feature, FeatureBank


class FrameLike(Protocol):
    t: float

    def load(self) -> np.ndarray: ...


class FrameSource(Protocol):
    """Where the tracker gets intensity frames from."""

    def closest(self, t: float) -> FrameLike | None: ...

    def next_after(self, t: float) -> FrameLike | None: ...


class ArrayFrame(NamedTuple):
    t: float
    image: np.ndarray

    def load(self) -> np.ndarray:
        return self.image


class ListFrameSource:
    """Frames held in a list sorted by time (dataset frames, or in-memory ``ArrayFrame`` objects); new frames may be
    appended online with :meth:`add`."""

    def __init__(self, frames: list[FrameLike] | None = None) -> None:
        self.frames: list[FrameLike] = sorted(frames or [], key=lambda f: f.t)
        self._times = [f.t for f in self.frames]

    def add(self, t: float, image: np.ndarray) -> None:
        if self._times and t < self._times[-1]:
            raise TrackerError(f"frame at t={t} s arrives before the last frame (t={self._times[-1]} s)")
        self.frames.append(ArrayFrame(t, image))
        self._times.append(t)

    def closest(self, t: float) -> FrameLike | None:
        if not self.frames:
            return None
        i = int(np.searchsorted(self._times, t))
        cands = [j for j in (i - 1, i) if 0 <= j < len(self.frames)]
        return self.frames[min(cands, key=lambda j: abs(self._times[j] - t))]

    def next_after(self, t: float) -> FrameLike | None:
        i = int(np.searchsorted(self._times, t, side="right"))
        return self.frames[i] if i < len(self.frames) else None


class FrameResult(NamedTuple):
    """What one event frame produced."""

    frame: EventFrame
    ids: np.ndarray  # live feature ids after this frame
    positions: np.ndarray  # their corners (K x 2)
    reinitialised: bool


@dataclass
class TrackerStats:
    event_frames: int = 0
    events: int = 0
    events_skipped: int = 0  # before the first initialisation, or while waiting for a usable frame
    initialisations: int = 0
    frames_skipped: int = 0  # intensity frames whose detection gave too few features (§3.4)
    features_detected: list[int] = field(default_factory=list)
    dropped: dict[str, int] = field(
        default_factory=lambda: {"border": 0, "data_points": 0, "step": 0, "overlap": 0}
    )
    bin_events: list[int] = field(default_factory=list)  # events per bin, binning.mode "adaptive" only
    # wall seconds per stage; "registration" includes the §3.4 discard of the same event frame (one compiled call
    # with the fast backend)
    seconds: dict[str, float] = field(
        default_factory=lambda: {"binning": 0.0, "detection": 0.0, "registration": 0.0}
    )

    def to_dict(self) -> dict:
        total = sum(self.seconds.values())
        return {
            "event_frames": self.event_frames,
            "events": self.events,
            "events_skipped": self.events_skipped,
            "initialisations": self.initialisations,
            "reinitialisations": max(self.initialisations - 1, 0),
            "intensity_frames_skipped": self.frames_skipped,
            "features_detected": self.features_detected,
            "features_total": int(sum(self.features_detected)),
            "dropped": dict(self.dropped),
            **(self._bin_sizes() if self.bin_events else {}),
            "seconds": {k: round(v, 4) for k, v in self.seconds.items()},
            "events_per_second": (self.events / total) if total > 0 else None,
        }

    def _bin_sizes(self) -> dict:
        b = np.asarray(self.bin_events)
        return {"bin_events": {"min": int(b.min()), "median": int(np.median(b)), "max": int(b.max())}}


class Tracker:
    """Event-based feature tracking with ICP (Algorithm 1)."""

    def __init__(self, config: TrackerConfig, sensor_size: tuple[int, int], frames: FrameSource) -> None:
        self.config = config
        self.sensor_size = sensor_size
        self.frames = frames
        self.backend = load_backend(config.backend)
        # frames run in one compiled call where no per-frame step of Python is asked for (tracker.fast.run_frames),
        # from the events: their images are then built only if asked for
        watch = config.binning.mode == "adaptive" or config.tracking.overlap_check
        self._run_frames = None if watch else self.backend.run_frames
        fill = self.backend.fill_frames if self._run_frames is None else None
        self.binner = Binner(config.binning, sensor_size, fill)
        # a bit per pixel (tracker.fast.run_frames)
        self._bits = (
            np.zeros((sensor_size[1], -(-sensor_size[0] // 64)), np.uint64) if self._run_frames else None
        )
        self.bank = FeatureBank()  # the live features, as arrays
        self.stats = TrackerStats()
        self.adaptive = AdaptiveBinSize(config.binning) if config.binning.mode == "adaptive" else None
        if self.adaptive is not None:
            self.binner.events_per_bin = self.adaptive.size
        self._next_id = 0
        self._n_init = 0
        self._trigger_t: float | None = None  # time the next (re)initialisation is for
        self._pending: FrameLike | None = None  # the intensity frame chosen for it
        self._need_init = True
        self._rows: list[np.ndarray] = []
        self._live: list[tuple[float, int]] = []  # (event frame time, live features after it)
        self._last_t: float | None = None

    # ----------------------------------------------------------------------------------------------- public API
    def step(self, events: np.ndarray) -> list[FrameResult]:
        """Feed a chunk of events (sorted, continuing the previous chunk); returns the event frames completed."""
        if events.size == 0:
            return []
        validate_events(
            events, self.sensor_size, where="Tracker.step events", all_valid=self.backend.events_valid
        )
        if self._last_t is not None and events["t"][0] < self._last_t:
            raise EventFormatError(
                f"Tracker.step: this chunk starts at t={events['t'][0]:.9f} s, before the end of the previous one "
                f"({self._last_t:.9f} s); feed chunks in time order"
            )
        self._last_t = float(events["t"][-1])
        if self._trigger_t is None:
            self._trigger_t = float(
                events["t"][0]
            )  # Algorithm 1, line 6: start at the frame closest to the events
        t0 = time.perf_counter()
        frames = self.binner.push(events)
        self.stats.seconds["binning"] += time.perf_counter() - t0
        self.stats.events += events.size
        if self.adaptive is not None:
            return self._step_adaptive()
        return self._process_all(frames)

    def _step_adaptive(self) -> list[FrameResult]:
        """binning.mode "adaptive": one bin at a time, each sized from the registrations before it."""
        out = []
        while True:
            t0 = time.perf_counter()
            f = self.binner.next_frame()
            self.stats.seconds["binning"] += time.perf_counter() - t0
            if f is None:
                return out
            self.stats.bin_events.append(f.n_events)
            if (r := self._process(f)) is not None:
                out.append(r)

    def flush(self) -> list[FrameResult]:
        """Process the last, incomplete event frame."""
        return self._process_all(self.binner.flush())

    @property
    def features(self) -> list[Feature]:
        """The live features (corner and current model points)."""
        return self.bank.features()

    @property
    def live(self) -> np.ndarray:
        """(event frame time, live features after it) per processed event frame."""
        return np.array(self._live, dtype=np.float64).reshape(-1, 2)

    @property
    def tracks(self) -> np.ndarray:
        """All track rows so far: N x 4 (id, t, x, y)."""
        return np.concatenate(self._rows) if self._rows else np.zeros((0, 4))

    # ----------------------------------------------------------------------------------------------- internals
    def _emit(self, t: float | np.ndarray, ids: np.ndarray, centers: np.ndarray) -> None:
        """Track rows of ``ids`` at ``centers``, at time ``t`` (one for all, or one per row)."""
        if len(ids):
            rows = np.empty((len(ids), 4))
            rows[:, 0] = ids
            rows[:, 1] = t
            rows[:, 2:] = centers
            self._rows.append(rows)

    def _choose_frame(self, t: float) -> FrameLike | None:
        if self.stats.initialisations > 0 and self.config.reinit.frame == "next":
            return self.frames.next_after(t)
        return self.frames.closest(t)

    def _try_initialise(self, t_now: float) -> bool:
        """Detect features on the chosen frame once the events have reached it; frames whose detection gives too
        few features are skipped for the next one (§3.4). Returns True when new features were adopted."""
        cfg = self.config
        if self._pending is None:
            self._pending = self._choose_frame(self._trigger_t)
        while self._pending is not None and self._pending.t <= t_now:
            t0 = time.perf_counter()
            image = self._pending.load()
            if image.shape[1] != self.sensor_size[0] or image.shape[0] != self.sensor_size[1]:
                where = getattr(self._pending, "path", f"t={self._pending.t:.6f} s")
                raise TrackerError(
                    f"intensity frame {where} is {image.shape[1]}x{image.shape[0]}, expected the sensor's "
                    f"{self.sensor_size[0]}x{self.sensor_size[1]}"
                )
            # a frame built from events detects on its own events (tracker.event_frames); others as §3.2
            detect = getattr(self._pending, "detect", None) or detect_features
            det = detect(image, cfg.detection, cfg.tracking.border_margin)
            self.stats.seconds["detection"] += time.perf_counter() - t0
            if len(det.corners) >= cfg.reinit.min_features:
                self._adopt(det.corners, det.models, self._pending.t)
                self._pending = None
                return True
            self.stats.frames_skipped += 1
            self._pending = self.frames.next_after(self._pending.t)
        return False

    def _adopt(self, corners: np.ndarray, models: list[np.ndarray], t_frame: float) -> None:
        cfg = self.config
        bank = self.bank
        if not cfg.reinit.keep_tracks:
            bank.clear()
        corners = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        take = np.ones(len(corners), bool)
        if len(bank):  # survivors keep going; new corners too close to one of them are not adopted
            d = np.hypot(*(corners[:, None, :] - bank.centers[None, :, :]).transpose(2, 0, 1))
            take = d.min(axis=1) >= cfg.detection.min_distance
        idx = np.flatnonzero(take)
        ids = self._next_id + np.arange(len(idx), dtype=np.int64)
        self._next_id += len(idx)
        new_c = corners[idx].copy()
        bank.add(ids, new_c, [models[i] for i in idx])
        self._n_init = len(bank)
        self.stats.initialisations += 1
        self.stats.features_detected.append(len(idx))
        self._need_init = False
        self._emit(t_frame, ids, new_c)

    def _process(self, ef: EventFrame) -> FrameResult | None:
        cfg = self.config
        reinit = False
        if self._need_init:
            # a frame up to this event frame's time joins now; one later within the bin joins after it, so that
            # no track gets a row before its own detection
            reinit = self._try_initialise(ef.t)
            if not len(self.bank):  # tracking is suspended until a usable frame is reached
                self._try_initialise(ef.t_end)
                self.stats.events_skipped += ef.n_events
                return None
        self.stats.event_frames += 1
        t0 = time.perf_counter()
        bank = self.bank
        # registration, then §3.4: discard features without enough data points, moved too far, or too close to the
        # border; the others move with their registration (the identity where it failed)
        watch = self.adaptive is not None or cfg.tracking.overlap_check
        before = (bank.ids, bank.centers) if watch else None
        gone = self.backend.register_and_discard(
            ef.image, bank, cfg.detection.half, cfg.tracking, cfg.icp, self.sensor_size
        )
        if before is not None:
            self._check_displacements(ef, *before)
        self.stats.seconds["registration"] += time.perf_counter() - t0
        if any(gone):
            for reason, n in zip(gone._fields, gone):
                self.stats.dropped[reason] += n
        self._emit(ef.t, bank.ids, bank.centers)
        self._live.append((ef.t, len(bank)))
        reinit = self._after_registration(ef) or reinit
        return FrameResult(ef, bank.ids, bank.centers, reinit)  # the bank replaces, never mutates, its arrays

    def _after_registration(self, ef: EventFrame) -> bool:
        """A pending (re)initialisation whose frame the events have reached, or §3.4's: too few features left, so
        reinitialise on the frame closest to this event frame. True when features were adopted."""
        cfg = self.config
        if self._need_init:
            return self._try_initialise(ef.t_end)
        if len(self.bank) < cfg.reinit.min_fraction * self._n_init:
            self._need_init = True
            self._trigger_t = ef.t_end
            self._pending = None
            if not cfg.reinit.keep_tracks:
                self.bank.clear()
            return self._try_initialise(ef.t_end)
        return False

    def _process_all(self, frames: list[EventFrame]) -> list[FrameResult]:
        """The event frames of one push: runs of them in one compiled call (``self._run_frames``) while features are
        live and no reinitialisation frame falls within them, the others one by one (:meth:`_process`)."""
        out: list[FrameResult] = []
        j = 0
        while j < len(frames):
            if self._run_frames is not None and len(self.bank):
                stop_t = self._reinit_frame_time()
                if frames[j].t_end < stop_t:
                    results = self._run(frames[j:], stop_t)
                    out += results
                    j += len(results)
                    continue
            if (r := self._process(frames[j])) is not None:
                out.append(r)
            j += 1
        return out

    def _reinit_frame_time(self) -> float:
        """The time of the intensity frame a pending (re)initialisation waits for (inf: none, or none yet)."""
        if not self._need_init:
            return np.inf
        if self._pending is None:
            self._pending = self._choose_frame(self._trigger_t)
        return np.inf if self._pending is None else float(self._pending.t)

    def _run(self, frames: list[EventFrame], stop_t: float) -> list[FrameResult]:
        """Consecutive frames of one block in one compiled call, up to the first that leaves too few features (it
        ends with :meth:`_after_registration`, as in :meth:`_process`) or before one ending at ``stop_t``."""
        cfg, bank = self.config, self.bank
        block = frames[0].block  # the frames of one push share it (tracker.binning.Binner)
        starts = np.array([f.start for f in frames] + [frames[-1].start + frames[-1].n_events], np.int64)
        t = np.array([f.t for f in frames])
        t_end = np.array([f.t_end for f in frames])
        min_live = -np.inf if self._need_init else cfg.reinit.min_fraction * self._n_init
        t0 = time.perf_counter()
        run = self._run_frames(
            block, starts, t, t_end, bank, cfg.detection.half, cfg.tracking, cfg.icp, self.sensor_size, self._bits,
            min_live, stop_t,
        )  # fmt: skip
        self.stats.seconds["registration"] += time.perf_counter() - t0
        n = run.frames
        self.stats.event_frames += n
        for reason, k in zip(run.dropped._fields, run.dropped):
            self.stats.dropped[reason] += k
        live = np.diff(run.row_end, prepend=0)  # survivors of each frame
        self._emit(np.repeat(t[:n], live), run.ids, run.xy)
        self._live += list(zip(t[:n].tolist(), live.tolist()))
        out = []
        a = 0
        for i in range(n - 1):
            b = int(run.row_end[i])
            out.append(FrameResult(frames[i], run.ids[a:b], run.xy[a:b], False))
            a = b
        reinit = self._after_registration(frames[n - 1])
        out.append(FrameResult(frames[n - 1], bank.ids, bank.centers, reinit))
        return out

    def _check_displacements(self, ef: EventFrame, ids: np.ndarray, centers: np.ndarray) -> None:
        """After an event frame's registration: the features' positions feed the adaptive bin size
        (tracker.adaptive), and the displacements of those registered in it (survivors with data) the
        overlapping-patch check (tracker.overlap)."""
        bank, cfg = self.bank, self.config
        if cfg.tracking.overlap_check:
            self._overlap_check(ids, centers)
        if self.adaptive is not None:
            self.binner.events_per_bin = self.adaptive.update(ef.n_events, bank.ids, bank.centers)

    def _overlap_check(self, ids: np.ndarray, centers: np.ndarray) -> None:
        bank, t = self.bank, self.config.tracking
        was = centers[np.isin(ids, bank.ids)]  # the bank keeps its order and adds no feature in registration
        reg = np.flatnonzero(bank.starved == 0)
        if len(reg) <= t.overlap_min_neighbours:
            return
        d = bank.centers[reg] - was[reg]
        off, judged = group_offsets(was[reg], d, self.config.detection.patch_size, t.overlap_min_neighbours)
        bad = judged & (np.hypot(off[:, 0], off[:, 1]) > t.overlap_tolerance)
        if not bad.any():
            return
        self.stats.dropped["overlap"] += int(bad.sum())
        if t.overlap_action == "drop":
            drop = np.zeros(len(bank), dtype=bool)
            drop[reg[bad]] = True
            bank.keep(~drop)
            return
        # "follow": moved back onto its group's median displacement, the corner and the model's transform alike
        fix = np.zeros((len(bank), 2))
        fix[reg[bad]] = -off[bad]
        A = bank.A.copy()  # the bank's arrays are replaced, never changed in place
        A[:, :2, 2] += fix
        bank.centers, bank.A = bank.centers + fix, A


class TrackResult(NamedTuple):
    tracks: np.ndarray  # N x 4 (id, t, x, y)
    stats: dict
    wall_seconds: float
    live: np.ndarray  # M x 2: (event frame time, live features after it)


def track_events(
    events: np.ndarray,
    frames: FrameSource,
    sensor_size: tuple[int, int],
    config: TrackerConfig,
    *,
    chunk: int = 200_000,
    progress=None,
) -> TrackResult:
    """Run the tracker over an event array (fed in chunks, as online); ``progress(n_events_done)`` is called per chunk."""
    tracker = Tracker(config, sensor_size, frames)
    t0 = time.perf_counter()
    for i in range(0, events.size, chunk):
        tracker.step(events[i : i + chunk])
        if progress is not None:
            progress(min(i + chunk, events.size))
    tracker.flush()
    wall = time.perf_counter() - t0
    stats = tracker.stats.to_dict()
    stats["wall_seconds"] = round(wall, 4)
    stats["events_per_second_wall"] = tracker.stats.events / wall if wall > 0 else None
    return TrackResult(tracker.tracks, stats, wall, tracker.live)


def track_dataset(dataset, config: TrackerConfig, *, progress=None, chunk: int = 200_000) -> TrackResult:
    """Track features through a :class:`tracker.io.Dataset`: its events after ``config.filters``, initialised on its
    intensity frames or (``init.source: events``) on frames built from the events (:mod:`tracker.sources`)."""
    from tracker.sources import tracking_inputs

    inputs = tracking_inputs(dataset, config)
    result = track_events(
        inputs.events,
        ListFrameSource(inputs.frames),
        dataset.sensor_size,
        config,
        chunk=chunk,
        progress=progress,
    )
    result.stats.update(inputs.stats)
    return result
