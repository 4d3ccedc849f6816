"""py_trees behaviours of the mission.

Lifecycle (py_trees): ``__init__`` holds configuration only, ``setup(**kwargs)`` receives the handles
(``robot``: :class:`behaviors.interface.RobotInterface`, ``slam``: a :class:`perception.slam.ScanMatchingSlam`,
``detector``: anything with ``detect(rgb, t) -> list`` of detections with ``id`` and ``T_cam_marker``, or
``detector_factory(image) -> detector``), ``update`` never blocks. Sensors write the blackboard, task
behaviours read it. Time is the robot clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.frontiers import (
    CameraCoverage,
    CoverageConfig,
    FrontierConfig,
    InspectionTarget,
    find_frontiers,
    inspection_targets,
)
from behaviors.planning import (
    ControllerConfig,
    PathFollower,
    PlannerConfig,
    cost_grid,
    obstacle_ahead,
    plan_path,
    wrap,
)
from perception.slam import se3_from_se2

# Blackboard keys and their initial values.
BB_DEFAULTS = {
    "t": 0.0,  # robot clock at the last sensor poll
    "pose": None,  # (x, y, yaw) SLAM pose of the base in the map frame
    "scan_points": None,  # N x 2 latest lidar points in the base frame
    "grid": None,  # perception.mapping.OccupancyGrid
    "new_images": [],  # images delivered at this tick
    "marker": None,  # MarkerEstimate of the target, once detected
    "goal": None,  # (x, y, yaw) standoff goal
    "stuck": False,  # set by a navigator that cannot move, cleared by Recover
    "explored": False,  # no reachable frontier left
    "arrived": False,  # the standoff was confirmed
    "failure_reason": None,
    "path": None,  # N x 2 current path, for plotting
    "recoveries": 0,
    "coverage": None,  # behaviors.frontiers.CameraCoverage: surfaces the camera has seen
    "goal_view": None,  # (x, y, yaw) current inspection viewpoint
    "last_image_stamp": -1.0,  # capture time of the latest image processed
}


def init_blackboard() -> None:
    """Reset the global blackboard to the mission's initial values."""
    py_trees.blackboard.Blackboard.clear()
    for k, v in BB_DEFAULTS.items():
        py_trees.blackboard.Blackboard.set("/" + k, list(v) if isinstance(v, list) else v)


class _Node(py_trees.behaviour.Behaviour):
    """A behaviour with blackboard access to the given keys and the robot handle."""

    READ: tuple[str, ...] = ()
    WRITE: tuple[str, ...] = ()

    def __init__(self, name: str):
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        for k in self.READ:
            self.bb.register_key(key=k, access=Access.READ)
        for k in self.WRITE:
            self.bb.register_key(key=k, access=Access.WRITE)
        self.robot = None

    def setup(self, **kwargs) -> None:
        self.robot = kwargs.get("robot", self.robot)

    def now(self) -> float:
        return float(self.robot.now())


# --- sensors -> blackboard --------------------------------------------------------------------------------------
class SensorsToBlackboard(_Node):
    """Polls the robot, feeds odometry and scans to SLAM (which updates the map), writes pose, scan, images."""

    WRITE = ("t", "pose", "scan_points", "grid", "new_images")

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", getattr(self, "slam", None))

    def update(self) -> Status:
        batch = self.robot.poll()
        # merge odometry and scans in time order so every scan has odometry up to its time
        events = [(o.t, 0, o) for o in batch.odometry] + [(s.t, 1, s) for s in batch.scans]
        for _, kind, r in sorted(events, key=lambda e: (e[0], e[1])):
            if kind == 0:
                self.slam.add_odometry(r.t, (r.x, r.y, r.yaw))
            elif self.slam.T_map_odom is not None:
                self.slam.process_scan(r.t, r.angles, r.ranges, r.range_max, r.T_base_lidar, r.range_min)
                self.bb.scan_points = self.slam.scan_points_base(
                    r.angles, r.ranges, r.range_max, r.T_base_lidar
                )
        self.bb.t = self.now()
        if self.slam.T_map_odom is not None:
            self.bb.pose = self.slam.pose
        self.bb.grid = self.slam.grid
        self.bb.new_images = list(batch.images)
        self.feedback_message = f"{len(batch.scans)} scans, {len(batch.images)} images"
        return Status.RUNNING


