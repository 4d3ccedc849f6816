"""The mission tree, in the spirit of the paper's Fig. 15.

```
Mission (Parallel, succeeds with Task)
├── ToBlackboard (Parallel)
│   ├── Sensors_To_BB     sensors -> SLAM -> map -> blackboard (always RUNNING)
│   ├── Camera_Coverage   which surfaces the camera has looked at
│   └── Event_Features    (with the event camera) DAVIS events -> feature tracks on the blackboard
├── Detect_ArUco          detection on every new image, in parallel with everything (always RUNNING)
└── Task_Timeout          sim-clock time budget
    └── Fresh_Sensors_Task (Sequence)
        ├── Sensors_Fresh?    lidar / odometry stale: stop and wait (the task restarts after); any sensor stale
        │                     for tree.stale.timeout: FAILURE, the reason naming it ("lidar stale for 10.0 s")
        └── Task (Selector)
            ├── Approach_Marker (Sequence)
            │   ├── Marker_Known?
            │   ├── Standoff_Goal
            │   ├── Navigate_or_Recover (Selector): Navigate_To_Marker, Recover
            │   └── Confirm_Arrival   (counts its time only while the camera is fresh)
            └── Explore (Selector): Inspect_Glimpse (the target seen too obliquely: look at it squarely),
                                    Explore_Frontiers, Inspect_Surfaces, Recover
```
Selectors and sequences have no memory: every tick re-checks ``Marker_Known?`` first, so a marker detected
during exploration pre-empts exploring at the next tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import py_trees

from behaviors.event_nodes import EventFeatures
from behaviors.frontiers import CoverageConfig, FrontierConfig
from behaviors.navigation import (
    ExploreFrontiers,
    InspectGlimpse,
    InspectSurfaces,
    NavConfig,
    NavigateToGoal,
    Recover,
)
from behaviors.nodes import (
    CameraCoverageUpdate,
    ComputeStandoffGoal,
    Confirm,
    DetectAruco,
    DetectionConfig,
    MarkerKnown,
    SensorsFresh,
    SensorsToBlackboard,
    SimTimeout,
    StaleConfig,
)
from behaviors.planning import ControllerConfig, PlannerConfig
from perception.scan_filter import ScanFilterConfig


@dataclass(frozen=True)
class TreeConfig:
    target_id: int = 0
    standoff: float = 0.5  # m in front of the marker
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    explore_controller: ControllerConfig = field(default_factory=ControllerConfig)
    approach_controller: ControllerConfig = field(default_factory=lambda: ControllerConfig(max_v=0.25))
    nav: NavConfig = field(default_factory=NavConfig)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    stale: StaleConfig = field(default_factory=StaleConfig)  # when sensor data is too old to drive on
    scan_filter: ScanFilterConfig = field(default_factory=ScanFilterConfig)  # lidar speckles dropped on input


def build_task(cfg: TreeConfig, max_sim_time: float) -> py_trees.behaviour.Behaviour:
    approach = py_trees.composites.Sequence(
        "Approach_Marker",
        memory=False,
        children=[
            MarkerKnown("Marker_Known?"),
            ComputeStandoffGoal("Standoff_Goal", cfg.standoff),
            py_trees.composites.Selector(
                "Navigate_or_Recover",
                memory=False,
                children=[
                    NavigateToGoal("Navigate_To_Marker", cfg.planner, cfg.approach_controller, cfg.nav),
                    Recover("Recover_Approach"),
                ],
            ),
            Confirm("Confirm_Arrival", stale=cfg.stale),
        ],
    )
    explore = py_trees.composites.Selector(
        "Explore",
        memory=False,
        children=[
            InspectGlimpse("Inspect_Glimpse", cfg.planner, cfg.explore_controller, cfg.nav, stale=cfg.stale),
            ExploreFrontiers("Explore_Frontiers", cfg.frontier, cfg.planner, cfg.explore_controller, cfg.nav),
            InspectSurfaces(
                "Inspect_Surfaces", cfg.planner, cfg.explore_controller, cfg.nav, stale=cfg.stale
            ),
            Recover("Recover_Explore"),
        ],
    )
    task = py_trees.composites.Selector("Task", memory=False, children=[approach, explore])
    guarded = py_trees.composites.Sequence(
        "Fresh_Sensors_Task", memory=False, children=[SensorsFresh("Sensors_Fresh?", cfg.stale), task]
    )
    return SimTimeout("Task_Timeout", guarded, max_sim_time)


class MissionTree(NamedTuple):
    """The tree's root and the behaviours whose results the run folder reports (handles, not names)."""

    root: py_trees.behaviour.Behaviour
    detect: DetectAruco
    events: EventFeatures | None  # with an event camera


