"""What the watchers of a run (the video, the live view) read: the session's state after a tick, and the latest
sensor data and perception results handed to the sinks.

:class:`WatchSink` is a :class:`perception.messages.MessageSink` that keeps what it is given (the latest camera
images, detections, event frame and tracked features, lidar scan) instead of turning it into ROS messages, and
is called after every tree tick with the session (``on_tick``, :meth:`behaviors.session.MissionSession._tick`).
:func:`mission_state` reads the rest from the session's handles (SLAM pose and grid, blackboard plan, goal and
marker estimate, the tree's active branch). :class:`MapFrame` maps world metres to pixels of the map image
(``OccupancyGrid.to_image``: top row = largest y), the same for both watchers.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np
import py_trees

from behaviors.tree import active_branch
from perception.messages import MessageSink


class MissionState(NamedTuple):
    """The session as a watcher sees it after a tick (world frame = map frame, metres)."""

    t: float  # s of robot time since the session started (sim time in simulation)
    pose: np.ndarray | None  # SLAM (x, y, yaw); None before the first scan match
    gt_pose: np.ndarray | None  # ground truth (x, y, yaw) where the backend has it (evaluation only)
    path: np.ndarray | None  # N x 2, the last planned path
    goal: np.ndarray | None  # (x, y, yaw), the standoff goal
    marker: np.ndarray | None  # (x, y, z), the marker estimate
    frontier: np.ndarray | None  # (x, y), the frontier the exploration is driving to
    branch: str  # the tree's active branch, e.g. 'Task > Explore > Explore_Frontiers'
    status: str  # the root's status


def _frontier_target(root) -> np.ndarray | None:
    from behaviors.navigation import ExploreFrontiers

    for node in root.iterate():
        if isinstance(node, ExploreFrontiers) and node.status == py_trees.common.Status.RUNNING:
            return None if node.target is None else np.asarray(node.target, dtype=np.float64)
    return None


def elapsed(session) -> float:
    """Robot-clock seconds since the session started (its ``t0``: 0 in simulation)."""
    return session.time - getattr(session, "t0", 0.0)


def mission_state(session) -> MissionState:
    bb = py_trees.blackboard.Blackboard
    slam, root = session.slam, session.tree.root
    path, goal, marker = bb.get("/path"), bb.get("/goal"), bb.get("/marker")
    gt = session.backend.ground_truth_pose()
    return MissionState(
        t=elapsed(session),
        pose=np.asarray(slam.pose, dtype=np.float64) if slam.T_map_odom is not None else None,
        gt_pose=None if gt is None else np.asarray(gt, dtype=np.float64),
        path=None if path is None or not len(path) else np.asarray(path, dtype=np.float64)[:, :2],
        goal=None if goal is None else np.asarray(goal, dtype=np.float64),
        marker=None if marker is None else np.asarray(marker.position, dtype=np.float64),
        frontier=_frontier_target(root),
        branch=active_branch(root) or root.status.name,
        status=root.status.name,
    )


class MapFrame:
    """World (x, y) in metres -> pixels of the grid's image (``to_image``: column = x, top row = largest y),
    scaled by ``scale`` pixels per cell."""

    def __init__(self, grid, scale: float = 1.0):
        self.rows, self.cols = grid.logodds.shape
        self.x0, self.y0 = (float(v) for v in grid.origin)
        self.res = float(grid.resolution)
        self.scale = float(scale)

    def pixels(self, xy) -> np.ndarray:
        """N x 2 float pixel coordinates (u right, v down) of N x 2 world points."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        u = (p[:, 0] - self.x0) / self.res
        v = self.rows - (p[:, 1] - self.y0) / self.res
        return np.column_stack([u, v]) * self.scale


def frontier_cells(free: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """Free cells next to an unknown one (4-neighbourhood), as a boolean grid."""
    near = np.zeros_like(unknown)
    near[1:] |= unknown[:-1]
    near[:-1] |= unknown[1:]
    near[:, 1:] |= unknown[:, :-1]
    near[:, :-1] |= unknown[:, 1:]
    return free & near


def scan_world(scan, pose, T_base_lidar) -> np.ndarray | None:
    """The lidar points of ``scan`` in the map frame at the SLAM ``pose``."""
    if scan is None or pose is None:
        return None
    a, r = np.asarray(scan.angles, dtype=np.float64), np.asarray(scan.ranges, dtype=np.float64)
    ok = np.isfinite(r) & (r < scan.range_max)
    lx, ly, lyaw = T_base_lidar[0, 3], T_base_lidar[1, 3], math.atan2(T_base_lidar[1, 0], T_base_lidar[0, 0])
    bx = lx + r[ok] * np.cos(a[ok] + lyaw)
    by = ly + r[ok] * np.sin(a[ok] + lyaw)
    x, y, yaw = pose
    c, sn = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * bx - sn * by, y + sn * bx + c * by])


FRONTIER_RGB = (0, 200, 200)


def grid_rgb(grid) -> np.ndarray:
    """The grid as an RGB image like ``OccupancyGrid.to_image`` (top row = largest y): free white, occupied
    black, unknown grey, frontier cells (free next to unknown) cyan."""
    free, unknown = grid.free(), grid.unknown()
    img = np.full(free.shape + (3,), 128, dtype=np.uint8)
    img[free] = 255
    img[grid.occupied()] = 0
    img[frontier_cells(free, unknown)] = FRONTIER_RGB
    return img[::-1]


class WatchSink(MessageSink):
    """A sink that keeps the latest data it is handed (no messages built); subclasses render it in
    :meth:`on_tick`. ``write_*`` methods not overridden here drop their data."""

    def __init__(self):
        super().__init__()
        self.images: deque = deque(maxlen=8)  # the latest camera readings (CameraImage)
        self.detections: tuple[float, list] | None = None  # (image stamp, detections) of the latest detection
        self.events: tuple[float, np.ndarray, int, int] | None = None  # (t, events, width, height)
        self.features: tuple[float, np.ndarray] | None = None  # (t, K x 2 pixels)
        self.scan = None  # the latest LidarScan
        self.tree_text: str = ""
        self.grid_changed = False  # a new map was handed over since the watcher last read it

    def emit(self, topic: str, msg: dict, t: float) -> None:
        """Messages are not built by watchers."""

    def write_clock(self, t: float) -> None:
        pass

    def write_static_tf(self, *args, **kwargs) -> None:
        pass

    def write_odom(self, reading) -> None:
        pass

    def write_camera(self, reading) -> None:
        self.images.append(reading)

    def write_scan(self, reading) -> None:
        self.scan = reading

    def write_map(self, grid, t: float, T_map_odom=None) -> None:
        self.grid_changed = True

    def write_aruco(self, detections, t: float, stamp_t: float | None = None) -> None:
        self.detections = (float(t if stamp_t is None else stamp_t), list(detections))

    def write_tree(self, text: str, t: float) -> None:
        self.tree_text = text

    def write_events(self, events: np.ndarray, width: int, height: int, t: float) -> None:
        self.events = (float(t), events, int(width), int(height))

    def write_features(self, positions: np.ndarray, t: float) -> None:
        self.features = (float(t), np.asarray(positions, dtype=np.float64).reshape(-1, 2))

    def camera_view(self):
        """(image reading, its detections): the image the latest detections were found in when it is still
        here, else the latest image with none; (None, []) before the first image."""
        if self.detections is not None:
            stamp, dets = self.detections
            for img in reversed(self.images):
                if abs(img.stamp - stamp) < 1e-6:
                    return img, dets
        return (self.images[-1], []) if self.images else (None, [])

    def on_tick(self, session) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:
        pass