# --- Detect_ArUco -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DetectionConfig:
    max_distance: float = (
        3.0  # m, farther detections are not used for the estimate (pose error grows with d^2)
    )
    max_reprojection_error: float = 2.0  # px
    min_detections: int = 3  # detections before the marker counts as known
    outlier_distance: float = 0.15  # m from the median: rejected


class MarkerObservation(NamedTuple):
    t: float
    position: np.ndarray  # world (x, y, z) of the marker centre
    normal: np.ndarray  # world unit (x, y) of the marker's outward normal
    distance: float  # camera to marker (m)


class MarkerEstimate(NamedTuple):
    position: np.ndarray  # world (x, y, z)
    normal: np.ndarray  # unit (x, y)
    n: int  # observations used
    first_seen: float
    last_seen: float


@dataclass
class MarkerEstimator:
    """Weighted average of world-frame observations (weight 1/d^2), median-based outlier rejection."""

    config: DetectionConfig = field(default_factory=DetectionConfig)
    observations: list = field(default_factory=list)

    def add(self, obs: MarkerObservation) -> None:
        self.observations.append(obs)

    def estimate(self) -> MarkerEstimate | None:
        if len(self.observations) < self.config.min_detections:
            return None
        P = np.array([o.position for o in self.observations])
        N = np.array([o.normal for o in self.observations])
        d = np.array([o.distance for o in self.observations])
        med = np.median(P, axis=0)
        ok = np.linalg.norm(P - med, axis=1) <= self.config.outlier_distance
        if ok.sum() < self.config.min_detections:
            return None
        w = 1.0 / np.maximum(d[ok], 0.3) ** 2
        pos = (P[ok] * w[:, None]).sum(0) / w.sum()
        nrm = (N[ok] * w[:, None]).sum(0)
        nrm = nrm / max(np.linalg.norm(nrm), 1e-9)
        ts = [o.t for o in self.observations]
        return MarkerEstimate(pos, nrm, int(ok.sum()), min(ts), max(ts))


class DetectAruco(_Node):
    """Runs the detector on every new image; target detections become world-frame observations."""

    READ = ("new_images",)
    WRITE = ("marker",)

    def __init__(self, name: str, target_id: int, config: DetectionConfig | None = None):
        super().__init__(name)
        self.target_id = int(target_id)
        self.config = config or DetectionConfig()
        self.estimator = MarkerEstimator(self.config)
        self.frames: list = []  # (image, detections) of frames with the target, for overlays
        self.max_frames = 24  # the first half kept, the second half a rolling window of the latest
        self.n_target_frames = 0
        self.n_images = 0
        self.detector = None
        self.detector_factory = None
        self.slam = None

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", self.slam)
        self.detector = kwargs.get("detector", self.detector)
        self.detector_factory = kwargs.get("detector_factory", self.detector_factory)

    def update(self) -> Status:
        for img in self.bb.new_images:
            self.n_images += 1
            if self.detector is None:
                self.detector = self.detector_factory(img)
            dets = self.detector.detect(img.rgb, t=img.stamp)
            mine = [d for d in dets if int(d.id) == self.target_id]
            if mine:
                self._keep_frame(img, dets)
            for det in mine:
                obs = self._observe(img, det)
                if obs is not None:
                    self.estimator.add(obs)
        est = self.estimator.estimate()
        if est is not None:
            self.bb.marker = est
            self.feedback_message = f"marker {self.target_id} at {np.round(est.position, 3)} ({est.n} obs)"
        return Status.RUNNING

    def _keep_frame(self, img, dets) -> None:
        self.n_target_frames += 1
        half = self.max_frames // 2
        if len(self.frames) < self.max_frames:
            self.frames.append((img, dets))
        else:
            self.frames[half:] = self.frames[half + 1 :] + [(img, dets)]

    def _observe(self, img, det) -> MarkerObservation | None:
        if det.T_cam_marker is None:
            return None
        T_cam_marker = np.asarray(det.T_cam_marker, dtype=np.float64)
        dist = float(np.linalg.norm(T_cam_marker[:3, 3]))
        err = float(getattr(det, "reprojection_error", 0.0) or 0.0)
        if dist > self.config.max_distance or err > self.config.max_reprojection_error:
            return None
        T_world_base = se3_from_se2(self.slam.pose_at(img.stamp))
        T_world_marker = T_world_base @ np.asarray(img.T_base_cam) @ T_cam_marker
        n = T_world_marker[:2, 2]
        if np.linalg.norm(n) < 0.5:  # marker lying flat: no usable facing direction
            return None
        return MarkerObservation(float(img.stamp), T_world_marker[:3, 3].copy(), n / np.linalg.norm(n), dist)


