"""World descriptions: frozen dataclasses and their YAML format (see docs/worlds.md).

A world is a list of walls (segments with thickness, height and doorways), obstacles (boxes and cylinders), boxes
carrying ArUco markers on chosen faces, optional named rooms (labels only) and the robot's start pose.
Lengths in metres; angles in the YAML file in degrees (``yaw_deg``), in the dataclasses in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eventbot.errors import quote, shorten
from eventbot.yaml_loading import load_yaml
from perception.aruco.dictionaries import DICTIONARIES, dictionary_size, is_dictionary
from sim.errors import SimError
from sim.markers import face_frame

WORLDS_DIR = Path(__file__).with_name("worlds")
FACES = ("+x", "-x", "+y", "-y")
FLOOR_TILE = 1.0  # m, checkerboard floor: visual texture for the cameras
FLOOR_COLORS = ((0.62, 0.6, 0.56), (0.52, 0.5, 0.47))
ROBOT_RADIUS = 0.178  # m, the Kobuki base (Kobuki user guide: diameter 351.5 mm), as sim.robot.RobotConfig
MARKER_STANDOFF = 0.002  # m, the textured quad floats this far in front of its face (no depth fighting)


class WorldFileError(SimError):
    """A world file (or spec) is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Door:
    at: float  # m, distance of the doorway's centre from the wall's start point
    width: float  # m


@dataclass(frozen=True)
class Wall:
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = 0.1  # m, interior wall
    height: float = 2.0  # m, well above the camera's view of nearby walls
    doors: tuple[Door, ...] = ()
    color: tuple[float, float, float] = (0.85, 0.83, 0.78)

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    def solid_spans(self) -> list[tuple[float, float]]:
        """Intervals [a, b] of distance along the wall that are solid (between doorways)."""
        spans, s = [], 0.0
        for d in sorted(self.doors, key=lambda d: d.at):
            if d.at - d.width / 2 > s + 1e-9:
                spans.append((s, d.at - d.width / 2))
            s = d.at + d.width / 2
        if self.length > s + 1e-9:
            spans.append((s, self.length))
        return spans


@dataclass(frozen=True)
class Obstacle:
    shape: str  # "box" or "cylinder"
    x: float
    y: float
    yaw: float = 0.0  # rad
    size: tuple[float, float, float] = (0.5, 0.5, 0.5)  # box: full extents; cylinder: (2r, 2r, height)
    color: tuple[float, float, float] = (0.55, 0.45, 0.35)


@dataclass(frozen=True)
class MarkerSpec:
    dictionary: str = "DICT_4X4_50"
    id: int = 0
    side: float = 0.16  # m, side of the black square as printed
    face: str = "+x"  # box-local face carrying the marker
    height: float | None = None  # m, marker centre above the floor; None: the face's centre
    offset: float = 0.0  # m, sideways shift of the marker centre along the face (marker x axis)
    quiet_zone: float = 0.03  # m, white margin around the black square


@dataclass(frozen=True)
class MarkerBox:
    x: float
    y: float
    yaw: float = 0.0
    size: tuple[float, float, float] = (0.4, 0.4, 0.5)
    color: tuple[float, float, float] = (0.75, 0.6, 0.4)
    markers: tuple[MarkerSpec, ...] = ()


@dataclass(frozen=True)
class Room:
    name: str
    rect: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax


