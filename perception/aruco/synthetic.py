"""Synthetic views of a marker with exact geometry, for tests and benchmarks."""

from __future__ import annotations

import cv2
import numpy as np

from perception.aruco.dictionaries import generate_marker, marker_bits


def render_marker_view(
    dictionary: str,
    marker_id: int,
    marker_size: float,
    K: np.ndarray,
    T_cam_marker: np.ndarray,
    width: int,
    height: int,
    *,
    dist: np.ndarray | None = None,
    supersample: int = 4,
    px_per_module: int = 24,
    quiet_zone_modules: float = 2.0,
    background: int = 110,
) -> np.ndarray:
    """Synthetic gray view of a marker (black square ``marker_size`` metres, white quiet zone, grey elsewhere) seen
    from ``T_cam_marker`` through ``K`` (and OpenCV distortion ``dist``), area-averaged over ``supersample``^2
    samples per pixel. Exact geometry, for tests and benchmarks."""
    bits = marker_bits(dictionary) + 2
    n = bits * px_per_module
    q = round(quiet_zone_modules * px_per_module)
    tex = np.full((n + 2 * q, n + 2 * q), 255, np.uint8)
    tex[q : q + n, q : q + n] = generate_marker(dictionary, marker_id, n)
    s = marker_size / n  # metres per texture pixel; texture pixel centres at integers
    # marker plane (X right, Y up, metres) -> texture pixel
    X_to_tex = np.array([[1 / s, 0, q - 0.5 + n / 2], [0, -1 / s, q - 0.5 + n / 2], [0, 0, 1]])
    f = int(supersample)
    Kh = np.array(K, dtype=np.float64).copy()
    Kh[0, 0] *= f
    Kh[1, 1] *= f
    Kh[0, 1] *= f
    Kh[0, 2] = f * (Kh[0, 2] + 0.5) - 0.5
    Kh[1, 2] = f * (Kh[1, 2] + 0.5) - 0.5
    R, t = np.asarray(T_cam_marker)[:3, :3], np.asarray(T_cam_marker)[:3, 3]
    size = (width * f, height * f)
    if dist is None or not np.any(dist):
        H = Kh @ np.column_stack([R[:, 0], R[:, 1], t]) @ np.linalg.inv(X_to_tex)  # texture -> image
        hi = cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR, borderValue=background)
    else:
        u, v = np.meshgrid(np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64))
        pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        xy = cv2.undistortPoints(pix, Kh, np.asarray(dist, dtype=np.float64)).reshape(-1, 2)
        rays = np.column_stack([xy, np.ones(len(xy))])
        normal = R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (normal @ t) / (rays @ normal)
        P = rays * depth[:, None] - t  # camera-frame offset from the marker centre
        XY = P @ R[:, :2]
        tx = XY @ X_to_tex[:2, :2].T + X_to_tex[:2, 2]
        tx[~(depth > 0)] = -1e6
        mx = tx[:, 0].reshape(size[1], size[0]).astype(np.float32)
        my = tx[:, 1].reshape(size[1], size[0]).astype(np.float32)
        hi = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    return cv2.resize(hi, (width, height), interpolation=cv2.INTER_AREA) if f > 1 else hi
