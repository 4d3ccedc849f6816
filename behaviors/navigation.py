"""Navigation behaviours: go to a goal pose, explore frontiers, inspect unseen surfaces, recover when stuck.

All follow a path planned by A* on the inflated grid with the pure-pursuit follower and its obstacle stop; all set
the blackboard's ``stuck`` flag (and fail) when blocked or without progress, which :class:`Recover` clears.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from behaviors.frontiers import FrontierConfig, InspectionTarget, find_frontiers, inspection_targets
from behaviors.nodes import StaleConfig, _Node, stale_sensors
from behaviors.planning import (
    ControllerConfig,
    PathFollower,
    PlannerConfig,
    cost_grid,
    navigable_mask,
    obstacle_ahead,
    plan_path,
    wrap,
)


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
        navigable = navigable_mask(grid, self.planner, margin=0.0)
        fr = find_frontiers(
            grid.free(),
            grid.unknown(),
            navigable,
            grid.world_to_cell([pose[:2]])[0],
            grid.cell_to_world,
            grid.resolution,
            self.frontier,
            self.blacklist,
            goal_mask=navigable_mask(grid, self.planner),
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


class InspectSurfaces(_Node):
    """Once the lidar map is complete: visit viewpoints in front of surfaces the camera has not seen yet.

    The camera sees less than the lidar (a 75 deg field of view, a marker readable up to ~2 m): a marker can face
    a wall the robot only passed. FAILURE when no unseen reachable surface is left (the mission's end). The dwell
    at a viewpoint counts its time only while the camera is fresh (``stale.camera_after``): a camera that delivers
    nothing there has not looked."""

    READ = ("pose", "grid", "scan_points", "stuck", "coverage", "last_image_stamp", "sensor_age")
    WRITE = ("stuck", "failure_reason", "path", "goal_view")

    def __init__(
        self,
        name: str,
        planner=None,
        controller=None,
        nav=None,
        dwell: float = 4.0,
        recheck: float = 1.0,
        stale: StaleConfig | None = None,
    ):
        super().__init__(name)
        self.stale = stale or StaleConfig()
        self.planner = planner or PlannerConfig()
        self.controller = controller or ControllerConfig()
        # a viewpoint need not be reached to the centimetre: 12 cm and 8 deg will do
        self._look = dataclasses.replace(
            self.controller, goal_tolerance=0.12, heading_tolerance=np.radians(8.0)
        )
        self.nav = nav or NavConfig()
        self.dwell = dwell  # s at most standing at a viewpoint waiting for an image captured there
        self.recheck = recheck
        self.drv = _Driver(self.nav)
        self.target: InspectionTarget | None = None
        self._arrived_t = None
        self._dwelt = 0.0  # s of the dwell counted (while the camera was fresh)
        self._dwell_t = 0.0  # robot clock at the dwell's latest tick
        self._empty_until = -np.inf
        self.visited = 0
        self.tries_per_tick = 5  # A* searches per tick at most (update() must not block)

    def initialise(self) -> None:
        self.drv.reset(self.now())
        self.target, self._arrived_t = None, None

    def _give_up_target(self) -> None:
        grid, cov = self.bb.grid, self.bb.coverage
        rc = grid.world_to_cell([self.target.point])[0]
        cov.mark_done(grid.occupied(), rc, int(np.ceil(0.4 / grid.resolution)))
        self.target, self._arrived_t, self.drv.follower = None, None, None

    def _choose(self, pose) -> bool:
        """Plan to one of the nearest targets; True while targets are left (the chosen one or, when all
        tried ones had no path and were given up, the rest for the next tick), False when none is left."""
        grid = self.bb.grid
        cost = cost_grid(grid, self.planner)
        targets = self._targets(pose)
        tried = targets[: self.tries_per_tick]
        for tg in tried:
            if not self._go_to(tg, pose, cost):
                self._give_up_target()  # marks its surface done: it is not offered again
                continue
            return True
        return len(targets) > len(tried)

    def _go_to(self, tg: InspectionTarget, pose, cost=None) -> bool:
        """``tg`` the target, and a path planned to its viewpoint to follow; False when A* finds none."""
        grid = self.bb.grid
        path = plan_path(grid, pose[:2], tg.viewpoint[:2], self.planner, cost=cost)
        self.target = tg
        if path is None:
            return False
        self.drv.reset(self.now())
        self.drv.follower = PathFollower(path.points, self._look, goal_yaw=float(tg.viewpoint[2]))
        self.drv.planned_t = self.now()
        self.bb.path = path.points
        self.bb.goal_view = tg.viewpoint
        return True

    def _targets(self, pose) -> list[InspectionTarget]:
        """The unseen surfaces' viewpoints, nearest first."""
        grid = self.bb.grid
        return inspection_targets(
            grid.occupied(),
            grid.free(),
            navigable_mask(grid, self.planner, margin=0.0),
            self.bb.coverage,
            grid.world_to_cell([pose[:2]])[0],
            grid.cell_to_world,
            grid.resolution,
        )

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
        if self.target is None:  # the nearest targets had no path: the others next tick
            self.robot.stop()
            self.feedback_message = "no path to the nearest viewpoints, trying the others"
            return Status.RUNNING
        if self._arrived_t is not None:  # dwell at the viewpoint so the camera delivers frames
            self.robot.stop()
            seen = self.bb.last_image_stamp >= self._arrived_t + 0.1  # an image taken here was processed
            if not stale_sensors(self.bb.sensor_age, self.stale, ("camera",)):
                self._dwelt += t - self._dwell_t
            self._dwell_t = t
            if seen or self._dwelt >= self.dwell:
                self.visited += 1
                self._give_up_target()
            return Status.RUNNING
        cmd = self.drv.follower.command(pose, self.bb.scan_points)
        if cmd.done:
            self.robot.stop()
            self._arrived_t = self._dwell_t = t
            self._dwelt = 0.0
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


class InspectGlimpse(InspectSurfaces):
    """The target seen only too obliquely to use (``marker_glimpse``, from Detect_ArUco): before exploring on, go
    to the viewpoints in front of the unseen surfaces there, so that the camera sees the marker squarely.

    The surfaces looked at are :class:`InspectSurfaces`' targets within ``radius`` of the glimpse that the glimpsing
    camera saw obliquely, as it saw the marker: their normal towards that camera, at least ``min_angle`` from its
    line of sight (a box's face seen square-on from there would have shown the marker squarely). At most
    ``max_visits`` viewpoints per glimpse; a glimpse within ``radius`` of one already handled is not followed
    again. FAILURE without a glimpse to follow or a viewpoint for it (the explorers after it run; a glimpse
    without a viewpoint stays pending, looked at again as the map grows).

    A viewpoint visit interrupted before its dwell was over (a stale-sensor pause stops the task; the marker's
    approach pre-empts it) is resumed when the node runs again: the same viewpoint, whether or not its surface
    still counts as unseen (the camera went on marking surfaces while the robot stood, short of the viewpoint and
    turned away from it; an office under harsh faults then dropped the viewpoint and explored for 2 minutes).

    A marker seen at 75 deg has a known position but an ambiguous facing; a 1.7 Hz camera that loses frames may
    not pass it at a better angle for minutes (an office under harsh faults ran out of time after such a glimpse)."""

    READ = (*InspectSurfaces.READ, "marker_glimpse")

    def __init__(
        self,
        name: str,
        planner=None,
        controller=None,
        nav=None,
        radius: float = 0.6,
        min_angle: float = 45.0,
        max_visits: int = 3,
        stale: StaleConfig | None = None,
    ):
        super().__init__(name, planner, controller, nav, stale=stale)
        self.radius, self.min_angle, self.max_visits = float(radius), float(min_angle), int(max_visits)
        self.handled: list[np.ndarray] = []  # glimpses followed (or with no viewpoint)
        self._glimpse: np.ndarray | None = None  # (marker x, y, camera x, y)
        self._visits = 0
        self._interrupted: InspectionTarget | None = None  # a visit stopped before its dwell was over
        self.resumed = 0  # visits resumed after an interruption

    def _new_glimpse(self) -> np.ndarray | None:
        g = self.bb.marker_glimpse
        if g is None or any(np.hypot(*(np.asarray(g[:2]) - h)) < self.radius for h in self.handled):
            return None
        return np.asarray(g, dtype=np.float64)

    def _targets(self, pose) -> list[InspectionTarget]:
        g = self._glimpse
        if g is None:
            return []
        out = []
        for t in super()._targets(pose):
            sight = g[2:] - t.point
            cos = float(t.normal @ sight) / max(float(np.hypot(*sight)), 1e-9)
            if np.hypot(*(t.point - g[:2])) <= self.radius and 0.0 < cos <= np.cos(
                np.radians(self.min_angle)
            ):
                out.append(t)
        return out

    def _give_up_target(self) -> None:
        super()._give_up_target()
        self._visits += 1
        if self._visits >= self.max_visits:
            self._done()

    def _done(self) -> None:
        if self._glimpse is not None:
            self.handled.append(self._glimpse[:2].copy())
        self._glimpse, self._visits = None, 0

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.target is not None and self._glimpse is not None:
            self._interrupted = self.target  # stopped from outside mid-visit: resumed at the next run
        super().terminate(new_status)

    def _resume(self) -> bool:
        """Back on the way to the viewpoint whose visit was interrupted; False when there is none (or no path)."""
        tg, self._interrupted = self._interrupted, None
        pose = self.bb.pose
        if tg is None or pose is None or self.bb.grid is None or self.bb.stuck:
            return False
        if self._go_to(tg, pose):
            self.resumed += 1
            return True
        self.target = None
        return False

    def update(self) -> Status:
        if self.target is None:
            g = self._new_glimpse()
            if g is not None and (
                self._glimpse is None or np.hypot(*(g[:2] - self._glimpse[:2])) >= self.radius
            ):
                self._glimpse, self._visits = g, 0  # a new place (the latest glimpse wins)
                self._interrupted = None
            elif g is not None:
                self._glimpse[2:] = g[2:]  # the same place: the latest camera
            if self._glimpse is None:
                self.feedback_message = "no glimpse of the marker to follow"
                return Status.FAILURE
            if self._interrupted is not None:
                self._resume()
        reason = self.bb.failure_reason
        status = super().update()
        if status == Status.FAILURE:
            # no viewpoint there (yet: the map may not reach the marker's front) is not the mission's end; the
            # glimpse stays pending, looked at again every ``recheck`` s, until a viewpoint was visited
            self.bb.failure_reason = reason
            if self._visits > 0:
                self._done()
        elif self.target is not None and self._glimpse is not None:
            prefix = f"glimpse at {np.round(self._glimpse[:2], 2)}: "
            if not self.feedback_message.startswith(prefix):  # the dwell leaves the last message as it was
                self.feedback_message = prefix + self.feedback_message
        return status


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
