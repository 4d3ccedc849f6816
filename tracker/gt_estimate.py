"""Ground-truth estimates of feature tracks from intensity frames (when no exact ground truth exists).

- :func:`estimate_gt_tracks_paper`: the paper's §3.5: Harris corners on the first frame, dilated (to bias the
  keypoints towards corners), turned into keypoints with SIFT descriptors; between consecutive frames the tracked
  features are matched to the new frame's Harris keypoints, a RANSAC homography is fitted to the matches, and the
  features are carried to the new frame by it (their descriptors are then recomputed there).
- :func:`estimate_gt_tracks_klt`: pyramidal Lucas-Kanade on the frames, as uzh-rpg/rpg_feature_tracking_analysis
  does (``config/KLT_params.yaml``: 21 x 21 window, one pyramid level);
- :func:`klt_tracks_from`: the same KLT started at the positions of given tracks (the protocol of
  rpg_feature_tracking_analysis), to score a tracker's own tracks.

Both return tracks as N x 4 arrays (id, t, x, y) at the frame times, like :mod:`tracker.tracks`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from tracker.errors import TrackerError


class GtEstimateError(TrackerError):
    """Bad frames or parameters for a ground-truth estimate."""


@dataclass(frozen=True)
class PaperGtConfig:
    harris_block: int = (
        2  # cv2.cornerHarris blockSize of OpenCV's Harris tutorial (the paper gives no values)
    )
    harris_ksize: int = 3  # Sobel aperture, same tutorial
    harris_k: float = 0.04  # Harris k, same tutorial
    harris_rel_threshold: float = 0.01  # keep dilated response > 0.01 * max (same tutorial)
    keypoint_size: float = 8.0  # px, SIFT descriptor support given to the corner keypoints
    ratio: float = 0.75  # Lowe's ratio test for "good matches" (Lowe, IJCV 2004)
    ransac_px: float = 3.0  # cv2.findHomography RANSAC reprojection threshold (OpenCV default)
    min_matches: int = 6  # fewer inlier matches: the homography is not trusted and tracking stops


@dataclass(frozen=True)
class KltConfig:
    window: int = 21  # rpg_feature_tracking_analysis config/KLT_params.yaml window_size
    levels: int = 1  # same file, num_pyramidal_layers
    max_corners: int = 100  # initial Shi-Tomasi corners when none are given (the paper's detector, §3.2)
    quality: float = 0.01
    min_distance: float = 7.0


def _check_frames(frames) -> list[tuple[float, np.ndarray]]:
    if len(frames) < 1:
        raise GtEstimateError("frames: need at least one (t, gray image) pair")
    out, shape, t_prev = [], None, -np.inf
    for i, fr in enumerate(frames):
        try:
            t, img = fr
        except (TypeError, ValueError):
            raise GtEstimateError(f"frames[{i}]: expected a (t, image) pair") from None
        img = np.asarray(img)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        if img.ndim != 2 or img.dtype != np.uint8:
            raise GtEstimateError(
                f"frames[{i}]: expected a gray uint8 image, got shape {img.shape} {img.dtype}"
            )
        if shape is not None and img.shape != shape:
            raise GtEstimateError(
                f"frames[{i}]: image shape {img.shape} differs from the first frame's {shape}"
            )
        if not float(t) > t_prev:
            raise GtEstimateError(f"frames[{i}]: time {t} is not after the previous frame's {t_prev}")
        shape, t_prev = img.shape, float(t)
        out.append((float(t), img))
    return out


def _inside(p: np.ndarray, shape) -> np.ndarray:
    h, w = shape
    return (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)


def harris_dilated_corners(gray: np.ndarray, cfg: PaperGtConfig = PaperGtConfig()) -> np.ndarray:
    """Harris response, dilated and thresholded; one corner (blob centroid) per connected blob. M x 2 (x, y)."""
    r = cv2.cornerHarris(np.float32(gray), cfg.harris_block, cfg.harris_ksize, cfg.harris_k)
    r = cv2.dilate(r, None)
    if r.max() <= 0:
        return np.zeros((0, 2))
    mask = (r > cfg.harris_rel_threshold * r.max()).astype(np.uint8)
    n, _, _, cent = cv2.connectedComponentsWithStats(mask)
    return cent[1:].astype(np.float64)


def _sift(sift, gray: np.ndarray, pts: np.ndarray, size: float):
    """SIFT descriptors at points; returns (indices of the points kept by OpenCV, descriptors)."""
    kps = [cv2.KeyPoint(float(x), float(y), size, -1, 0, 0, i) for i, (x, y) in enumerate(pts)]
    kps, desc = sift.compute(gray, kps)
    if desc is None or not kps:
        return np.zeros(0, int), np.zeros((0, 128), np.float32)
    return np.array([k.class_id for k in kps], int), desc


def estimate_gt_tracks_paper(
    frames: Sequence[tuple[float, np.ndarray]],
    cfg: PaperGtConfig = PaperGtConfig(),
    initial: np.ndarray | None = None,
) -> np.ndarray:
    """The paper's §3.5 ground-truth estimate: Harris corners of the first frame carried by SIFT + RANSAC homographies.

    ``initial`` (M x 2) replaces the first frame's Harris corners if given."""
    fr = _check_frames(frames)
    t0, g0 = fr[0]
    pts = (
        harris_dilated_corners(g0, cfg)
        if initial is None
        else np.array(initial, dtype=np.float64).reshape(-1, 2)
    )
    ids = np.arange(len(pts))
    alive = _inside(pts, g0.shape)
    rows = [np.column_stack([ids[alive], np.full(alive.sum(), t0), pts[alive]])]
    sift = cv2.SIFT_create()
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    keep, desc = _sift(sift, g0, pts, cfg.keypoint_size)
    for t, g in fr[1:]:
        if not alive.any():
            break
        cand = harris_dilated_corners(g, cfg)
        ckeep, cdesc = _sift(sift, g, cand, cfg.keypoint_size)
        sel = alive[keep]
        q_idx, q_desc = keep[sel], desc[sel]
        if len(q_idx) < 2 or len(ckeep) < 2:
            break
        good = [m for m, n in matcher.knnMatch(q_desc, cdesc, k=2) if m.distance < cfg.ratio * n.distance]
        if len(good) < cfg.min_matches:
            break
        src = pts[q_idx[[m.queryIdx for m in good]]]
        dst = cand[ckeep[[m.trainIdx for m in good]]]
        H, inl = cv2.findHomography(src, dst, cv2.RANSAC, cfg.ransac_px)
        if H is None or int(inl.sum()) < cfg.min_matches:
            break
        pts = cv2.perspectiveTransform(pts.reshape(-1, 1, 2), H).reshape(-1, 2)
        alive &= _inside(pts, g.shape)
        keep, desc = _sift(sift, g, pts, cfg.keypoint_size)
        rows.append(np.column_stack([ids[alive], np.full(alive.sum(), t), pts[alive]]))
    return np.concatenate(rows)


