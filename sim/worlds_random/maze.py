"""The ``maze`` family (``random:maze``): parallel corridors joined by narrow openings, with dead ends.

4-5 corridors of 1.0-1.3 m run side by side over 8-11 m, each wall between two neighbours pierced by one opening of
exactly 0.8 m, alternately near the east and the west end (1.8-3 m from it), sometimes by a second one near the
middle; the stretch of a corridor beyond its last opening is a dead end. The robot starts at the west end of the
first corridor facing along it; the target stands at the far end of the last corridor (beyond its one opening),
its marker facing back along it. Distractors stand at the other corridor ends; clutter is small (bins, small boxes)
against the corridor walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.world_spec import Door, Room, Wall, WorldSpec
from sim.worlds_random.common import FamilyConfig, Layout, Slot, generate, scatter

OPENING = 0.8  # m, the openings between corridors


@dataclass(frozen=True)
class MazeConfig:
    corridors: tuple[int, int] = (4, 5)  # inclusive
    length_range: tuple[float, float] = (8.0, 11.0)  # m
    width_range: tuple[float, float] = (1.0, 1.3)  # m, free width of each corridor
    opening_from_end: tuple[float, float] = (1.8, 3.0)  # m, opening centre to the corridor's end wall
    second_opening: float = 0.25  # probability of a second opening near the middle of a wall
    wall_height: float = 2.0


def maze_world_spec(
    seed: int = 0, cfg: MazeConfig | None = None, family: FamilyConfig | None = None
) -> WorldSpec:
    """A random maze of parallel corridors; the same seed gives the same world, and it is always solvable."""
    return generate("maze", seed, _draw, cfg or MazeConfig(), family)


def _u(rng, lo: float, hi: float, nd: int = 2) -> float:
    return round(float(rng.uniform(lo, hi)), nd)


def _draw(rng, cfg: MazeConfig) -> Layout:
    n = int(rng.integers(cfg.corridors[0], cfg.corridors[1] + 1))
    L = _u(rng, *cfg.length_range, 1)
    t, h = 0.1, cfg.wall_height
    lines = [
        0.0
    ]  # wall centre lines across y; corridor k is free between lines[k] + t/2 and lines[k+1] - t/2
    for _ in range(n):
        lines.append(round(lines[-1] + _u(rng, *cfg.width_range) + t, 2))
    H = lines[-1]
    walls = [
        Wall((0.0, 0.0), (L, 0.0), t, h),
        Wall((L, 0.0), (L, H), t, h),
        Wall((L, H), (0.0, H), t, h),
        Wall((0.0, H), (0.0, 0.0), t, h),
    ]
    for k in range(1, n):  # the wall between corridors k-1 and k
        d = _u(rng, *cfg.opening_from_end)
        at = round(L - d, 2) if k % 2 == 1 else d
        doors = [Door(at, OPENING)]
        if rng.random() < cfg.second_opening:
            doors.append(Door(_u(rng, 0.4 * L, 0.6 * L), OPENING))
        walls.append(Wall((0.0, lines[k]), (L, lines[k]), t, h, tuple(sorted(doors, key=lambda d: d.at))))
    rooms = [Room(f"corridor{k}", (0.0, lines[k], L, lines[k + 1])) for k in range(n)]
    mid = [(lines[k] + lines[k + 1]) / 2 for k in range(n)]
    start = (_u(rng, 0.6, 1.1), round(mid[0], 2), math.radians(round(float(rng.uniform(-15, 15)))))
    last_east = (n - 1) % 2 == 1  # the last corridor's one opening is near its east end: its far end is west
    target = Slot(0.0, mid[-1], 0.0) if last_east else Slot(L, mid[-1], math.pi)
    ends = [Slot(0.0, m, 0.0) for m in mid[1:]] + [Slot(L, m, math.pi) for m in mid]
    ends = [s for s in ends if (s.x, s.y) != (target.x, target.y)]

    def clutter(rng, keep_out, scale):
        placed = []
        for k in range(n):
            lo, hi = lines[k] + t / 2, lines[k + 1] - t / 2
            for band in ((0.0, lo, L, lo + 0.55), (0.0, hi - 0.55, L, hi)):
                if rng.random() < 0.45 * scale:
                    scatter(rng, band, 1, ("bin", "small"), keep_out, placed, gap=1.0)
        return placed

    return Layout(walls, rooms, start, [target], ends, clutter, max_depth=0.3)