# --- task conditions and actions ----------------------------------------------------------------------------------
class MarkerKnown(_Node):
    READ = ("marker",)

    def update(self) -> Status:
        return Status.SUCCESS if self.bb.marker is not None else Status.FAILURE


class ComputeStandoffGoal(_Node):
    """Goal = marker position + standoff along its normal, facing the marker."""

    READ = ("marker",)
    WRITE = ("goal",)

    def __init__(self, name: str, standoff: float = 0.5):
        super().__init__(name)
        self.standoff = float(standoff)  # m, default 0.5 m in front of the marker

    def update(self) -> Status:
        m = self.bb.marker
        if m is None:
            return Status.FAILURE
        p = np.asarray(m.position[:2]) + self.standoff * np.asarray(m.normal)
        self.bb.goal = np.array([p[0], p[1], np.arctan2(-m.normal[1], -m.normal[0])])
        return Status.SUCCESS


@dataclass(frozen=True)
class NavConfig:
    replan_period: float = 2.0  # s of sim time between replans (the map changes)
    goal_moved: float = 0.05  # m, a goal that moved more than this triggers a replan
    blocked_timeout: float = 3.0  # s blocked by an obstacle ahead before declaring "stuck"
    progress_timeout: float = 12.0  # s without 0.1 m progress before declaring "stuck"
    no_path_cooldown: float = 2.0  # s before retrying a goal A* could not reach
    direct_reach: float = 0.6  # m, a snapped path end this close to the goal is extended to the goal


class _Driver:
    """Shared bookkeeping of a navigator: follower, blocked and progress timers."""

    def __init__(self, nav: NavConfig):
        self.nav = nav
        self.follower: PathFollower | None = None
        self.blocked_since: float | None = None
        self.best_remaining = np.inf
        self.progress_t = 0.0
        self.planned_t = -np.inf

    def reset(self, t: float) -> None:
        self.follower, self.blocked_since, self.best_remaining, self.progress_t = None, None, np.inf, t

    def stuck(self, t: float, pose, cmd) -> bool:
        if cmd.blocked:
            self.blocked_since = t if self.blocked_since is None else self.blocked_since
        else:
            self.blocked_since = None
        rem = self.follower.remaining(pose)
        if rem < self.best_remaining - 0.1:
            self.best_remaining, self.progress_t = rem, t
        blocked = self.blocked_since is not None and t - self.blocked_since > self.nav.blocked_timeout
        return blocked or t - self.progress_t > self.nav.progress_timeout