def estimate_gt_tracks_klt(
    frames: Sequence[tuple[float, np.ndarray]],
    cfg: KltConfig = KltConfig(),
    initial: np.ndarray | None = None,
) -> np.ndarray:
    """KLT (cv2.calcOpticalFlowPyrLK) from frame to frame; features from Shi-Tomasi on the first frame or ``initial``."""
    fr = _check_frames(frames)
    t0, g0 = fr[0]
    if initial is None:
        c = cv2.goodFeaturesToTrack(g0, cfg.max_corners, cfg.quality, cfg.min_distance)
        pts = np.zeros((0, 2)) if c is None else c.reshape(-1, 2).astype(np.float64)
    else:
        pts = np.array(initial, dtype=np.float64).reshape(-1, 2)
    ids = np.arange(len(pts))
    alive = _inside(pts, g0.shape)
    rows = [np.column_stack([ids[alive], np.full(alive.sum(), t0), pts[alive]])]
    prev = g0
    for t, g in fr[1:]:
        if not alive.any():
            break
        p = pts[alive].astype(np.float32).reshape(-1, 1, 2)
        new, status, _ = cv2.calcOpticalFlowPyrLK(
            prev, g, p, None, winSize=(cfg.window, cfg.window), maxLevel=cfg.levels
        )
        idx = np.flatnonzero(alive)
        pts[idx] = new.reshape(-1, 2)
        alive[idx] = status.reshape(-1) == 1
        alive &= _inside(pts, g.shape)
        rows.append(np.column_stack([ids[alive], np.full(alive.sum(), t), pts[alive]]))
        prev = g
    return np.concatenate(rows)