@dataclass(frozen=True)
class WorldSpec:
    name: str
    walls: tuple[Wall, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    marker_boxes: tuple[MarkerBox, ...] = ()
    rooms: tuple[Room, ...] = ()
    robot_start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, yaw (rad)
    explicit_bounds: tuple[float, float, float, float] | None = None
    source: str = field(default="<spec>", compare=False)
    # (dictionary, id) of the marker the mission goes to; None: the first marker. The other markers are
    # distractors, never to be approached (the random families other than apartment have some)
    target: tuple[str, int] | None = None

    @property
    def target_marker(self) -> MarkerSpec | None:
        """The marker the spec names as its target (or its first marker; None in a world without markers)."""
        markers = [m for b in self.marker_boxes for m in b.markers]
        if self.target is None:
            return markers[0] if markers else None
        return next((m for m in markers if (m.dictionary, m.id) == tuple(self.target)), None)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax): the file's ``bounds`` or the extent of all walls and objects."""
        if self.explicit_bounds is not None:
            return self.explicit_bounds
        ext = self.extent()
        if ext is None:
            x, y = self.robot_start[:2]
            return x, y, x, y
        x, y = self.robot_start[:2]
        return min(ext[0], x), min(ext[1], y), max(ext[2], x), max(ext[3], y)

    def extent(self) -> tuple[float, float, float, float] | None:
        """(xmin, ymin, xmax, ymax) of the walls and objects alone (None for a world without any)."""
        xs: list[float] = []
        ys: list[float] = []
        for w in self.walls:
            for p in (w.start, w.end):
                xs += [p[0] - w.thickness / 2, p[0] + w.thickness / 2]
                ys += [p[1] - w.thickness / 2, p[1] + w.thickness / 2]
        for o in (*self.obstacles, *self.marker_boxes):
            c, s = abs(math.cos(o.yaw)), abs(math.sin(o.yaw))
            hx = (c * o.size[0] + s * o.size[1]) / 2
            hy = (s * o.size[0] + c * o.size[1]) / 2
            xs += [o.x - hx, o.x + hx]
            ys += [o.y - hy, o.y + hy]
        return (min(xs), min(ys), max(xs), max(ys)) if xs else None


# ---------------------------------------------------------------------------------------------------- reading
class _Node:
    """A mapping from the YAML file with its key path, for error messages that name the file and key."""

    def __init__(self, data: Any, path: str, source: str):
        if not isinstance(data, dict):
            raise WorldFileError(
                f"{source}: {path or 'top level'}: expected a mapping, got {type(data).__name__}"
            )
        self.data, self.path, self.source, self.used = data, path, source, set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def fail(self, k: str, msg: str):
        raise WorldFileError(f"{self.source}: {shorten(self.key(k), 120)}: {msg}")

    def get(self, k: str, default: Any = ..., *, kind: str = "any") -> Any:
        self.used.add(k)
        if k not in self.data:
            if default is ...:
                self.fail(k, "required key is missing")
            return default
        return _convert(self.data[k], kind, lambda msg: self.fail(k, msg))

    def child(self, k: str, data: Any) -> _Node:
        return _Node(data, self.key(k), self.source)

    def items(self, k: str) -> list[tuple[str, Any]]:
        self.used.add(k)
        v = self.data.get(k, [])
        if v is None:
            return []
        if not isinstance(v, list):
            self.fail(k, f"expected a list, got {type(v).__name__}")
        return [(f"{k}[{i}]", item) for i, item in enumerate(v)]

    def done(self):
        extra = sorted(set(self.data) - self.used)
        if extra:
            self.fail(extra[0], f"unknown key (known here: {', '.join(sorted(self.used))})")