class NavigateToGoal(_Node):
    """A* to the blackboard goal and path following; SUCCESS at the goal pose, FAILURE when stuck or no path."""

    READ = ("goal", "pose", "grid", "scan_points", "stuck")
    WRITE = ("stuck", "path")

    def __init__(self, name: str, planner=None, controller=None, nav=None):
        super().__init__(name)
        self.planner = planner or PlannerConfig()
        self.controller = controller or ControllerConfig()
        self.nav = nav or NavConfig()
        self.drv = _Driver(self.nav)
        self._goal = None
        self._no_path = (None, -np.inf)

    def _at_goal(self, pose, goal) -> bool:
        c = self.controller
        return (
            np.hypot(pose[0] - goal[0], pose[1] - goal[1]) <= c.goal_tolerance
            and abs(wrap(goal[2] - pose[2])) <= c.heading_tolerance
        )

    def initialise(self) -> None:
        self.drv.reset(self.now())
        self._goal = None

    def _plan(self, pose, goal) -> bool:
        t = self.now()
        failed_goal, failed_t = self._no_path
        if (
            failed_goal is not None
            and np.hypot(*(failed_goal[:2] - goal[:2])) < 0.1
            and t - failed_t < self.nav.no_path_cooldown
        ):
            return False
        path = plan_path(self.bb.grid, pose[:2], goal[:2], self.planner)
        if path is None:
            self._no_path = (goal.copy(), t)
            return False
        pts = path.points
        gap = np.hypot(*(pts[-1] - goal[:2]))
        if gap > 1e-6:
            if gap > self.nav.direct_reach:
                self._no_path = (goal.copy(), t)
                return False
            pts = np.vstack([pts, goal[:2]])
        self.drv.follower = PathFollower(pts, self.controller, goal_yaw=float(goal[2]))
        self.drv.planned_t = t
        self._goal = goal.copy()
        self.bb.path = pts
        return True

    def update(self) -> Status:
        goal, pose = self.bb.goal, self.bb.pose
        if self.bb.stuck:
            return Status.FAILURE
        if goal is None or pose is None or self.bb.grid is None:
            self.feedback_message = "waiting for goal / pose / map"
            return Status.FAILURE
        goal = np.asarray(goal, dtype=np.float64)
        if self.drv.follower is None and self._at_goal(pose, goal):
            self.robot.stop()
            return Status.SUCCESS
        t = self.now()
        moved = (
            self._goal is None
            or np.hypot(*(self._goal[:2] - goal[:2])) > self.nav.goal_moved
            or abs(wrap(self._goal[2] - goal[2])) > np.radians(3)
        )
        far = self.drv.follower is not None and self.drv.follower.remaining(pose) > 0.5
        if moved or (far and t - self.drv.planned_t > self.nav.replan_period):
            if not self._plan(pose, goal):
                self.robot.stop()
                self.feedback_message = "no path to the goal"
                return Status.FAILURE
        cmd = self.drv.follower.command(pose, self.bb.scan_points)
        if cmd.done:
            self.robot.stop()
            self.drv.follower = None
            return Status.SUCCESS
        if self.drv.stuck(t, pose, cmd):
            self.robot.stop()
            self.bb.stuck = True
            self.feedback_message = "stuck"
            return Status.FAILURE
        self.robot.send_velocity(cmd.v, cmd.w)
        self.feedback_message = f"remaining {self.drv.follower.remaining(pose):.2f} m"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.robot is not None and self.status == Status.RUNNING and new_status != Status.SUCCESS:
            self.robot.stop()


class Confirm(_Node):
    """Stand still at the goal until fresh detections refined the estimate; SUCCESS when still at the goal."""

    READ = ("goal", "pose", "marker")
    WRITE = ("arrived",)

    def __init__(
        self,
        name: str,
        settle: float = 1.0,
        fresh: int = 2,
        timeout: float = 10.0,
        tolerance: float = 0.08,
        heading_tolerance: float = np.radians(8.0),
    ):
        super().__init__(name)
        self.settle, self.fresh, self.timeout = settle, fresh, timeout
        self.tolerance, self.heading_tolerance = tolerance, heading_tolerance
        self._t0, self._n0 = 0.0, 0

    def initialise(self) -> None:
        self._t0 = self.now()
        m = self.bb.marker
        self._n0 = m.n if m is not None else 0

    def update(self) -> Status:
        self.robot.stop()
        goal, pose, m = self.bb.goal, self.bb.pose, self.bb.marker
        if goal is None or pose is None:
            return Status.FAILURE
        off = np.hypot(pose[0] - goal[0], pose[1] - goal[1])
        if off > self.tolerance or abs(wrap(goal[2] - pose[2])) > self.heading_tolerance:
            self.feedback_message = f"{off:.3f} m off the goal"
            return Status.RUNNING
        dt = self.now() - self._t0
        fresh = (m.n if m is not None else 0) - self._n0
        if dt >= self.settle and (fresh >= self.fresh or dt >= self.timeout):
            self.bb.arrived = True
            self.feedback_message = f"confirmed ({fresh} fresh detections)"
            return Status.SUCCESS
        self.feedback_message = f"confirming ({fresh} fresh detections)"
        return Status.RUNNING


