"""The ``hall`` family (``random:hall``): a large hall of 12-15 m a side with pillars and few walls in lidar range.

A grid of 2-4 x 2-4 pillars (square or round, 0.4-0.6 m, 3 m high, jittered) stands in the hall, with 0-2
free-standing screens (2-3 m long); from most of the floor the outer walls are beyond or near the lidar's 8 m, so
scans are mostly pillars. The robot starts in one quarter; the target stands in the far half, against the outer
wall or on a free-standing box. Clutter: crates and bins on the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.world_spec import Obstacle, Room, Wall, WorldSpec
from sim.worlds_random.common import FamilyConfig, Layout, Slot, generate, scatter, side_slots

PILLAR_HEIGHT = 3.0  # m: pillars are the obstacles this tall


@dataclass(frozen=True)
class HallConfig:
    size_range: tuple[float, float] = (12.0, 15.0)  # m, each side
    pillar_grid: tuple[int, int] = (2, 4)  # pillars along each side, inclusive
    pillar_size_range: tuple[float, float] = (0.4, 0.6)  # m, side or diameter
    pillar_jitter: float = 0.3  # m
    screens: tuple[int, int] = (0, 2)  # free-standing walls, inclusive
    clutter: tuple[int, int] = (3, 8)  # inclusive
    wall_height: float = 3.0


def hall_world_spec(
    seed: int = 0, cfg: HallConfig | None = None, family: FamilyConfig | None = None
) -> WorldSpec:
    """A random pillared hall; the same seed gives the same world, and it is always solvable."""
    return generate("hall", seed, _draw, cfg or HallConfig(), family)


def _u(rng, lo: float, hi: float, nd: int = 2) -> float:
    return round(float(rng.uniform(lo, hi)), nd)


def _pillars(rng, cfg: HallConfig, W: float, H: float) -> list[Obstacle]:
    nx, ny = (int(rng.integers(cfg.pillar_grid[0], cfg.pillar_grid[1] + 1)) for _ in range(2))
    out = []
    for i in range(nx):
        for j in range(ny):
            x = W * (i + 1) / (nx + 1) + float(rng.uniform(-cfg.pillar_jitter, cfg.pillar_jitter))
            y = H * (j + 1) / (ny + 1) + float(rng.uniform(-cfg.pillar_jitter, cfg.pillar_jitter))
            s = _u(rng, *cfg.pillar_size_range)
            shape = "box" if rng.random() < 0.5 else "cylinder"
            out.append(
                Obstacle(shape, round(x, 3), round(y, 3), 0.0, (s, s, PILLAR_HEIGHT), (0.7, 0.7, 0.72))
            )
    return out


def _screens(rng, cfg: HallConfig, W: float, H: float, pillars: list[Obstacle]) -> list[Wall]:
    out = []
    for _ in range(int(rng.integers(cfg.screens[0], cfg.screens[1] + 1))):
        for _try in range(20):
            length = _u(rng, 2.0, 3.0)
            x, y = _u(rng, 2.5, W - 2.5), _u(rng, 2.5, H - 2.5)
            a, b = (
                ((x - length / 2, y), (x + length / 2, y))
                if rng.random() < 0.5
                else ((x, y - length / 2), (x, y + length / 2))
            )
            if all(_segment_distance((p.x, p.y), a, b) > 1.2 for p in pillars):
                out.append(Wall((round(a[0], 2), round(a[1], 2)), (round(b[0], 2), round(b[1], 2)), 0.1, 2.0))
                break
    return out


def _segment_distance(p, a, b) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    s = max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / (ax * ax + ay * ay)))
    return math.dist(p, (a[0] + s * ax, a[1] + s * ay))


def _draw(rng, cfg: HallConfig) -> Layout:
    W, H = _u(rng, *cfg.size_range, 1), _u(rng, *cfg.size_range, 1)
    h = cfg.wall_height
    walls = [
        Wall((0.0, 0.0), (W, 0.0), 0.2, h),
        Wall((W, 0.0), (W, H), 0.2, h),
        Wall((W, H), (0.0, H), 0.2, h),
        Wall((0.0, H), (0.0, 0.0), 0.2, h),
    ]
    pillars = _pillars(rng, cfg, W, H)
    walls += _screens(rng, cfg, W, H, pillars)
    rooms = [Room("hall", (0.0, 0.0, W, H))]
    qx, qy = rng.random() < 0.5, rng.random() < 0.5  # the start's quarter
    for _ in range(50):
        x = _u(rng, 1.5, W / 2 - 1.0)
        y = _u(rng, 1.5, H / 2 - 1.0)
        x, y = (x if qx else round(W - x, 2)), (y if qy else round(H - y, 2))
        if all(math.dist((x, y), (p.x, p.y)) > 1.0 for p in pillars):
            break
    start = (x, y, math.radians(round(float(rng.uniform(-180, 180)))))
    wall_slots = side_slots(rooms[0].rect, 6, rng, margin=1.0)
    free = [
        Slot(_u(rng, 2.0, W - 2.0), _u(rng, 2.0, H - 2.0), float(rng.uniform(-math.pi, math.pi)), False)
        for _ in range(24)
    ]
    free = [s for s in free if all(math.dist((s.x, s.y), (p.x, p.y)) > 1.4 for p in pillars)]
    diag = math.hypot(W, H)
    target = [s for s in wall_slots + free if math.dist((s.x, s.y), (x, y)) > 0.5 * diag]

    def clutter(rng, keep_out, scale):
        keep = keep_out + [((p.x, p.y), 0.9) for p in pillars]
        n = round(int(rng.integers(cfg.clutter[0], cfg.clutter[1] + 1)) * scale)
        return scatter(rng, (0.0, 0.0, W, H), n, ("crate", "crate", "bin", "small"), keep, [])

    return Layout(walls, rooms, start, target, wall_slots + free, clutter, tuple(pillars))
