"""The event-ICP tracker as an online perception module of the robot, with ground truth from the rendered depth.

:class:`EventFeatureTracker` takes DAVIS packets as the sensor delivers them (anything with the fields of
``sim.davis.DavisReading``: ``t``, ``t_start``, ``t_events``, ``events``, ``aps_frame``, ``depth``, ``T_world_cam``,
``pose_times``, ``poses``): APS frames go to the tracker's frame source, from which it takes the frames it needs for
(re)initialisation (§3.4: frames are obtained as required), and the events go to :meth:`tracker.pipeline.Tracker.step`
in the chunks they came in.

Ground truth for robot-mounted tracking: when the tracker adopts a corner detected on an APS frame, the corner is
back-projected with that frame's rendered depth and true camera pose to a 3-D point, which is reprojected with the
true poses of the later samples; the ground-truth track ends when the point leaves the image, goes behind the camera
or is hidden (the APS depth in front of it). Corners on a depth edge (silhouettes, T-junctions of an edge passing in
front of another: no single 3-D point) or on the far background get no ground truth and are not scored.
:meth:`EventFeatureTracker.metrics` scores the tracks with :func:`tracker.metrics.evaluate_tracks`.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from perception.errors import PerceptionError
from perception.event_overlay import EventOverlay
from tracker.config import TrackerConfig, apply_overrides, preset
from tracker.metrics import MetricsError, evaluate_tracks
from tracker.pipeline import ArrayFrame, FrameResult, Tracker


class EventFeaturesError(PerceptionError):
    """Bad configuration or input of the event feature tracker."""


@dataclass(frozen=True)
class EventFeaturesConfig:
    preset: str = "default"  # tracker.config preset
    # dotted tracker keys -> values, applied after the preset. The simulated rooms are flat-shaded: Shi-Tomasi's
    # relative threshold then also picks points on straight edges, which slide along the edge, and the eigenvalue-
    # ratio test keeps corners only; low-contrast corners (the floor's checker) get few events per bin, and a feature
    # may go 10 event frames without enough data points. Measured on the default world's mission (seed 0, 35 s,
    # docs/event_camera.md): preset "default" te_5 1.49 px / age_5 0.26; + eigen ratio 0.87 / 0.37; + 10 starved
    # frames 1.29 / 0.60.
    overrides: tuple[tuple[str, Any], ...] = (
        ("detection.min_eigen_ratio", 0.2),
        ("tracking.max_starved_frames", 10),
    )
    gt_step: float = 0.005  # s between ground-truth samples (taken at the DAVIS's rendered samples)
    depth_window: int = 3  # px: half size of the window around a corner whose rendered depth is looked at
    max_depth_step: float = 0.05  # relative depth jump between neighbouring pixels that makes a depth edge
    # share of the window the near surface may fill at a corner on a depth edge, whose 3-D point is then taken on
    # the near surface; 1: all such corners (convex outline vertices fill ~1/3, T-junctions ~1/2, concave ~2/3)
    max_near_fraction: float = 1.0
    # m: a corner gets no ground truth when any pixel within depth_window of it is farther (or background)
    max_depth: float = 12.0
    occlusion_margin: float = 0.1  # relative: a gt point is hidden when the APS depth is this much nearer
    border: float = (
        2.0  # px: gt tracks end this close to the image edge (tracker.config default edge_distance)
    )
    max_frames: int = 60  # APS frames kept for (re)initialisation (3 s at 20 Hz)
    pose_history: float = 5.0  # s of true poses kept for the ground truth of features adopted late
    overlay_frames: int = 400  # overlay frames kept (decimated in time when more come)
    overlay_events: int = 4000  # events drawn per overlay frame at most

    def __post_init__(self) -> None:
        for name in (
            "gt_step",
            "max_depth_step",
            "max_near_fraction",
            "max_depth",
            "occlusion_margin",
            "pose_history",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise EventFeaturesError(f"EventFeaturesConfig.{name} must be a positive number, got {v!r}")
        if self.depth_window < 0 or self.border < 0:
            raise EventFeaturesError(
                f"EventFeaturesConfig: depth_window and border must be >= 0, got {self.depth_window}, {self.border}"
            )
        if self.max_frames < 2 or self.overlay_frames < 2:
            raise EventFeaturesError("EventFeaturesConfig: max_frames and overlay_frames must be >= 2")

    def tracker_config(self) -> TrackerConfig:
        return apply_overrides(preset(self.preset), dict(self.overrides))


class LiveTracks(NamedTuple):
    """The tracker's features after the latest event frame (what the blackboard gets)."""

    t: float  # s, time of the latest event frame
    ids: np.ndarray  # (K,) feature ids
    positions: np.ndarray  # K x 2 pixels
    n_events: int  # events processed so far
    reinitialisations: int


