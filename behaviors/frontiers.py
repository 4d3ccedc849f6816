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
    min_frontier_size: float = 0.5  # m, explore_lite default min_frontier_size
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
) -> list[Frontier]:
    """Frontiers reachable from ``robot_rc``, cheapest first.

    ``free``/``unknown`` are the map's cell classes, ``navigable`` the free cells outside the inflated
    obstacles, ``cell_to_world`` maps N x 2 (row, col) to N x 2 world points."""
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