def build_mission_tree(
    cfg: TreeConfig | None = None, max_sim_time: float = 300.0, task: bool = True, event_camera: bool = False
) -> (
    MissionTree
):  # max_sim_time: the mission's budget (behaviors.config.MissionConfig.max_sim_time) is passed in
    """The mission tree (configuration only; handles come with ``setup``). ``task=False``: the sensor branch and
    Detect_ArUco alone (perception while something else drives); ``event_camera``: Event_Features (DAVIS ->
    event-ICP tracker -> /event_tracks) under ToBlackboard."""
    cfg = cfg or TreeConfig()
    events = EventFeatures("Event_Features") if event_camera else None
    to_bb = py_trees.composites.Parallel(
        "ToBlackboard",
        policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False),
        children=[
            SensorsToBlackboard("Sensors_To_BB", scan_filter=cfg.scan_filter),
            CameraCoverageUpdate("Camera_Coverage", cfg.coverage),
        ]
        + ([events] if events is not None else []),
    )
    detect = DetectAruco("Detect_ArUco", cfg.target_id, cfg.detection)
    if not task:
        root = py_trees.composites.Parallel(
            "Perception", policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False)
        )
        root.add_children([to_bb, detect])
        return MissionTree(root, detect, events)
    task_node = build_task(cfg, max_sim_time)
    root = py_trees.composites.Parallel(
        "Mission",
        policy=py_trees.common.ParallelPolicy.SuccessOnSelected(children=[task_node], synchronise=False),
        children=[to_bb, detect, task_node],
    )
    return MissionTree(root, detect, events)


def build_tree(cfg: TreeConfig | None = None, max_sim_time: float = 300.0) -> py_trees.behaviour.Behaviour:
    """The root of the mission tree with its task (see :func:`build_mission_tree`)."""
    return build_mission_tree(cfg, max_sim_time).root


def find(root: py_trees.behaviour.Behaviour, name: str) -> py_trees.behaviour.Behaviour:
    for b in root.iterate():
        if b.name == name:
            return b
    raise KeyError(f"no behaviour named {name!r} in the tree")


def active_branch(root: py_trees.behaviour.Behaviour) -> str:
    """Names of the running path under Task, e.g. 'Task > Explore > Explore_Frontiers'."""
    try:
        node = find(root, "Task")
    except KeyError:
        return ""
    names = []
    while node is not None and node.status == py_trees.common.Status.RUNNING:
        names.append(node.name)
        running = [c for c in getattr(node, "children", []) if c.status == py_trees.common.Status.RUNNING]
        node = running[0] if running else None
    return " > ".join(names)


def active_leaf(root: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour | None:
    """The deepest running behaviour under Task (None when the task is not running)."""
    try:
        node = find(root, "Task")
    except KeyError:
        return None
    leaf = None
    while node is not None and node.status == py_trees.common.Status.RUNNING:
        leaf = node
        running = [c for c in getattr(node, "children", []) if c.status == py_trees.common.Status.RUNNING]
        node = running[0] if running else None
    return leaf