class _Frame(NamedTuple):
    t: float
    image: np.ndarray
    depth: np.ndarray | None
    T_world_cam: np.ndarray


class RecentFrames:
    """A frame source over the latest APS frames (a bounded window). Each frame is offered for detection once: the
    same image gives the same detection, so a frame whose detection was skipped is not detected on again."""

    def __init__(self, maxlen: int) -> None:
        self._frames: deque[_Frame] = deque(maxlen=maxlen)
        self._served = -np.inf  # time of the latest frame handed out

    @property
    def latest_t(self) -> float | None:
        return self._frames[-1].t if self._frames else None

    def add(self, frame: _Frame) -> None:
        if self._frames and frame.t <= self._frames[-1].t:
            raise EventFeaturesError(
                f"APS frame at t={frame.t} s is not after the previous one (t={self._frames[-1].t} s)"
            )
        self._frames.append(frame)

    def at(self, t: float) -> _Frame | None:
        for f in reversed(self._frames):
            if abs(f.t - t) < 1e-9:
                return f
        return None

    def _serve(self, f: _Frame | None) -> ArrayFrame | None:
        if f is None:
            return None
        self._served = f.t
        return ArrayFrame(f.t, f.image)

    def closest(self, t: float) -> ArrayFrame | None:
        fresh = [f for f in self._frames if f.t > self._served]
        return self._serve(min(fresh, key=lambda f: abs(f.t - t)) if fresh else None)

    def next_after(self, t: float) -> ArrayFrame | None:
        t = max(t, self._served)
        return self._serve(next((f for f in self._frames if f.t > t), None))


