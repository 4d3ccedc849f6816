"""Tree structure, priority logic and failure paths of the mission tree."""

import numpy as np
import py_trees
from bt_fakes import GeometricDetector, KinematicRobot, ScriptedRobot, box
from py_trees.common import Status

from behaviors.nodes import MarkerEstimate, MarkerKnown, SimTimeout
from behaviors.tree import TreeConfig, active_branch, build_tree, find
from perception.mapping import OccupancyGrid
from perception.slam import ScanMatchingSlam

BB = py_trees.blackboard.Blackboard
MARKER = MarkerEstimate(np.array([2.0, 1.0, 0.3]), np.array([0.0, 1.0]), 3, 0.0, 1.0)


def tick(b):
    for _ in b.tick():
        pass
    return b.status


def test_tree_shape_follows_fig15():
    root = build_tree()
    assert [c.name for c in root.children] == ["ToBlackboard", "Detect_ArUco", "Task_Timeout"]
    task = find(root, "Task")
    assert [c.name for c in task.children] == ["Approach_Marker", "Explore"]
    assert [c.name for c in find(root, "Approach_Marker").children] == [
        "Marker_Known?",
        "Standoff_Goal",
        "Navigate_or_Recover",
        "Confirm_Arrival",
    ]
    assert "Detect_ArUco" in py_trees.display.unicode_tree(root)


def scripted_task(approach_queue, explore_queue):
    approach = py_trees.composites.Sequence(
        "Approach",
        memory=False,
        children=[
            MarkerKnown("Marker_Known?"),
            py_trees.behaviours.StatusQueue("Go", approach_queue, eventually=Status.SUCCESS),
        ],
    )
    explore = py_trees.behaviours.StatusQueue("Explore", explore_queue, eventually=Status.RUNNING)
    return py_trees.composites.Selector("Task", memory=False, children=[approach, explore]), explore


def test_marker_seen_mid_exploration_preempts_exploring():
    task, explore = scripted_task([Status.RUNNING, Status.RUNNING], [Status.RUNNING] * 5)
    assert tick(task) == Status.RUNNING and explore.status == Status.RUNNING
    assert tick(task) == Status.RUNNING and explore.status == Status.RUNNING
    BB.set("/marker", MARKER)  # Detect_ArUco wrote an estimate
    assert tick(task) == Status.RUNNING
    assert explore.status == Status.INVALID  # exploring was pre-empted
    assert task.current_child.name == "Approach"
    assert tick(task) == Status.RUNNING
    assert tick(task) == Status.SUCCESS


def test_explore_failure_fails_the_task():
    task, _ = scripted_task([], [Status.RUNNING, Status.FAILURE])
    assert tick(task) == Status.RUNNING
    assert tick(task) == Status.FAILURE


def test_time_budget_fails_the_task():
    robot = ScriptedRobot()
    task, _ = scripted_task([], [Status.RUNNING] * 100)
    to = SimTimeout("Task_Timeout", task, 5.0)
    to.setup(robot=robot)
    assert tick(to) == Status.RUNNING
    robot.t = 5.5
    assert tick(to) == Status.FAILURE
    assert "time budget" in BB.get("/failure_reason")


def run(robot, detector, initial, bounds, cfg, max_ticks=3000, max_sim_time=600.0):
    slam = ScanMatchingSlam(grid=OccupancyGrid.around(bounds), initial_pose=initial)
    root = build_tree(cfg, max_sim_time)
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(robot=robot, slam=slam, detector=detector)
    branches = []
    for _ in range(max_ticks):
        tree.tick()
        branches.append(active_branch(root))
        if root.status != Status.RUNNING:
            break
        robot.step()
    return root, branches


def test_mission_in_a_fake_world_finds_and_reaches_the_marker():
    walls = box(0, 0, 6, 5) + [[3, 0, 3, 3.2]] + box(4.5, 3.8, 5.0, 4.3)
    robot = KinematicRobot(walls, start=(1.0, 1.0, 0.0), odom_scale=1.02)
    det = GeometricDetector(robot, (4.5, 4.05, 0.3), np.pi, marker_id=7)
    root, branches = run(robot, det, (1.0, 1.0, 0.0), (0, 0, 6, 5), TreeConfig(target_id=7))
    assert root.status == Status.SUCCESS and BB.get("/arrived") is True
    assert any("Explore_Frontiers" in b for b in branches)
    first_approach = next(i for i, b in enumerate(branches) if "Approach_Marker" in b)
    assert all("Explore" not in b for b in branches[first_approach:])  # once known, never explores again
    # 0.5 m in front of the marker (normal -x), facing it
    assert np.hypot(robot.pose[0] - 4.0, robot.pose[1] - 4.05) < 0.08
    assert abs(np.angle(np.exp(1j * robot.pose[2]))) < np.radians(6)


def test_mission_without_marker_fails_with_explored_reason():
    walls = box(0, 0, 4, 3) + [[2, 0, 2, 2]]
    robot = KinematicRobot(walls, start=(1.0, 1.0, 0.0))
    det = GeometricDetector(robot, (10.0, 10.0, 0.3), 0.0, marker_id=7)  # outside the world
    root, _ = run(robot, det, (1.0, 1.0, 0.0), (0, 0, 4, 3), TreeConfig(target_id=7))
    assert root.status == Status.FAILURE
    assert BB.get("/explored") is True and "explored" in BB.get("/failure_reason")


def test_mission_time_budget_exhausted():
    walls = box(0, 0, 10, 3)
    robot = KinematicRobot(walls, start=(1.0, 1.0, 0.0))
    det = GeometricDetector(robot, (9.5, 1.5, 0.3), np.pi, marker_id=7)
    root, _ = run(robot, det, (1.0, 1.0, 0.0), (0, 0, 10, 3), TreeConfig(target_id=7), max_sim_time=3.0)
    assert root.status == Status.FAILURE and robot.t <= 3.3
    assert "time budget" in BB.get("/failure_reason")


def test_marker_only_seen_by_inspecting_surfaces_after_exploration():
    # a closed room: the lidar maps it from the start, the camera faces away from the marker on the west wall
    walls = box(0, 0, 5, 3)
    robot = KinematicRobot(walls, start=(3.5, 1.5, 0.0))
    det = GeometricDetector(robot, (0.01, 2.2, 0.3), 0.0, marker_id=7, max_range=2.5)
    root, branches = run(robot, det, (3.5, 1.5, 0.0), (0, 0, 5, 3), TreeConfig(target_id=7))
    assert root.status == Status.SUCCESS
    first_inspect = next(i for i, b in enumerate(branches) if "Inspect_Surfaces" in b)
    first_approach = next(i for i, b in enumerate(branches) if "Approach_Marker" in b)
    assert first_inspect < first_approach
    assert np.hypot(robot.pose[0] - 0.51, robot.pose[1] - 2.2) < 0.08
