"""Marker geometry: the square's object points, the shape of a detected quadrilateral, rotation distances."""

from __future__ import annotations

import math

import numpy as np


def square_object_points(marker_size: float) -> np.ndarray:
    """The marker's corners in its own frame, in the order SOLVEPNP_IPPE_SQUARE requires (= ArUco's TL TR BR BL)."""
    h = marker_size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


_NEXT, _PREV = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2])  # np.roll's indices, without its overhead


def quad_shape(corners: np.ndarray) -> tuple[float, float, float]:
    """(area px^2, shortest side px, largest |corner angle - 90| degrees) of a 4 x 2 quadrilateral (a corner
    with a zero-length side counts as 0 degrees). Scalar arithmetic: on four points numpy's overhead is 10x it."""
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2).tolist()
    area2 = sum(c[i][0] * c[(i + 1) % 4][1] - c[i][1] * c[(i + 1) % 4][0] for i in range(4))
    ex = [c[(i + 1) % 4][0] - c[i][0] for i in range(4)]
    ey = [c[(i + 1) % 4][1] - c[i][1] for i in range(4)]
    sides = [math.hypot(ex[i], ey[i]) for i in range(4)]
    worst = 0.0
    for i in range(4):  # at corner i: to the previous corner (-edge i-1) and to the next (edge i)
        den = sides[i - 1] * sides[i]
        cos = -(ex[i - 1] * ex[i] + ey[i - 1] * ey[i]) / den if den > 0 else 1.0
        if cos != cos:  # NaN from non-finite corners
            cos = 1.0
        worst = max(worst, abs(math.degrees(math.acos(min(1.0, max(-1.0, cos)))) - 90.0))
    return 0.5 * abs(area2), min(sides), worst


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotation matrices, degrees."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
