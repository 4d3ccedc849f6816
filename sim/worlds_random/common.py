"""What the families of random worlds other than ``apartment`` share: marker boxes on wall slots, distractor
markers, clutter, and the loop that draws a layout until it passes :func:`check_solvable`.

A family draws a :class:`Layout` (walls, rooms, the start, where the target may stand, where distractors may stand,
how to scatter its clutter); :func:`generate` furnishes it: the target's box on one of its target slots, 0-3
distractor markers (other ids of the target's dictionary, or markers of other dictionaries whose bit grids differ
from the target's, sometimes with the target's id), the first of them preferably facing the robot's early path
(visible from the start, its face turned to it), then the clutter; and checks the whole world solvable (rooms and
markers reachable, no free region cut off, the target on exactly one marker). The spec names its target
(``WorldSpec.target``): the mission goes there and nowhere else.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.world_spec import MarkerBox, MarkerSpec, Obstacle, Room, Wall, WorldSpec, marker_pose
from sim.worlds_random.solvable import check_solvable, line_of_sight, occupancy

#: the marker grid (bits a side) of the dictionaries the generator prints; a distractor of another dictionary
#: has another grid than the target's, so the target's detector cannot read it as one of its own markers
GRID_BITS = {
    "DICT_4X4_50": 4,
    "DICT_ARUCO_ORIGINAL": 5,
    "DICT_5X5_100": 5,
    "DICT_6X6_50": 6,
    "DICT_APRILTAG_36h11": 6,
}


@dataclass(frozen=True)
class FamilyConfig:
    dictionaries: tuple[str, ...] = ("DICT_4X4_50", "DICT_ARUCO_ORIGINAL")  # the target's
    distractor_dictionaries: tuple[str, ...] = tuple(GRID_BITS)
    distractors: tuple[int, int] = (0, 3)  # inclusive
    early_distractor: float = 0.7  # probability that the first distractor faces the robot's early path
    marker_side_range: tuple[float, float] = (0.15, 0.2)  # m
    marker_height_range: tuple[float, float] = (0.2, 0.3)  # m, centre above the floor; the camera is at 0.3 m
    robot_radius: float = 0.178
    free_in_front: float = 0.5  # m, free in front of every marker face
    max_cutoff: float = 0.25  # m^2, the largest free region clutter may cut off from the start
    layouts: int = 30  # layouts drawn before giving up
    furnishings: int = 8  # furnishings of one layout (the last without clutter)


class Slot(NamedTuple):
    """Where a marker box may stand: against a wall (``x, y`` on the wall's room-side edge, ``yaw`` the normal
    into the room) or free (``x, y`` the box's centre); ``yaw`` is the direction its marker faces."""

    x: float
    y: float
    yaw: float
    wall: bool = True


class Layout(NamedTuple):
    walls: list[Wall]
    rooms: list[Room]
    start: tuple[float, float, float]
    target_slots: list[Slot]
    distractor_slots: list[Slot]
    # clutter(rng, keep_out, scale) -> obstacles; keep_out: ((x, y), radius) discs to leave free; scale in [0, 1]
    clutter: Callable[[np.random.Generator, list, float], list[Obstacle]]
    fixtures: tuple[Obstacle, ...] = ()  # obstacles of the layout itself (pillars)
    max_depth: float = 0.45  # m, deepest marker box (narrow corridors want thin ones)


def rng_for(family: str, seed: int) -> np.random.Generator:
    """The family's generator for ``seed`` (its own stream: the same seed draws unrelated worlds per family)."""
    salt = sum((i + 1) * ord(ch) for i, ch in enumerate(family))
    return np.random.default_rng([salt, int(seed)])


def generate(family: str, seed: int, draw: Callable, params, cfg: FamilyConfig | None = None) -> WorldSpec:
    """A solvable world of ``family``: layouts drawn by ``draw(rng, params) -> Layout`` and furnished (module
    doc); the same seed gives the same world."""
    cfg = cfg or FamilyConfig()
    rng = rng_for(family, seed)
    problems: tuple[str, ...] = ()
    for _ in range(cfg.layouts):
        lay = draw(rng, params)
        placed = _markers(rng, cfg, lay)
        if placed is None:
            problems = ("no free slot for the marker boxes",)
            continue
        boxes, target = placed
        for k in range(cfg.furnishings):
            scale = 0.0 if k == cfg.furnishings - 1 else 1.0 - k / cfg.furnishings
            keep = _keep_out(lay, boxes, cfg)
            clutter = lay.clutter(rng, keep, scale) if scale > 0 else []
            spec = WorldSpec(
                name=f"random-{family}-{seed}",
                walls=tuple(lay.walls),
                obstacles=tuple(lay.fixtures) + tuple(clutter),
                marker_boxes=tuple(boxes),
                rooms=tuple(lay.rooms),
                robot_start=lay.start,
                source=f"random_world_spec(seed={seed}, family={family!r})",
                target=target,
            )
            report = check_solvable(spec, cfg.robot_radius, cfg.free_in_front, max_cutoff=cfg.max_cutoff)
            if report.ok:
                return spec
            problems = report.problems
    raise RuntimeError(f"random:{family} seed {seed}: no solvable layout found: {'; '.join(problems)}")


# ---------------------------------------------------------------------------------------------------- markers
def door_points(walls: list[Wall]) -> list[tuple[float, float]]:
    pts = []
    for w in walls:
        ux, uy = (w.end[0] - w.start[0]) / w.length, (w.end[1] - w.start[1]) / w.length
        pts += [(w.start[0] + ux * d.at, w.start[1] + uy * d.at) for d in w.doors]
    return pts


def marker_box(rng, cfg: FamilyConfig, slot: Slot, dictionary: str, marker_id: int, max_depth: float):
    """A box carrying one marker on its +x face, standing on ``slot`` with that face turned to ``slot.yaw``."""
    side = round(float(rng.uniform(*cfg.marker_side_range)), 3)
    quiet = round(side / 6, 3)
    height = round(float(rng.uniform(*cfg.marker_height_range)), 3)
    bw = round(max(0.4, side + 2 * quiet + 0.08), 2)
    bh = round(max(0.45, height + side / 2 + quiet + 0.05), 2)
    depth = round(float(rng.uniform(0.2, max_depth)), 2)
    x, y = slot.x, slot.y
    if slot.wall:  # back against the wall, half an interior wall plus a little air behind it
        x, y = x + math.cos(slot.yaw) * (0.1 + depth / 2), y + math.sin(slot.yaw) * (0.1 + depth / 2)
    color = tuple(round(float(c), 2) for c in rng.uniform(0.4, 0.8, 3))
    marker = MarkerSpec(dictionary, int(marker_id), side, "+x", height, 0.0, quiet)
    yaw = math.radians(round(math.degrees(slot.yaw)))  # whole degrees: the YAML form is exact
    return MarkerBox(round(x, 3), round(y, 3), yaw, (depth, bw, bh), color, (marker,))


def marker_front(box: MarkerBox, distance: float) -> tuple[float, float]:
    T = marker_pose(box, box.markers[0])
    p = T[:3, 3] + T[:3, 2] * distance
    return float(p[0]), float(p[1])


def distractor_marker(rng, cfg: FamilyConfig, target: tuple[str, int]) -> tuple[str, int]:
    """Another id of the target's dictionary, or a marker of a dictionary with another bit grid (then half the
    time with the target's id: the detector must not take it for the target)."""
    d, i = target
    others = [o for o in cfg.distractor_dictionaries if GRID_BITS.get(o) != GRID_BITS.get(d)]
    if not others or rng.random() < 0.5:
        return d, int(rng.choice([k for k in range(50) if k != i]))
    o = others[int(rng.integers(len(others)))]
    return o, i if rng.random() < 0.5 else int(rng.integers(50))


def _faces(slot: Slot, p, max_angle: float = math.radians(55)) -> bool:
    dx, dy = p[0] - slot.x, p[1] - slot.y
    return math.cos(slot.yaw) * dx + math.sin(slot.yaw) * dy > math.cos(max_angle) * math.hypot(dx, dy)


def _early(lay: Layout, slots: list[Slot]) -> list[Slot]:
    """Slots in sight of the start (through the layout's walls and fixtures) whose marker would face it."""
    spec = WorldSpec("layout", tuple(lay.walls), tuple(lay.fixtures), robot_start=lay.start)
    solid, origin = occupancy(spec, 0.0, 0.1)
    s = lay.start[:2]
    out = []
    for sl in slots:
        if not 1.5 <= math.dist(s, (sl.x, sl.y)) <= 9.0 or not _faces(sl, s):
            continue
        p = (sl.x + 0.6 * math.cos(sl.yaw), sl.y + 0.6 * math.sin(sl.yaw))  # in front of the face
        if line_of_sight(solid, origin, 0.1, s, p):
            out.append(sl)
    return out


def _clear(box: MarkerBox, boxes: list[MarkerBox], doors, start, cfg: FamilyConfig) -> bool:
    front = marker_front(box, cfg.free_in_front)
    if any(math.dist((box.x, box.y), p) < 1.2 or math.dist(front, p) < 1.0 for p in doors):
        return False
    if math.dist((box.x, box.y), start[:2]) < 1.2:
        return False
    return all(math.dist((box.x, box.y), (b.x, b.y)) > 1.2 for b in boxes)


def _markers(rng, cfg: FamilyConfig, lay: Layout):
    """The target's box and the distractors' boxes (in a random order: the spec's target names which), or None."""
    doors = door_points(lay.walls)
    dictionary = cfg.dictionaries[int(rng.integers(len(cfg.dictionaries)))]
    target = (dictionary, int(rng.integers(50)))
    tbox = None
    for _ in range(40):
        slot = lay.target_slots[int(rng.integers(len(lay.target_slots)))]
        cand = marker_box(rng, cfg, slot, *target, lay.max_depth)
        if _clear(cand, [], doors, lay.start, cfg):
            tbox = cand
            break
    if tbox is None:
        return None
    boxes = [tbox]
    n = int(rng.integers(cfg.distractors[0], cfg.distractors[1] + 1))
    early = _early(lay, lay.distractor_slots) if n and rng.random() < cfg.early_distractor else []
    for k in range(n):
        pool = early if k == 0 and early else lay.distractor_slots
        for _ in range(40):
            slot = pool[int(rng.integers(len(pool)))]
            if not slot.wall and pool is early:  # a free box turns its marker straight to the start
                slot = slot._replace(yaw=math.atan2(lay.start[1] - slot.y, lay.start[0] - slot.x))
            marker = distractor_marker(rng, cfg, target)
            if marker in [(b.markers[0].dictionary, b.markers[0].id) for b in boxes]:
                continue  # every marker of the world is another
            cand = marker_box(rng, cfg, slot, *marker, lay.max_depth)
            if _clear(cand, boxes, doors, lay.start, cfg):
                boxes.append(cand)
                break
    order = rng.permutation(len(boxes))
    return [boxes[i] for i in order], target


# ---------------------------------------------------------------------------------------------------- clutter
def _keep_out(lay: Layout, boxes: list[MarkerBox], cfg: FamilyConfig) -> list:
    keep = [(p, 1.0) for p in door_points(lay.walls)]
    keep.append(((lay.start[0], lay.start[1]), 0.9))
    for b in boxes:
        keep.append((marker_front(b, cfg.free_in_front), 1.0))
        keep.append(((b.x, b.y), 0.8))
    return keep


def clutter_item(rng, kind: str) -> tuple[str, tuple[float, float, float]]:
    """(shape, size) of a piece of clutter: ``desk``, ``cabinet``, ``chair``, ``bin``, ``crate``, ``small``."""
    u = lambda a, b: round(float(rng.uniform(a, b)), 2)  # noqa: E731
    if kind == "desk":
        return "box", (u(1.0, 1.4), u(0.6, 0.8), u(0.7, 0.78))
    if kind == "cabinet":
        return "box", (u(0.4, 0.9), u(0.4, 0.6), u(0.9, 1.6))
    if kind == "crate":
        return "box", (u(0.4, 1.0), u(0.4, 0.9), u(0.4, 1.2))
    if kind == "small":
        return "box", (u(0.2, 0.3), u(0.2, 0.3), u(0.3, 0.6))
    r = u(0.2, 0.28) if kind == "chair" else u(0.1, 0.16)
    return "cylinder", (2 * r, 2 * r, u(0.4, 0.9))


def scatter(rng, rect, n: int, kinds: tuple[str, ...], keep_out: list, placed: list, gap: float = 0.5):
    """Up to ``n`` pieces of clutter inside ``rect`` (x0, y0, x1, y1), clear of ``keep_out`` discs and ``gap`` m
    from the ``placed`` obstacles (wide enough for the robot, or against them); appended to ``placed``."""
    x0, y0, x1, y1 = rect
    for _ in range(n):
        for _try in range(20):
            shape, size = clutter_item(rng, kinds[int(rng.integers(len(kinds)))])
            rad = math.hypot(size[0], size[1]) / 2 if shape == "box" else size[0] / 2
            if x1 - x0 <= 2 * rad + 0.2 or y1 - y0 <= 2 * rad + 0.2:
                continue
            x = float(rng.uniform(x0 + rad + 0.1, x1 - rad - 0.1))
            y = float(rng.uniform(y0 + rad + 0.1, y1 - rad - 0.1))
            if any(math.dist((x, y), p) < r_keep + rad for p, r_keep in keep_out):
                continue
            if any(math.dist((x, y), (o.x, o.y)) < rad + _radius(o) + gap for o in placed):
                continue
            yaw = math.radians(round(float(rng.uniform(-180.0, 180.0)))) if shape == "box" else 0.0
            color = tuple(round(float(c), 2) for c in rng.uniform(0.25, 0.85, 3))
            placed.append(Obstacle(shape, round(x, 3), round(y, 3), yaw, size, color))
            break
    return placed


def _radius(o: Obstacle) -> float:
    return math.hypot(o.size[0], o.size[1]) / 2 if o.shape == "box" else o.size[0] / 2


def side_slots(rect, n: int, rng, margin: float = 0.5, sides=(0, 1, 2, 3)) -> list[Slot]:
    """``n`` wall slots on each chosen side of ``rect`` (0 bottom, 1 right, 2 top, 3 left), facing into it."""
    x0, y0, x1, y1 = rect
    out = []
    for k in sides:
        lo, hi = (x0, x1) if k in (0, 2) else (y0, y1)
        if hi - lo < 2 * margin:
            continue
        for _ in range(n):
            a = float(rng.uniform(lo + margin, hi - margin))
            if k == 0:
                out.append(Slot(a, y0, math.pi / 2))
            elif k == 2:
                out.append(Slot(a, y1, -math.pi / 2))
            elif k == 1:
                out.append(Slot(x1, a, math.pi))
            else:
                out.append(Slot(x0, a, 0.0))
    return out
