"""Stale sensor data is not taken for fresh: the tree stops and waits, carries on when data comes back, and ends
with a reason naming the sensor when it does not; the faults section of the mission config."""

from __future__ import annotations

import dataclasses

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.config import FaultsConfig, MissionConfig, MissionError
from behaviors.nodes import (
    Confirm,
    MarkerEstimate,
    SensorsFresh,
    SensorsToBlackboard,
    SimTimeout,
    StaleConfig,
    faults_noticed,
    init_blackboard,
)
from perception.readings import LidarScan, Odometry, SensorBatch
from perception.slam import ScanMatchingSlam

BB = py_trees.blackboard.Blackboard


class QuietableRobot:
    """Odometry at 50 Hz and scans at 10 Hz, except while ``quiet`` names the sensor."""

    def __init__(self):
        self.t, self.quiet, self.stops, self.batch = 0.0, set(), 0, SensorBatch()
        self._a = np.linspace(-np.pi, np.pi, 90, endpoint=False)

    def now(self):
        return self.t

    def stop(self):
        self.stops += 1

    def send_velocity(self, v, w):
        pass

    def poll(self):
        b, self.batch = self.batch, SensorBatch()
        return b

    def advance(self, dt=0.1):
        t0, self.t = self.t, round(self.t + dt, 6)
        if "odometry" not in self.quiet:
            self.batch.odometry += [
                Odometry(t, 0.0, 0.0, 0.0) for t in np.arange(t0 + 0.02, self.t + 1e-9, 0.02)
            ]
        if "lidar" not in self.quiet:
            self.batch.scans.append(LidarScan(self.t, self._a, np.full(90, 2.0), 0.12, 8.0))


class Task(py_trees.behaviour.Behaviour):
    def __init__(self):
        super().__init__("task")
        self.starts = self.stops = 0

    def initialise(self):
        self.starts += 1

    def update(self):
        return Status.RUNNING

    def terminate(self, new_status):
        self.stops += new_status == Status.INVALID


def _guarded(robot, cfg=None):
    init_blackboard()
    sensors, guard, task = SensorsToBlackboard("s"), SensorsFresh("g", cfg or StaleConfig()), Task()
    seq = py_trees.composites.Sequence("guarded", memory=False, children=[guard, task])
    root = py_trees.composites.Parallel(
        "root", policy=py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=False), children=[sensors, seq]
    )
    for node in root.iterate():
        node.setup(robot=robot, slam=ScanMatchingSlam(initial_pose=(0.0, 0.0, 0.0)))
    return root, guard, task


def test_a_lidar_that_stops_for_two_seconds_pauses_the_task_which_then_carries_on():
    robot = QuietableRobot()
    root, guard, task = _guarded(robot)
    statuses = []
    for k in range(60):  # 6 s: the lidar is quiet from 1 s to 3 s
        robot.quiet = {"lidar"} if 10 <= k < 30 else set()
        root.tick_once()
        statuses.append(guard.status)
        robot.advance()
    paused = [i for i, s in enumerate(statuses) if s == Status.RUNNING]
    # stale once its latest scan is older than 0.5 s, fresh again at the first new scan
    assert paused[0] in (15, 16) and paused[-1] in (29, 30) and len(paused) == paused[-1] - paused[0] + 1
    assert robot.stops == len(paused) and guard.pauses == 1
    assert task.stops == 1 and task.starts == 2  # the task was stopped, and started afresh after
    assert root.status == Status.RUNNING and BB.get("/failure_reason") is None
    assert BB.get("/sensor_age")["lidar"] < 0.2


@pytest.mark.parametrize("sensor", ["lidar", "odometry"])
def test_a_sensor_that_stays_quiet_ends_the_task_naming_it(sensor):
    robot = QuietableRobot()
    root, guard, _ = _guarded(robot, StaleConfig(timeout=3.0))
    robot.advance()
    robot.quiet = {sensor}
    for _ in range(40):
        root.tick_once()
        if guard.status == Status.FAILURE:
            break
        robot.advance()
    assert guard.status == Status.FAILURE
    reason = BB.get("/failure_reason")
    assert reason.startswith(f"{sensor} stale for 3.") and "tree.stale.timeout 3 s" in reason
    assert robot.t == pytest.approx(3.2, abs=0.11)


def test_a_quiet_camera_ends_the_task_only_after_its_own_timeout():
    """The robot drives on lidar and odometry: a camera quiet past ``timeout`` (3 s) does not stop it; past
    ``camera_timeout`` (6 s) the task ends naming the camera."""
    robot = QuietableRobot()
    root, guard, _ = _guarded(robot, StaleConfig(timeout=3.0, camera_timeout=6.0))
    robot.advance()
    robot.quiet = {"camera"}
    for _ in range(80):
        root.tick_once()
        if guard.status == Status.FAILURE:
            break
        assert guard.status == Status.SUCCESS
        robot.advance()
    assert guard.status == Status.FAILURE
    reason = BB.get("/failure_reason")
    assert reason.startswith("camera stale for 6.") and "tree.stale.camera_timeout 6 s" in reason
    assert robot.t == pytest.approx(6.2, abs=0.11)


def _timed(robot, duration, cfg=None):
    init_blackboard()
    sensors, guard, task = SensorsToBlackboard("s"), SensorsFresh("g", cfg or StaleConfig()), Task()
    seq = py_trees.composites.Sequence("guarded", memory=False, children=[guard, task])
    timeout = SimTimeout("budget", seq, duration)
    root = py_trees.composites.Parallel(
        "root", policy=py_trees.common.ParallelPolicy.SuccessOnSelected([timeout], synchronise=False)
    )
    root.add_children([sensors, timeout])
    for node in root.iterate():
        node.setup(robot=robot, slam=ScanMatchingSlam(initial_pose=(0.0, 0.0, 0.0)))
    return root, guard


