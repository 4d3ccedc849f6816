"""One short end-to-end mission in the default world (real pybullet, OpenCV ArUco, the full tree)."""

import json

import pytest

from behaviors.cli import main
from behaviors.mission import MissionConfig, MissionError, run_mission

KEYS = (
    "success",
    "reason",
    "sim_time_to_detection",
    "sim_time_to_arrival",
    "marker_position_error_m",
    "standoff_error_m",
    "heading_error_deg",
    "path_length_m",
    "slam_drift_m",
    "real_time_factor",
)


@pytest.mark.slow
def test_default_world_mission_succeeds_and_writes_its_folder(tmp_path):
    out = tmp_path / "run"
    lines = []
    summary = run_mission(MissionConfig(max_sim_time=150.0), out, progress=lines.append)
    assert all(k in summary for k in KEYS)
    assert summary["success"] is True, summary["reason"]
    assert summary["marker_position_error_m"] <= 0.05
    assert abs(summary["standoff_error_m"]) <= 0.10
    assert summary["heading_error_deg"] <= 10.0
    assert 0 < summary["sim_time_to_detection"] <= summary["sim_time_to_arrival"] <= 150.0
    assert summary["slam_drift_m"] < 0.1
    assert summary["path_length_m"] > 3.0
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["success"] is True
    for name in ("map.png", "map.npz", "tree.txt", "tree.dot", "ticks.jsonl", "config.json"):
        assert (out / name).stat().st_size > 0, name
    assert "Detect_ArUco" in (out / "tree.txt").read_text(encoding="utf-8")
    assert list((out / "overlays").glob("*.png"))
    assert any("explored" in s for s in lines)
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["target"]["id"] == 7 and cfg["target"]["dictionary"] == "DICT_4X4_50"


def test_time_budget_fails_cleanly_with_reason(tmp_path):
    rc = main(["--world", "default", "--max-sim-time", "2", "--out", str(tmp_path / "short"), "--quiet"])
    assert rc == 1
    s = json.loads((tmp_path / "short" / "summary.json").read_text())
    assert s["success"] is False and "time budget" in s["reason"]
    assert s["standoff_error_m"] is None


def test_unknown_target_is_a_clear_error(tmp_path):
    with pytest.raises(MissionError, match="not in world"):
        run_mission(MissionConfig().with_overrides({"target.id": 42}), tmp_path / "x")
    assert main(["--world", "default", "--target-id", "42", "--out", str(tmp_path / "y")]) == 2


def test_interrupted_run_still_writes_its_folder(tmp_path):
    def progress(line):
        if line.startswith("t=") and "explored" in line and not line.startswith("t=   0.0"):
            raise KeyboardInterrupt  # what Ctrl-C raises in the loop

    out = tmp_path / "int"
    cfg = MissionConfig().with_overrides({"output.progress_period": 1.0})
    with pytest.raises(KeyboardInterrupt):  # raised again once the folder is written
        run_mission(cfg, out, progress=progress)
    s = json.loads((out / "summary.json").read_text())
    assert s["success"] is False and s["reason"] == "interrupted"
    assert (out / "map.png").exists() and (out / "ticks.jsonl").exists()
    assert 0.9 <= s["sim_time_s"] <= 1.5


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"target.dictionary": "DICT_NOPE", "target.id": 7, "target.marker_size": 0.16}, "DICT_NOPE"),
        ({"target.marker_size": -0.1}, "-0.1"),
        ({"target.dictionary": "DICT_4X4_50", "target.id": 50, "target.marker_size": 0.16}, "id 50"),
    ],
)
def test_bad_target_marker_is_refused_before_the_run(tmp_path, overrides, match):
    out = tmp_path / "bad"
    with pytest.raises(MissionError, match=match):
        run_mission(MissionConfig(max_sim_time=5.0).with_overrides(overrides), out)
    assert not (out / "tree.txt").exists()  # refused before the tree was set up


def _strict(text):
    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")

    return json.loads(text, parse_constant=refuse)


