"""Pose refinement on the marker's own bit pattern: sub-pixel points on every black/white cell boundary.

Four corners of a 20-60 px square pin the tilt of a square-on marker only to several degrees; the ~25x more edge points
of the cell boundaries (quiet zone included) pin it to about one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numba import njit

from perception.aruco.dictionaries import generate_marker, marker_bits
from perception.aruco.geometry import _NEXT, square_object_points
from perception.camera import CameraModel


def pattern_edges(dictionary: str, marker_id: int, marker_size: float, border_bits: int = 1) -> np.ndarray:
    """The straight black/white boundaries of a marker's cell grid, quiet zone (white) included, one cell long each:
    N x 2 x 3 marker-frame end points (metres, z = 0), oriented so that black is on the left of a -> b seen with
    x right and y up (i.e. the right-hand normal of a -> b points into the white cell)."""
    bits = marker_bits(dictionary) + 2 * border_bits
    black = np.zeros((bits + 2, bits + 2), bool)  # with a one-cell white ring (the quiet zone)
    black[1:-1, 1:-1] = generate_marker(dictionary, marker_id, bits, border_bits) < 128  # one pixel per cell
    cell = marker_size / bits
    h = marker_size / 2.0

    def xy(row: int, col: int) -> list[float]:  # grid vertex (row, col) of the marker's own grid, 0..bits
        return [-h + col * cell, h - row * cell, 0.0]

    segs = []
    for r in range(bits + 1):  # horizontal line between grid rows r-1 and r (extended indices r, r+1)
        for c in range(bits):
            up, down = black[r, c + 1], black[r + 1, c + 1]
            if up != down:  # a -> b along +x; black above (left of +x with y up) or swap
                a, b = xy(r, c), xy(r, c + 1)
                segs.append((a, b) if up else (b, a))
    for c in range(bits + 1):  # vertical line between grid columns c-1 and c
        for r in range(bits):
            left, right = black[r + 1, c], black[r + 1, c + 1]
            if left != right:  # a -> b along -y (downwards); its left (x right, y up) is +x
                a, b = xy(r, c), xy(r + 1, c)
                segs.append((a, b) if right else (b, a))
    return np.array(segs, dtype=np.float64).reshape(-1, 2, 3)


def edge_continuations(edges: np.ndarray) -> np.ndarray:
    """N x 2 bools: whether segment i of :func:`pattern_edges` continues straight, with the same black side, past its
    start a (column 0) and its end b (column 1)."""
    key = np.round(edges[:, :, :2] * 1e6).astype(np.int64)
    d = key[:, 1] - key[:, 0]
    starts = {(tuple(k[0]), tuple(dd)) for k, dd in zip(key, d)}
    ends = {(tuple(k[1]), tuple(dd)) for k, dd in zip(key, d)}
    return np.array(
        [[(tuple(k[0]), tuple(dd)) in ends, (tuple(k[1]), tuple(dd)) in starts] for k, dd in zip(key, d)]
    )


def pattern_edge_points(
    gray: np.ndarray,
    corners: np.ndarray,
    edges: np.ndarray,
    bits: int,
    marker_size: float,
    min_cell_px: float = 2.5,
    max_per_cell: int = 6,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
    continuations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Sub-pixel points (N x 2 px) on the cell boundaries ``edges`` (:func:`pattern_edges`) and the index of the
    boundary of each, found along the boundaries' normals as ``project`` (marker-plane N x 2 metres -> N x 2 px, e.g.
    a pose through a distorting camera) predicts them, or, without it, the corners' homography; None when the cells
    along the shortest side are narrower than ``min_cell_px`` or fewer than 12 points are found. ``continuations``:
    :func:`edge_continuations` of ``edges`` when the caller keeps them (computed here otherwise)."""
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    sides = np.linalg.norm(c[_NEXT] - c, axis=1)
    cell_px = float(np.mean(sides)) / bits
    if float(sides.min()) / bits < min_cell_px:  # cells too narrow along the shortest side
        return None
    g = gray if gray.dtype == np.float32 else gray.astype(np.float32)

    def homography(XY: np.ndarray) -> np.ndarray:
        obj4 = square_object_points(marker_size)
        Hm = cv2.getPerspectiveTransform(obj4[:, :2].astype(np.float32), c.astype(np.float32))
        q = np.column_stack([XY, np.ones(len(XY))]) @ Hm.astype(np.float64).T
        return q[:, :2] / q[:, 2:3]

    img_of = project if project is not None else homography
    # profiles reach the centres of the two cells the boundary separates, where the intensity has settled: a step
    # edge integrated over pixels and interpolated bilinearly is not flat until up to 1.5 px from the edge
    reach = float(np.clip(0.5 * cell_px, 0.75, 3.0))
    # sample along each segment, stopping short of an end where the edge turns (blur bends the profile there);
    # where the same edge continues in the next cell, sample up to the end
    m = int(np.clip(0.8 * cell_px, 2, max_per_cell))
    margin = float(np.clip(1.5 / cell_px, 0.25, 0.45))
    cont = edge_continuations(edges) if continuations is None else continuations
    lo_f = np.where(cont[:, 0], 0.0, margin)
    hi_f = np.where(cont[:, 1], 1.0, 1.0 - margin)
    fr = lo_f[:, None] + (hi_f - lo_f)[:, None] * ((np.arange(m) + 0.5) / m)[None, :]  # S x m
    nst = int(np.ceil(2 * reach / 0.25))
    offs = np.linspace(-reach, reach, nst + 1)
    step = float(offs[1] - offs[0])
    S = len(edges)
    a_xy, b_xy = edges[:, 0, :2], edges[:, 1, :2]
    P = (a_xy[:, None, :] + fr[:, :, None] * (b_xy - a_xy)[:, None, :]).reshape(-1, 2)  # S*m marker points
    t_xy = np.repeat((b_xy - a_xy) / np.linalg.norm(b_xy - a_xy, axis=1, keepdims=True), m, axis=0)
    eps = 1e-4 * marker_size
    img3 = img_of(np.concatenate([P, P - eps * t_xy, P + eps * t_xy])).reshape(3, -1, 2)
    d = img3[2] - img3[1]  # the boundary's image direction at each sample (curved under distortion)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    nn = np.column_stack(
        [-d[:, 1], d[:, 0]]
    )  # image left of a -> b (y down): the white side (marker y up flips)
    base = np.ascontiguousarray(img3[0])
    mx, my = _profile_points(base, np.ascontiguousarray(nn), offs)
    prof = cv2.remap(g, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    s_off, ok = _step_offsets(prof, offs, step)
    found = base + s_off[:, None] * nn
    seg = np.repeat(np.arange(S), m)
    if int(ok.sum()) < 12:
        return None
    return found[ok], seg[ok]


@njit(cache=True)
def _profile_points(base, nn, offs):  # pragma: no cover - compiled
    """The remap maps (float32 x and y, N x O) of the profiles through each base point along its normal."""
    n, o = base.shape[0], offs.shape[0]
    mx = np.empty((n, o), np.float32)
    my = np.empty((n, o), np.float32)
    for i in range(n):
        for k in range(o):
            mx[i, k] = base[i, 0] + offs[k] * nn[i, 0]
            my[i, k] = base[i, 1] + offs[k] * nn[i, 1]
    return mx, my


@njit(cache=True)
def _step_offsets(prof, offs, step):  # pragma: no cover - compiled
    """Per profile (black to white): the offset of the edge where a step of the same area would be (first moment:
    unlike the half-way crossing of the interpolated profile, it does not depend on the edge's sub-pixel phase),
    and whether the profile is a clean step (contrast > 10 grey levels, crossing half-way once, upwards)."""
    n, o = prof.shape
    s_off = np.empty(n)
    ok = np.empty(n, np.bool_)
    for r in range(n):
        lo, hi = prof[r, 0], prof[r, o - 1]
        mid = 0.5 * (lo + hi)
        first, count = -1, 0
        for k in range(o):
            if prof[r, k] >= mid:
                count += 1
                if first < 0:
                    first = k
        j = min(max(first if first >= 0 else 0, 1), o - 1)
        ok[r] = hi - lo > 10.0 and prof[r, j] >= mid and not prof[r, j - 1] >= mid and count == o - j
        span = max(hi - lo, 1e-6)
        acc = 0.0
        for k in range(1, o - 1):
            acc += min(max((prof[r, k] - lo) / span, 0.0), 1.0)
        u0 = min(max((prof[r, 0] - lo) / span, 0.0), 1.0)
        u1 = min(max((prof[r, o - 1] - lo) / span, 0.0), 1.0)
        s_off[r] = offs[o - 1] - step * (acc + 0.5 * (u0 + u1))
    return s_off, ok


@njit(cache=True)
def _pattern_residuals(X, ends, und, seg, f):  # pragma: no cover - compiled
    """k x N point-to-boundary residuals (px) for k parameter vectors (rvec, tvec, growth): each boundary's end
    points ``ends`` (2 per boundary) projected to normalised coordinates, the line through them, and each
    undistorted point's signed distance to its boundary ``seg``, times the focal length, minus the growth. A
    numba kernel: the same arithmetic in numpy costs ~0.4 ms a call on 20-60 px markers in small-array overhead."""
    k, n, s = X.shape[0], und.shape[0], ends.shape[0] // 2
    out = np.empty((k, n))
    nrm = np.empty((s, 2))
    off = np.empty(s)
    for q in range(k):
        rx, ry, rz = X[q, 0], X[q, 1], X[q, 2]
        th = math.sqrt(rx * rx + ry * ry + rz * rz)
        R = np.eye(3)
        if th > 1e-15:
            ux, uy, uz = rx / th, ry / th, rz / th
            c, sn = math.cos(th), math.sin(th)
            C = 1.0 - c
            R[0, 0], R[0, 1], R[0, 2] = c + ux * ux * C, ux * uy * C - uz * sn, ux * uz * C + uy * sn
            R[1, 0], R[1, 1], R[1, 2] = uy * ux * C + uz * sn, c + uy * uy * C, uy * uz * C - ux * sn
            R[2, 0], R[2, 1], R[2, 2] = uz * ux * C - uy * sn, uz * uy * C + ux * sn, c + uz * uz * C
        for j in range(s):
            ab = np.empty((2, 2))
            for e in range(2):
                P = ends[2 * j + e]
                px = R[0, 0] * P[0] + R[0, 1] * P[1] + R[0, 2] * P[2] + X[q, 3]
                py = R[1, 0] * P[0] + R[1, 1] * P[1] + R[1, 2] * P[2] + X[q, 4]
                pz = R[2, 0] * P[0] + R[2, 1] * P[1] + R[2, 2] * P[2] + X[q, 5]
                ab[e, 0], ab[e, 1] = px / pz, py / pz
            dx, dy = ab[1, 0] - ab[0, 0], ab[1, 1] - ab[0, 1]
            ln = max(math.hypot(dx, dy), 1e-12)
            nrm[j, 0], nrm[j, 1] = -dy / ln, dx / ln
            off[j] = nrm[j, 0] * ab[0, 0] + nrm[j, 1] * ab[0, 1]
        for i in range(n):
            j = seg[i]
            out[q, i] = f * (und[i, 0] * nrm[j, 0] + und[i, 1] * nrm[j, 1] - off[j]) - X[q, 6]
    return out


def refine_pose_by_pattern(
    points: np.ndarray,
    seg: np.ndarray,
    edges: np.ndarray,
    camera: CameraModel,
    rvec: np.ndarray,
    tvec: np.ndarray,
    iterations: int = 6,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Pose (rvec, tvec) refined from ``rvec``/``tvec`` by robust Gauss-Newton on the distances of the edge points
    (:func:`pattern_edge_points`) to their projected boundaries, with one more unknown: the apparent growth of
    the black cells (px). Returns (rvec, tvec, RMS point-to-line residual px) or None."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    f = float(camera.K[0, 0])
    und = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2).astype(np.float64)
    seg = np.ascontiguousarray(seg, dtype=np.int64)
    ends = np.ascontiguousarray(edges[:, :, :3].reshape(-1, 3))  # boundaries' end points

    def residuals(X: np.ndarray) -> np.ndarray:
        """Residuals (k x N px) for k parameter vectors at once (the finite-difference Jacobian in one pass)."""
        return _pattern_residuals(np.ascontiguousarray(X), ends, und, seg, f)

    # x: rvec, tvec, and the apparent growth of the black cells (px, towards white: blur, gamma, texture filtering)
    x = np.concatenate([np.asarray(rvec, float).reshape(3), np.asarray(tvec, float).reshape(3), [0.0]])
    w = np.ones(len(pts))
    for it in range(iterations):
        h = np.full(7, 1e-6)
        h[3:6] *= max(abs(x[5]), 1e-3)
        rr = residuals(np.vstack([x, x + np.diag(h)]))
        r = rr[0]
        J = ((rr[1:] - r) / h[:, None]).T
        if it >= 1:  # Huber weights after the first step
            scale = max(1.4826 * float(np.median(np.abs(r))), 0.05)
            w = np.minimum(1.0, 2.5 * scale / np.maximum(np.abs(r), 1e-12))
        Jw = J * w[:, None]
        try:
            step_x = np.linalg.solve(Jw.T @ J + 1e-9 * np.eye(7), -(Jw.T @ r))
        except np.linalg.LinAlgError:
            return None
        x = x + step_x
        if np.abs(step_x[:3]).max() < 1e-5:  # 0.0006 deg: converged (3-4 iterations from IPPE)
            break
    r = residuals(x[None])[0]
    if not np.all(np.isfinite(x)):
        return None
    return x[:3].copy(), x[3:6].copy(), float(np.sqrt(np.mean(r**2)))
