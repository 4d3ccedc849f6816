"""Missions among distractor markers and with a sensor that stops: the target is the world's, and a stale sensor
ends the mission with a reason naming it. Short missions (seeded, sim clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from behaviors.config import MissionConfig
from behaviors.session import MissionSession
from perception.messages import MessageSink
from sim.world_spec import MarkerBox, MarkerSpec, Wall, WorldSpec, marker_pose, spec_to_dict


class SeenIds(MessageSink):
    """Every id the mission's detector reported."""

    def __init__(self):
        super().__init__()
        self.ids: set[int] = set()

    def emit(self, topic, msg, t):
        pass

    def write_aruco(self, detections, t, stamp_t=None):
        self.ids.update(int(d.id) for d in detections)


def _distractor_world() -> WorldSpec:
    """A 5 x 4 m room: two distractors face the robot's start (id 3 of the target's dictionary 1.6 m ahead, and
    id 7 of DICT_6X6_50 off to the right), the target (DICT_4X4_50 id 7) stands behind the robot. The
    distractors come first in the file: only the spec's ``target`` names the right one."""
    walls = [((0, 0), (5, 0)), ((5, 0), (5, 4)), ((5, 4), (0, 4)), ((0, 4), (0, 0))]

    def box(x, y, yaw_deg, dictionary, mid):
        m = MarkerSpec(dictionary, mid, 0.16, "+x", 0.28, 0.0, 0.03)
        return MarkerBox(x, y, math.radians(yaw_deg), (0.3, 0.4, 0.45), (0.7, 0.6, 0.5), (m,))

    return WorldSpec(
        "distractors",
        walls=tuple(Wall(a, b, 0.15, 2.0) for a, b in walls),
        marker_boxes=(
            box(3.0, 2.0, 180, "DICT_4X4_50", 3),
            box(2.9, 0.7, 150, "DICT_6X6_50", 7),
            box(0.3, 3.3, 0, "DICT_4X4_50", 7),
        ),
        robot_start=(1.4, 2.0, 0.0),
        target=("DICT_4X4_50", 7),
    )


def _run(cfg: MissionConfig, sinks=(), budget: float = 120.0) -> MissionSession:
    s = MissionSession(cfg, sinks)
    while not s.done and s.elapsed < budget:
        s.step(cfg.robot.control_dt)
    return s


def test_a_distractor_facing_the_early_path_is_never_approached(tmp_path):
    import yaml

    world = tmp_path / "distractors.yaml"
    world.write_text(yaml.safe_dump(spec_to_dict(_distractor_world())))
    cfg = MissionConfig().with_overrides(
        {"world.source": str(world), "max_sim_time": 90.0, "camera.rate": 10.0, "seed": 1}
    )
    seen = SeenIds()
    s = _run(cfg, [seen])
    try:
        spec = _distractor_world()
        T_target = marker_pose(spec.marker_boxes[2], spec.marker_boxes[2].markers[0])
        assert (s.target.dictionary, s.target.id) == ("DICT_4X4_50", 7)
        assert np.allclose(s.target.truth.T_world_marker, T_target)
        assert 3 in seen.ids  # the distractor straight ahead was in view and read
        r = s.results()
        assert r["success"], r["reason"]
        assert r["marker_position_error_m"] < 0.05
        assert r["other_marker_detections"]["3"] > 0  # read, and ignored
        # every observation the estimate took is of the target, none of a distractor
        obs = np.array([o.position for o in s.tree.detect.estimator.observations])
        assert len(obs) and np.linalg.norm(obs - T_target[:3, 3], axis=1).max() < 0.15
        # the robot went to the target's standoff, never to a distractor's
        gt = np.array(s.log.gt)[:, :2]
        standoff = T_target[:2, 3] + 0.5 * T_target[:2, 2]
        assert np.linalg.norm(gt[-1] - standoff) < 0.15
        for b in spec.marker_boxes[:2]:
            T = marker_pose(b, b.markers[0])
            assert np.linalg.norm(gt - (T[:2, 3] + 0.5 * T[:2, 2]), axis=1).min() > 0.3
    finally:
        s.close()


def test_a_sensor_that_stops_ends_the_mission_with_a_reason_naming_it():
    cfg = MissionConfig().with_overrides(
        {
            "world.source": "default",
            "max_sim_time": 40.0,
            "camera.size": "160x120",
            "camera.rate": 10.0,
            "faults.outage_rate": 2.0,  # the first outage within a second or so
            "faults.outage_duration": 60.0,  # and it lasts
            "tree.stale.timeout": 5.0,
        }
    )
    s = _run(cfg, budget=30.0)
    try:
        sensor, t0, _ = s.backend.world.faults.outages[0]
        assert s.done and not s.success
        assert s.reason.startswith(f"{sensor} stale for 5.") and "tree.stale.timeout 5 s" in s.reason
        assert s.elapsed == pytest.approx(t0 + 5.0, abs=0.6)
        r = s.results()
        assert r["faults"]["profile"] == "none" and r["faults"]["outages"][0][0] == sensor
    finally:
        s.close()