class ExploreFrontiers(_Node):
    """explore_lite-like exploration: go to the cheapest reachable frontier; FAILURE when none is left or stuck."""

    READ = ("pose", "grid", "scan_points", "stuck")
    WRITE = ("stuck", "explored", "failure_reason", "path")

    def __init__(
        self,
        name: str,
        frontier=None,
        planner=None,
        controller=None,
        nav=None,
        reached: float = 0.3,
        recheck: float = 1.0,
    ):
        super().__init__(name)
        self.frontier = frontier or FrontierConfig()
        self.planner = planner or PlannerConfig()
        self.controller = controller or ControllerConfig()
        self.nav = nav or NavConfig()
        self.reached = reached  # m, a frontier goal this close counts as reached
        self.recheck = recheck  # s between frontier searches once none was left
        self.drv = _Driver(self.nav)
        self.blacklist: list[np.ndarray] = []
        self.target = None
        self._empty_until = -np.inf

    def initialise(self) -> None:
        self.drv.reset(self.now())
        self.target = None

    def _choose(self, pose) -> bool:
        grid = self.bb.grid
        cost = cost_grid(grid, self.planner)
        navigable = (
            grid.free() & np.isfinite(cost) & (grid.obstacle_distance() > self.planner.inflation_radius)
        )
        fr = find_frontiers(
            grid.free(),
            grid.unknown(),
            navigable,
            grid.world_to_cell([pose[:2]])[0],
            grid.cell_to_world,
            grid.resolution,
            self.frontier,
            self.blacklist,
        )
        if self.target is not None and fr:
            # keep the current target while its frontier still exists and is not much worse (no dithering)
            keep = [f for f in fr if np.hypot(*(f.goal - self.target)) < 0.5]
            if keep and keep[0].cost <= fr[0].cost + 2.0:
                fr = keep + [f for f in fr if f is not keep[0]]
        for f in fr[:5]:
            path = plan_path(grid, pose[:2], f.goal, self.planner, cost=cost)
            if path is not None:
                if self.target is None or np.hypot(*(f.goal - self.target)) > 0.05:
                    self.drv.reset(self.now())
                self.target = f.goal.copy()
                self.drv.follower = PathFollower(path.points, self.controller)
                self.drv.planned_t = self.now()
                self.bb.path = path.points
                return True
            self.blacklist.append(f.goal.copy())
        self.target = None
        return bool(fr)

    def update(self) -> Status:
        pose, grid = self.bb.pose, self.bb.grid
        if self.bb.stuck:
            return Status.FAILURE
        if pose is None or grid is None or not grid.free().any():
            self.feedback_message = "waiting for a map"
            return Status.RUNNING
        t = self.now()
        need = self.drv.follower is None or t - self.drv.planned_t > self.nav.replan_period
        if self.target is not None and np.hypot(*(self.target - pose[:2])) < self.reached:
            self.blacklist.append(self.target.copy())  # reached: this goal is done
            need, self.target = True, None
        if need and (t < self._empty_until or not self._choose(pose)):
            # nothing left to explore with the lidar: let the next behaviour (surface inspection) work
            if t >= self._empty_until:
                self._empty_until = t + self.recheck
            self.drv.follower = None
            self.bb.explored = True
            self.bb.failure_reason = "explored: no reachable frontier left and the marker was not found"
            self.feedback_message = "explored"
            return Status.FAILURE
        self.bb.explored = False
        if self.drv.follower is None:
            return Status.RUNNING
        cmd = self.drv.follower.command(pose, self.bb.scan_points)
        if cmd.done:
            self.drv.follower = None
            self.robot.stop()
            return Status.RUNNING
        if self.drv.stuck(t, pose, cmd):
            self.robot.stop()
            if self.target is not None:
                self.blacklist.append(self.target.copy())  # no progress: blacklist (explore_lite)
            self.bb.stuck = True
            self.feedback_message = "stuck"
            return Status.FAILURE
        self.robot.send_velocity(cmd.v, cmd.w)
        self.feedback_message = f"frontier at {np.round(self.target, 2)}, {len(self.blacklist)} blacklisted"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.robot is not None and self.status == Status.RUNNING:
            self.robot.stop()


