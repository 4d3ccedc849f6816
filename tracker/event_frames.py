"""Frames built from the events themselves, for (re)initialising features on sensors without intensity frames.

The paper detects features on the DAVIS's intensity (APS) frames (§3.4). A Prophesee or DVXplorer sensor has none,
so with ``init.source: events`` the tracker is handed candidate frames every ``init.period`` seconds, each built from
the events *before* its time (so the tracker never looks ahead):

- ``accumulate``: events per pixel over the last ``init.window`` seconds (or the last ``init.window_events``
  events), either polarity, scaled so the 99th percentile of active pixels is white;
- ``time_surface``: ``exp(-(t - t_last) / init.tau)`` of each pixel's latest event (1 where an event just fired).

Optionally blurred by a Gaussian of ``init.blur_sigma`` px. Corners are Shi-Tomasi corners of the built image, as on
intensity frames (§3.2); the model points of each patch are, with ``init.model: events`` (default), the pixels that
fired in the window: an edge shows in the events as a thin line, and Canny on it (``init.model: edges``) gives two
contours, one each side. Frames are built lazily, when the tracker loads one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tracker.config import DetectionConfig, InitConfig
from tracker.detection import Detection, detect_corners, detect_features, patch_points, to_gray
from tracker.events import time_slice


def event_count_image(events: np.ndarray, sensor_size: tuple[int, int]) -> np.ndarray:
    """H x W int64: events per pixel."""
    w, h = sensor_size
    return np.bincount(events["y"].astype(np.int64) * w + events["x"], minlength=w * h).reshape(h, w)


def accumulate_image(events: np.ndarray, sensor_size: tuple[int, int], blur_sigma: float = 0.0) -> np.ndarray:
    """H x W uint8: events per pixel, the 99th percentile of active pixels white, optionally blurred."""
    img = event_count_image(events, sensor_size).astype(np.float32)
    active = img[img > 0]
    if active.size:
        img = np.minimum(img / max(float(np.percentile(active, 99)), 1.0), 1.0)
    return _finish(img, blur_sigma)


def time_surface_image(
    events: np.ndarray, sensor_size: tuple[int, int], t: float, tau: float, blur_sigma: float = 0.0
) -> np.ndarray:
    """H x W uint8: exp(-(t - t_last) / tau) of each pixel's latest event before ``t``, optionally blurred."""
    w, h = sensor_size
    last = np.full(h * w, -np.inf)
    idx = events["y"].astype(np.int64) * w + events["x"]
    np.maximum.at(last, idx, events["t"])
    img = np.exp(-(t - last.reshape(h, w)) / tau).astype(np.float32)
    return _finish(img, blur_sigma)


def _finish(img: np.ndarray, blur_sigma: float) -> np.ndarray:
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
        peak = float(img.max())
        if peak > 0:
            img = img / peak
    return np.round(img * 255).astype(np.uint8)


@dataclass
class EventBuiltFrame:
    """A candidate initialisation frame at time ``t``, built from the events before it when loaded."""

    t: float
    events: np.ndarray  # the whole (sorted) event array; the frame reads its window from it
    sensor_size: tuple[int, int]
    cfg: InitConfig

    @property
    def path(self) -> str:
        return f"event frame at t={self.t:.6f} s ({self.cfg.representation})"

    def window(self) -> np.ndarray:
        ev = self.events
        i1 = int(np.searchsorted(ev["t"], self.t, side="left"))
        if self.cfg.window_events > 0:
            return ev[max(i1 - self.cfg.window_events, 0) : i1]
        return time_slice(ev, self.t - self.cfg.window, self.t)

    def detect(self, image: np.ndarray, cfg: DetectionConfig, border_margin: int = 0) -> Detection:
        """Features on this frame: Shi-Tomasi corners of the built image (§3.2) with, for ``init.model: events``,
        the pixels that fired in the window as each patch's model points (else Canny edges, as for APS frames)."""
        if self.cfg.model == "edges":
            return detect_features(image, cfg, border_margin)
        gray = to_gray(image)
        corners = detect_corners(gray, cfg, cfg.half + 1 + border_margin)
        fired = (event_count_image(self.window(), self.sensor_size) > 0).astype(np.uint8)
        keep, models = [], []
        for i, c in enumerate(corners):
            m = patch_points(fired, c, cfg.half)
            if len(m) >= cfg.min_model_points:
                keep.append(i)
                models.append(m)
        return Detection(corners[keep].reshape(-1, 2), models, fired, corners, gray)

    def load(self) -> np.ndarray:
        ev = self.window()
        if self.cfg.representation == "time_surface":
            tau = self.cfg.tau
            ev = time_slice(ev, self.t - 5 * tau, self.t) if self.cfg.window_events == 0 else ev
            return time_surface_image(ev, self.sensor_size, self.t, tau, self.cfg.blur_sigma)
        return accumulate_image(ev, self.sensor_size, self.cfg.blur_sigma)


def event_frames(events: np.ndarray, sensor_size: tuple[int, int], cfg: InitConfig) -> list[EventBuiltFrame]:
    """Candidate frames every ``cfg.period`` s, from one window after the first event to the last event."""
    if events.size == 0:
        return []
    t_first, t_last = float(events["t"][0]), float(events["t"][-1])
    if cfg.window_events > 0:
        k = min(cfg.window_events, events.size) - 1
        start = float(events["t"][k]) + 1e-9
    else:
        start = t_first + (cfg.window if cfg.representation == "accumulate" else cfg.tau)
    if start > t_last:
        start = t_last
    times = start + cfg.period * np.arange(int(np.floor((t_last - start) / cfg.period)) + 1)
    return [EventBuiltFrame(float(t), events, sensor_size, cfg) for t in times]


__all__ = ["EventBuiltFrame", "accumulate_image", "event_count_image", "event_frames", "time_surface_image"]
