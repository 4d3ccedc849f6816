"""A* on the inflated occupancy grid, and a path-following controller with an obstacle stop.

The cost grid follows the ROS costmap layers: cells closer than the robot radius to an obstacle are lethal,
an exponentially decaying cost surrounds them up to the inflation radius and a little beyond (so paths keep
to the middle of corridors), unknown cells are allowed at a high cost. The follower is pure pursuit along the
path, rotating in place for large heading errors, slowing down near the end, turning to an optional final
heading, and refusing to drive forward while the lidar sees something in the corridor ahead.
"""

from __future__ import annotations

import dataclasses
import heapq
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from behaviors.frontiers import nearest_passable
from perception.mapping import OccupancyGrid


def wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True)
class PlannerConfig:
    robot_radius: float = 0.178  # m, Kobuki base radius: closer to an obstacle is lethal
    inflation_radius: float = 0.30  # m, robot radius + margin: cost decays up to here and beyond
    inflation_cost: float = 30.0  # cost added at the lethal boundary (costmap_2d inflation, scaled)
    cost_decay: float = (
        0.08  # m, e-folding distance of the inflation cost (costmap cost_scaling_factor ~ 12/m)
    )
    unknown_cost: float = 6.0  # per-cell cost of unknown space (allowed, discouraged)
    escape_radius: float = 0.3  # m, around the start lethal cells are passable (the robot may sit inside)
    goal_snap: float = 0.5  # m, a goal in a lethal cell moves to the nearest passable cell within this
    # m beyond the robot radius: cells at least this clear are preferred as frontier goals (the searches
    # themselves run over all collision-free cells, so that a robot in a tight pocket still finds its way out)
    navigable_margin: float = 0.04


class PlannedPath(NamedTuple):
    points: np.ndarray  # N x 2 world (x, y), start first
    length: float  # m
    cost: float


def cost_grid(grid: OccupancyGrid, config: PlannerConfig | None = None) -> np.ndarray:
    """Per-cell traversal cost (np.inf where lethal)."""
    cfg = config or PlannerConfig()
    d = grid.obstacle_distance()
    cost = np.ones(d.shape, dtype=np.float64)
    cost[grid.unknown()] = cfg.unknown_cost
    cost += cfg.inflation_cost * np.exp(-np.maximum(d - cfg.robot_radius, 0.0) / cfg.cost_decay)
    cost[d <= cfg.robot_radius] = np.inf
    return cost


def navigable_mask(
    grid: OccupancyGrid, config: PlannerConfig | None = None, margin: float | None = None
) -> np.ndarray:
    """Known free cells farther than robot radius + margin (default ``navigable_margin``) from every obstacle."""
    cfg = config or PlannerConfig()
    m = cfg.navigable_margin if margin is None else margin
    return grid.free() & (grid.obstacle_distance() > cfg.robot_radius + m)