class CameraCoverageUpdate(_Node):
    """Marks the surfaces each new camera image looked at (from the SLAM pose at the capture stamp)."""

    READ = ("new_images", "grid")
    WRITE = ("coverage", "last_image_stamp")

    def __init__(self, name: str, config: CoverageConfig | None = None):
        super().__init__(name)
        self.config = config or CoverageConfig()
        self.coverage = None
        self.slam = None

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", self.slam)

    def update(self) -> Status:
        grid, images = self.bb.grid, self.bb.new_images
        if grid is None or not images or self.slam is None or self.slam.T_map_odom is None:
            return Status.RUNNING
        if self.coverage is None:
            self.coverage = CameraCoverage(grid.logodds.shape, self.config)
            self.bb.coverage = self.coverage
        occ, free = grid.occupied(), grid.free()
        for img in images:
            T_world_cam = se3_from_se2(self.slam.pose_at(img.stamp)) @ np.asarray(img.T_base_cam)
            z = T_world_cam[:3, 2]  # optical axis
            width = np.asarray(img.rgb).shape[1]
            hfov = 2.0 * np.arctan(0.5 * width / float(np.asarray(img.K)[0, 0]))
            rc = (T_world_cam[:2, 3] - np.asarray(grid.origin)) / grid.resolution - 0.5
            self.coverage.mark(
                occ, free, (rc[1], rc[0]), float(np.arctan2(z[1], z[0])), hfov, grid.resolution
            )
        self.feedback_message = f"{int(self.coverage.viewed.sum())} surface cells seen"
        return Status.RUNNING


class InspectSurfaces(_Node):
    """Once the lidar map is complete: visit viewpoints in front of surfaces the camera has not seen yet.

    The camera sees less than the lidar (a 75 deg field of view, a marker readable up to ~2 m): a marker can face
    a wall the robot only passed. FAILURE when no unseen reachable surface is left (the mission's end)."""

    READ = ("pose", "grid", "scan_points", "stuck", "coverage", "last_image_stamp")
    WRITE = ("stuck", "failure_reason", "path", "goal_view")

    def __init__(
        self, name: str, planner=None, controller=None, nav=None, dwell: float = 4.0, recheck: float = 1.0
    ):
        super().__init__(name)
        self.planner = planner or PlannerConfig()
        self.controller = controller or ControllerConfig()
        self.nav = nav or NavConfig()
        self.dwell = dwell  # s at most standing at a viewpoint waiting for an image captured there
        self.recheck = recheck
        self.drv = _Driver(self.nav)
        self.target: InspectionTarget | None = None
        self._arrived_t = None
        self._empty_until = -np.inf
        self.visited = 0

    def initialise(self) -> None:
        self.drv.reset(self.now())
        self.target, self._arrived_t = None, None

    def _give_up_target(self) -> None:
        grid, cov = self.bb.grid, self.bb.coverage
        rc = grid.world_to_cell([self.target.point])[0]
        cov.mark_done(grid.occupied(), rc, int(np.ceil(0.4 / grid.resolution)))
        self.target, self._arrived_t, self.drv.follower = None, None, None

    def _choose(self, pose) -> bool:
        grid, cov = self.bb.grid, self.bb.coverage
        cost = cost_grid(grid, self.planner)
        navigable = (
            grid.free() & np.isfinite(cost) & (grid.obstacle_distance() > self.planner.inflation_radius)
        )
        targets = inspection_targets(
            grid.occupied(),
            grid.free(),
            navigable,
            cov,
            grid.world_to_cell([pose[:2]])[0],
            grid.cell_to_world,
            grid.resolution,
        )
        for tg in targets[:5]:
            path = plan_path(grid, pose[:2], tg.viewpoint[:2], self.planner, cost=cost)
            self.target = tg
            if path is None:
                self._give_up_target()
                continue
            self.drv.reset(self.now())
            self.drv.follower = PathFollower(path.points, self.controller, goal_yaw=float(tg.viewpoint[2]))
            self.drv.planned_t = self.now()
            self.bb.path = path.points
            self.bb.goal_view = tg.viewpoint
            return True
        return False

    def update(self) -> Status:
        pose, grid, cov = self.bb.pose, self.bb.grid, self.bb.coverage
        if self.bb.stuck:
            return Status.FAILURE
        if pose is None or grid is None or cov is None:
            self.feedback_message = "waiting for map and camera"
            return Status.RUNNING
        t = self.now()
        if self.target is None and (t < self._empty_until or not self._choose(pose)):
            if t >= self._empty_until:
                self._empty_until = t + self.recheck
            self.bb.failure_reason = (
                "explored and every reachable surface inspected: the marker was not found"
            )
            self.feedback_message = "nothing left to inspect"
            return Status.FAILURE
        if self._arrived_t is not None:  # dwell at the viewpoint so the camera delivers frames
            self.robot.stop()
            seen = self.bb.last_image_stamp >= self._arrived_t + 0.1  # an image taken here was processed
            if seen or t - self._arrived_t >= self.dwell:
                self.visited += 1
                self._give_up_target()
            return Status.RUNNING
        cmd = self.drv.follower.command(pose, self.bb.scan_points)
        if cmd.done:
            self.robot.stop()
            self._arrived_t = t
            return Status.RUNNING
        if self.drv.stuck(t, pose, cmd):
            self.robot.stop()
            self._give_up_target()
            self.bb.stuck = True
            return Status.FAILURE
        self.robot.send_velocity(cmd.v, cmd.w)
        self.feedback_message = f"viewpoint {np.round(self.target.viewpoint, 2)} ({self.visited} visited)"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.robot is not None and self.status == Status.RUNNING:
            self.robot.stop()