__all__ = [
    "GtEstimateError",
    "KltConfig",
    "PaperGtConfig",
    "estimate_gt_tracks_klt",
    "estimate_gt_tracks_paper",
    "harris_dilated_corners",
]


def klt_tracks_from(
    frames: Sequence[tuple[float, np.ndarray]],
    tracks: np.ndarray,
    cfg: KltConfig = KltConfig(),
    fb_max: float | None = None,
) -> np.ndarray:
    """KLT ground truth for given tracks (N x 4: id, t, x, y), as uzh-rpg/rpg_feature_tracking_analysis builds it
    for EKLT's evaluation (``big_pun/tracker_init.py``, type ``tracks``): each track's position is interpolated at
    the first frame at or after its start, and KLT follows that point from there, frame to frame, until it is lost.
    The reference track keeps the track's id, so it scores the tracking itself, not where the tracker chose its
    corners. A track that ends before that frame, or that KLT loses at once, has no reference. With ``fb_max`` (px),
    a reference track is kept only when KLT run back from its last frame returns within ``fb_max`` of where it
    started."""
    from tracker.tracks import split_tracks

    fr = _check_frames(frames)
    times = np.array([t for t, _ in fr])
    starts: dict[int, list[tuple[int, np.ndarray]]] = {}
    for tid, tr in split_tracks(np.asarray(tracks, dtype=np.float64).reshape(-1, 4)).items():
        j = int(np.searchsorted(times, tr[0, 0], side="left"))
        if j == len(fr) or times[j] > tr[-1, 0]:
            continue
        p = np.array([np.interp(times[j], tr[:, 0], tr[:, 1]), np.interp(times[j], tr[:, 0], tr[:, 2])])
        starts.setdefault(j, []).append((tid, p))
    rows = []
    for j, items in sorted(starts.items()):
        ids = np.array([i for i, _ in items], dtype=np.float64)
        fwd = split_tracks(estimate_gt_tracks_klt(fr[j:], cfg, initial=np.array([p for _, p in items])))
        keep = {k for k, t in fwd.items() if len(t) > 1}  # KLT lost at once: nothing to score against
        if fb_max is not None:
            by_end: dict[int, list[int]] = {}
            for k in keep:
                by_end.setdefault(len(fwd[k]), []).append(k)
            keep = set()
            for n, ks in by_end.items():
                back_frames = [(-t, g) for t, g in reversed(fr[j : j + n])]
                back = split_tracks(
                    estimate_gt_tracks_klt(back_frames, cfg, initial=np.array([fwd[k][-1, 1:] for k in ks]))
                )
                for m, k in enumerate(ks):
                    b = back.get(m)
                    if b is not None and len(b) == n and np.hypot(*(b[-1, 1:] - fwd[k][0, 1:])) < fb_max:
                        keep.add(k)
        for k in sorted(keep):
            t = fwd[k]
            rows.append(np.column_stack([np.full(len(t), ids[k]), t]))
    return np.concatenate(rows) if rows else np.zeros((0, 4))
