"""The mission as an H.264 MP4 (``eventbot-mission --video``): one frame every ``speedup / fps`` s of sim time.

Each frame (1280 x 720) shows the top-down map (occupancy grid, frontier cells, the trajectories by SLAM and
ground truth, the lidar scan, the planned path, the frontier or standoff goal, the marker estimate and the true
marker), the camera image with its detections and their axes, the DAVIS events and tracked features (with
``--event-camera``), the tree's active branch and the sim time. Frames are drawn with OpenCV (~7 ms of CPU a
frame with the 640 x 480 camera, 12 s into the default mission; the run folder's matplotlib map plot alone takes
~350 ms) and piped to an ``ffmpeg`` process (imageio-ffmpeg, BSD-2-Clause; the ffmpeg executable it ships is GPL and
runs as a separate program, never linked into this one), so encoding runs beside the mission on another core.

Frames are taken at fixed sim times (``k * speedup / fps``): a tick later than one of them draws the state of
that tick, and a tick that passes several repeats its frame, so the video's clock is the sim clock sped up.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from behaviors.config import check_video_settings
from behaviors.errors import BehaviorsError
from behaviors.watch import MapFrame, MissionState, WatchSink, elapsed, grid_rgb, mission_state, scan_world
from perception.messages import event_frame

WIDTH, HEIGHT = 1280, 720  # frame size (multiples of 16: no rescaling by the encoder)
MAP_SIZE = 720  # the map panel, a square on the left
CAM_W, CAM_H = 560, 420  # the camera panel, top right
FONT = cv2.FONT_HERSHEY_SIMPLEX

# BGR colours
BG = (32, 32, 32)
WHITE = (255, 255, 255)
GT = (60, 180, 60)
SLAM = (230, 140, 40)
PATH = (40, 40, 220)
SCAN = (0, 140, 255)
GOAL = (200, 60, 160)
MARKER = (0, 0, 255)
TRUTH = (0, 215, 255)


class VideoError(BehaviorsError):
    """The video cannot be written (bad settings, or the encoder failed)."""


_BLANKS: dict[tuple[int, int], np.ndarray] = {}


def _blank(h: int, w: int) -> np.ndarray:
    """A fresh ``h`` x ``w`` panel of the background colour (a copy of a cached one: ``np.full`` with a colour
    takes ~1.7 ms a frame, a copy ~0.3 ms)."""
    if (h, w) not in _BLANKS:
        _BLANKS[(h, w)] = np.full((h, w, 3), BG, dtype=np.uint8)
    return _BLANKS[(h, w)].copy()


def _text(img, s: str, org, scale: float = 0.5, color=WHITE, thick: int = 1) -> None:
    cv2.putText(img, s, org, FONT, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
    cv2.putText(img, s, org, FONT, scale, color, thick, cv2.LINE_AA)


def _pt(p) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def _pose_glyph(img, frame: MapFrame, pose, color, radius: int) -> None:
    x, y, yaw = pose
    c = frame.pixels([x, y])[0]
    tip = frame.pixels([x + 0.35 * math.cos(yaw), y + 0.35 * math.sin(yaw)])[0]
    cv2.circle(img, _pt(c), radius, color, 2, cv2.LINE_AA)
    cv2.line(img, _pt(c), _pt(tip), color, 2, cv2.LINE_AA)


def _grid_image(grid, scale: float) -> np.ndarray:
    """The grid as BGR (free white, occupied black, unknown grey, frontier cells cyan), ``scale`` px per cell."""
    img = np.ascontiguousarray(grid_rgb(grid)[:, :, ::-1])
    h, w = img.shape[:2]
    return cv2.resize(img, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_NEAREST)


def draw_map(grid, s: MissionState, est: np.ndarray, gt: np.ndarray, scan_xy, truth) -> np.ndarray:
    """The map panel (``MAP_SIZE`` square): grid, trajectories (N x 2, SLAM and ground truth), the scan
    (M x 2 world points or None), the plan, goals and markers (``truth``: the true marker position or None)."""
    rows, cols = grid.logodds.shape
    scale = min(MAP_SIZE / rows, MAP_SIZE / cols)
    frame = MapFrame(grid, scale)
    panel = _blank(MAP_SIZE, MAP_SIZE)
    g = _grid_image(grid, scale)
    gh, gw = min(g.shape[0], MAP_SIZE), min(g.shape[1], MAP_SIZE)
    panel[:gh, :gw] = g[:gh, :gw]
    if scan_xy is not None and len(scan_xy):
        uv = np.round(frame.pixels(scan_xy)).astype(np.intp)
        for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):  # 2 x 2 pixels a point
            u, v = uv[:, 0] + du, uv[:, 1] + dv
            ok = (u >= 0) & (u < MAP_SIZE) & (v >= 0) & (v < MAP_SIZE)
            panel[v[ok], u[ok]] = SCAN
    for traj, color in ((gt, GT), (est, SLAM)):
        pts = traj[np.all(np.isfinite(traj), axis=1)]
        if len(pts) > 1:
            cv2.polylines(panel, [np.round(frame.pixels(pts)).astype(np.int32)], False, color, 2, cv2.LINE_AA)
    if s.path is not None and len(s.path) > 1:
        cv2.polylines(panel, [np.round(frame.pixels(s.path)).astype(np.int32)], False, PATH, 1, cv2.LINE_AA)
    if s.frontier is not None:
        cv2.circle(panel, _pt(frame.pixels(s.frontier)[0]), 7, GOAL, 2, cv2.LINE_AA)
    if s.goal is not None:
        _pose_glyph(panel, frame, s.goal, GOAL, 5)
    if truth is not None:
        cv2.drawMarker(panel, _pt(frame.pixels(truth[:2])[0]), TRUTH, cv2.MARKER_STAR, 18, 2)
    if s.marker is not None:
        cv2.drawMarker(panel, _pt(frame.pixels(s.marker[:2])[0]), MARKER, cv2.MARKER_TILTED_CROSS, 16, 3)
    if s.gt_pose is not None:
        _pose_glyph(panel, frame, s.gt_pose, GT, 7)
    if s.pose is not None:
        _pose_glyph(panel, frame, s.pose, SLAM, 7)
    return panel


def _fit(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """``img`` scaled to fit ``w`` x ``h`` (aspect kept), centred on the background."""
    ih, iw = img.shape[:2]
    s = min(w / iw, h / ih)
    small = cv2.resize(img, (max(1, round(iw * s)), max(1, round(ih * s))), interpolation=cv2.INTER_LINEAR)
    out = _blank(h, w)
    y0, x0 = (h - small.shape[0]) // 2, (w - small.shape[1]) // 2
    out[y0 : y0 + small.shape[0], x0 : x0 + small.shape[1]] = small
    return out


def draw_camera(reading, detections, camera, marker_size: float) -> np.ndarray:
    """The camera panel: the image with its detections (outline, id, distance, axes)."""
    from perception.aruco.overlay import draw_detections

    if reading is None:
        panel = _blank(CAM_H, CAM_W)
        _text(panel, "no camera image yet", (20, CAM_H // 2))
        return panel
    bgr = cv2.cvtColor(np.asarray(reading.rgb), cv2.COLOR_RGB2BGR)
    over = draw_detections(bgr, detections, camera=camera, axis_length=0.5 * marker_size)
    panel = _fit(over, CAM_W, CAM_H)
    _text(panel, f"camera  t = {reading.stamp:.2f} s  {len(detections)} marker(s)", (8, 18), 0.45)
    return panel


def draw_events(events, features, w: int, h: int) -> np.ndarray:
    """The event panel: the DAVIS events of the latest APS interval (ON blue, OFF red on white) and the tracked
    features (green circles)."""
    panel = _blank(h, w)
    if events is None:
        _text(panel, "no events yet", (10, h // 2))
        return panel
    t, ev, sw, sh = events
    img = cv2.cvtColor(event_frame(ev, sw, sh), cv2.COLOR_RGB2BGR)
    s = min(w / sw, h / sh)
    img = cv2.resize(img, (round(sw * s), round(sh * s)), interpolation=cv2.INTER_NEAREST)
    n = 0
    if features is not None:
        for u, v in features[1]:
            cv2.circle(img, (int((u + 0.5) * s), int((v + 0.5) * s)), 4, (0, 170, 0), 1, cv2.LINE_AA)
        n = len(features[1])
    panel[: img.shape[0], : img.shape[1]] = img
    _text(panel, f"events t = {t:.2f} s  {len(ev)} ev  {n} tracks", (6, 16), 0.42)
    return panel


def draw_status(s: MissionState, speedup: float, w: int, h: int) -> np.ndarray:
    """The text panel: sim time and the tree's active branch, one behaviour a line."""
    panel = _blank(h, w)
    _text(panel, f"sim t = {s.t:.1f} s  (video x{speedup:g})", (10, 26), 0.55)
    _text(panel, f"tree: {s.status}", (10, 54), 0.5)
    for i, name in enumerate(s.branch.split(" > ")[:8]):
        _text(panel, "  " * i + name, (14, 80 + 22 * i), 0.5, (180, 230, 255))
    legend = [
        ("trajectory: ground truth", GT),
        ("trajectory / pose: SLAM", SLAM),
        ("plan", PATH),
        ("lidar", SCAN),
        ("frontier / goal", GOAL),
        ("marker: estimate x  true *", MARKER),
    ]
    for i, (label, color) in enumerate(legend):
        _text(panel, label, (10, h - 12 - 18 * (len(legend) - 1 - i)), 0.42, color)
    return panel


