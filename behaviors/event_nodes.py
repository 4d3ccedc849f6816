"""The event-camera behaviour: DAVIS packets -> the event-ICP tracker -> live feature tracks on the blackboard.

``setup(event_source=...)`` receives anything with ``poll_packets() -> list`` of DAVIS packets (the fields of
``sim.davis.DavisReading``), ``K`` and ``sensor_size`` (the simulator's ``sim.davis.DavisRig``, or a ROS 2 bridge).
Without a source the behaviour does nothing and stays RUNNING, so the tree is the same with or without a DAVIS.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from py_trees.common import Status

from behaviors.nodes import _Node
from perception.event_features import EventFeaturesConfig, EventFeatureTracker, LiveTracks


class EventFeatures(_Node):
    """Feeds every new DAVIS packet to the tracker and writes ``/event_tracks`` (:class:`LiveTracks`)."""

    WRITE = ("event_tracks",)

    def __init__(self, name: str, config: EventFeaturesConfig | None = None):
        super().__init__(name)
        self.config = config or EventFeaturesConfig()
        self.source = None
        self.module: EventFeatureTracker | None = None
        self.sink = None  # optional: event frames at the APS rate and the tracked features, as messages
        self._chunks: list = []
        self._aps_seen = False

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.source = kwargs.get("event_source", self.source)
        self.sink = kwargs.get("sink", self.sink)
        if self.source is not None and self.module is None:
            self.module = EventFeatureTracker(self.source.K, self.source.sensor_size, self.config)

    def update(self) -> Status:
        if self.source is None or self.module is None:
            self.feedback_message = "no event camera"
            return Status.RUNNING
        for packet in self.source.poll_packets():
            results = self.module.process(packet)
            if self.sink is not None:
                self._report(packet, results)
        live: LiveTracks = self.module.live
        self.bb.event_tracks = live
        self.feedback_message = f"{len(live.ids)} features, {live.n_events} events"
        return Status.RUNNING

    def _report(self, packet, results) -> None:
        """At every APS frame, an event frame of the events since the previous one (the first APS frame only
        starts the stream); the features of every event frame the tracker completed."""
        self._chunks.append(packet.events)
        if packet.aps_frame is not None:
            events = np.concatenate(self._chunks)
            self._chunks = []
            if self._aps_seen:
                w, h = self.source.sensor_size
                self.sink.write_events(events, w, h, packet.t)
            self._aps_seen = True
        for r in results:
            self.sink.write_features(r.positions, r.frame.t)


def event_outputs(node: EventFeatures, out: str | Path) -> dict | None:
    """Tracker metrics for the run's summary; writes the overlay video and stills into ``out/event_camera``."""
    if node.module is None:
        return None
    m = node.module.metrics()
    files = node.module.write_tracks(Path(out) / "event_camera")
    files += node.module.write_overlay(Path(out) / "event_camera")
    m["overlay"] = [str(p.relative_to(out)) for p in files]
    sensor = getattr(node.source, "davis", None)
    if sensor is not None and hasattr(sensor, "stats"):
        m["sensor"] = sensor.stats()
    m["tracker_backend"] = node.module.tracker_config.backend
    m["config"] = {
        "event_features": dataclasses.asdict(node.module.config),
        "tracker": node.module.tracker_config.to_dict(),
    }
    davis_cfg = getattr(node.source, "config", None)
    if dataclasses.is_dataclass(davis_cfg):
        m["config"]["davis"] = dataclasses.asdict(davis_cfg)
    return m
