"""A short mission with the event camera (real pybullet, DAVIS rig, event-ICP tracker in the tree)."""

import json

import pytest

from behaviors.cli import main


@pytest.mark.slow
def test_event_camera_mission_tracks_features_that_match_the_reprojection_gt(tmp_path):
    out = tmp_path / "ev"
    rc = main(["--world", "default", "--event-camera", "--max-sim-time", "10", "--out", str(out), "--quiet"])
    assert rc == 1  # the 10 s budget ends the mission before the marker: the run folder is still complete
    s = json.loads((out / "summary.json").read_text())
    assert "time budget" in s["reason"]
    e = s["event_camera"]
    assert e["events"] > 100_000 and e["event_rate_hz"] > 10_000
    assert e["features_total"] >= 10 and e["n_matched"] >= 10  # tracks exist and have ground truth
    assert e["te_5"] <= 2.0  # they follow the reprojected 3-D points
    assert e["inliers_5"] >= 0.5 and e["age_5"] > 0.1
    for k in (
        "processing_time_s",
        "processing_cpu_s",
        "tracker_load",
        "tracker_load_cpu",
        "events_per_second",
    ):
        assert e[k] is not None and e[k] > 0, k  # measured and reported (their size depends on the machine)
    assert isinstance(e["keeps_up"], bool)
    assert e["sim_time_of_events_s"] == pytest.approx(s["sim_time_s"], abs=0.2)
    assert e["sensor"]["max_motion_px"] <= 1.2
    assert e["config"]["davis"]["width"] == 240 and e["config"]["tracker"]["backend"] == e["tracker_backend"]
    assert e["sensor"]["aps_frames"] == pytest.approx(20 * s["sim_time_s"], abs=2)
    assert (out / "event_camera" / "event_tracks.mp4").stat().st_size > 0
    tracks = (out / "event_camera" / "tracks.txt").read_text().splitlines()
    gt = (out / "event_camera" / "gt_tracks.txt").read_text().splitlines()
    assert len(tracks) > 100 and len(gt) > 100
    assert len(list((out / "event_camera").glob("*.png"))) >= 2
    assert "Event_Features" in (out / "tree.txt").read_text(encoding="utf-8")
    assert json.loads((out / "config.json").read_text())["events"]["enabled"] is True


def test_without_the_flag_there_is_no_event_camera(tmp_path):
    rc = main(["--world", "default", "--max-sim-time", "1", "--out", str(tmp_path / "plain"), "--quiet"])
    assert rc == 1
    s = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert "event_camera" not in s
    assert "Event_Features" not in (tmp_path / "plain" / "tree.txt").read_text(encoding="utf-8")
