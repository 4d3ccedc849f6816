"""Feature detection (§3.2): Shi-Tomasi corners inside a border mask, a Canny edge map, and the edge pixels of a
square patch around each corner as its model points; corners with too few model points are dropped."""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from tracker.config import DetectionConfig


class Detection(NamedTuple):
    corners: np.ndarray  # K x 2 float64 (x, y) of the kept corners
    models: list[
        np.ndarray
    ]  # K arrays M_i x 2 float64: model points (edge pixels in the patch), image coordinates
    edges: np.ndarray  # H x W uint8 edge map (1 = edge pixel)
    all_corners: np.ndarray  # every Shi-Tomasi corner before the model-point outlier rejection
    gray: np.ndarray  # the grayscale frame the detection ran on


def to_gray(image: np.ndarray) -> np.ndarray:
    """Grayscale uint8 view of an intensity frame (gray, BGR or BGRA)."""
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    return image


def border_mask(shape: tuple[int, int], margin: int) -> np.ndarray:
    """255 inside the image except a ``margin``-pixel frame, so that patches stay inside the image."""
    h, w = shape
    mask = np.zeros((h, w), dtype=np.uint8)
    if h > 2 * margin and w > 2 * margin:
        mask[margin : h - margin, margin : w - margin] = 255
    return mask


def edge_map(gray: np.ndarray, cfg: DetectionConfig) -> np.ndarray:
    """Canny edges with hysteresis (§4.2.2), as a 0/1 map."""
    g = gray
    if cfg.blur_sigma > 0:
        g = cv2.GaussianBlur(gray, (0, 0), cfg.blur_sigma)
    return (cv2.Canny(g, cfg.canny_low, cfg.canny_high) > 0).astype(np.uint8)


def patch_points(binary: np.ndarray, center: np.ndarray, half: int) -> np.ndarray:
    """Pixel coordinates (x, y) of the nonzero pixels in the square patch of half-size ``half`` around ``center``."""
    cx, cy = int(round(center[0])), int(round(center[1]))
    h, w = binary.shape
    x0, x1 = max(cx - half, 0), min(cx + half + 1, w)
    y0, y1 = max(cy - half, 0), min(cy + half + 1, h)
    ys, xs = np.nonzero(binary[y0:y1, x0:x1])
    return np.column_stack([xs + x0, ys + y0]).astype(np.float64)


def subpixel_edge_points(gray: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Sub-pixel positions of edge pixels ``pts`` (N x 2 integer x, y): the parabolic peak of the gradient magnitude
    along the gradient direction, within half a pixel of the pixel centre."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return pts
    h, w = gray.shape
    xs, ys = pts[:, 0].astype(np.int64), pts[:, 1].astype(np.int64)
    x0, x1 = max(int(xs.min()) - 4, 0), min(int(xs.max()) + 5, w)  # margin: Sobel + remap stay exact
    y0, y1 = max(int(ys.min()) - 4, 0), min(int(ys.max()) + 5, h)
    g = gray[y0:y1, x0:x1].astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    lx, ly = xs - x0, ys - y0
    m0 = mag[ly, lx].astype(np.float64)
    dx = gx[ly, lx] / np.maximum(m0, 1e-9)
    dy = gy[ly, lx] / np.maximum(m0, 1e-9)
    map_x = np.stack([lx - dx, lx + dx]).astype(np.float32)
    map_y = np.stack([ly - dy, ly + dy]).astype(np.float32)
    side = cv2.remap(mag, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    mm, mp = side[0].astype(np.float64), side[1].astype(np.float64)
    den = mm - 2 * m0 + mp
    peak = den < -1e-9
    off = np.clip(np.where(peak, 0.5 * (mm - mp) / np.where(peak, den, 1.0), 0.0), -0.5, 0.5)
    return np.column_stack([xs + off * dx, ys + off * dy])


def detect_corners(gray: np.ndarray, cfg: DetectionConfig, margin: int) -> np.ndarray:
    """Shi-Tomasi corners (K x 2, x y) with a border mask of ``margin`` pixels."""
    pts = cv2.goodFeaturesToTrack(
        gray,
        maxCorners=cfg.max_corners,
        qualityLevel=cfg.quality_level,
        minDistance=cfg.min_distance,
        mask=border_mask(gray.shape, margin),
        blockSize=cfg.block_size,
        useHarrisDetector=False,
    )
    if pts is None:
        return np.zeros((0, 2))
    if cfg.min_eigen_ratio > 0:
        eig = cv2.cornerEigenValsAndVecs(gray, cfg.block_size, 3)
        ij = np.round(pts.reshape(-1, 2)).astype(int)
        lam = eig[ij[:, 1], ij[:, 0], :2]
        ratio = lam.min(axis=1) / np.maximum(lam.max(axis=1), 1e-12)
        pts = pts[ratio >= cfg.min_eigen_ratio]
        if not len(pts):
            return np.zeros((0, 2))
    if cfg.subpixel_corners:
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
        pts = cv2.cornerSubPix(gray, pts.astype(np.float32), (3, 3), (-1, -1), crit)
    return pts.reshape(-1, 2).astype(np.float64)


def detect_features(image: np.ndarray, cfg: DetectionConfig, border_margin: int = 0) -> Detection:
    """Algorithm 1, lines 1-4: corners, edges, model points per patch, outlier corners removed."""
    gray = to_gray(image)
    margin = cfg.half + 1 + border_margin
    corners = detect_corners(gray, cfg, margin)
    edges = edge_map(gray, cfg)
    keep, models = [], []
    for i, c in enumerate(corners):
        m = patch_points(edges, c, cfg.half)
        if len(m) >= cfg.min_model_points:
            keep.append(i)
            models.append(m)
    if cfg.subpixel_edges and models:  # one pass over the model points of every kept patch
        sizes = np.cumsum([len(m) for m in models])[:-1]
        models = np.split(subpixel_edge_points(gray, np.concatenate(models)), sizes)
    return Detection(corners[keep].reshape(-1, 2), models, edges, corners, gray)
