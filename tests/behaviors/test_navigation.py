"""Target choice of the navigation behaviours: unreachable and stuck targets are given up, the others tried."""

import numpy as np
import py_trees
import pytest
from bt_fakes import KinematicRobot, ScriptedRobot, box
from py_trees.common import Status

import behaviors.navigation as navigation
from behaviors.frontiers import CameraCoverage, inspection_targets
from behaviors.navigation import ExploreFrontiers, InspectSurfaces
from behaviors.nodes import SensorsToBlackboard
from behaviors.planning import PlannerConfig, navigable_mask
from perception.mapping import OccupancyGrid
from perception.slam import ScanMatchingSlam

BB = py_trees.blackboard.Blackboard


def tick(b):
    for _ in b.tick():
        pass
    return b.status


def segmented_room() -> OccupancyGrid:
    """A known free 6 x 4 m room whose walls are 1 m pieces with 0.3 m unknown gaps: 14 separate surfaces."""
    g = OccupancyGrid.around((0, 0, 6, 4))

    def fill(x0, y0, x1, y1, v):
        (r0, c0), (r1, c1) = g.world_to_cell([[x0, y0], [x1, y1]])
        g.logodds[r0:r1, c0:c1] = v

    fill(0, 0, 6, 4, -3.0)
    for x in np.arange(0.0, 6.0, 1.3):
        fill(x, -0.1, x + 1.0, 0.0, 3.0)
        fill(x, 4.0, x + 1.0, 4.1, 3.0)
    for y in np.arange(0.0, 4.0, 1.3):
        fill(-0.1, y, 0.0, y + 1.0, 3.0)
        fill(6.0, y, 6.1, y + 1.0, 3.0)
    return g


class NoPathFirst:
    """plan_path that finds no path for its first ``n`` calls, then plans for real."""

    def __init__(self, n, real):
        self.n, self.real, self.goals = n, real, []

    def __call__(self, grid, start, goal, config=None, cost=None):
        self.goals.append(np.asarray(goal, dtype=float).copy())
        if len(self.goals) <= self.n:
            return None
        return self.real(grid, start, goal, config, cost=cost)


@pytest.fixture
def room_bb():
    grid = segmented_room()
    pose = np.array([3.0, 2.0, 0.0])
    BB.set("/grid", grid)
    BB.set("/coverage", CameraCoverage(grid.logodds.shape))
    BB.set("/pose", pose)
    BB.set("/scan_points", np.zeros((0, 2)))
    nav = navigable_mask(grid, PlannerConfig(), margin=0.0)
    rc = grid.world_to_cell([pose[:2]])[0]
    # the targets as InspectSurfaces sees them (own coverage: the search marks surfaces without a viewpoint)
    cov = CameraCoverage(grid.logodds.shape)
    return inspection_targets(grid.occupied(), grid.free(), nav, cov, rc, grid.cell_to_world, grid.resolution)


def test_inspect_tries_beyond_the_nearest_unreachable_viewpoints(room_bb, monkeypatch):
    targets = room_bb
    assert len(targets) > 7
    fake = NoPathFirst(6, navigation.plan_path)
    monkeypatch.setattr(navigation, "plan_path", fake)
    ins = InspectSurfaces("ins")
    ins.setup(robot=ScriptedRobot())
    assert tick(ins) == Status.RUNNING  # the 5 nearest have no path: given up, the others remain
    assert ins.target is None and len(fake.goals) == 5
    assert tick(ins) == Status.RUNNING  # the 6th has no path either, the 7th has one
    assert len(fake.goals) == 7 and ins.drv.follower is not None
    np.testing.assert_allclose(ins.target.point, targets[6].point)
    np.testing.assert_allclose(BB.get("/goal_view"), targets[6].viewpoint)
    for tg, goal in zip(targets[:7], fake.goals):
        np.testing.assert_allclose(goal, tg.viewpoint[:2])


def test_inspect_fails_once_no_viewpoint_has_a_path(room_bb, monkeypatch):
    targets = room_bb
    fake = NoPathFirst(10**6, navigation.plan_path)
    monkeypatch.setattr(navigation, "plan_path", fake)
    ins = InspectSurfaces("ins")
    ins.setup(robot=ScriptedRobot())
    statuses = [tick(ins) for _ in range(len(targets))]
    n_ticks = -(-len(targets) // 5)
    assert statuses[: n_ticks - 1] == [Status.RUNNING] * (n_ticks - 1)
    assert statuses[n_ticks - 1] == Status.FAILURE and "every reachable surface" in BB.get("/failure_reason")
    assert len(fake.goals) == len(targets)  # each tried once


def test_explore_blacklists_a_frontier_without_progress_and_takes_the_next():
    # a 30 m corridor, the robot in the middle: unknown beyond the lidar's cleared range at both ends
    robot = KinematicRobot(box(0, 0, 30, 1.2), start=(15.0, 0.6, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 30, 1.2)), initial_pose=(15.0, 0.6, 0.0))
    sensors = SensorsToBlackboard("s")
    sensors.setup(robot=robot, slam=slam)
    for _ in range(3):
        tick(sensors)
        robot.step()
    tick(sensors)
    ex = ExploreFrontiers("ex")
    ex.setup(robot=robot)
    statuses = []
    first = None
    for _ in range(200):
        tick(sensors)
        BB.set("/scan_points", np.array([[0.25, 0.0]]))  # always something right ahead, unseen by the map
        statuses.append(tick(ex))
        first = first if first is not None or ex.target is None else ex.target.copy()
        if statuses[-1] != Status.RUNNING:
            break
        robot.step()
    assert statuses[-1] == Status.FAILURE and BB.get("/stuck") is True and BB.get("/explored") is False
    assert len(ex.blacklist) == 1  # the frontier it was stuck on (its goal moved a little as the map grew)
    np.testing.assert_allclose(ex.blacklist[0], ex.target)
    assert np.sign(ex.target[0] - 15.0) == np.sign(first[0] - 15.0)
    assert abs(robot.pose[0] - 15.0) < 1e-9  # never drove into the obstacle
    BB.set("/stuck", False)  # what Recover does
    ex.stop(Status.INVALID)
    tick(sensors)
    assert tick(ex) == Status.RUNNING
    assert ex.target is not None and np.sign(ex.target[0] - 15.0) == -np.sign(
        first[0] - 15.0
    )  # the other end


