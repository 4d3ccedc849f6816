"""The ``office`` family (``random:office``): a long corridor with offices on both sides, a door from each.

A corridor of 12-16 m, 1.6-2.2 m wide, runs the length of the floor; 3-4 offices (3-4 m deep) open off each side
through one doorway of 0.9-1.0 m each, and some neighbouring offices are joined by a connecting door. The robot
starts at one end of the corridor facing along it; the target stands against a wall of an office in the far half.
Clutter: desks, cabinets and chairs in the offices, bins along the corridor walls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.world_spec import Door, Room, Wall, WorldSpec
from sim.worlds_random.common import FamilyConfig, Layout, Slot, generate, scatter, side_slots


@dataclass(frozen=True)
class OfficeConfig:
    length_range: tuple[float, float] = (12.0, 16.0)  # m, the corridor (and the floor)
    corridor_width_range: tuple[float, float] = (1.6, 2.2)  # m
    depth_range: tuple[float, float] = (3.0, 4.0)  # m, offices on each side
    offices_per_side: tuple[int, int] = (3, 4)  # inclusive
    door_width_range: tuple[float, float] = (0.9, 1.0)  # m
    connecting_door: float = 0.3  # probability of a door between neighbouring offices
    door_margin: float = 0.35  # m, doorway edge to a wall end or a joining wall
    wall_height: float = 2.0


def office_world_spec(
    seed: int = 0, cfg: OfficeConfig | None = None, family: FamilyConfig | None = None
) -> WorldSpec:
    """A random office floor; the same seed gives the same world, and it is always solvable."""
    return generate("office", seed, _draw, cfg or OfficeConfig(), family)


def _u(rng, lo: float, hi: float, nd: int = 2) -> float:
    return round(float(rng.uniform(lo, hi)), nd)


def _draw(rng, cfg: OfficeConfig) -> Layout:
    L, cw = _u(rng, *cfg.length_range, 1), _u(rng, *cfg.corridor_width_range)
    dS, dN = _u(rng, *cfg.depth_range, 1), _u(rng, *cfg.depth_range, 1)
    yc0, yc1 = dS, round(dS + cw, 2)
    H = round(yc1 + dN, 2)
    h = cfg.wall_height
    walls = [
        Wall((0.0, 0.0), (L, 0.0), 0.15, h),
        Wall((L, 0.0), (L, H), 0.15, h),
        Wall((L, H), (0.0, H), 0.15, h),
        Wall((0.0, H), (0.0, 0.0), 0.15, h),
    ]
    rooms = [Room("corridor", (0.0, yc0, L, yc1))]
    for side, (ya, yb) in (("s", (0.0, yc0)), ("n", (yc1, H))):
        n = int(rng.integers(cfg.offices_per_side[0], cfg.offices_per_side[1] + 1))
        xs = [round(L * i / n, 2) for i in range(n + 1)]
        doors = []
        for i in range(n):
            dw = _u(rng, *cfg.door_width_range)
            lo, hi = xs[i] + cfg.door_margin + dw / 2, xs[i + 1] - cfg.door_margin - dw / 2
            doors.append(Door(_u(rng, lo, hi), dw))
            rooms.append(Room(f"office-{side}{i}", (xs[i], ya, xs[i + 1], yb)))
        y = yc0 if side == "s" else yc1
        walls.append(Wall((0.0, y), (L, y), 0.1, h, tuple(doors)))
        for x in xs[1:-1]:  # partitions from the corridor wall to the outer wall
            joined = ()
            if rng.random() < cfg.connecting_door:
                dw = _u(rng, *cfg.door_width_range)
                joined = (Door(round((yb - ya) / 2, 2), dw),)
            walls.append(Wall((x, ya), (x, yb), 0.1, h, joined))
    east = rng.random() < 0.5  # start at the west end facing east, or the other way round
    x = _u(rng, 0.7, 1.4)
    x = x if east else round(L - x, 2)
    yaw = math.radians(round(float(rng.uniform(-20, 20))) + (0 if east else 180))
    start = (x, round((yc0 + yc1) / 2 + float(rng.uniform(-0.2, 0.2)), 2), yaw)
    offices = [r for r in rooms if r.name != "corridor"]
    far = [r for r in offices if abs((r.rect[0] + r.rect[2]) / 2 - x) > L / 2]
    target_slots, other_slots = [], []
    for r in offices:
        back = (0,) if r.name.startswith("office-s") else (2,)  # the side away from the corridor
        sides = (*back, 1, 3)
        slots = side_slots(r.rect, 4, rng, sides=sides)
        other_slots += slots
        if r in far:
            target_slots += slots
    corridor = rooms[0].rect
    other_slots += side_slots(corridor, 3, rng, sides=(0, 2)) + [
        Slot(0.0, (yc0 + yc1) / 2, 0.0),
        Slot(L, (yc0 + yc1) / 2, math.pi),
    ]

    def clutter(rng, keep_out, scale):
        placed = []
        for r in offices:
            n = round(int(rng.integers(1, 4)) * scale)
            scatter(rng, r.rect, n, ("desk", "cabinet", "chair", "chair"), keep_out, placed)
        band = (0.0, yc0, L, yc0 + 0.56)  # bins along the corridor walls, out of the way
        scatter(rng, band, round(int(rng.integers(0, 3)) * scale), ("bin",), keep_out, placed)
        return placed

    return Layout(walls, rooms, start, target_slots, other_slots, clutter)