class EventFeatureTracker:
    """The tracker fed online from DAVIS packets, with reprojection ground truth and metrics."""

    def __init__(
        self, K: np.ndarray, sensor_size: tuple[int, int], config: EventFeaturesConfig | None = None
    ) -> None:
        self.config = config or EventFeaturesConfig()
        self.K = np.asarray(K, dtype=np.float64)
        if self.K.shape != (3, 3):
            raise EventFeaturesError(f"K must be a 3 x 3 intrinsic matrix, got shape {self.K.shape}")
        self.sensor_size = (int(sensor_size[0]), int(sensor_size[1]))
        self.tracker_config = self.config.tracker_config()
        self.frames = RecentFrames(self.config.max_frames)
        self.tracker = Tracker(self.tracker_config, self.sensor_size, self.frames)
        self._inits_seen = 0
        self._ids_seen = 0  # features with id below this have been looked at for ground truth
        self._poses_t: deque[float] = deque()
        self._poses: deque[np.ndarray] = deque()
        self._gt_ids: list[int] = []  # features whose ground-truth 3-D point is still visible
        self._gt_X: list[np.ndarray] = []  # those points (world)
        self._gt_t = -np.inf  # time of the latest ground-truth sample
        self._gt_rows: list[np.ndarray] = []
        self._gt_latest: dict[int, np.ndarray] = {}  # latest gt position of each live gt point
        self.no_gt = {"depth_edge": 0, "far": 0, "no_frame": 0}
        self.silhouette_corners = 0  # corners on a convex outline vertex (3-D point on the near surface)
        self.gt_ended = {"left_image": 0, "hidden": 0}
        self.live = LiveTracks(0.0, np.zeros(0, np.int64), np.zeros((0, 2)), 0, 0)
        self.processing_s = 0.0  # wall time in Tracker.step
        # CPU time of the process during Tracker.step (its helper threads included; other jobs on a shared
        # machine inflate the wall time, not this)
        self.processing_cpu_s = 0.0
        self.gt_s = 0.0  # wall time of the ground-truth bookkeeping (evaluation only)
        self.sim_span_s = 0.0  # sim time covered by the packets processed
        self.events = 0
        self.packets = 0
        self.aps_frames_dropped = 0  # APS frames whose stamp is not after the previous frame's
        self.overlay = EventOverlay(self.config.overlay_frames, self.config.overlay_events)
        self._ev_since_frame: list[np.ndarray] = []

    # ---------------------------------------------------------------------------------------------- online
    def process(self, packet) -> list[FrameResult]:
        """Feed one DAVIS packet; returns the event frames it completed."""
        t0 = time.perf_counter()
        aps = packet.aps_frame
        if aps is not None and self.frames.latest_t is not None and float(packet.t) <= self.frames.latest_t:
            aps = None  # a repeated or out-of-order stamp (a bridge resending a frame): dropped, counted
            self.aps_frames_dropped += 1
        if aps is not None:
            self.frames.add(_Frame(float(packet.t), aps, packet.depth, packet.T_world_cam))
        self._add_poses(packet.pose_times, packet.poses)
        self.gt_s += time.perf_counter() - t0
        t1, c1 = time.perf_counter(), time.process_time()
        results = self.tracker.step(packet.events)
        self.processing_s += time.perf_counter() - t1
        self.processing_cpu_s += time.process_time() - c1
        self.events += int(packet.events.size)
        self.packets += 1
        self.sim_span_s += float(getattr(packet, "t_events", packet.t) - packet.t_start)
        t2 = time.perf_counter()
        if self.tracker.stats.initialisations != self._inits_seen:
            self._inits_seen = self.tracker.stats.initialisations
            self._adopt_ground_truth()
        self._advance_ground_truth(float(packet.t))
        if packet.depth is not None:
            self._hide_occluded(packet)
        if results:
            r = results[-1]
            self.live = LiveTracks(
                float(r.frame.t),
                r.ids,
                r.positions,
                self.tracker.stats.events,
                max(self.tracker.stats.initialisations - 1, 0),
            )
        self._keep_overlay(packet, aps)
        self.gt_s += time.perf_counter() - t2
        return results

    # ---------------------------------------------------------------------------------------------- ground truth
    def _add_poses(self, times, poses) -> None:
        for t, T in zip(np.asarray(times, dtype=np.float64), np.asarray(poses, dtype=np.float64)):
            if self._poses_t and t <= self._poses_t[-1]:
                continue
            self._poses_t.append(float(t))
            self._poses.append(T)
        while self._poses_t and self._poses_t[-1] - self._poses_t[0] > self.config.pose_history:
            self._poses_t.popleft()
            self._poses.popleft()

    def _project(self, T_world_cam: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pc = (X - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = pc[:, :2] / z[:, None] * self.K[[0, 1], [0, 1]] + self.K[[0, 1], [2, 2]]
        return uv, z

    def _inside(self, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
        b = self.config.border
        w, h = self.sensor_size
        return (
            (z > 0.05) & (uv[:, 0] >= b) & (uv[:, 0] <= w - 1 - b) & (uv[:, 1] >= b) & (uv[:, 1] <= h - 1 - b)
        )

    def _adopt_ground_truth(self) -> None:
        """3-D points of the features adopted since the last look, and their gt up to the latest gt sample."""
        tr = self.tracker.tracks
        new = tr[tr[:, 0] >= self._ids_seen]
        if not len(new):
            return
        self._ids_seen = int(new[:, 0].max()) + 1
        ids, first = np.unique(new[:, 0], return_index=True)
        c = self.config
        Kinv = np.linalg.inv(self.K)
        for fid, i in zip(ids.astype(int), first):
            t0, x, y = new[i, 1], new[i, 2], new[i, 3]
            frame = self.frames.at(t0)
            if frame is None or frame.depth is None:
                self.no_gt["no_frame"] += 1
                continue
            d = self._corner_depth(frame.depth, x, y)
            if d is None:
                continue
            X = frame.T_world_cam[:3, :3] @ (d * (Kinv @ [x, y, 1.0]))
            X = X + frame.T_world_cam[:3, 3]
            # its track from the frame's time up to the latest common gt sample, then with the others
            # the tracker also reports the feature at the event frame that triggered the detection, whose time
            # may lie before the frame's: the gt starts there too (pose of the nearest rendered sample)
            t_first = float(new[new[:, 0] == fid, 1].min())
            early = [(t_first, self._nearest_pose(t_first))] if t_first < t0 - 1e-9 else []
            samples = (
                early
                + [(t0, frame.T_world_cam)]
                + [
                    (t, T)
                    for t, T in zip(self._poses_t, self._poses)
                    if t0 + c.gt_step - 1e-9 <= t <= self._gt_t
                ]
            )
            rows = []
            alive = True
            for t, T in samples:
                if rows and t < rows[-1][1] + c.gt_step - 1e-9:
                    continue
                uv, z = self._project(T, X[None, :])
                if not self._inside(uv, z)[0]:
                    alive = False
                    self.gt_ended["left_image"] += 1
                    break
                rows.append((fid, t, uv[0, 0], uv[0, 1]))
            if rows:
                self._gt_rows.append(np.asarray(rows, dtype=np.float64))
            if alive:
                self._gt_ids.append(fid)
                self._gt_X.append(X)
                self._gt_latest[fid] = np.asarray(rows[-1][2:]) if rows else np.array([x, y])

    def _nearest_pose(self, t: float) -> np.ndarray:
        times = np.asarray(self._poses_t)
        if not len(times):
            raise EventFeaturesError("no camera pose received before the first feature")
        return self._poses[int(np.argmin(np.abs(times - t)))]

    def _corner_depth(self, depth: np.ndarray, x: float, y: float) -> float | None:
        """Depth of the 3-D point under a corner, or None (counted in ``no_gt``) when it has none.

        On a depth edge (a jump between neighbouring pixels of the window) the corner belongs to the occluding
        outline when the near surface fills at most ``max_near_fraction`` of the window (a convex vertex of a
        silhouette, whose 3-D point is on the near surface); a larger share means an edge passing in front of another
        (a T-junction) or a concave outline, which is no point of the scene."""
        c, r = self.config, self.config.depth_window
        w, h = self.sensor_size
        u, v = int(round(x)), int(round(y))
        win = np.asarray(
            depth[max(v - r, 0) : min(v + r + 1, h), max(u - r, 0) : min(u + r + 1, w)], np.float64
        )
        d_min, d_max = float(np.min(win)), float(np.max(win))
        if not np.isfinite(d_max) or d_max > c.max_depth or d_min <= 0:
            self.no_gt["far"] += 1
            return None
        jump = max(
            float(np.abs(np.diff(win, axis=0)).max(initial=0.0)),
            float(np.abs(np.diff(win, axis=1)).max(initial=0.0)),
        )
        if jump <= c.max_depth_step * d_min:
            return float(depth[v, u])
        near = win < 0.5 * (d_min + d_max)
        if near.mean() > c.max_near_fraction:
            self.no_gt["depth_edge"] += 1
            return None
        self.silhouette_corners += 1
        return float(np.median(win[near]))

    def _advance_ground_truth(self, t_now: float) -> None:
        """Project the live gt points at the new pose samples (at least gt_step apart)."""
        step = self.config.gt_step
        fresh = []
        for t, T in zip(reversed(self._poses_t), reversed(self._poses)):
            if t <= self._gt_t:
                break
            fresh.append((t, T))
        for t, T in reversed(fresh):
            if t < self._gt_t + step - 1e-9 or t > t_now:
                continue
            self._gt_t = t
            if not self._gt_ids:
                continue
            X = np.asarray(self._gt_X)
            uv, z = self._project(T, X)
            ins = self._inside(uv, z)
            ids = np.asarray(self._gt_ids)
            self._gt_rows.append(np.column_stack([ids[ins], np.full(ins.sum(), t), uv[ins]]))
            for f, p in zip(ids[ins], uv[ins]):
                self._gt_latest[int(f)] = p
            if not ins.all():
                self._drop_gt(~ins, "left_image")

    def _drop_gt(self, mask: np.ndarray, why: str) -> None:
        for f in np.asarray(self._gt_ids)[mask]:
            self._gt_latest.pop(int(f), None)
        keep = ~mask
        self._gt_ids = [f for f, k in zip(self._gt_ids, keep) if k]
        self._gt_X = [x for x, k in zip(self._gt_X, keep) if k]
        self.gt_ended[why] += int(mask.sum())

    def _hide_occluded(self, packet) -> None:
        """End the gt of points that something nearer hides in this APS frame's depth."""
        if not self._gt_ids:
            return
        uv, z = self._project(packet.T_world_cam, np.asarray(self._gt_X))
        w, h = self.sensor_size
        hidden = np.zeros(len(z), bool)
        for k, ((u, v), zi) in enumerate(zip(uv, z)):
            if not (np.isfinite(u) and np.isfinite(v)) or zi <= 0:
                continue
            ui, vi = int(round(u)), int(round(v))
            win = packet.depth[max(vi - 1, 0) : min(vi + 2, h), max(ui - 1, 0) : min(ui + 2, w)]
            hidden[k] = win.size > 0 and float(np.median(win)) < zi * (1.0 - self.config.occlusion_margin)
        if hidden.any():
            self._drop_gt(hidden, "hidden")

    @property
    def gt_tracks(self) -> np.ndarray:
        """Ground-truth tracks so far: N x 4 (id, t, x, y), ids those of the tracked features."""
        return np.concatenate(self._gt_rows) if self._gt_rows else np.zeros((0, 4))

    @property
    def tracks(self) -> np.ndarray:
        return self.tracker.tracks

    # ---------------------------------------------------------------------------------------------- results
    def metrics(self) -> dict:
        """te_5, age_5 and the other tracking metrics against the reprojection ground truth, with throughput (wall
        and CPU time); ``keeps_up``: the tracker's CPU time is below the sim time of the events it processed."""
        self.tracker.flush()
        stats = self.tracker.stats.to_dict()
        sim = self.sim_span_s
        out: dict[str, Any] = {
            "events": self.events,
            "packets": self.packets,
            "aps_frames_dropped": self.aps_frames_dropped,
            "sim_time_of_events_s": round(self.sim_span_s, 4),
            "processing_time_s": round(self.processing_s, 4),
            "processing_cpu_s": round(self.processing_cpu_s, 4),
            "ground_truth_time_s": round(self.gt_s, 4),
            "events_per_second": self.events / self.processing_s if self.processing_s > 0 else None,
            "events_per_cpu_second": self.events / self.processing_cpu_s
            if self.processing_cpu_s > 0
            else None,
            "event_rate_hz": self.events / sim if sim > 0 else None,
            "tracker_load": self.processing_s / sim if sim > 0 else None,  # wall / sim
            "tracker_load_cpu": self.processing_cpu_s / sim if sim > 0 else None,
            # on CPU time: the wall time of a machine shared with other jobs says little about the tracker
            "keeps_up": bool(self.processing_cpu_s < sim) if sim > 0 else None,
            "features_without_gt": dict(self.no_gt),
            "silhouette_corners": self.silhouette_corners,
            "gt_tracks_ended": dict(self.gt_ended),
            "tracker": {
                k: stats[k] for k in ("event_frames", "initialisations", "reinitialisations", "dropped")
            },
            "features_total": stats["features_total"],
            "te_5": None,
            "age_5": None,
        }
        gt, est = self.gt_tracks, self.tracks
        if len(gt) and len(est):
            try:
                res = evaluate_tracks(est, gt, radius=1.0)
            except MetricsError as exc:
                out["metrics_error"] = str(exc)
            else:
                s = res.summary()
                out.update(
                    {k: s[k] for k in s if k in ("te_5", "age_5", "age_5_abs_s", "n_matched", "n_estimated")}
                )
                out["inliers_5"] = float(res.inliers[int(np.flatnonzero(np.isclose(res.thresholds, 5))[0])])
                out["expected_age"] = s.get("expected_age")
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}

    def write_tracks(self, folder: str | Path) -> list[Path]:
        """``tracks.txt`` and ``gt_tracks.txt`` (id t x y, the layout of ``eventbot-track eval``)."""
        from tracker.tracks import write_tracks

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = [folder / "tracks.txt", folder / "gt_tracks.txt"]
        write_tracks(out[0], self.tracks)
        write_tracks(out[1], self.gt_tracks)
        return out

    # ---------------------------------------------------------------------------------------------- overlay
    def _keep_overlay(self, packet, aps: np.ndarray | None) -> None:
        if packet.events.size:
            self._ev_since_frame.append(packet.events)
        if aps is None:
            return
        ev = np.concatenate(self._ev_since_frame) if self._ev_since_frame else packet.events[:0]
        self._ev_since_frame = []
        live = set(self.live.ids.tolist())
        gt = [self._gt_latest[i] for i in sorted(self._gt_latest) if i in live]
        self.overlay.add(packet.t, aps, ev, self.live.ids, self.live.positions, gt)

    def write_overlay(self, folder: str | Path, scale: int = 3, trail: int = 8) -> list[Path]:
        """Overlay video (events red/blue, tracks green with trails, ground truth yellow) and three stills."""
        return self.overlay.write(folder, scale, trail)


__all__ = ["EventFeatureTracker", "EventFeaturesConfig", "EventFeaturesError", "LiveTracks", "RecentFrames"]
