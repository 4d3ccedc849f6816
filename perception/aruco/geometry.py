"""Marker geometry: the square's object points, the shape of a detected quadrilateral, rotation distances."""

from __future__ import annotations

import numpy as np


def square_object_points(marker_size: float) -> np.ndarray:
    """The marker's corners in its own frame, in the order SOLVEPNP_IPPE_SQUARE requires (= ArUco's TL TR BR BL)."""
    h = marker_size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


_NEXT, _PREV = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2])  # np.roll's indices, without its overhead


def quad_shape(corners: np.ndarray) -> tuple[float, float, float]:
    """(area px^2, shortest side px, largest |corner angle - 90| degrees) of a 4 x 2 quadrilateral."""
    c = np.asarray(corners, dtype=np.float64)
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * abs(float(np.dot(x, y[_NEXT]) - np.dot(y, x[_NEXT])))
    edges = c[_NEXT] - c
    sides = np.sqrt(np.sum(edges * edges, axis=1))
    a, b = -edges[_PREV], edges  # at each corner: to the previous corner, to the next
    with np.errstate(invalid="ignore", divide="ignore"):
        cosang = np.sum(a * b, axis=1) / (sides[_PREV] * sides)
    ang = np.degrees(np.arccos(np.clip(np.nan_to_num(cosang, nan=1.0), -1.0, 1.0)))
    return area, float(sides.min()), float(np.max(np.abs(ang - 90.0)))


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotation matrices, degrees."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
