"""Frames built from the events themselves, for (re)initialising features on sensors without intensity frames.

The paper detects features on the DAVIS's intensity (APS) frames (§3.4). A Prophesee or DVXplorer sensor has none,
so with ``init.source: events`` the tracker is handed candidate frames every ``init.period`` seconds, each built from
the events *before* its time (so the tracker never looks ahead):

- ``accumulate``: events per pixel over the last ``init.window`` seconds (or the last ``init.window_events``
  events), either polarity, scaled so the 99th percentile of active pixels is white;
- ``time_surface``: ``exp(-(t - t_last) / init.tau)`` of each pixel's latest event (1 where an event just fired).

Optionally blurred by a Gaussian of ``init.blur_sigma`` px. Corners are Shi-Tomasi corners of the built image, as on
intensity frames (§3.2). On a line image of events these sit off the true corner (0.8 px on synthetic shapes_6dof,
against 0.2 px on intensity frames): Shi-Tomasi answers inside the angle the two lines make, and the lines lag the
motion by half the window. With ``init.corners: lines`` (default) each corner is refined instead
(:func:`refine_corner_lines`): two straight arms are fitted to the fired pixels around it, each as a line moving along
its normal (position against the pixels' mean event time), and the corner is where the two lines cross,
``init.corner_extrapolation`` of the way from the events' mean time to the frame time; a corner without two such arms
(a curve, a line end, noise) is dropped. The model points of each patch are, with ``init.model: events`` (default), the
pixels that fired in the window: an edge shows in the events as a thin line, and Canny on it (``init.model: edges``)
gives two contours, one each side. Frames are built lazily, when the tracker loads one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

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


LINE_RADIUS = 8.0  # px: events this far from a corner are fitted as its two arms
LINE_INNER = 2.0  # px: nearer than this the arms cannot be told apart; left out
LINE_TOLERANCE = 1.2  # px from an arm's line at which a pixel still belongs to it
LINE_MIN_PIXELS = 5  # fired pixels an arm needs
LINE_MIN_ANGLE = 25.0  # degrees between the arms (below: one direction only, no corner)
LINE_MAX_SHIFT = 2.0  # px a refined corner may lie from its Shi-Tomasi corner
LINE_ITERATIONS = 3


def pixel_events(
    events: np.ndarray, sensor_size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels that fired: (N x 2 float x y, N event counts, N mean event times)."""
    w, h = sensor_size
    idx = events["y"].astype(np.int64) * w + events["x"]
    cnt = np.bincount(idx, minlength=w * h)
    tsum = np.bincount(idx, events["t"], minlength=w * h)
    nz = np.flatnonzero(cnt)
    pts = np.column_stack([nz % w, nz // w]).astype(np.float64)
    return pts, cnt[nz].astype(np.float64), tsum[nz] / cnt[nz]


class DenseEvents(NamedTuple):
    """Events per pixel (H x W float64) and the sum of their times relative to ``t_ref`` (H x W float64)."""

    counts: np.ndarray
    tsum: np.ndarray
    t_ref: float


def dense_events(events: np.ndarray, sensor_size: tuple[int, int], t_ref: float = 0.0) -> DenseEvents:
    w, h = sensor_size
    idx = events["y"].astype(np.int64) * w + events["x"]
    cnt = np.bincount(idx, minlength=w * h).astype(np.float64).reshape(h, w)
    tsum = np.bincount(idx, events["t"] - t_ref, minlength=w * h).reshape(h, w)  # relative: well scaled
    return DenseEvents(cnt, tsum, float(t_ref))


def centre_line_points(
    events: np.ndarray | None,
    sensor_size: tuple[int, int],
    t_frame: float,
    extrapolation: float = 0.5,
    where: np.ndarray | None = None,
    dense: DenseEvents | None = None,
) -> np.ndarray:
    """Model points from the events (``init.model: centre_line``): each pixel that fired, moved across its band of
    events onto the band's centre line and on along the band's normal to the frame time (N x 2, sub-pixel x y).

    A moving edge fires a band of pixels one or two pixels wide, jagged, and behind the edge by half the window. Over
    the 5 x 5 pixels around each fired pixel (weighted by their events): the normal ``n`` is the direction of least
    spread, the pixel moves by ``n . (mean - p)`` onto the centre line, and by ``extrapolation * s * (t_frame -
    mean time)`` along ``n``, ``s`` the normal speed fitted to the pixels' positions against their mean event times
    (the same half speed as :func:`refine_corner_lines`: the window's ends inflate the fit), at most LINE_MAX_SHIFT
    px. A pixel with fewer than three fired neighbours stays where it is. ``where`` (H x W bool): only the fired
    pixels there (the patches of the corners) are computed and returned. ``dense``: :func:`dense_events` of the
    events, if already at hand (then ``events`` is not read)."""
    w, h = sensor_size
    if dense is None:
        dense = dense_events(events, sensor_size, t_frame)
    cnt = dense.counts
    fired = cnt > 0
    # mean event time of each pixel, relative to the frame time
    tm = np.divide(dense.tsum, cnt, out=np.zeros((h, w)), where=fired) + (dense.t_ref - t_frame)
    ys, xs = np.nonzero(fired if where is None else fired & where)
    if not len(xs):
        return np.zeros((0, 2))
    m = {k: np.zeros(len(xs)) for k in ("w", "x", "y", "xx", "yy", "xy", "t", "tt", "xt", "yt", "n")}
    for dy in range(-2, 3):  # moments of the 5 x 5 neighbourhood about each pixel (none beyond the image)
        qy = ys + dy
        in_y = (qy >= 0) & (qy < h)
        qy = np.clip(qy, 0, h - 1)
        for dx in range(-2, 3):
            qx = xs + dx
            inside = in_y & (qx >= 0) & (qx < w)
            qx = np.clip(qx, 0, w - 1)
            c = np.where(inside, cnt[qy, qx], 0.0)
            t = tm[qy, qx]
            ct = c * t
            m["w"] += c
            m["n"] += c > 0
            m["x"] += c * dx
            m["y"] += c * dy
            m["xx"] += c * (dx * dx)
            m["yy"] += c * (dy * dy)
            m["xy"] += c * (dx * dy)
            m["t"] += ct
            m["tt"] += ct * t
            m["xt"] += ct * dx
            m["yt"] += ct * dy
    wsum = m["w"]
    mx, my, mt = m["x"] / wsum, m["y"] / wsum, m["t"] / wsum
    cxx, cyy, cxy = m["xx"] / wsum - mx * mx, m["yy"] / wsum - my * my, m["xy"] / wsum - mx * my
    theta = 0.5 * np.arctan2(2 * cxy, cxx - cyy)  # direction of the larger eigenvector of the spread
    nx, ny = -np.sin(theta), np.cos(theta)  # the normal: the smaller one
    var_t = m["tt"] / wsum - mt * mt
    cov_nt = nx * (m["xt"] / wsum - mx * mt) + ny * (m["yt"] / wsum - my * mt)
    speed = np.where(var_t > 1e-18, cov_nt / np.maximum(var_t, 1e-18), 0.0)  # px/s along n
    shift = np.clip(extrapolation * speed * (0.0 - mt), -LINE_MAX_SHIFT, LINE_MAX_SHIFT)
    along = np.where(m["n"] >= 3, nx * mx + ny * my + shift, 0.0)
    return np.column_stack([xs + along * nx, ys + along * ny])


_PREV_BIN = (np.arange(36) - 1) % 36
_NEXT_BIN = (np.arange(36) + 1) % 36


def _arm_directions(rel: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The two strongest directions (unit vectors) of the pixels around a corner, from a weighted histogram of their
    angles (10 degree bins, smoothed), at least LINE_MIN_ANGLE apart; None when the second is weak (< 0.3 of the
    first) or missing."""
    nb = 36
    theta = np.arctan2(rel[:, 1], rel[:, 0]) % (2 * np.pi)
    hist = np.bincount(np.minimum((theta / (2 * np.pi) * nb).astype(np.int64), nb - 1), weight, minlength=nb)
    hist = hist + 0.5 * (hist[_PREV_BIN] + hist[_NEXT_BIN])  # circular smoothing
    order = np.argsort(-hist, kind="stable")
    first = order[0]
    for b in order[1:]:
        sep = abs((b - first + nb / 2) % nb - nb / 2) * 360.0 / nb
        if sep >= max(LINE_MIN_ANGLE, 30.0):
            if hist[b] < 0.3 * hist[first]:
                return None
            a1, a2 = (first + 0.5) * 2 * np.pi / nb, (b + 0.5) * 2 * np.pi / nb
            return np.array([np.cos(a1), np.sin(a1)]), np.array([np.cos(a2), np.sin(a2)])
    return None


def refine_corner_lines(
    corner: np.ndarray,
    pts: np.ndarray,
    counts: np.ndarray,
    times: np.ndarray,
    t_frame: float,
    extrapolation: float = 0.5,
) -> np.ndarray | None:
    """A corner of an event image refined to the crossing of two straight arms, or None where it has not two.

    ``pts`` / ``counts`` / ``times``: the fired pixels near ``corner`` (:func:`pixel_events`). Each arm is the pixels
    within LINE_TOLERANCE px of a ray from the current corner estimate, LINE_INNER..LINE_RADIUS px out; its line
    (normal ``n``) is fitted to them weighted by their counts, and its offset along ``n`` is fitted against their mean
    event times, ``n . p = d + s (t - t_frame)``, so that the line can be placed at any time. The corner is where the
    two lines cross at ``extrapolation`` of the way from the arm's mean event time to ``t_frame`` (0: the lines through
    the events, as they lie on the image; 1: extrapolated to the frame time). Refined LINE_ITERATIONS times from the
    Shi-Tomasi corner; None if an arm has fewer than LINE_MIN_PIXELS pixels, the arms are closer than LINE_MIN_ANGLE
    degrees, or the corner moves more than LINE_MAX_SHIFT px."""
    c0 = np.asarray(corner, dtype=np.float64)
    rel = pts - c0
    dist = np.hypot(rel[:, 0], rel[:, 1])
    ring = (dist > LINE_INNER) & (dist <= LINE_RADIUS)
    if ring.sum() < 2 * LINE_MIN_PIXELS:  # too few events to tell: the corner as Shi-Tomasi found it
        return c0.copy()
    dirs = _arm_directions(rel[ring], counts[ring])
    if dirs is None:
        return None
    dirs = list(dirs)
    v = c0
    cos_min = np.cos(np.deg2rad(LINE_MIN_ANGLE))
    for it in range(LINE_ITERATIONS):
        rel = pts - v
        normals, offsets = [], []
        for k, d in enumerate(dirs):
            along = rel @ d
            perp = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0])
            sel = (along > 0.5 * LINE_INNER) & (along <= LINE_RADIUS) & (perp <= LINE_TOLERANCE)
            if (
                sel.sum() < LINE_MIN_PIXELS
            ):  # first pass: an arm too sparse to tell, the corner as it was found
                return c0.copy() if it == 0 else None
            p, w, t = pts[sel], counts[sel], times[sel]
            mean = (p * w[:, None]).sum(0) / w.sum()
            q = p - mean
            cxx, cyy, cxy = (w * q[:, 0] ** 2).sum(), (w * q[:, 1] ** 2).sum(), (w * q[:, 0] * q[:, 1]).sum()
            theta = 0.5 * np.arctan2(2 * cxy, cxx - cyy)  # the line's direction: the larger spread
            d_new, n = np.array([np.cos(theta), np.sin(theta)]), np.array([-np.sin(theta), np.cos(theta)])
            dirs[k] = d_new if d_new @ d >= 0 else -d_new
            off = float(n @ mean)
            tau = t - t_frame
            tau_mean = float((tau * w).sum() / w.sum())
            var = float((w * (tau - tau_mean) ** 2).sum())
            if extrapolation > 0 and var > 0:
                speed = float((w * (tau - tau_mean) * (p @ n - off)).sum()) / var  # px/s along n
                off -= (
                    extrapolation * speed * tau_mean
                )  # the line moved on from its mean time to the frame time
            normals.append(n)
            offsets.append(off)
        if abs(dirs[0] @ dirs[1]) > cos_min:
            return None
        v = np.linalg.solve(np.array(normals), np.array(offsets))
        if np.hypot(*(v - c0)) > LINE_MAX_SHIFT:
            return None
    return v


def refine_corners(
    corners: np.ndarray,
    events: np.ndarray | None,
    sensor_size: tuple[int, int],
    t_frame: float,
    extrapolation: float,
    limit: int | None = None,
    dense: DenseEvents | None = None,
) -> np.ndarray:
    """:func:`refine_corner_lines` for each corner (K x 2) in order: the refined corners, the others dropped; at most
    ``limit`` of them (the corners after the ``limit``-th refined one are not tried). ``dense``: :func:`dense_events`
    of the events, if already at hand (then ``events`` is not read)."""
    w, h = sensor_size
    if dense is None:
        dense = dense_events(events, sensor_size, t_frame)
    cnt, tsum = dense.counts, dense.tsum
    t_rel = t_frame - dense.t_ref
    out: list[np.ndarray] = []
    r = LINE_RADIUS + LINE_MAX_SHIFT + 1
    for c in np.asarray(corners, dtype=np.float64).reshape(-1, 2):
        if limit is not None and len(out) >= limit:
            break
        # the fired pixels within r px (each axis) of the corner, read from a crop of the count image
        x0, x1 = max(int(np.ceil(c[0] - r)), 0), min(int(np.floor(c[0] + r)) + 1, w)
        y0, y1 = max(int(np.ceil(c[1] - r)), 0), min(int(np.floor(c[1] + r)) + 1, h)
        ys, xs = np.nonzero(cnt[y0:y1, x0:x1])
        ys, xs = ys + y0, xs + x0
        n = cnt[ys, xs]
        pts = np.column_stack([xs, ys]).astype(np.float64)
        v = refine_corner_lines(c, pts, n, tsum[ys, xs] / n, t_rel, extrapolation)
        if v is not None:
            out.append(v)
    return np.array(out, dtype=np.float64).reshape(-1, 2)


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
        """Features on this frame: Shi-Tomasi corners of the built image (§3.2), refined on two fitted arms with
        ``init.corners: lines``, and as each patch's model points the fired pixels moved onto the centre lines of
        their bands (``init.model: centre_line``), the fired pixels as they are (``events``) or Canny edges of the
        built image, as for APS frames (``edges``)."""
        if self.cfg.model == "edges":
            det = detect_features(image, cfg, border_margin)
            if self.cfg.corners != "lines":
                return det
            corners = self._refine(det.all_corners, dense_events(self.window(), self.sensor_size, self.t))
            keep, models = [], []
            for i, c in enumerate(corners):
                m = patch_points(det.edges, c, cfg.half)
                if len(m) >= cfg.min_model_points:
                    keep.append(i)
                    models.append(m)
            return Detection(corners[keep].reshape(-1, 2), models, det.edges, det.all_corners, det.gray)
        gray = to_gray(image)
        dense = dense_events(self.window(), self.sensor_size, self.t)  # once for corners and model points
        if self.cfg.corners == "lines":  # candidates beyond max_corners stand in for the corners dropped
            more = replace(cfg, max_corners=cfg.max_corners * self.cfg.corner_candidates)
            corners = self._refine(
                detect_corners(gray, more, cfg.half + 1 + border_margin), dense, cfg.max_corners
            )
        else:
            corners = detect_corners(gray, cfg, cfg.half + 1 + border_margin)
        fired = (dense.counts > 0).astype(np.uint8)
        if self.cfg.model == "centre_line":
            where = np.zeros(fired.shape, bool)
            for c in corners:
                cx, cy = int(round(c[0])), int(round(c[1]))
                where[
                    max(cy - cfg.half, 0) : cy + cfg.half + 1, max(cx - cfg.half, 0) : cx + cfg.half + 1
                ] = True
            pts = centre_line_points(
                None, self.sensor_size, self.t, self.cfg.corner_extrapolation, where, dense
            )
        keep, models = [], []
        for i, c in enumerate(corners):
            if self.cfg.model == "centre_line":
                lim = cfg.half + 0.5  # the patch of patch_points, to sub-pixel positions
                m = pts[(np.abs(pts[:, 0] - round(c[0])) <= lim) & (np.abs(pts[:, 1] - round(c[1])) <= lim)]
            else:
                m = patch_points(fired, c, cfg.half)
            if len(m) >= cfg.min_model_points:
                keep.append(i)
                models.append(m)
        return Detection(corners[keep].reshape(-1, 2), models, fired, corners, gray)

    def _refine(self, corners: np.ndarray, dense: DenseEvents, limit: int | None = None) -> np.ndarray:
        return refine_corners(
            corners, None, self.sensor_size, self.t, self.cfg.corner_extrapolation, limit, dense
        )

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


__all__ = [
    "DenseEvents",
    "EventBuiltFrame",
    "accumulate_image",
    "centre_line_points",
    "dense_events",
    "event_count_image",
    "event_frames",
    "pixel_events",
    "refine_corner_lines",
    "refine_corners",
    "time_surface_image",
]
