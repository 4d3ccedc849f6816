"""Overlay of the event tracker: APS frame, the events since the previous frame, tracks with trails, ground truth.

:class:`EventOverlay` keeps up to ``max_frames`` frames in memory (halving its time resolution when full, so a long
run keeps frames from its whole duration) and writes them as an mp4 video (``cv2.VideoWriter``, mp4v) with three
PNG stills, or as PNG frames where no video writer is available.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np


class OverlayFrame(NamedTuple):
    t: float
    image: np.ndarray  # H x W uint8 grey
    ev_xy: np.ndarray  # N x 2 int32 event pixels
    ev_p: np.ndarray  # (N,) polarities
    ids: np.ndarray  # live feature ids
    positions: np.ndarray  # K x 2
    gt_positions: np.ndarray  # ground truth of the live features that have one, M x 2


class EventOverlay:
    def __init__(self, max_frames: int = 400, max_events: int = 4000, rate_hz: float = 20.0) -> None:
        self.max_frames, self.max_events, self.rate_hz = int(max_frames), int(max_events), float(rate_hz)
        self.frames: list[OverlayFrame] = []
        self.stride = 1  # one frame kept out of this many
        self._count = 0

    def __len__(self) -> int:
        return len(self.frames)

    def add(self, t: float, image: np.ndarray, events: np.ndarray, ids, positions, gt_positions) -> None:
        self._count += 1
        if (self._count - 1) % self.stride:
            return
        if len(events) > self.max_events:
            events = events[np.linspace(0, len(events) - 1, self.max_events).astype(int)]
        self.frames.append(
            OverlayFrame(
                float(t),
                image,
                np.column_stack([events["x"], events["y"]]).astype(np.int32),
                events["p"].copy(),
                np.array(ids, dtype=np.int64),
                np.array(positions, dtype=np.float64).reshape(-1, 2),
                np.array(gt_positions, dtype=np.float64).reshape(-1, 2),
            )
        )
        if len(self.frames) > self.max_frames:
            self.frames = self.frames[::2]
            self.stride *= 2

    def write(self, folder: str | Path, scale: int = 3, trail: int = 8) -> list[Path]:
        """``event_tracks.mp4`` and three stills in ``folder`` (all frames as PNG if no video writer opens).

        Frames are drawn and written one at a time (a 400-frame run at 3x is ~480 MB of drawn frames)."""
        import cv2

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        n = len(self.frames)
        if not n:
            return []
        first = self.draw(0, scale, trail)
        h, w = first.shape[:2]
        path = folder / "event_tracks.mp4"
        fps = max(1.0, self.rate_hz / self.stride)
        vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        video = vw.isOpened()
        stills = {0, n // 2, n - 1} if video else set(range(n))
        written = []
        try:
            for i in range(n):
                im = first if i == 0 else self.draw(i, scale, trail)
                if video:
                    vw.write(im)
                if i in stills:
                    p = folder / f"event_tracks_{i:04d}_t{self.frames[i].t:07.2f}.png"
                    if not cv2.imwrite(str(p), im):
                        raise OSError(f"{p}: cannot write the overlay still")
                    written.append(p)
        finally:
            vw.release()
        return [path, *written] if video else written

    def draw(self, i: int, scale: int = 3, trail: int = 8) -> np.ndarray:
        """Frame i as a BGR image, ``scale`` times the sensor size."""
        import cv2

        f = self.frames[i]
        img = cv2.cvtColor(f.image, cv2.COLOR_GRAY2BGR) // 2 + 64
        if len(f.ev_xy):
            img[f.ev_xy[:, 1], f.ev_xy[:, 0]] = np.where(f.ev_p[:, None] > 0, [60, 60, 255], [255, 120, 40])
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

        def px(p):
            return (int(round((p[0] + 0.5) * scale - 0.5)), int(round((p[1] + 0.5) * scale - 0.5)))

        hist = self.frames[max(0, i - trail) : i + 1]
        for fid, p in zip(f.ids, f.positions):
            pts = [q.positions[k] for q in hist for k in np.flatnonzero(q.ids == fid)]
            for a, b in zip(pts[:-1], pts[1:]):
                cv2.line(img, px(a), px(b), (0, 200, 0), 1, cv2.LINE_AA)
            cv2.circle(img, px(p), 2 * scale, (0, 230, 0), 1, cv2.LINE_AA)
        for p in f.gt_positions:
            cv2.drawMarker(img, px(p), (0, 220, 255), cv2.MARKER_CROSS, 3 * scale, 1)
        font = cv2.FONT_HERSHEY_SIMPLEX
        white = (255, 255, 255)
        cv2.putText(
            img, f"t = {f.t:.2f} s  {len(f.ids)} features", (6, 16), font, 0.45, white, 1, cv2.LINE_AA
        )
        legend = "events on/off: red/blue  tracks: green  ground truth: yellow"
        cv2.putText(img, legend, (6, img.shape[0] - 8), font, 0.4, white, 1, cv2.LINE_AA)
        return img


__all__ = ["EventOverlay", "OverlayFrame"]