def test_run_folder_json_is_strict_even_before_slam_has_a_pose(tmp_path):
    out = tmp_path / "tiny"
    run_mission(MissionConfig(max_sim_time=0.05), out)
    s = _strict((out / "summary.json").read_text())
    assert s["success"] is False
    _strict((out / "config.json").read_text())
    rows = [_strict(line) for line in (out / "ticks.jsonl").read_text().splitlines()]
    assert rows[0]["pose"] == [None, None, None]  # the first tick comes before any odometry


def test_summary_is_strict_json_when_slam_never_had_a_pose(tmp_path):
    def interrupt(line):
        if line.startswith("t="):  # the progress line of the first tick, before the first sim step
            raise KeyboardInterrupt

    out = tmp_path / "first"
    with pytest.raises(KeyboardInterrupt):
        run_mission(MissionConfig(), out, progress=interrupt)
    s = _strict((out / "summary.json").read_text())
    assert s["reason"] == "interrupted" and s["slam_drift_m"] is None


def test_non_finite_numbers_are_written_as_null():
    import numpy as np

    from behaviors.run_report import _json

    text = _json(
        {"a": float("nan"), "b": [np.inf, 1.5], "c": np.float64(-np.inf), "d": np.array([np.nan, 2.0])}
    )
    assert _strict(text) == {"a": None, "b": [None, 1.5], "c": None, "d": [None, 2.0]}


WALL_CLOCK = {"wall_time_s", "real_time_factor", "cpu_time_s", "real_time_factor_cpu"}


def test_a_run_folder_config_replays_the_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    argv = ["--world", "random", "--seed", "3", "--max-sim-time", "3", "--camera-size", "160x120", "--quiet"]
    assert main([*argv, "--out", str(a)]) == 1  # 3 s is too short to arrive
    assert main(["--config", str(a / "config.json"), "--out", str(b), "--quiet"]) == 1
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert {k: v for k, v in sa.items() if k not in WALL_CLOCK} == {
        k: v for k, v in sb.items() if k not in WALL_CLOCK
    }
    assert (a / "ticks.jsonl").read_text() == (b / "ticks.jsonl").read_text()
    assert json.loads((a / "config.json").read_text()) == json.loads((b / "config.json").read_text())


@pytest.mark.parametrize(
    "signame, status, reason", [("SIGTERM", 143, "terminated"), ("SIGINT", 130, "interrupted")]
)
def test_a_signal_ends_the_mission_with_its_folder_written(tmp_path, signame, status, reason):
    import signal
    import subprocess
    import sys

    out = tmp_path / "term"
    cmd = [sys.executable, "-m", "behaviors.cli", "--max-sim-time", "200", "--camera-size", "160x120"]
    # a shell's background job (CI) starts with SIGINT ignored, and Python then keeps it so: restore the default
    default_sigint = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    proc = subprocess.Popen(
        [*cmd, "--out", str(out)], stdout=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    try:
        for line in proc.stdout:  # the progress line at t = 0 comes after the tree's first tick
            if line.startswith("t="):
                break
        proc.send_signal(getattr(signal, signame))
        assert proc.wait(timeout=60) == status
    finally:
        proc.kill()
        proc.stdout.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["success"] is False and s["reason"] == reason
    assert json.loads((out / ".eventbot-run.json").read_text())["status"] == reason
    for name in ("config.json", "ticks.jsonl", "map.png", "tree.txt"):
        assert (out / name).exists(), name


def test_a_reused_run_folder_keeps_nothing_of_the_earlier_run(tmp_path):
    out = tmp_path / "run"
    argv = ["--max-sim-time", "1", "--camera-size", "160x120", "--quiet", "--out", str(out)]
    assert main(argv) == 1
    (out / "overlays").mkdir(exist_ok=True)
    (out / "overlays" / "detection_9999_t0099.99.png").write_bytes(b"an earlier run's frame")
    (out / "mission.mcap").write_bytes(b"an earlier run's recording")
    assert main(["--seed", "1", *argv]) == 1
    assert (
        not (out / "overlays" / "detection_9999_t0099.99.png").exists()
        and not (out / "mission.mcap").exists()
    )
    assert json.loads((out / "summary.json").read_text())["seed"] == 1