@numba.njit(cache=True)
def _astar(cost, sr, sc, gr, gc):  # pragma: no cover
    rows, cols = cost.shape
    g = np.full((rows, cols), np.inf)
    parent = np.full((rows, cols), -1, dtype=np.int64)
    closed = np.zeros((rows, cols), dtype=np.bool_)
    g[sr, sc] = 0.0
    heap = [(0.0, sr * cols + sc)]
    s2 = np.sqrt(2.0)
    while len(heap) > 0:
        _, idx = heapq.heappop(heap)
        r, c = idx // cols, idx % cols
        if closed[r, c]:
            continue
        closed[r, c] = True
        if r == gr and c == gc:
            break
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if rr < 0 or rr >= rows or cc < 0 or cc >= cols or closed[rr, cc]:
                    continue
                cst = cost[rr, cc]
                if not np.isfinite(cst):
                    continue
                step = s2 if dr != 0 and dc != 0 else 1.0
                ng = g[r, c] + step * 0.5 * (cst + cost[r, c])
                if ng < g[rr, cc]:
                    g[rr, cc] = ng
                    parent[rr, cc] = r * cols + c
                    h = np.hypot(rr - gr, cc - gc)  # admissible: every cell costs >= 1
                    heapq.heappush(heap, (ng + h, rr * cols + cc))
    if not closed[gr, gc]:
        return np.empty((0, 2), dtype=np.int64), np.inf
    n = 0
    idx = gr * cols + gc
    while idx >= 0:
        n += 1
        idx = parent[idx // cols, idx % cols]
    out = np.empty((n, 2), dtype=np.int64)
    idx = gr * cols + gc
    k = n - 1
    while idx >= 0:
        out[k, 0] = idx // cols
        out[k, 1] = idx % cols
        idx = parent[idx // cols, idx % cols]
        k -= 1
    return out, g[gr, gc]


def astar(cost: np.ndarray, start_rc, goal_rc) -> tuple[np.ndarray, float]:
    """Cheapest 8-connected cell path (K x 2 (row, col)) and its cost; empty and inf when unreachable."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    (sr, sc), (gr, gc) = (int(v) for v in start_rc), (int(v) for v in goal_rc)
    for name, (r, c) in (("start", (sr, sc)), ("goal", (gr, gc))):
        if not (0 <= r < cost.shape[0] and 0 <= c < cost.shape[1]):
            raise ValueError(f"astar: {name} cell {(r, c)} is outside the grid of shape {cost.shape}")
    c0 = cost[sr, sc]
    cost[sr, sc] = 1.0 if not np.isfinite(c0) else c0
    return _astar(cost, sr, sc, gr, gc)


def plan_path(
    grid: OccupancyGrid, start_xy, goal_xy, config: PlannerConfig | None = None, cost=None
) -> PlannedPath | None:
    """A* from ``start_xy`` to ``goal_xy`` (world metres); None when no path exists."""
    cfg = config or PlannerConfig()
    cost = cost_grid(grid, cfg) if cost is None else cost.copy()
    start = grid.world_to_cell([start_xy])[0]
    goal = grid.world_to_cell([goal_xy])[0]
    if not (grid.in_bounds(start)[0] and grid.in_bounds(goal)[0]):
        return None
    # the robot may stand inside the lethal zone (map noise, after an approach): let it out
    rr, cc = np.ogrid[: cost.shape[0], : cost.shape[1]]
    near = (rr - start[0]) ** 2 + (cc - start[1]) ** 2 <= (cfg.escape_radius / grid.resolution) ** 2
    cost[near & ~np.isfinite(cost) & ~grid.occupied()] = 4 * cfg.inflation_cost
    if not np.isfinite(cost[goal[0], goal[1]]):
        snapped = nearest_passable(np.isfinite(cost), goal, int(np.ceil(cfg.goal_snap / grid.resolution)))
        if snapped is None:
            return None
        goal = np.array(snapped)
    cells, total = astar(cost, start, goal)
    if len(cells) == 0:
        return None
    pts = grid.cell_to_world(cells)
    pts[0] = start_xy[:2]
    if np.hypot(*(pts[-1] - np.asarray(goal_xy[:2]))) < 1.5 * grid.resolution:
        pts[-1] = goal_xy[:2]
    length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
    return PlannedPath(pts, length, float(total))


# --- path following ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerConfig:
    max_v: float = 0.5  # m/s, cruise (Kobuki max 0.7)
    max_w: float = 2.0  # rad/s (Kobuki max 3.0)
    min_v: float = 0.04  # m/s, slowest forward speed near the goal
    lookahead: float = 0.35  # m, pure pursuit lookahead
    k_v: float = 0.8  # 1/s, v = k_v * remaining distance near the end
    k_w: float = 2.5  # 1/s, yaw rate per rad of heading error when rotating
    rotate_in_place: float = np.radians(45.0)  # rad, heading error above which the robot turns on the spot
    goal_tolerance: float = 0.04  # m
    heading_tolerance: float = np.radians(3.0)
    robot_radius: float = 0.178  # m
    stop_distance: float = 0.12  # m of free space required ahead of the bumper
    side_margin: float = 0.03  # m, corridor half-width = robot radius + margin
    creep_v: float = 0.08  # m/s through gaps narrower than the corridor but wider than the robot


class Command(NamedTuple):
    v: float
    w: float
    done: bool
    blocked: bool


def obstacle_ahead(
    points_base: np.ndarray, config: ControllerConfig, direction: float = 1.0, remaining: float = np.inf
) -> bool:
    """True when a lidar point (base frame, N x 2) lies in the corridor ahead (direction=+1) or behind (-1).

    The corridor reaches ``stop_distance`` beyond the bumper, or only ``remaining`` metres plus the side margin
    when the goal is closer than that (so a goal next to a wall can be reached)."""
    if points_base is None or len(points_base) == 0:
        return False
    c = config
    x = points_base[:, 0] * direction
    y = points_base[:, 1]
    reach = c.robot_radius + min(c.stop_distance, remaining + c.side_margin)
    return bool(np.any((x > 0) & (x < reach) & (np.abs(y) < c.robot_radius + c.side_margin)))


class PathFollower:
    """Pure pursuit along a world path, with an optional final heading."""

    def __init__(
        self, path: np.ndarray, config: ControllerConfig | None = None, goal_yaw: float | None = None
    ):
        self.path = np.atleast_2d(np.asarray(path, dtype=np.float64))
        if self.path.shape[1] != 2 or len(self.path) == 0:
            raise ValueError(f"PathFollower: path must be N x 2 with N >= 1, got {self.path.shape}")
        self.config = config or ControllerConfig()
        self.goal_yaw = goal_yaw
        self._tight = dataclasses.replace(self.config, side_margin=0.0)
        self._i = 0
        self._rotating = False

    @property
    def goal(self) -> np.ndarray:
        return self.path[-1]

    def remaining(self, pose) -> float:
        p = np.asarray(pose[:2], dtype=np.float64)
        rest = self.path[self._i :]
        return float(np.hypot(*(rest[0] - p)) + np.sum(np.hypot(*np.diff(rest, axis=0).T)))

    def command(self, pose, points_base: np.ndarray | None = None) -> Command:
        c = self.config
        x, y, yaw = (float(v) for v in pose)
        p = np.array([x, y])
        d_goal = float(np.hypot(*(self.goal - p)))
        if self._rotating and d_goal > 2.5 * c.goal_tolerance:
            self._rotating = False
        if self._rotating or d_goal <= c.goal_tolerance:
            self._rotating = True
            if self.goal_yaw is None:
                return Command(0.0, 0.0, True, False)
            err = wrap(self.goal_yaw - yaw)
            if abs(err) <= c.heading_tolerance:
                return Command(0.0, 0.0, True, False)
            w = float(np.clip(c.k_w * err, -c.max_w, c.max_w))
            w = float(np.sign(w) * max(abs(w), 0.15))
            return Command(0.0, w, False, False)
        # progress along the path (never backwards), then the lookahead point
        d = np.hypot(*(self.path[self._i :] - p).T)
        window = min(len(d), 40)
        self._i += int(np.argmin(d[:window]))
        d = np.hypot(*(self.path[self._i :] - p).T)
        ahead = np.nonzero(d >= c.lookahead)[0]
        target = self.path[self._i + ahead[0]] if len(ahead) else self.goal
        alpha = wrap(np.arctan2(target[1] - y, target[0] - x) - yaw)
        if abs(alpha) > c.rotate_in_place:
            w = float(np.clip(c.k_w * alpha, -c.max_w, c.max_w))
            return Command(0.0, w, False, False)
        v = float(np.clip(c.k_v * self.remaining(pose), c.min_v, c.max_v)) * max(np.cos(alpha), 0.2)
        L = max(float(np.hypot(*(target - p))), 1e-3)
        w = float(np.clip(2.0 * v * np.sin(alpha) / L + 0.5 * alpha, -c.max_w, c.max_w))
        if obstacle_ahead(points_base, c, remaining=d_goal):
            # a round robot moving straight only hits what lies within its radius of the centre line: between
            # there and the safety margin (a tight doorway, a gap beside furniture) it creeps instead of stopping
            if not obstacle_ahead(points_base, self._tight, remaining=d_goal):
                v = min(v, c.creep_v)
                return Command(v, float(np.clip(w, -4 * v, 4 * v)), False, False)
            return Command(0.0, w if abs(alpha) > np.radians(10) else 0.0, False, True)
        return Command(v, w, False, False)