def test_the_dwell_at_a_viewpoint_counts_only_while_the_camera_is_fresh(room_bb):
    robot = ScriptedRobot()
    ins = InspectSurfaces("ins")  # dwell 4 s, the camera stale after 3 s without an image
    ins.setup(robot=robot)
    BB.set("/sensor_age", {"lidar": 0.1, "odometry": 0.02, "camera": 0.2})
    assert tick(ins) == Status.RUNNING and ins.target is not None
    BB.set("/pose", np.array(ins.target.viewpoint))
    tick(ins)  # arrived: the dwell starts
    for k in range(30):  # 3 s fresh, 6 s stale (no image), then fresh again
        robot.t = 0.3 * (k + 1)
        BB.set("/sensor_age", {"lidar": 0.1, "odometry": 0.02, "camera": 5.0 if 10 <= k < 30 else 0.2})
        tick(ins)
    assert ins.visited == 0 and ins.target is not None  # 3 s counted of 9
    for k in range(30, 35):
        robot.t = 0.3 * (k + 1)
        BB.set("/sensor_age", {"lidar": 0.1, "odometry": 0.02, "camera": 0.2})
        tick(ins)
    assert ins.visited == 1  # 4 s counted, no image taken there: given up


def test_inspect_glimpse_looks_at_the_surface_where_the_marker_was_glimpsed(room_bb, monkeypatch):
    from behaviors.navigation import InspectGlimpse

    BB.set("/failure_reason", None)
    ins = InspectGlimpse("glimpse")
    ins.setup(robot=ScriptedRobot())
    BB.set("/marker_glimpse", None)
    assert tick(ins) == Status.FAILURE and ins.target is None  # nothing glimpsed: the explorers run
    # on the right wall's piece y in [1.3, 2.3], seen from (5.0, 0.2): 62 deg from the wall's normal
    glimpse = np.array([6.0, 2.1, 5.0, 0.2])
    BB.set("/marker_glimpse", glimpse)
    assert tick(ins) == Status.RUNNING
    assert np.hypot(*(ins.target.point - glimpse[:2])) <= 0.6
    assert (
        ins.target.viewpoint[0] < 6.0 and abs(np.cos(ins.target.viewpoint[2]) - 1.0) < 0.3
    )  # in front, facing it
    # no path to it: given up, the glimpse handled and not followed again; not the mission's end
    ins.stop(Status.INVALID)
    monkeypatch.setattr(navigation, "plan_path", NoPathFirst(10**6, navigation.plan_path))
    statuses = [tick(ins) for _ in range(6)]
    assert statuses[-1] == Status.FAILURE and len(ins.handled) == 1
    assert BB.get("/failure_reason") is None
    BB.set("/marker_glimpse", glimpse + [0.0, 0.2, 0.0, 0.0])  # the same place again
    assert tick(ins) == Status.FAILURE and len(ins.handled) == 1


def test_inspect_glimpse_resumes_a_visit_a_stale_pause_interrupted(room_bb):
    """A stale-sensor pause stops the task mid-visit; meanwhile the camera, still running, marks the surface seen
    from where the robot stood (short of the viewpoint, turned away). Back, the node goes on to that viewpoint
    instead of finding no unseen surface there and leaving the glimpse to the explorers."""
    from behaviors.navigation import InspectGlimpse

    BB.set("/failure_reason", None)
    robot = ScriptedRobot()
    ins = InspectGlimpse("glimpse")
    ins.setup(robot=robot)
    BB.set("/marker_glimpse", np.array([6.0, 2.1, 5.0, 0.2]))
    assert tick(ins) == Status.RUNNING
    visit = ins.target
    ins.stop(Status.INVALID)  # Sensors_Fresh? paused the task
    BB.get("/coverage").viewed[BB.get("/grid").occupied()] = True  # every surface now counts as seen
    assert tick(ins) == Status.RUNNING
    assert ins.target is visit and ins.resumed == 1 and ins._visits == 0
    assert robot.commands[-1][0] > 0 or robot.commands[-1][1] != 0  # on its way again
    # a visit that ended (the viewpoint reached, the dwell over) is not resumed after the next interruption
    BB.set("/pose", np.array(visit.viewpoint))
    for _ in range(3):
        tick(ins)
        assert ins.feedback_message.count("glimpse at") <= 1  # once, however long the dwell
        robot.t += 5.0
    assert ins.visited == 1 and ins.target is None
    ins.stop(Status.INVALID)
    assert ins._interrupted is None


def test_inspect_glimpse_skips_surfaces_the_camera_saw_square_on(room_bb):
    """Seen square-on from (3.0, 2.0), a marker on that wall would have been read: no surface there to look at."""
    from behaviors.navigation import InspectGlimpse

    ins = InspectGlimpse("glimpse")
    ins.setup(robot=ScriptedRobot())
    BB.set("/marker_glimpse", np.array([6.0, 2.1, 3.0, 2.0]))
    assert tick(ins) == Status.FAILURE and ins.target is None
    assert not ins.handled  # pending: the map may yet show a surface there
