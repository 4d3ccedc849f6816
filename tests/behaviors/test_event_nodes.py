"""Event_Features: DAVIS packets from the simulated rig -> tracker -> /event_tracks, ticked like the mission does."""

import numpy as np
import py_trees
from py_trees.common import Status

from behaviors.event_nodes import EventFeatures, event_outputs
from perception.event_features import LiveTracks
from sim.davis import DavisRig
from sim.sensors import CameraConfig
from sim.world import World, load_world_spec


def test_without_an_event_source_it_runs_and_writes_nothing():
    node = EventFeatures("Event_Features")
    node.setup(robot=None)
    node.tick_once()
    assert node.status == Status.RUNNING
    assert node.feedback_message == "no event camera"
    assert "/event_tracks" not in py_trees.blackboard.Blackboard.storage
    assert event_outputs(node, "unused") is None


def test_live_tracks_reach_the_blackboard_while_the_robot_turns(tmp_path):
    with World(load_world_spec("default"), seed=2, camera=CameraConfig(enabled=False)) as world:
        rig = DavisRig(world)
        node = EventFeatures("Event_Features")
        node.setup(event_source=rig)
        seen = []
        world.robot.cmd_vel(0.0, 1.0)
        for _ in range(12):
            rig.step(0.1)
            node.tick_once()
            assert node.status == Status.RUNNING
            live = py_trees.blackboard.Blackboard.get("/event_tracks")
            assert isinstance(live, LiveTracks)
            seen.append(len(live.ids))
        assert live.n_events > 10_000
        assert max(seen) >= 4  # features were detected and are being tracked
        assert np.all(np.isfinite(live.positions))
        m = event_outputs(node, tmp_path)
    assert m["events"] == live.n_events
    # the tracks have ground truth and follow it (the reprojected 3-D points of their corners)
    assert m["features_total"] >= 4 and m["n_matched"] >= 0.8 * m["n_estimated"]
    assert m["te_5"] <= 2.0 and m["inliers_5"] >= 0.5
    for k in ("processing_time_s", "processing_cpu_s", "tracker_load", "tracker_load_cpu", "event_rate_hz"):
        assert np.isfinite(m[k]) and m[k] > 0, k
    assert isinstance(m["keeps_up"], bool)
    assert m["sensor"]["aps_frames"] >= 24
    assert (tmp_path / "event_camera" / "tracks.txt").exists()
