"""Log-odds occupancy grid from 2-D lidar scans, with inflation for planning.

Cells are indexed ``grid[row, col]`` with ``col = floor((x - origin_x) / resolution)`` and
``row = floor((y - origin_y) / resolution)`` (row 0 at the bottom, like ROS ``nav_msgs/OccupancyGrid``).
Each scan is ray cast from the sensor with Bresenham's line (numba): cells crossed by a beam get the free
update, the end cell of a beam that hit something gets the occupied update. Beams that return nothing
(``inf``) clear free space up to ``max_free_range``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np
from scipy import ndimage

from perception.errors import PerceptionError

UNKNOWN, FREE, OCCUPIED = -1, 0, 100  # nav_msgs/OccupancyGrid values


class MapError(PerceptionError):
    """Bad map input (shape, file, key)."""


def _logit(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


@dataclass(frozen=True)
class GridConfig:
    """Occupancy grid parameters."""

    resolution: float = 0.05  # m per cell; gmapping / slam_toolbox default
    p_hit: float = 0.7  # OctoMap default sensor model (prob_hit)
    p_miss: float = 0.4  # OctoMap default (prob_miss)
    p_min: float = 0.12  # OctoMap clamping thresholds
    p_max: float = 0.97
    free_below: float = 0.45  # a cell with p < 0.45 is free, p > 0.55 occupied, else unknown
    occupied_above: float = 0.55
    max_free_range: float = (
        3.0  # m cleared along a beam without return (explore_lite/costmap raytrace_range-like)
    )
    robot_radius: float = 0.178  # m, Kobuki base radius
    inflation_margin: float = 0.07  # m, added to the robot radius for planning clearance


class GridGeometry(NamedTuple):
    origin: tuple[float, float]  # world (x, y) of the lower-left corner of cell (0, 0)
    resolution: float
    shape: tuple[int, int]  # (rows, cols)


@numba.njit(cache=True)
def _raycast(logodds, r0, c0, rows_end, cols_end, hit, l_free, l_occ, l_min, l_max):  # pragma: no cover
    n_rows, n_cols = logodds.shape
    for k in range(rows_end.shape[0]):
        r1 = rows_end[k]
        c1 = cols_end[k]
        dr = abs(r1 - r0)
        dc = abs(c1 - c0)
        sr = 1 if r1 > r0 else -1
        sc = 1 if c1 > c0 else -1
        err = dc - dr
        r = r0
        c = c0
        while not (r == r1 and c == c1):
            if 0 <= r < n_rows and 0 <= c < n_cols:
                v = logodds[r, c] + l_free
                logodds[r, c] = l_min if v < l_min else v
            e2 = 2 * err
            if e2 > -dr:
                err -= dr
                c += sc
            if e2 < dc:
                err += dc
                r += sr
        if 0 <= r1 < n_rows and 0 <= c1 < n_cols:
            if hit[k]:
                v = logodds[r1, c1] + l_occ
                logodds[r1, c1] = l_max if v > l_max else v
            else:
                v = logodds[r1, c1] + l_free
                logodds[r1, c1] = l_min if v < l_min else v


class OccupancyGrid:
    """A fixed-size log-odds occupancy grid."""

    def __init__(self, origin: tuple[float, float], shape: tuple[int, int], config: GridConfig | None = None):
        self.config = config or GridConfig()
        if self.config.resolution <= 0:
            raise MapError(f"GridConfig.resolution must be > 0, got {self.config.resolution}")
        if len(shape) != 2 or min(shape) <= 0:
            raise MapError(f"grid shape must be two positive integers, got {shape}")
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(self.config.resolution)
        self.logodds = np.zeros((int(shape[0]), int(shape[1])), dtype=np.float32)
        c = self.config
        self._l = (_logit(c.p_miss), _logit(c.p_hit), _logit(c.p_min), _logit(c.p_max))
        self._l_free_thr = _logit(c.free_below)
        self._l_occ_thr = _logit(c.occupied_above)

    @classmethod
    def around(
        cls, bounds: tuple[float, float, float, float], config: GridConfig | None = None, pad: float = 1.0
    ):
        """A grid covering ``bounds`` = (xmin, ymin, xmax, ymax) plus ``pad`` metres on each side."""
        cfg = config or GridConfig()
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        if xmax <= xmin or ymax <= ymin:
            raise MapError(f"bounds must be (xmin, ymin, xmax, ymax) with max > min, got {bounds}")
        cols = int(np.ceil((xmax - xmin + 2 * pad) / cfg.resolution))
        rows = int(np.ceil((ymax - ymin + 2 * pad) / cfg.resolution))
        return cls((xmin - pad, ymin - pad), (rows, cols), cfg)

    @property
    def geometry(self) -> GridGeometry:
        return GridGeometry(self.origin, self.resolution, self.logodds.shape)

    # --- coordinates -------------------------------------------------------------------------------
    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """N x 2 world points -> N x 2 integer (row, col); may lie outside the grid."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=1)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """N x 2 (row, col) -> N x 2 world (x, y) of the cell centres."""
        rc = np.atleast_2d(np.asarray(rc, dtype=np.float64))
        x = self.origin[0] + (rc[:, 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[:, 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        rc = np.atleast_2d(rc)
        return (
            (rc[:, 0] >= 0)
            & (rc[:, 0] < self.logodds.shape[0])
            & (rc[:, 1] >= 0)
            & (rc[:, 1] < self.logodds.shape[1])
        )

    # --- update ------------------------------------------------------------------------------------
    def clear(self) -> None:
        """Every cell back to unknown (log-odds 0), in place (a rebuild from corrected poses starts here)."""
        self.logodds[:] = 0.0

    def integrate_scan(
        self,
        sensor_pose: tuple[float, float, float],
        angles: np.ndarray,
        ranges: np.ndarray,
        range_max: float,
        range_min: float = 0.0,
    ) -> None:
        """Ray cast one scan taken from ``sensor_pose`` = (x, y, yaw) of the lidar in the map frame."""
        angles = np.asarray(angles, dtype=np.float64)
        ranges = np.asarray(ranges, dtype=np.float64)
        if angles.shape != ranges.shape or angles.ndim != 1:
            raise MapError(f"angles {angles.shape} and ranges {ranges.shape} must be equal 1-D arrays")
        x, y, yaw = (float(v) for v in sensor_pose)
        hit = np.isfinite(ranges) & (ranges < range_max) & (ranges >= range_min)
        # +inf / >= range_max: nothing within range (clear free space); -inf or < range_min: too close, skipped
        valid = hit | (ranges >= range_max)
        r = np.where(hit, ranges, min(self.config.max_free_range, range_max))[valid]
        a = angles[valid] + yaw
        ends = np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=1)
        rc_end = self.world_to_cell(ends)
        r0, c0 = self.world_to_cell([[x, y]])[0]
        l_free, l_occ, l_min, l_max = self._l
        _raycast(
            self.logodds,
            int(r0),
            int(c0),
            rc_end[:, 0].copy(),
            rc_end[:, 1].copy(),
            hit[valid].copy(),
            np.float32(l_free),
            np.float32(l_occ),
            np.float32(l_min),
            np.float32(l_max),
        )

    # --- queries -----------------------------------------------------------------------------------
    def probabilities(self) -> np.ndarray:
        return 1.0 / (1.0 + np.exp(-self.logodds.astype(np.float64)))

    def occupied(self) -> np.ndarray:
        return self.logodds > self._l_occ_thr

    def free(self) -> np.ndarray:
        return self.logodds < self._l_free_thr

    def unknown(self) -> np.ndarray:
        return ~(self.occupied() | self.free())

    def ternary(self) -> np.ndarray:
        """int8 grid with UNKNOWN (-1), FREE (0), OCCUPIED (100)."""
        out = np.full(self.logodds.shape, UNKNOWN, dtype=np.int8)
        out[self.free()] = FREE
        out[self.occupied()] = OCCUPIED
        return out

    def obstacle_distance(self) -> np.ndarray:
        """Distance (m) of every cell to the nearest occupied cell (large where there is none)."""
        occ = self.occupied()
        if not occ.any():
            return np.full(occ.shape, 1e6)
        return ndimage.distance_transform_edt(~occ) * self.resolution

    def inflated(self, radius: float | None = None) -> np.ndarray:
        """Cells closer than ``radius`` (default robot radius + margin) to an obstacle."""
        if radius is None:
            radius = self.config.robot_radius + self.config.inflation_margin
        return self.obstacle_distance() <= radius

    def explored_area(self) -> float:
        """Known (free or occupied) area in m^2."""
        return float((~self.unknown()).sum()) * self.resolution**2

    # --- I/O ---------------------------------------------------------------------------------------
    def save_npz(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            logodds=self.logodds,
            ternary=self.ternary(),
            origin=np.asarray(self.origin),
            resolution=np.asarray(self.resolution),
        )

    @classmethod
    def load_npz(cls, path: str | Path, config: GridConfig | None = None) -> OccupancyGrid:
        try:
            data = np.load(path)
        except (OSError, ValueError) as exc:
            raise MapError(f"{path}: not a readable .npz map ({exc})") from exc
        for key in ("logodds", "origin", "resolution"):
            if key not in data:
                raise MapError(f"{path}: missing key {key!r} (expected logodds, origin, resolution)")
        cfg = config or GridConfig()
        from dataclasses import replace

        cfg = replace(cfg, resolution=float(data["resolution"]))
        grid = cls(tuple(data["origin"]), data["logodds"].shape, cfg)
        grid.logodds[:] = data["logodds"]
        return grid

    def to_image(self) -> np.ndarray:
        """Grey uint8 image, top row = largest y: white free, black occupied, grey unknown."""
        img = np.full(self.logodds.shape, 128, dtype=np.uint8)
        img[self.free()] = 255
        img[self.occupied()] = 0
        return img[::-1].copy()

    def save_png(self, path: str | Path) -> None:
        import cv2

        if not cv2.imwrite(str(path), self.to_image()):
            raise MapError(f"{path}: could not write the PNG")