class Trajectories:
    """The run log's trajectories (SLAM, ground truth) as growing N x 2 arrays, copied incrementally."""

    def __init__(self):
        self.est = np.zeros((0, 2))
        self.gt = np.zeros((0, 2))

    def update(self, log) -> None:
        n = len(self.gt)
        if len(log.gt) > n:
            self.gt = np.vstack([self.gt, np.asarray(log.gt[n:])[:, :2]])
            self.est = np.vstack([self.est, np.asarray(log.est[n:])[:, :2]])


class VideoSink(WatchSink):
    """Writes the run as an MP4 at ``path``: ``fps`` frames per second of video, ``speedup`` s of sim time per
    second of video."""

    def __init__(self, path: str | Path, speedup: float = 4.0, fps: float = 10.0):
        super().__init__()
        self.path = Path(path)
        check_video_settings(self.path.name, speedup, fps)
        self.speedup, self.fps = float(speedup), float(fps)
        self.period = self.speedup / self.fps  # s of sim time per frame
        self.frames = 0
        self._next_t = 0.0
        self._traj = Trajectories()
        self._gen = None
        self._closed = False

    def render(self, session) -> np.ndarray:
        """The frame of the session's state now (BGR, ``HEIGHT`` x ``WIDTH``)."""
        s = mission_state(session)
        truth = session.target.truth
        truth_xy = None if truth is None else np.asarray(truth.T_world_marker)[:2, 3]
        scan = scan_world(self.scan, s.pose, np.asarray(session.backend.T_base_lidar))
        frame = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)  # every pixel is a panel's
        frame[:, :MAP_SIZE] = draw_map(session.grid, s, self._traj.est, self._traj.gt, scan, truth_xy)
        reading, dets = self.camera_view()
        camera = getattr(session.tree.detect.detector, "camera", None)
        frame[:CAM_H, MAP_SIZE:] = draw_camera(reading, dets, camera, session.target.size)
        low_h = HEIGHT - CAM_H
        if session.tree.events is not None:
            ev_w = 300  # the DAVIS's 240 x 180 at 1.25x, the rest for the text
            frame[CAM_H:, MAP_SIZE : MAP_SIZE + ev_w] = draw_events(self.events, self.features, ev_w, low_h)
            frame[CAM_H:, MAP_SIZE + ev_w :] = draw_status(s, self.speedup, WIDTH - MAP_SIZE - ev_w, low_h)
        else:
            frame[CAM_H:, MAP_SIZE:] = draw_status(s, self.speedup, WIDTH - MAP_SIZE, low_h)
        return frame

    def on_tick(self, session) -> None:
        """Draw the frames due at the session's time (and a last one when the session has ended)."""
        self._traj.update(session.log)
        t = elapsed(session)
        if t + 1e-9 < self._next_t and not (session.done and self.frames):
            return
        frame = self.render(session)
        if t + 1e-9 < self._next_t:  # the last state of an ended session, between two frame times
            self._write(frame)
        while t + 1e-9 >= self._next_t:
            self._write(frame)
            self._next_t = self.frames * self.period

    def _write(self, frame: np.ndarray) -> None:
        if self._closed:
            raise VideoError(f"{self.path}: the video is closed")
        try:
            if self._gen is None:
                self._gen = _encoder(self.path, self.fps)
            self._gen.send(np.ascontiguousarray(frame))
        except OSError as exc:
            raise VideoError(f"{self.path}: the encoder failed ({exc})") from exc
        self.frames += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._gen is not None:
                self._gen.close()

    def summary(self) -> dict:
        """What the run's summary says of the video."""
        return {
            "video": {
                "file": self.path.name,
                "frames": self.frames,
                "fps": self.fps,
                "speedup": self.speedup,
                "size": [WIDTH, HEIGHT],
                "codec": "h264",
            }
        }


def _encoder(path: Path, fps: float):
    """A started imageio-ffmpeg writer of BGR frames into an H.264 MP4 (yuv420p: plays everywhere)."""
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    gen = imageio_ffmpeg.write_frames(
        str(path),
        (WIDTH, HEIGHT),
        pix_fmt_in="bgr24",
        fps=fps,
        codec="libx264",
        quality=None,
        macro_block_size=16,
        ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-crf", "26", "-movflags", "+faststart"],
    )
    gen.send(None)
    return gen
