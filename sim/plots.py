"""Figures of a world: a top-down map with the robot's path, and a lidar scan (matplotlib, Agg)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.world_spec import WorldSpec, marker_pose


def _axes(figsize=(7, 7)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=figsize)
    return plt, fig, ax


def _rect_patch(cx, cy, sx, sy, yaw, **kw):
    from matplotlib.patches import Polygon

    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(-sx / 2, -sy / 2), (sx / 2, -sy / 2), (sx / 2, sy / 2), (-sx / 2, sy / 2)]
    return Polygon([(cx + c * x - s * y, cy + s * x + c * y) for x, y in pts], closed=True, **kw)


def draw_world(ax, spec: WorldSpec) -> None:
    """Walls, obstacles, marker boxes (marker face in red with its id), room labels and the start pose."""
    from matplotlib.patches import Circle

    for r in spec.rooms:
        ax.text(
            (r.rect[0] + r.rect[2]) / 2,
            (r.rect[1] + r.rect[3]) / 2,
            r.name,
            ha="center",
            va="center",
            color="0.6",
            fontsize=9,
        )
    for w in spec.walls:
        ux, uy = (w.end[0] - w.start[0]) / w.length, (w.end[1] - w.start[1]) / w.length
        for a, b in w.solid_spans():
            a -= w.thickness / 2 if a <= 1e-9 else 0.0
            b += w.thickness / 2 if b >= w.length - 1e-9 else 0.0
            m = (a + b) / 2
            ax.add_patch(
                _rect_patch(
                    w.start[0] + ux * m,
                    w.start[1] + uy * m,
                    b - a,
                    w.thickness,
                    math.atan2(uy, ux),
                    color="0.2",
                )
            )
    for o in spec.obstacles:
        if o.shape == "cylinder":
            ax.add_patch(Circle((o.x, o.y), o.size[0] / 2, color=o.color))
        else:
            ax.add_patch(_rect_patch(o.x, o.y, o.size[0], o.size[1], o.yaw, color=o.color))
    for b in spec.marker_boxes:
        ax.add_patch(_rect_patch(b.x, b.y, b.size[0], b.size[1], b.yaw, color=b.color))
        for m in b.markers:
            T = marker_pose(b, m)
            p, xa, n = T[:3, 3], T[:3, 0], T[:3, 2]
            e = np.array([p - xa * m.side / 2, p + xa * m.side / 2])
            ax.plot(e[:, 0], e[:, 1], color="red", lw=3)
            ax.annotate(
                f"{m.dictionary.replace('DICT_', '')} #{m.id}",
                p[:2] + n[:2] * 0.25,
                color="red",
                fontsize=8,
                ha="center",
            )
    x, y, yaw = spec.robot_start
    ax.add_patch(Circle((x, y), 0.178, fill=False, color="tab:blue"))
    ax.arrow(x, y, 0.3 * math.cos(yaw), 0.3 * math.sin(yaw), width=0.02, color="tab:blue")
    xmin, ymin, xmax, ymax = spec.bounds
    ax.set_xlim(xmin - 0.2, xmax + 0.2)
    ax.set_ylim(ymin - 0.2, ymax + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def save_topdown(
    path: Path,
    spec: WorldSpec,
    truth: np.ndarray | None = None,
    odom: np.ndarray | None = None,
    title: str | None = None,
) -> None:
    """Top-down image of the world with the true path and the odometry path (N x 2 arrays)."""
    plt, fig, ax = _axes()
    draw_world(ax, spec)
    if truth is not None and len(truth):
        ax.plot(truth[:, 0], truth[:, 1], color="tab:green", lw=1.5, label="ground truth")
    if odom is not None and len(odom):
        ax.plot(odom[:, 0], odom[:, 1], color="tab:orange", lw=1, ls="--", label="wheel odometry")
    if truth is not None or odom is not None:
        ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or spec.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_lidar(
    path: Path, scan, pose: tuple[float, float, float] | None = None, spec: WorldSpec | None = None
) -> None:
    """A lidar scan as points; in the world frame over the map when ``pose`` and ``spec`` are given."""
    plt, fig, ax = _axes((6, 6))
    ok = np.isfinite(scan.ranges)
    a, r = scan.angles[ok], scan.ranges[ok]
    ox, oy = scan.T_base_lidar[0, 3], scan.T_base_lidar[1, 3]
    px, py = ox + r * np.cos(a), oy + r * np.sin(a)
    if pose is not None:
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        px, py = x + c * px - s * py, y + s * px + c * py
        if spec is not None:
            draw_world(ax, spec)
        ax.plot([x], [y], "o", color="tab:blue")
    else:
        ax.plot([0], [0], "o", color="tab:blue")
        ax.set_aspect("equal")
    ax.scatter(px, py, s=3, color="tab:red", label=f"lidar t={scan.t:.2f} s ({ok.sum()} returns)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
