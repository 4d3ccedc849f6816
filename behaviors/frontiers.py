"""Frontier search in the manner of explore_lite.

Breadth-first search from the robot cell through navigable free cells; a frontier cell is an unknown cell
next to a reached free cell; frontier cells are clustered (8-connected), clusters shorter than a minimum
size are dropped, and each cluster is ranked by ``potential_scale * distance - gain_scale * size``
(explore_lite's cost without the orientation term). The goal of a frontier is the reached free cell next to
it that lies closest to its centroid, so every goal is reachable. Goals near blacklisted points are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class FrontierConfig:
    min_frontier_size: float = (
        0.75  # m (explore_lite default 0.5; slivers behind furniture are not worth a trip)
    )
    potential_scale: float = 3.0  # explore_lite default potential_scale
    gain_scale: float = 1.0  # explore_lite default gain_scale
    blacklist_radius: float = 0.4  # m, goals closer than this to a blacklisted point are skipped


class Frontier(NamedTuple):
    size: int  # cells
    centroid: np.ndarray  # world (x, y)
    goal: np.ndarray  # world (x, y) of a reachable free cell next to the frontier
    distance: float  # m, BFS path length from the robot to the goal
    cost: float


@numba.njit(cache=True)
def bfs_distance(passable: np.ndarray, start_r: int, start_c: int) -> np.ndarray:  # pragma: no cover
    """8-connected BFS steps from the start cell over ``passable`` cells (-1 where not reached)."""
    n_rows, n_cols = passable.shape
    dist = np.full((n_rows, n_cols), -1, dtype=np.int32)
    if not (0 <= start_r < n_rows and 0 <= start_c < n_cols):
        return dist
    queue = np.empty(n_rows * n_cols, dtype=np.int64)
    head, tail = 0, 0
    dist[start_r, start_c] = 0
    queue[tail] = start_r * n_cols + start_c
    tail += 1
    while head < tail:
        idx = queue[head]
        head += 1
        r, c = idx // n_cols, idx % n_cols
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if 0 <= rr < n_rows and 0 <= cc < n_cols and dist[rr, cc] < 0 and passable[rr, cc]:
                    dist[rr, cc] = dist[r, c] + 1
                    queue[tail] = rr * n_cols + cc
                    tail += 1
    return dist


def nearest_passable(passable: np.ndarray, rc, max_cells: int = 10) -> tuple[int, int] | None:
    """The passable cell nearest to ``rc`` within ``max_cells`` (the cell itself when passable)."""
    r, c = int(rc[0]), int(rc[1])
    rows, cols = passable.shape
    r0, r1, c0, c1 = (
        max(0, r - max_cells),
        min(rows, r + max_cells + 1),
        max(0, c - max_cells),
        min(cols, c + max_cells + 1),
    )
    win = passable[r0:r1, c0:c1]
    cand = np.argwhere(win)
    if len(cand) == 0:
        return None
    d = (cand[:, 0] + r0 - r) ** 2 + (cand[:, 1] + c0 - c) ** 2
    k = int(np.argmin(d))
    return int(cand[k, 0] + r0), int(cand[k, 1] + c0)


def find_frontiers(
    free: np.ndarray,
    unknown: np.ndarray,
    navigable: np.ndarray,
    robot_rc,
    cell_to_world,
    resolution: float,
    config: FrontierConfig | None = None,
    blacklist: list | None = None,
    goal_mask: np.ndarray | None = None,
) -> list[Frontier]:
    """Frontiers reachable from ``robot_rc``, cheapest first.

    ``free``/``unknown`` are the map's cell classes, ``navigable`` the free cells outside the inflated
    obstacles, ``cell_to_world`` maps N x 2 (row, col) to N x 2 world points. ``goal_mask``: cells preferred
    as goals (more clearance than the search needs); a frontier without such a cell keeps a reached one."""
    cfg = config or FrontierConfig()
    if free.shape != unknown.shape or free.shape != navigable.shape:
        raise ValueError(
            f"find_frontiers: grids differ in shape {free.shape}, {unknown.shape}, {navigable.shape}"
        )
    start = nearest_passable(navigable, robot_rc)
    if start is None:
        return []
    dist = bfs_distance(navigable, start[0], start[1])
    reached = dist >= 0
    near_reached = ndimage.binary_dilation(reached, structure=np.ones((3, 3), bool))
    frontier_cells = unknown & near_reached
    labels, n = ndimage.label(frontier_cells, structure=np.ones((3, 3), int))
    if n == 0:
        return []
    min_cells = cfg.min_frontier_size / resolution
    out: list[Frontier] = []
    bl = np.asarray(blacklist, dtype=np.float64).reshape(-1, 2) if blacklist else np.zeros((0, 2))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    rows, cols = labels.shape
    for lab, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None or sizes[lab] < min_cells:
            continue
        r0, r1 = max(0, sl[0].start - 1), min(rows, sl[0].stop + 1)
        c0, c1 = max(0, sl[1].start - 1), min(cols, sl[1].stop + 1)
        mine = labels[r0:r1, c0:c1] == lab
        centroid_rc = np.argwhere(mine).mean(axis=0) + [r0, c0]
        # reached free cells touching this frontier
        ring = ndimage.binary_dilation(mine, structure=np.ones((3, 3), bool)) & reached[r0:r1, c0:c1]
        if goal_mask is not None and (ring & goal_mask[r0:r1, c0:c1]).any():
            ring &= goal_mask[r0:r1, c0:c1]
        cand = np.argwhere(ring) + [r0, c0]
        if len(cand) == 0:
            continue
        k = int(np.argmin(((cand - centroid_rc) ** 2).sum(axis=1)))
        goal = cell_to_world(cand[k : k + 1])[0]
        if len(bl) and np.min(np.hypot(*(bl - goal).T)) < cfg.blacklist_radius:
            continue
        d = float(dist[cand[k, 0], cand[k, 1]]) * resolution
        size_m = float(sizes[lab]) * resolution
        cost = cfg.potential_scale * d - cfg.gain_scale * size_m
        out.append(Frontier(int(sizes[lab]), cell_to_world(centroid_rc[None])[0], goal, d, cost))
    out.sort(key=lambda f: f.cost)
    return out


# --- camera coverage: which surfaces has the camera looked at? ------------------------------------------------
@dataclass(frozen=True)
class CoverageConfig:
    # m: a surface farther than this (divided by the cosine of the incidence) is not "seen"; at 640x480 a 0.15 m
    # marker 2.5 m away spans 25 px (3.5 px per bit of a 5x5 ARUCO_ORIGINAL code with its border)
    max_range: float = 2.5
    max_incidence: float = np.radians(60.0)  # rad, grazing views do not count
    min_clearance: float = 0.35  # m from any obstacle for a viewpoint (the robot turns there and looks)
    min_view_distance: float = 0.6  # m, viewpoint to surface
    rays: int = 120  # rays across the horizontal field of view
    min_cluster: float = 0.2  # m of unseen surface worth a visit
    view_distances: tuple[float, ...] = (1.0, 1.4, 0.8, 1.8)  # m, viewpoint distances tried, in order


class InspectionTarget(NamedTuple):
    point: np.ndarray  # world (x, y) on the unseen surface
    normal: np.ndarray  # unit (x, y) out of the surface into free space
    viewpoint: np.ndarray  # world (x, y, yaw): where to stand and look
    distance: float  # m, BFS path length from the robot to the viewpoint
    cells: int


@numba.njit(cache=True)
def _mark_view(occ, free, viewed, r0, c0, yaw, hfov, max_cells, n_rays, cos_max):  # pragma: no cover
    rows, cols = occ.shape
    for k in range(n_rays):
        a = yaw - hfov / 2 + hfov * (k + 0.5) / n_rays
        dr, dc = np.sin(a), np.cos(a)
        s = 0.0
        while s < max_cells:
            r = int(np.floor(r0 + 0.5 + s * dr))
            c = int(np.floor(c0 + 0.5 + s * dc))
            if r < 0 or r >= rows or c < 0 or c >= cols:
                break
            if occ[r, c]:
                # surface normal: towards the free cells around the hit
                nr, nc = 0.0, 0.0
                for i in range(-2, 3):
                    for j in range(-2, 3):
                        rr, cc = r + i, c + j
                        if 0 <= rr < rows and 0 <= cc < cols and free[rr, cc]:
                            nr += i
                            nc += j
                norm = np.hypot(nr, nc)
                cos_inc = -(nr * dr + nc * dc) / norm if norm > 0 else 0.0
                # seen: not too oblique, and the foreshortened marker no smaller than face-on at max range
                if cos_inc >= cos_max and s <= max_cells * cos_inc:
                    for i in range(-1, 2):
                        for j in range(-1, 2):
                            rr, cc = r + i, c + j
                            if 0 <= rr < rows and 0 <= cc < cols and occ[rr, cc]:
                                viewed[rr, cc] = True
                break
            s += 0.5


@numba.njit(cache=True)
def line_of_sight(occ, r0, c0, r1, c1) -> bool:  # pragma: no cover
    """True when no occupied cell lies on the segment before the last 1.5 cells."""
    n = int(max(abs(r1 - r0), abs(c1 - c0)) * 2) + 1
    for k in range(n):
        f = k / n
        r = int(np.floor(r0 + 0.5 + f * (r1 - r0)))
        c = int(np.floor(c0 + 0.5 + f * (c1 - c0)))
        if np.hypot(r - r1, c - c1) <= 1.5:
            return True
        if occ[r, c]:
            return False
    return True


class CameraCoverage:
    """Occupied cells the camera has seen from close enough and not too obliquely."""

    def __init__(self, shape: tuple[int, int], config: CoverageConfig | None = None):
        self.config = config or CoverageConfig()
        self.viewed = np.zeros(shape, dtype=bool)

    def mark(
        self, occupied: np.ndarray, free: np.ndarray, cam_rc, cam_yaw: float, hfov: float, resolution: float
    ) -> None:
        """One camera view from cell ``cam_rc`` looking along ``cam_yaw`` (world) with horizontal FOV ``hfov``."""
        c = self.config
        _mark_view(
            occupied,
            free,
            self.viewed,
            float(cam_rc[0]),
            float(cam_rc[1]),
            float(cam_yaw),
            float(hfov),
            c.max_range / resolution,
            c.rays,
            float(np.cos(c.max_incidence)),
        )

    def mark_done(self, occupied: np.ndarray, rc, radius_cells: int) -> None:
        """Give up on the surface around ``rc`` (visited, or no viewpoint)."""
        r, cc = int(rc[0]), int(rc[1])
        rows, cols = self.viewed.shape
        r0, r1, c0, c1 = (
            max(0, r - radius_cells),
            min(rows, r + radius_cells + 1),
            max(0, cc - radius_cells),
            min(cols, cc + radius_cells + 1),
        )
        self.viewed[r0:r1, c0:c1] |= occupied[r0:r1, c0:c1]


def inspection_targets(
    occupied: np.ndarray,
    free: np.ndarray,
    navigable: np.ndarray,
    coverage: CameraCoverage,
    robot_rc,
    cell_to_world,
    resolution: float,
) -> list[InspectionTarget]:
    """Unseen surfaces next to reachable free space, nearest viewpoint first."""
    cfg = coverage.config
    start = nearest_passable(navigable, robot_rc)
    if start is None:
        return []
    dist = bfs_distance(navigable, start[0], start[1])
    reached_free = ndimage.binary_dilation(dist >= 0, iterations=int(np.ceil(0.35 / resolution))) & free
    clearance = ndimage.distance_transform_edt(~occupied) * resolution if occupied.any() else np.inf
    standable = (dist >= 0) & (clearance >= cfg.min_clearance)
    surface = (
        occupied & ~coverage.viewed & ndimage.binary_dilation(reached_free, structure=np.ones((3, 3), bool))
    )
    labels, n = ndimage.label(surface, structure=np.ones((3, 3), int))
    if n == 0:
        return []
    # normals: gradient of the smoothed free mask points from surfaces into free space
    sm = ndimage.gaussian_filter(free.astype(np.float64), 1.5)
    g_r, g_c = np.gradient(sm)
    out = []
    min_cells = cfg.min_cluster / resolution
    for lab, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        cells = np.argwhere(labels[sl] == lab) + [sl[0].start, sl[1].start]
        if len(cells) < min_cells:
            continue
        centre = cells[np.argmin(((cells - cells.mean(0)) ** 2).sum(1))]
        nrm = np.array([g_c[cells[:, 0], cells[:, 1]].sum(), g_r[cells[:, 0], cells[:, 1]].sum()])  # (x, y)
        if np.linalg.norm(nrm) < 1e-9:
            continue
        nrm = nrm / np.linalg.norm(nrm)
        p = cell_to_world(centre[None])[0]
        for d in cfg.view_distances:
            v = p + d * nrm
            vrc = np.floor((v - p) / resolution).astype(int)[::-1] + centre
            if not (0 <= vrc[0] < navigable.shape[0] and 0 <= vrc[1] < navigable.shape[1]):
                continue
            snap = nearest_passable(standable, vrc, max_cells=int(0.3 / resolution))
            if snap is None or not line_of_sight(occupied, snap[0], snap[1], int(centre[0]), int(centre[1])):
                continue
            vp = cell_to_world(np.array([snap]))[0]
            if np.hypot(*(vp - p)) < cfg.min_view_distance:
                continue
            yaw = float(np.arctan2(p[1] - vp[1], p[0] - vp[0]))
            out.append(
                InspectionTarget(
                    p, nrm, np.array([vp[0], vp[1], yaw]), float(dist[snap]) * resolution, len(cells)
                )
            )
            break
        else:
            coverage.viewed[cells[:, 0], cells[:, 1]] = True  # no viewpoint: not worth retrying
    out.sort(key=lambda t: t.distance)
    return out