def test_a_spent_time_budget_names_the_stale_sensors_the_tree_noticed():
    robot = QuietableRobot()  # it has no camera: stale once its first 2 s are over (camera_after)
    root, guard = _timed(robot, 8.0, StaleConfig(camera_after=2.0))
    for k in range(100):
        robot.quiet = {"lidar"} if 10 <= k < 30 or 50 <= k < 60 else set()  # 2 s and 1 s without scans
        root.tick_once()
        if root.status != Status.RUNNING:
            break
        robot.advance()
    assert root.status == Status.FAILURE
    reason = BB.get("/failure_reason")
    assert reason.startswith("time budget of 8 s sim time exhausted; noticed: ")
    # the last scans before the gaps at 1.0 and 5.0 s: stale (older than 0.5 s) from the ticks at 1.6 to 3.0 s
    # and 5.6 to 6.0 s; the camera from 2 s to the end (8 s)
    assert "lidar stale 2x for 1.8 s" in reason and "camera stale 1x for 6.0 s" in reason
    assert "odometry" not in reason
    assert guard.episodes["lidar"][0] == 2 and guard.pauses == 2


def test_a_spent_time_budget_with_nothing_noticed_says_only_that():
    robot = QuietableRobot()
    root, _ = _timed(robot, 2.0, StaleConfig(camera_after=100.0))
    for _ in range(40):
        root.tick_once()
        if root.status != Status.RUNNING:
            break
        robot.advance()
    assert BB.get("/failure_reason") == "time budget of 2 s sim time exhausted"
    assert faults_noticed({}, {"speckles": 0, "odometry_gaps": 0, "slip": 0}) == ""
    assert faults_noticed({"odometry": (1, 0.4)}, {"slip": 3, "speckles": 12}) == (
        "odometry stale 1x for 0.4 s, wheel slip in 3 scan matches, 12 lone lidar returns dropped"
    )


def test_no_reading_at_all_is_stale_from_the_first_tick():
    robot = QuietableRobot()
    robot.quiet = {"lidar", "odometry"}
    root, guard, _ = _guarded(robot)
    root.tick_once()
    assert guard.status == Status.SUCCESS  # 0 s old at the start
    for _ in range(6):
        robot.advance()
    root.tick_once()
    assert guard.status == Status.RUNNING and "lidar stale for 0.6 s" in guard.feedback_message


def test_confirm_does_not_count_time_while_the_camera_is_stale():
    init_blackboard()
    robot = QuietableRobot()
    c = Confirm("c", settle=0.5, fresh=2, timeout=2.0, stale=StaleConfig(camera_after=1.0))
    c.setup(robot=robot)
    BB.set("/goal", np.zeros(3))
    BB.set("/pose", np.zeros(3))
    BB.set("/marker", MarkerEstimate(np.zeros(3), np.array([1.0, 0.0]), 5, 0.0, 0.0))
    ticks = 0
    for k in range(80):
        age = 5.0 if k < 40 else 0.1  # no images for the first 4 s
        BB.set("/sensor_age", {"lidar": 0.1, "odometry": 0.02, "camera": age})
        c.tick_once()
        ticks += 1
        if c.status == Status.SUCCESS:
            break
        robot.advance()
    assert c.status == Status.SUCCESS  # on the timeout, no fresh detection came
    assert robot.t == pytest.approx(4.0 + 2.0, abs=0.15)  # the 4 s without a camera did not count


def test_the_faults_section_matches_the_simulator_and_resolves():
    from sim.faults import FaultConfig

    assert [f.name for f in dataclasses.fields(FaultsConfig)][1:] == [
        f.name for f in dataclasses.fields(FaultConfig)
    ]
    cfg = MissionConfig().with_overrides({"faults.profile": "mild", "faults.lidar_drop_rate": 0.2})
    assert cfg.faults.lidar_drop_rate == 0.2 and cfg.faults.camera_drop_rate is None
    with pytest.raises(MissionError, match="faults.profile must be one of none, mild, harsh"):
        MissionConfig().with_overrides({"faults.profile": "awful"})
    from behaviors.session import SimBackend

    b = SimBackend(cfg.with_overrides({"camera.size": "160x120"}))
    try:
        resolved = b.resolved(cfg).faults
        assert resolved.lidar_drop_rate == 0.2 and resolved.camera_drop_rate == 0.05  # the profile's, as run
        assert b.world.faults is not None and b.world.robot.cfg.wheel_radius_bias == 0.01
    finally:
        b.close()


def test_the_mission_flag_sets_the_profile():
    from behaviors.cli import mission_config, parse_args

    cfg = mission_config(parse_args(["--faults", "harsh", "--set", "faults.outage_rate=0.1"]))
    assert cfg.faults.profile == "harsh" and cfg.faults.outage_rate == 0.1


def test_scans_wait_for_odometry_and_those_inside_an_odometry_outage_are_dropped():
    robot = QuietableRobot()
    root, _, _ = _guarded(robot)
    sensors = next(b for b in root.iterate() if isinstance(b, SensorsToBlackboard))
    slam = sensors.slam
    for k in range(50):  # odometry quiet from 1 s to 3 s: its next reading holds the whole gap
        robot.quiet = {"odometry"} if 10 <= k < 30 else set()
        root.tick_once()
        robot.advance()
    root.tick_once()
    placed = [u.t for u in slam.history]
    # the scans at 1.1 .. 3.0 s were taken inside the gap (1.0 s to 3.02 s): not placed at a stale pose, dropped
    assert sensors.dropped == 20 and not any(1.05 < t < 3.01 for t in placed)
    assert placed[-1] == pytest.approx(robot.t) and len(placed) == 50 - 20
