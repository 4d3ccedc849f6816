"""Corner refinement after OpenCV's: straight lines fitted to sub-pixel edge points of each side, intersected."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

from perception.aruco.geometry import _NEXT
from perception.camera import CameraModel


@njit(cache=True)
def _side_samples(c, outward, offs):  # pragma: no cover - compiled
    """Profile sample points (N x O x 2, float32) across the middle 70 % of each side i (corner i to i + 1) along
    its outward normal, with their base points (N x 2), normals (N x 2) and sides (N): max(4, 0.7 x length) per
    side."""
    ms = np.empty(4, np.int64)
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        ms[i] = max(4, int(0.7 * math.hypot(b[0] - a[0], b[1] - a[1])))
    n = int(ms.sum())
    base = np.empty((n, 2))
    nrm = np.empty((n, 2))
    side = np.empty(n, np.int64)
    pts = np.empty((n, offs.shape[0], 2), np.float32)
    k = 0
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        m = ms[i]
        for q in range(m):
            t = 0.15 + 0.7 * q / (m - 1)  # np.linspace(0.15, 0.85, m)
            base[k, 0] = a[0] + t * (b[0] - a[0])
            base[k, 1] = a[1] + t * (b[1] - a[1])
            nrm[k, 0], nrm[k, 1] = outward[i, 0], outward[i, 1]
            side[k] = i
            for o in range(offs.shape[0]):
                pts[k, o, 0] = base[k, 0] + offs[o] * nrm[k, 0]
                pts[k, o, 1] = base[k, 1] + offs[o] * nrm[k, 1]
            k += 1
    return base, nrm, side, pts


@njit(cache=True)
def _crossings(prof, offs, step):  # pragma: no cover - compiled
    """Per profile (dark inside to light outside): the offset where it first crosses halfway between its ends,
    interpolated linearly, and whether that is a clean crossing (contrast > 10, below before, above at)."""
    n, o = prof.shape
    s = np.empty(n)
    ok = np.empty(n, np.bool_)
    for r in range(n):
        lo, hi = prof[r, 0], prof[r, o - 1]
        mid = 0.5 * (lo + hi)
        j = o - 1
        for q in range(o):
            if prof[r, q] >= mid:
                j = q
                break
        else:
            j = 0  # argmax of an all-False row
        j = min(max(j, 1), o - 1)
        p0, p1 = prof[r, j - 1], prof[r, j]
        ok[r] = (hi - lo > 10.0) and p1 >= mid and not p0 >= mid
        frac = (mid - p0) / max(p1 - p0, 1e-6)
        s[r] = offs[j - 1] + min(max(frac, 0.0), 1.0) * step
    return s, ok


def _edge_points(g: np.ndarray, c: np.ndarray, outward: np.ndarray, reach: float):
    """Sub-pixel points of the dark-to-light edge of each side i (corner i to corner i + 1, the middle 70 % of
    it): along its outward normal ``outward[i]``, where the intensity profile crosses halfway between its inner and
    outer ends; (N x 2 points, N sides). One remap for the four sides (per side it costs 10x the arithmetic)."""
    step = 0.25
    offs = np.arange(-reach, reach + 1e-9, step)
    base, nrm, side, pts = _side_samples(c, outward, offs)
    prof = cv2.remap(g, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    s, ok = _crossings(prof, offs, step)
    found = base + s[:, None] * nrm
    return found[ok], side[ok]


@njit(cache=True)
def _fit_line(pts):  # pragma: no cover - compiled
    """Homogeneous line (a, b, c), a^2 + b^2 = 1, by total least squares with one round of outlier rejection;
    all NaN when fewer than 3 points are left."""
    out = np.full(3, np.nan)
    nx, ny, mux, muy = 1.0, 0.0, 0.0, 0.0
    for _ in range(2):
        n = pts.shape[0]
        if n < 3:
            return out
        mux, muy = pts[:, 0].mean(), pts[:, 1].mean()
        dx, dy = pts[:, 0] - mux, pts[:, 1] - muy
        sxx, syy, sxy = (dx * dx).sum(), (dy * dy).sum(), (dx * dy).sum()
        # the scatter's least direction (the line's normal), in closed form for a 2 x 2 symmetric matrix
        lam = 0.5 * (sxx + syy) - math.hypot(0.5 * (sxx - syy), sxy)
        v1x, v1y, v2x, v2y = sxy, lam - sxx, lam - syy, sxy
        vx, vy = (v1x, v1y) if v1x * v1x + v1y * v1y >= v2x * v2x + v2y * v2y else (v2x, v2y)
        nv = math.hypot(vx, vy)
        nx, ny = (vx / nv, vy / nv) if nv > 0 else (1.0, 0.0)
        res = np.abs(dx * nx + dy * ny)
        keep = res <= 3.0 * 1.4826 * np.median(res) + 1e-12
        if keep.all():
            break
        pts = pts[keep]
    out[0], out[1], out[2] = nx, ny, -(nx * mux + ny * muy)
    return out


def refine_corners_by_edges(
    gray: np.ndarray, corners: np.ndarray, bits: int, camera: CameraModel | None = None
) -> np.ndarray:
    """Corners as intersections of lines fitted to the four sides' sub-pixel edge points. With a camera model the
    lines are fitted in undistorted normalised coordinates (sides are straight there). Returns the input corners
    when the fit fails or moves a corner further than a module."""
    g = gray if gray.dtype == np.float32 else gray.astype(np.float32)
    c = np.asarray(corners, dtype=np.float64)
    module = float(np.mean(np.linalg.norm(c[_NEXT] - c, axis=1))) / bits
    reach = float(np.clip(0.45 * module, 0.75, 3.0))  # stay within the one-module black border
    centre = c.mean(axis=0)
    outward = np.empty((4, 2))
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        n = np.array([-d[1], d[0]])
        outward[i] = -n if np.dot(n, 0.5 * (a + b) - centre) < 0 else n
    pts, side = _edge_points(g, c, outward, reach)
    if camera is not None and len(pts):
        if np.any(camera.dist):
            pts = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
        else:  # no distortion: K's inverse alone
            pts = np.column_stack([pts, np.ones(len(pts))]) @ np.linalg.inv(camera.K)[:2].T
    lines = []
    for i in range(4):
        line = _fit_line(np.ascontiguousarray(pts[side == i]))
        if not np.isfinite(line[0]):
            return c
        lines.append(line)
    out = np.empty((4, 2))
    for i in range(4):
        a, b = lines[i - 1], lines[i]  # their intersection: the cross product (np.cross costs 10x this)
        p = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
        if abs(p[2]) < 1e-12:
            return c
        out[i] = p[:2] / p[2]
    if camera is not None:
        out = camera.project(np.column_stack([out, np.ones(4)]))
    if not np.all(np.isfinite(out)) or np.max(np.linalg.norm(out - c, axis=1)) > max(1.5, module):
        return c
    return out
