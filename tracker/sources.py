"""What the tracker is fed from a dataset: its events after the real-sensor filters (``filters``), and the frames it
(re)initialises on: the intensity frames (``init.source: aps``, §3.4) or frames built from the events
(``init.source: events``, :mod:`tracker.event_frames`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tracker.config import TrackerConfig
from tracker.errors import TrackerError
from tracker.event_frames import event_frames
from tracker.filters import apply_filters


class TrackingInputs(NamedTuple):
    events: np.ndarray
    frames: list  # FrameLike objects (t, load())
    stats: dict  # what the filters removed, where the frames came from


def tracking_inputs(dataset, config: TrackerConfig) -> TrackingInputs:
    """Filtered events and the initialisation frames for ``dataset`` (a :class:`tracker.io.Dataset`)."""
    events = dataset.events
    stats: dict = {"init_source": config.init.source}
    f = config.filters
    if f.hot_pixels or f.flicker:
        res = apply_filters(events, dataset.sensor_size, f)
        events = res.events
        stats["filters"] = {
            "events_in": int(dataset.events.size),
            "removed": res.removed,
            "hot_pixels": len(res.hot_pixels),
            "flicker_pixels": len(res.flicker_pixels),
            "flicker_hz": res.flicker_hz,
        }
        if events.size == 0:
            raise TrackerError(f"{dataset.root}: the filters removed every event ({res.removed})")
    if config.init.source == "events":
        frames = event_frames(events, dataset.sensor_size, config.init)
    else:
        frames = dataset.frames
        if not frames:
            raise TrackerError(
                f"{dataset.root}: the tracker needs intensity frames (images.txt, or a recording with frames) to "
                "detect features; for a sensor without them use --init-from events (init.source: events)"
            )
    stats["init_frames"] = len(frames)
    return TrackingInputs(events, frames, stats)
