"""Is a world solvable? A check on a grid, shared by every family of random worlds (and usable on any world)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim.world_spec import WorldSpec, marker_pose


class Solvability(NamedTuple):
    ok: bool
    problems: tuple[str, ...]


# ---------------------------------------------------------------------------------------------------- checking
def occupancy(spec: WorldSpec, inflate: float = 0.0, resolution: float = 0.05):
    """Boolean grid (rows y, cols x) of cells within ``inflate`` of any solid; returns (grid, origin xy)."""
    xmin, ymin, xmax, ymax = spec.bounds
    nx, ny = int(math.ceil((xmax - xmin) / resolution)), int(math.ceil((ymax - ymin) / resolution))
    xs = xmin + (np.arange(nx) + 0.5) * resolution
    ys = ymin + (np.arange(ny) + 0.5) * resolution
    X, Y = np.meshgrid(xs, ys)
    occ = np.zeros((ny, nx), dtype=bool)

    def rect(cx, cy, hx, hy, yaw):
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = X - cx, Y - cy
        lx, ly = np.abs(c * dx + s * dy) - hx, np.abs(-s * dx + c * dy) - hy
        d = np.hypot(np.maximum(lx, 0), np.maximum(ly, 0))
        occ[(d <= inflate) & True] = True

    for w in spec.walls:
        ux, uy = (w.end[0] - w.start[0]) / w.length, (w.end[1] - w.start[1]) / w.length
        yaw = math.atan2(uy, ux)
        for a, b in w.solid_spans():
            a -= w.thickness / 2 if a <= 1e-9 else 0.0
            b += w.thickness / 2 if b >= w.length - 1e-9 else 0.0
            m = (a + b) / 2
            rect(w.start[0] + ux * m, w.start[1] + uy * m, (b - a) / 2, w.thickness / 2, yaw)
    for o in spec.obstacles:
        if o.shape == "cylinder":
            occ[np.hypot(X - o.x, Y - o.y) <= o.size[0] / 2 + inflate] = True
        else:
            rect(o.x, o.y, o.size[0] / 2, o.size[1] / 2, o.yaw)
    for b in spec.marker_boxes:
        rect(b.x, b.y, b.size[0] / 2, b.size[1] / 2, b.yaw)
    return occ, (xmin, ymin)


def check_solvable(
    spec: WorldSpec,
    robot_radius: float = 0.178,
    free_in_front: float = 0.5,
    resolution: float = 0.05,
    max_cutoff: float | None = None,
) -> Solvability:
    """Can the robot (a disc) reach every room and a pose ``free_in_front`` m in front of every marker? And
    does the world's target (``spec.target``, when it names one) stand on exactly one marker? With
    ``max_cutoff`` (m^2), also: no region of free space larger than that is cut off from the start (clutter
    must not close a corridor; the random families other than ``apartment`` ask for it)."""
    from scipy import ndimage

    problems = list(target_problems(spec))
    cspace, (x0, y0) = occupancy(spec, robot_radius + 0.02, resolution)
    solid, _ = occupancy(spec, 0.0, resolution)

    def cell(x, y):
        return int((y - y0) / resolution), int((x - x0) / resolution)

    labels, _ = ndimage.label(~cspace)
    sr, sc = cell(*spec.robot_start[:2])
    if not (0 <= sr < labels.shape[0] and 0 <= sc < labels.shape[1]) or cspace[sr, sc]:
        return Solvability(False, ("the robot's start pose collides with an obstacle or wall",))
    reach = labels == labels[sr, sc]
    if max_cutoff is not None:
        problems += _cut_off(labels, labels[sr, sc], max_cutoff, resolution, (x0, y0))
    for room in spec.rooms:
        x_a, y_a, x_b, y_b = room.rect
        (ra, ca), (rb, cb) = cell(x_a, y_a), cell(x_b, y_b)
        if not reach[max(ra, 0) : rb + 1, max(ca, 0) : cb + 1].any():
            problems.append(f"room {room.name} is not reachable")
    for box in spec.marker_boxes:
        for m in box.markers:
            T = marker_pose(box, m)
            centre, normal = T[:3, 3], T[:3, 2]
            steps = np.linspace(0.05, free_in_front, 10)
            for s in steps:
                p = centre + normal * s
                r, c = cell(p[0], p[1])
                if solid[r, c]:
                    problems.append(f"marker {m.id}: something stands within {free_in_front} m of its face")
                    break
            p = centre + normal * (free_in_front + robot_radius)
            r, c = cell(p[0], p[1])
            if not (0 <= r < reach.shape[0] and 0 <= c < reach.shape[1]) or not reach[r, c]:
                problems.append(f"marker {m.id}: the robot cannot reach {free_in_front} m in front of it")
    return Solvability(not problems, tuple(problems))


def target_problems(spec: WorldSpec) -> tuple[str, ...]:
    """The target the spec names must be on exactly one marker ("" problems when it names none)."""
    if spec.target is None:
        return ()
    d, i = spec.target
    n = sum(m.dictionary == d and m.id == i for b in spec.marker_boxes for m in b.markers)
    if n == 1:
        return ()
    return (f"target {d} id {i} is on {n} markers (expected exactly one)",)


def _cut_off(labels, start_label: int, max_cutoff: float, resolution: float, origin) -> list[str]:
    """Free regions (components of the configuration space) other than the start's, larger than ``max_cutoff``."""
    counts = np.bincount(labels.ravel())
    out = []
    for lab in np.flatnonzero(counts * resolution**2 > max_cutoff):
        if lab == 0 or lab == start_label:
            continue
        rows, cols = np.nonzero(labels == lab)
        x, y = origin[0] + (cols.mean() + 0.5) * resolution, origin[1] + (rows.mean() + 0.5) * resolution
        area = counts[lab] * resolution**2
        out.append(f"a free region of {area:.2f} m^2 around ({x:.2f}, {y:.2f}) is cut off from the start")
    return out


def line_of_sight(solid: np.ndarray, origin, resolution: float, a, b) -> bool:
    """No solid cell on the segment from ``a`` to ``b`` (world xy), on the grid of :func:`occupancy`."""
    n = max(2, int(math.dist(a, b) / (resolution / 2)))
    xs = np.linspace(a[0], b[0], n)
    ys = np.linspace(a[1], b[1], n)
    r = ((ys - origin[1]) / resolution).astype(int)
    c = ((xs - origin[0]) / resolution).astype(int)
    ok = (r >= 0) & (r < solid.shape[0]) & (c >= 0) & (c < solid.shape[1])
    return bool(ok.all() and not solid[r, c].any())