class Recover(_Node):
    """When ``stuck``: back up a little (if the way behind is clear), rotate, then clear ``stuck``.

    FAILURE when not stuck; RUNNING while recovering and on the tick that clears the flag, so the
    navigator before it in a Selector takes over again on the next tick."""

    READ = ("stuck", "pose", "scan_points", "recoveries")
    WRITE = ("stuck", "recoveries")

    def __init__(
        self,
        name: str,
        backup: float = 0.2,
        speed: float = 0.1,
        turn: float = np.pi / 2,
        w: float = 1.0,
        timeout: float = 8.0,
    ):
        super().__init__(name)
        self.backup, self.speed, self.turn, self.w, self.timeout = backup, speed, turn, w, timeout
        self.controller = ControllerConfig()
        self._phase, self._start, self._t0, self._dir = "backup", None, 0.0, 1.0

    def initialise(self) -> None:
        self._phase, self._start, self._t0 = "backup", None, self.now()

    def update(self) -> Status:
        if not self.bb.stuck:
            return Status.FAILURE
        pose = np.asarray(self.bb.pose, dtype=np.float64)
        if self._start is None:
            self._start = pose.copy()
            pts = self.bb.scan_points
            left = np.sum((pts[:, 1] > 0) & (np.hypot(*pts.T) < 1.0)) if pts is not None and len(pts) else 0
            right = np.sum((pts[:, 1] < 0) & (np.hypot(*pts.T) < 1.0)) if pts is not None and len(pts) else 0
            self._dir = 1.0 if left <= right else -1.0  # turn towards the freer side
        elapsed = self.now() - self._t0
        if self._phase == "backup":
            moved = np.hypot(*(pose[:2] - self._start[:2]))
            if (
                moved >= self.backup
                or obstacle_ahead(self.bb.scan_points, self.controller, -1.0)
                or elapsed > self.timeout / 2
            ):
                self._phase, self._start = "rotate", pose.copy()
            else:
                self.robot.send_velocity(-self.speed, 0.0)
                self.feedback_message = "backing up"
                return Status.RUNNING
        turned = abs(wrap(pose[2] - self._start[2]))
        if turned >= self.turn or elapsed > self.timeout:
            self.robot.stop()
            self.bb.stuck = False
            self.bb.recoveries = self.bb.recoveries + 1
            self.feedback_message = "recovered"
            return Status.RUNNING
        self.robot.send_velocity(0.0, self._dir * self.w)
        self.feedback_message = "rotating"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.robot is not None and self.status == Status.RUNNING:
            self.robot.stop()


# --- sim-clock timeout ------------------------------------------------------------------------------------------
class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE (and the child stopped) once the child ran longer than ``duration`` seconds of robot clock."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration: float):
        super().__init__(name=name, child=child)
        self.duration = float(duration)
        self.robot = None
        self.finish_time = np.inf
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(key="failure_reason", access=Access.WRITE)

    def setup(self, **kwargs) -> None:
        self.robot = kwargs.get("robot", self.robot)

    def initialise(self) -> None:
        self.finish_time = self.robot.now() + self.duration

    def update(self) -> Status:
        now = self.robot.now()
        if self.decorated.status == Status.RUNNING and now > self.finish_time:
            self.decorated.stop(Status.INVALID)
            self.bb.failure_reason = f"time budget of {self.duration:g} s sim time exhausted"
            self.feedback_message = "timed out"
            return Status.FAILURE
        self.feedback_message = f"{max(self.finish_time - now, 0.0):.1f} s left"
        return self.decorated.status