def _convert(v: Any, kind: str, fail) -> Any:
    def num(x):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            fail(f"expected a finite number, got {quote(x)}")
        return float(x)

    if kind == "any":
        return v
    if kind == "num":
        return num(v)
    if kind == "pos":
        x = num(v)
        if x <= 0:
            fail(f"expected a positive number, got {quote(v)}")
        return x
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            fail(f"expected an integer, got {quote(v)}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            fail(f"expected a string, got {quote(v)}")
        return v
    if kind.startswith("vec"):
        n = int(kind[3])
        if not isinstance(v, list | tuple) or len(v) != n:
            fail(f"expected a list of {n} numbers, got {quote(v)}")
        return tuple(num(x) for x in v)
    if kind == "pos3":
        t = _convert(v, "vec3", fail)
        if min(t) <= 0:
            fail(f"expected 3 positive numbers, got {quote(v)}")
        return t
    if kind == "color":
        t = _convert(v, "vec3", fail)
        if not all(0 <= c <= 1 for c in t):
            fail(f"expected an RGB colour with components in [0, 1], got {quote(v)}")
        return t
    raise AssertionError(kind)  # programming error, not input validation


def _yaw(node: _Node) -> float:
    return math.radians(node.get("yaw_deg", 0.0, kind="num"))


def _wall(n: _Node, defaults: _Node | None) -> Wall:
    thickness = n.get(
        "thickness", defaults.get("wall_thickness", 0.1, kind="pos") if defaults else 0.1, kind="pos"
    )
    height = n.get("height", defaults.get("wall_height", 2.0, kind="pos") if defaults else 2.0, kind="pos")
    w = Wall(
        start=n.get("from", kind="vec2"),
        end=n.get("to", kind="vec2"),
        thickness=thickness,
        height=height,
        color=n.get("color", Wall.color, kind="color"),
    )
    if w.length < 1e-6:
        n.fail("to", f"the wall has zero length (from == to == {w.start})")
    doors = []
    for key, item in n.items("doors"):
        d = n.child(key, item)
        door = Door(at=d.get("at", kind="num"), width=d.get("width", kind="pos"))
        if door.at - door.width / 2 < -1e-9 or door.at + door.width / 2 > w.length + 1e-9:
            d.fail(
                "at",
                f"doorway [{door.at - door.width / 2:.3f}, {door.at + door.width / 2:.3f}] m "
                f"does not fit in the wall of length {w.length:.3f} m",
            )
        d.done()
        doors.append(door)
    doors.sort(key=lambda d: d.at)
    for a, b in zip(doors, doors[1:]):
        if a.at + a.width / 2 > b.at - b.width / 2:
            n.fail("doors", f"doorways at {a.at} m and {b.at} m overlap")
    n.done()
    return Wall(w.start, w.end, w.thickness, w.height, tuple(doors), w.color)


def _obstacle(n: _Node) -> Obstacle:
    shape = n.get("shape", kind="str")
    x, y = n.get("pose", kind="vec2")
    yaw = _yaw(n)
    color = n.get("color", Obstacle.color, kind="color")
    if shape == "box":
        size = n.get("size", kind="pos3")
    elif shape == "cylinder":
        r, h = n.get("radius", kind="pos"), n.get("height", kind="pos")
        size = (2 * r, 2 * r, h)
    else:
        n.fail("shape", f"expected 'box' or 'cylinder', got {quote(shape)}")
    n.done()
    return Obstacle(shape, x, y, yaw, size, color)


def _marker(n: _Node, box_size: tuple[float, float, float]) -> MarkerSpec:
    m = MarkerSpec(
        dictionary=n.get("dictionary", MarkerSpec.dictionary, kind="str"),
        id=n.get("id", kind="int"),
        side=n.get("side", MarkerSpec.side, kind="pos"),
        face=n.get("face", MarkerSpec.face, kind="str"),
        height=n.get("height", kind="pos") if "height" in n.data else None,
        offset=n.get("offset", 0.0, kind="num"),
        quiet_zone=n.get("quiet_zone", MarkerSpec.quiet_zone, kind="num"),
    )
    n.done()
    if not is_dictionary(m.dictionary):
        n.fail(
            "dictionary",
            f"unknown ArUco dictionary {quote(m.dictionary)}; expected one of {', '.join(DICTIONARIES)}",
        )
    if not 0 <= m.id < dictionary_size(m.dictionary):
        n.fail("id", f"id {m.id} is outside {m.dictionary} (0..{dictionary_size(m.dictionary) - 1})")
    if m.face not in FACES:
        n.fail("face", f"expected one of {', '.join(FACES)}, got {quote(m.face)}")
    if m.quiet_zone < 0:
        n.fail("quiet_zone", f"expected a non-negative width, got {m.quiet_zone}")
    check_marker_fits(m, box_size, lambda key, msg: n.fail(key, msg))
    return m


def check_marker_fits(m: MarkerSpec, box_size, fail) -> None:
    """Raise through ``fail(key, message)`` when the marker with its quiet zone leaves its face."""
    face_width = box_size[1] if m.face in ("+x", "-x") else box_size[0]
    half = m.side / 2 + m.quiet_zone
    if abs(m.offset) + half > face_width / 2 + 1e-9:
        fail(
            "side",
            f"marker with quiet zone ({2 * half:.3f} m, offset {m.offset}) is wider than face "
            f"{m.face} ({face_width:.3f} m)",
        )
    h = box_size[2] / 2 if m.height is None else m.height
    if h - half < -1e-9 or h + half > box_size[2] + 1e-9:
        fail(
            "height",
            f"marker with quiet zone spans [{h - half:.3f}, {h + half:.3f}] m, outside the box "
            f"height [0, {box_size[2]:.3f}] m",
        )


def _marker_box(n: _Node) -> MarkerBox:
    x, y = n.get("pose", kind="vec2")
    size = n.get("size", MarkerBox.size, kind="pos3")
    markers = tuple(_marker(n.child(k, item), size) for k, item in n.items("markers"))
    box = MarkerBox(x, y, _yaw(n), size, n.get("color", MarkerBox.color, kind="color"), markers)
    n.done()
    return box


def spec_from_dict(data: Any, source: str = "<dict>") -> WorldSpec:
    """Parse and validate the YAML mapping of a world; errors name ``source`` and the key."""
    top = _Node(data, "", source)
    name = top.get("name", Path(source).stem, kind="str")
    defaults = top.child("defaults", top.get("defaults")) if "defaults" in top.data else None
    if defaults is not None:
        defaults.get("wall_thickness", 0.1, kind="pos")
        defaults.get("wall_height", 2.0, kind="pos")
        defaults.done()
    walls = tuple(_wall(top.child(k, d), defaults) for k, d in top.items("walls"))
    obstacles = tuple(_obstacle(top.child(k, d)) for k, d in top.items("obstacles"))
    boxes = tuple(_marker_box(top.child(k, d)) for k, d in top.items("marker_boxes"))
    rooms = []
    for k, d in top.items("rooms"):
        r = top.child(k, d)
        rect = r.get("rect", kind="vec4")
        if rect[2] <= rect[0] or rect[3] <= rect[1]:
            r.fail(
                "rect",
                f"expected [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {list(rect)}",
            )
        rooms.append(Room(r.get("name", k, kind="str"), rect))
        r.done()
    robot = top.child("robot", top.get("robot"))
    sx, sy = robot.get("start", kind="vec2")
    start = (sx, sy, _yaw(robot))
    robot.done()
    bounds = top.get("bounds", None, kind="vec4") if "bounds" in top.data else None
    if bounds is not None and (bounds[2] <= bounds[0] or bounds[3] <= bounds[1]):
        top.fail(
            "bounds",
            f"expected [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax, got {list(bounds)}",
        )
    target = _target(top.child("target", top.get("target")), boxes) if "target" in top.data else None
    top.done()
    spec = WorldSpec(name, walls, obstacles, boxes, tuple(rooms), start, bounds, source, target)
    problem = start_problem(spec)
    if problem:
        robot.fail("start", problem)
    return spec


def _target(n: _Node, boxes: tuple[MarkerBox, ...]) -> tuple[str, int]:
    """``target: {dictionary: D, id: N}``: one of the world's markers."""
    d = n.get("dictionary", kind="str")
    i = n.get("id", kind="int")
    n.done()
    found = sum(m.dictionary == d and m.id == i for b in boxes for m in b.markers)
    if found != 1:
        n.fail("id", f"the target {d} id {i} must be on exactly one marker of marker_boxes, found {found}")
    return d, i


def _inside(x: float, y: float, rect: tuple[float, float, float, float]) -> bool:
    return rect[0] <= x <= rect[2] and rect[1] <= y <= rect[3]


def start_problem(spec: WorldSpec, radius: float = ROBOT_RADIUS) -> str:
    """Why the robot (a disc of ``radius``) cannot start where the spec puts it; "" when it can. The start must
    lie inside the explicit bounds, inside the extent of the walls and objects (or inside a room), and the disc
    must not overlap an obstacle, a marker box or a solid part of a wall."""
    x, y = spec.robot_start[:2]
    b = spec.explicit_bounds
    if b is not None and not _inside(x, y, b):
        return f"({x:g}, {y:g}) lies outside the world bounds {b}"
    ext = spec.extent()
    if ext is not None and not _inside(x, y, ext) and not any(_inside(x, y, r.rect) for r in spec.rooms):
        e = tuple(round(v, 3) for v in ext)
        return f"({x:g}, {y:g}) lies outside the extent of the walls and objects {e} and outside every room"
    p = np.array([x, y])
    for kind, items in (("obstacles", spec.obstacles), ("marker_boxes", spec.marker_boxes)):
        for i, o in enumerate(items):
            d = p - (o.x, o.y)
            if getattr(o, "shape", "box") == "cylinder":
                gap = float(np.linalg.norm(d)) - o.size[0] / 2
            else:  # distance to the rotated rectangle (negative inside)
                c, s = math.cos(o.yaw), math.sin(o.yaw)
                q = np.abs([c * d[0] + s * d[1], -s * d[0] + c * d[1]]) - np.asarray(o.size[:2]) / 2
                gap = float(np.linalg.norm(np.maximum(q, 0.0)) + min(max(q[0], q[1]), 0.0))
            if gap < radius:
                return f"({x:g}, {y:g}): the robot (radius {radius:g} m) overlaps {kind}[{i}] at ({o.x:g}, {o.y:g})"
    for i, w in enumerate(spec.walls):
        a, e = np.asarray(w.start, float), np.asarray(w.end, float)
        if w.length == 0:
            continue
        u = (e - a) / w.length
        along = float(np.clip((p - a) @ u, 0.0, w.length))
        if any(s0 <= along <= s1 for s0, s1 in w.solid_spans()):
            gap = float(np.linalg.norm(p - a - along * u)) - w.thickness / 2
            if gap < radius:
                return f"({x:g}, {y:g}): the robot (radius {radius:g} m) overlaps walls[{i}]"
    return ""


def load_world_spec(name_or_path: str | Path) -> WorldSpec:
    """A world by the name of a shipped world (``sim/worlds/<name>.yaml``) or by the path of a YAML file (read
    with the project's bounded loader: size, alias expansion and duplicate keys checked)."""
    p = Path(name_or_path)
    if not p.suffix and not p.exists():
        shipped = WORLDS_DIR / f"{name_or_path}.yaml"
        if not shipped.exists():
            names = sorted(f.stem for f in WORLDS_DIR.glob("*.yaml"))
            raise WorldFileError(
                f"no world named {quote(str(name_or_path))}; shipped worlds: {', '.join(names)}"
            )
        p = shipped
    if not p.exists():
        raise WorldFileError(f"{p}: world file not found")
    if not p.is_file():
        raise WorldFileError(f"{p}: not a file")
    data = load_yaml(p, error=WorldFileError, what="world file")
    return spec_from_dict(data, str(p))


def spec_to_dict(spec: WorldSpec) -> dict:
    """The YAML mapping of a spec (inverse of :func:`spec_from_dict`)."""

    def deg(a):
        return round(math.degrees(a), 6)

    d: dict[str, Any] = {"name": spec.name}
    if spec.explicit_bounds is not None:
        d["bounds"] = list(spec.explicit_bounds)
    d["robot"] = {"start": list(spec.robot_start[:2]), "yaw_deg": deg(spec.robot_start[2])}
    d["rooms"] = [{"name": r.name, "rect": list(r.rect)} for r in spec.rooms]
    d["walls"] = [
        {
            "from": list(w.start),
            "to": list(w.end),
            "thickness": w.thickness,
            "height": w.height,
            "color": list(w.color),
            "doors": [{"at": dr.at, "width": dr.width} for dr in w.doors],
        }
        for w in spec.walls
    ]
    obs = []
    for o in spec.obstacles:
        e: dict[str, Any] = {
            "shape": o.shape,
            "pose": [o.x, o.y],
            "yaw_deg": deg(o.yaw),
            "color": list(o.color),
        }
        if o.shape == "box":
            e["size"] = list(o.size)
        else:
            e["radius"], e["height"] = o.size[0] / 2, o.size[2]
        obs.append(e)
    d["obstacles"] = obs
    d["marker_boxes"] = [
        {
            "pose": [b.x, b.y],
            "yaw_deg": deg(b.yaw),
            "size": list(b.size),
            "color": list(b.color),
            "markers": [{k: v for k, v in vars(m).items() if v is not None} for m in b.markers],
        }
        for b in spec.marker_boxes
    ]
    if spec.target is not None:
        d["target"] = {"dictionary": spec.target[0], "id": int(spec.target[1])}
    return d


def marker_pose(box: MarkerBox, m: MarkerSpec) -> np.ndarray:
    """T_world_marker of a marker on a box face (at the textured quad, just in front of the face)."""
    normals = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}
    nx, ny = normals[m.face]
    half_depth = box.size[0] / 2 if m.face in ("+x", "-x") else box.size[1] / 2
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    n_world = np.array([c * nx - s * ny, s * nx + c * ny, 0.0])
    x_axis = np.cross([0.0, 0.0, 1.0], n_world)
    h = box.size[2] / 2 if m.height is None else m.height
    centre = np.array([box.x, box.y, h]) + n_world * (half_depth + MARKER_STANDOFF) + x_axis * m.offset
    return face_frame(n_world, centre)
