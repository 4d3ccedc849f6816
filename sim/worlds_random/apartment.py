"""The ``apartment`` family of random worlds (``random`` / ``random:apartment``): rooms of an apartment.

The floor plan is a binary space partition of a rectangle into rooms; every partition wall gets one doorway, so
every room is reachable, and later walls keep clear of earlier doorways. Obstacles are boxes and cylinders placed
away from doorways, the start and the marker. A box with an ArUco marker stands against a wall of the room farthest
from the start room, its marker facing into the room. :func:`check_solvable` verifies the result on a grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.world_spec import Door, MarkerBox, MarkerSpec, Obstacle, Room, Wall, WorldSpec, marker_pose
from sim.worlds_random.common import door_points
from sim.worlds_random.solvable import check_solvable


@dataclass(frozen=True)
class RandomWorldConfig:
    size_range: tuple[float, float] = (6.0, 8.5)  # m, side lengths of the apartment
    rooms_range: tuple[int, int] = (3, 5)  # number of rooms, inclusive
    min_room: float = 2.2  # m, smallest room side
    door_width_range: tuple[float, float] = (0.9, 1.1)  # m, doorways (>= 0.8 m needed)
    door_margin: float = 0.35  # m, doorway edge to a wall end or a joining wall
    obstacles_per_room: tuple[int, int] = (1, 3)
    dictionaries: tuple[str, ...] = ("DICT_4X4_50", "DICT_ARUCO_ORIGINAL")
    marker_side_range: tuple[float, float] = (0.15, 0.2)  # m
    marker_height_range: tuple[float, float] = (0.2, 0.3)  # m, centre above the floor; the camera is at 0.3 m
    wall_height: float = 2.0
    robot_radius: float = 0.178  # Kobuki
    free_in_front: float = 0.5  # m, free space in front of the marker face


_ROOM_NAMES = ("living", "kitchen", "bedroom", "study", "bathroom")  # largest first


# ---------------------------------------------------------------------------------------------------- generator
def random_world_spec(seed: int = 0, cfg: RandomWorldConfig | None = None) -> WorldSpec:
    """A random apartment-like world; the same seed gives the same world, and it is always solvable."""
    cfg = cfg or RandomWorldConfig()
    rng = np.random.default_rng(seed)
    problems: tuple[str, ...] = ()
    for _layout in range(20):
        W = round(float(rng.uniform(*cfg.size_range)), 1)
        H = round(float(rng.uniform(*cfg.size_range)), 1)
        walls, rooms = _floor_plan(rng, cfg, W, H)
        start_room = int(rng.integers(len(rooms)))
        far = _farthest(_room_graph(rooms, walls), start_room)
        rs = rooms[start_room].rect
        start = (
            round(float(rng.uniform(rs[0] + 0.6, rs[2] - 0.6)), 2),
            round(float(rng.uniform(rs[1] + 0.6, rs[3] - 0.6)), 2),
            math.radians(round(float(rng.uniform(-180.0, 180.0)))),  # whole degrees: the YAML form is exact
        )
        box = None
        for _ in range(50):
            box = _marker_box(rng, cfg, rooms[far].rect, walls)
            if box is not None:
                break
        if box is None:
            problems = ("no wall of the marker room is free for the marker box",)
            continue
        for attempt in range(30):
            obstacles = _obstacles(rng, cfg, rooms, walls, start, box, 0 if attempt == 29 else None)
            spec = WorldSpec(
                name=f"random-{seed}",
                walls=tuple(walls),
                obstacles=tuple(obstacles),
                marker_boxes=(box,),
                rooms=tuple(rooms),
                robot_start=start,
                source=f"random_world_spec(seed={seed})",
            )
            report = check_solvable(spec, cfg.robot_radius, cfg.free_in_front)
            if report.ok:
                return spec
            problems = report.problems
    raise RuntimeError(f"random_world_spec(seed={seed}): no solvable layout found: {'; '.join(problems)}")


def _floor_plan(rng, cfg: RandomWorldConfig, W: float, H: float):
    outer = 0.15
    walls = [
        Wall((0.0, 0.0), (W, 0.0), outer, cfg.wall_height),
        Wall((W, 0.0), (W, H), outer, cfg.wall_height),
        Wall((W, H), (0.0, H), outer, cfg.wall_height),
        Wall((0.0, H), (0.0, 0.0), outer, cfg.wall_height),
    ]
    doors: list[tuple[str, float, float, float]] = []  # (axis of the wall "x"/"y", fixed coordinate, lo, hi)
    leaves = [(0.0, 0.0, W, H)]
    target = int(rng.integers(cfg.rooms_range[0], cfg.rooms_range[1] + 1))
    while len(leaves) < target:
        order = sorted(range(len(leaves)), key=lambda i: -_area(leaves[i]))
        for i in order:
            split = _try_split(rng, cfg, leaves[i], doors)
            if split is not None:
                wall, door, a, b = split
                walls.append(wall)
                doors.append(door)
                leaves[i : i + 1] = [a, b]
                break
        else:
            break
    by_area = sorted(range(len(leaves)), key=lambda i: -_area(leaves[i]))
    names = {i: _ROOM_NAMES[k] if k < len(_ROOM_NAMES) else f"room{k}" for k, i in enumerate(by_area)}
    rooms = [Room(names[i], r) for i, r in enumerate(leaves)]
    return walls, rooms


def _area(r) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _blocked(pos: float, axis: str, fixed: float, doors, margin: float) -> bool:
    """Would a wall end at ``pos`` on a wall along ``axis`` at ``fixed`` cut into a doorway?"""
    return any(
        a == axis and abs(f - fixed) < 1e-6 and lo - margin < pos < hi + margin for a, f, lo, hi in doors
    )


def _try_split(rng, cfg: RandomWorldConfig, r, doors):
    x0, y0, x1, y1 = r
    w, h = x1 - x0, y1 - y0
    axes = [ax for ax, n in (("x", w), ("y", h)) if n >= 2 * cfg.min_room]
    if not axes:
        return None
    # split across the longer side more often: rooms stay compact
    ax = axes[0] if len(axes) == 1 else ("x" if rng.random() < w / (w + h) else "y")
    lo, hi = (x0, x1) if ax == "x" else (y0, y1)
    for _ in range(20):
        c = round(float(rng.uniform(lo + cfg.min_room, hi - cfg.min_room)), 2)
        # the new wall crosses ``ax`` at c; its two ends touch walls that run along ``ax``
        ends = (y0, y1) if ax == "x" else (x0, x1)
        if any(_blocked(c, ax, e, doors, cfg.door_margin) for e in ends):
            continue
        length = ends[1] - ends[0]
        dw = round(float(rng.uniform(*cfg.door_width_range)), 2)
        at = round(float(rng.uniform(cfg.door_margin + dw / 2, length - cfg.door_margin - dw / 2)), 2)
        if ax == "x":  # vertical wall x = c
            wall = Wall((c, y0), (c, y1), 0.1, cfg.wall_height, (Door(at, dw),))
            door = ("y", c, y0 + at - dw / 2, y0 + at + dw / 2)
            a, b = (x0, y0, c, y1), (c, y0, x1, y1)
        else:  # horizontal wall y = c
            wall = Wall((x0, c), (x1, c), 0.1, cfg.wall_height, (Door(at, dw),))
            door = ("x", c, x0 + at - dw / 2, x0 + at + dw / 2)
            a, b = (x0, y0, x1, c), (x0, c, x1, y1)
        return wall, door, a, b
    return None


def _room_graph(rooms: list[Room], walls: list[Wall]) -> dict[int, set[int]]:
    """Rooms joined by a doorway (a doorway's two sides lie in the two rooms)."""
    g: dict[int, set[int]] = {i: set() for i in range(len(rooms))}

    def room_of(p) -> int | None:
        for i, r in enumerate(rooms):
            if r.rect[0] < p[0] < r.rect[2] and r.rect[1] < p[1] < r.rect[3]:
                return i
        return None

    for w in walls:
        ux, uy = (w.end[0] - w.start[0]) / w.length, (w.end[1] - w.start[1]) / w.length
        for d in w.doors:
            px, py = w.start[0] + ux * d.at, w.start[1] + uy * d.at
            a, b = room_of((px - uy * 0.3, py + ux * 0.3)), room_of((px + uy * 0.3, py - ux * 0.3))
            if a is not None and b is not None:
                g[a].add(b)
                g[b].add(a)
    return g


def _farthest(g: dict[int, set[int]], start: int) -> int:
    dist, frontier = {start: 0}, [start]
    while frontier:
        nxt = []
        for u in frontier:
            for v in sorted(g[u]):
                if v not in dist:
                    dist[v] = dist[u] + 1
                    nxt.append(v)
        frontier = nxt
    if len(dist) == 1:
        return start
    return max(sorted(dist), key=lambda k: dist[k])


def _marker_box(rng, cfg: RandomWorldConfig, rect, walls: list[Wall]) -> MarkerBox | None:
    x0, y0, x1, y1 = rect
    side = round(float(rng.uniform(*cfg.marker_side_range)), 3)
    quiet = round(side / 6, 3)
    height = round(float(rng.uniform(*cfg.marker_height_range)), 3)
    bw = round(max(0.4, side + 2 * quiet + 0.08), 2)
    bh = round(max(0.45, height + side / 2 + quiet + 0.05), 2)
    depth = round(float(rng.uniform(0.3, 0.45)), 2)
    k = int(rng.integers(4))  # against which side of the room: 0 bottom, 1 right, 2 top, 3 left
    gap = 0.05 + 0.05  # half an interior wall plus a little air
    if k in (0, 2):
        x = float(rng.uniform(x0 + bw / 2 + 0.2, x1 - bw / 2 - 0.2))
        y = y0 + gap + depth / 2 if k == 0 else y1 - gap - depth / 2
        yaw = math.radians(90.0 if k == 0 else -90.0)
    else:
        y = float(rng.uniform(y0 + bw / 2 + 0.2, y1 - bw / 2 - 0.2))
        x = x1 - gap - depth / 2 if k == 1 else x0 + gap + depth / 2
        yaw = math.radians(180.0 if k == 1 else 0.0)
    if any(math.dist((x, y), p) < 1.2 for p in door_points(walls)):
        return None
    dictionary = cfg.dictionaries[int(rng.integers(len(cfg.dictionaries)))]
    marker = MarkerSpec(dictionary, int(rng.integers(50)), side, "+x", height, 0.0, quiet)
    color = tuple(round(float(c), 2) for c in rng.uniform(0.4, 0.8, 3))
    return MarkerBox(round(x, 3), round(y, 3), yaw, (depth, bw, bh), color, (marker,))


def _obstacles(rng, cfg, rooms, walls, start, box: MarkerBox, n_override: int | None) -> list[Obstacle]:
    keep_out = [(p, 1.0) for p in door_points(walls)]
    keep_out.append(((start[0], start[1]), 0.9))
    front = _marker_front(box, box.markers[0], cfg.free_in_front)
    keep_out.append((front, 1.0))
    keep_out.append(((box.x, box.y), 0.8))
    out: list[Obstacle] = []
    for room in rooms:
        x0, y0, x1, y1 = room.rect
        n = int(rng.integers(cfg.obstacles_per_room[0], cfg.obstacles_per_room[1] + 1))
        if n_override is not None:
            n = n_override
        for _ in range(n):
            for _try in range(20):
                if rng.random() < 0.6:
                    size = (round(float(rng.uniform(0.3, 1.2)), 2), round(float(rng.uniform(0.3, 0.8)), 2))
                    size = (*size, round(float(rng.uniform(0.35, 1.2)), 2))
                    shape = "box"
                else:
                    r = round(float(rng.uniform(0.12, 0.35)), 2)
                    size, shape = (2 * r, 2 * r, round(float(rng.uniform(0.35, 1.0)), 2)), "cylinder"
                rad = math.hypot(size[0], size[1]) / 2
                x = float(rng.uniform(x0 + rad + 0.1, x1 - rad - 0.1)) if x1 - x0 > 2 * rad + 0.2 else None
                y = float(rng.uniform(y0 + rad + 0.1, y1 - rad - 0.1)) if y1 - y0 > 2 * rad + 0.2 else None
                if x is None or y is None:
                    continue
                if any(math.dist((x, y), p) < r_keep + rad for p, r_keep in keep_out):
                    continue
                if any(math.dist((x, y), (o.x, o.y)) < rad + math.hypot(*o.size[:2]) / 2 + 0.1 for o in out):
                    continue
                yaw = math.radians(round(float(rng.uniform(-180.0, 180.0)))) if shape == "box" else 0.0
                color = tuple(round(float(c), 2) for c in rng.uniform(0.25, 0.85, 3))
                out.append(Obstacle(shape, round(x, 3), round(y, 3), yaw, size, color))
                break
    return out


def _marker_front(box: MarkerBox, m: MarkerSpec, distance: float) -> tuple[float, float]:
    T = marker_pose(box, m)
    p = T[:3, 3] + T[:3, 2] * distance
    return float(p[0]), float(p[1])
