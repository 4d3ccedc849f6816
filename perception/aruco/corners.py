"""Corner refinement after OpenCV's: straight lines fitted to sub-pixel edge points of each side, intersected."""

from __future__ import annotations

import math

import cv2
import numpy as np

from perception.aruco.geometry import _NEXT
from perception.camera import CameraModel


def _edge_points(g: np.ndarray, c: np.ndarray, outward: np.ndarray, reach: float) -> list[np.ndarray]:
    """Sub-pixel points of the dark-to-light edge of each side i (corner i to corner i + 1, the middle 70 % of
    it): along its outward normal ``outward[i]``, where the intensity profile crosses halfway between its inner and
    outer ends. One remap for the four sides (per side it costs 10x the arithmetic)."""
    step = 0.25
    offs = np.arange(-reach, reach + 1e-9, step)
    bases, normals = [], []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        m = max(4, int(0.7 * float(np.linalg.norm(b - a))))
        bases.append(a + np.linspace(0.15, 0.85, m)[:, None] * (b - a))
        normals.append(np.broadcast_to(outward[i], (m, 2)))
    base, nrm = np.concatenate(bases), np.concatenate(normals)
    pts = (base[:, None, :] + offs[None, :, None] * nrm[:, None, :]).astype(np.float32)
    prof = cv2.remap(g, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lo, hi = prof[:, 0], prof[:, -1]
    mid = 0.5 * (lo + hi)
    above = prof >= mid[:, None]
    j = np.clip(np.argmax(above, axis=1), 1, len(offs) - 1)
    rows = np.arange(len(base))
    p0, p1 = prof[rows, j - 1], prof[rows, j]
    ok = (hi - lo > 10.0) & above[rows, j] & ~above[rows, j - 1]
    frac = (mid - p0) / np.maximum(p1 - p0, 1e-6)
    s = offs[j - 1] + np.clip(frac, 0.0, 1.0) * step
    found = base + s[:, None] * nrm
    split = np.cumsum([len(x) for x in bases])[:-1]
    return [f[k] for f, k in zip(np.split(found, split), np.split(ok, split))]


def _fit_line(pts: np.ndarray) -> np.ndarray | None:
    """Homogeneous line (a, b, c), a^2 + b^2 = 1, by total least squares with one round of outlier rejection."""
    for _ in range(2):
        if len(pts) < 3:
            return None
        mu = pts.mean(axis=0)
        d = pts - mu
        sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
        # the scatter's least direction (the line's normal), in closed form for a 2 x 2 symmetric matrix
        lam = 0.5 * (sxx + syy) - math.hypot(0.5 * (sxx - syy), sxy)
        v1, v2 = (sxy, lam - sxx), (lam - syy, sxy)
        v = v1 if v1[0] * v1[0] + v1[1] * v1[1] >= v2[0] * v2[0] + v2[1] * v2[1] else v2
        n = math.hypot(v[0], v[1])
        normal = np.array([v[0] / n, v[1] / n]) if n > 0 else np.array([1.0, 0.0])
        res = d @ normal
        scale = 1.4826 * np.median(np.abs(res))
        keep = np.abs(res) <= 3.0 * scale + 1e-12
        if keep.all():
            break
        pts = pts[keep]
    return np.array([normal[0], normal[1], -normal @ mu])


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
    lines = []
    for pts in _edge_points(g, c, outward, reach):
        if camera is not None and len(pts):
            pts = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
        line = _fit_line(pts)
        if line is None:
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
