"""The batch's grid, results table and summary, without Ray."""

from __future__ import annotations

import json

import pytest

from behaviors.batch import grid, plans, report
from behaviors.batch.errors import BatchError
from behaviors.batch.results import ResultsTable, make_row
from behaviors.batch.runner import Outcome


def test_seeds_ranges_and_lists():
    assert grid.parse_seeds("0:8") == list(range(8))
    assert grid.parse_seeds("3") == [3]
    assert grid.parse_seeds("0:2,10,20:22") == [0, 1, 10, 20, 21]
    for bad in ("8:0", "a", "0:2,1", "-1", "1:"):
        with pytest.raises(BatchError, match="--seeds"):
            grid.parse_seeds(bad)


def test_set_axes_split_at_commas_outside_brackets():
    axes = grid.parse_set_axes(["tree.standoff=0.3,0.4", "camera.size=[320,240],640x480"])
    assert axes == {"tree.standoff": ["0.3", "0.4"], "camera.size": ["[320,240]", "640x480"]}
    with pytest.raises(BatchError, match="expected key=v1,v2"):
        grid.parse_set_axes(["tree.standoff"])
    with pytest.raises(BatchError, match="given twice"):
        grid.parse_set_axes(["seed=1", "seed=2"])
    with pytest.raises(BatchError, match="no empty value"):
        grid.parse_set_axes(["seed=1,,2"])


def test_expand_is_the_product_with_the_last_axis_fastest():
    combos = grid.expand({"a": [1, 2], "seed": [0, 1, 2]}, [{"w": "x"}])
    assert len(combos) == 6
    assert combos[:3] == [{"w": "x", "a": 1, "seed": s} for s in range(3)]


def test_mission_grid_families_seeds_profiles_and_set():
    runs = plans.mission_runs(
        families="apartment", seeds="0:3", profiles="sim,real-robot", sets=["max_sim_time=5,10"]
    )
    assert len(runs) == 12
    assert {r.config["world"]["source"] for r in runs} == {"random"}
    assert {r.config["max_sim_time"] for r in runs} == {5.0, 10.0}
    assert sorted({r.group for r in runs}) == [
        "camera.profile=real-robot max_sim_time=10",
        "camera.profile=real-robot max_sim_time=5",
        "camera.profile=sim max_sim_time=10",
        "camera.profile=sim max_sim_time=5",
    ]
    assert [r.seed for r in runs[:3]] == [0, 1, 2] and all(r.config["seed"] == r.seed for r in runs)
    assert len({r.run_id for r in runs}) == 12
    # the id is the resolved config's: the same command, or the same values typed otherwise, give the same ids
    again = plans.mission_runs(
        families="apartment", seeds="0:3", profiles="sim,real-robot", sets=["max_sim_time=5.0,10"]
    )
    assert [r.run_id for r in again] == [r.run_id for r in runs]


def test_mission_grid_errors_name_the_key_or_option():
    with pytest.raises(BatchError, match="tree.standof"):
        plans.mission_runs(sets=["tree.standof=0.3"])
    with pytest.raises(BatchError, match="apartment"):
        plans.mission_runs(families="castle")
    with pytest.raises(BatchError, match="same config"):
        plans.mission_runs(sets=["seed=1,1.0"])


def test_world_files_reach_the_runs_as_absolute_paths(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (run,) = plans.mission_runs(worlds="flat.yaml")
    assert run.config["world"]["source"] == str(tmp_path / "flat.yaml")
    assert run.group == "all" and run.values == {"world.source": "flat.yaml"}


def test_sweep_file_base_grid_runs_and_the_command_line_replacing_an_axis(tmp_path):
    from behaviors.config import MissionConfig

    f = tmp_path / "sweep.yaml"
    f.write_text(
        "base: {max_sim_time: 20, camera: {size: 160x120}}\n"
        "grid: {seed: '0:2', camera.profile: [sim, real-robot]}\n"
        "runs: [{world.source: default}, {world.source: random, tree.standoff: 0.4}]\n"
    )
    runs = plans.mission_runs(sweep=f)
    assert len(runs) == 2 * 2 * 2
    assert {tuple(r.config["camera"]["size"]) for r in runs} == {(160, 120)}
    assert {(r.config["world"]["source"], r.config["tree"]["standoff"]) for r in runs} == {
        ("default", MissionConfig().tree.standoff),
        ("random", 0.4),
    }
    assert len(plans.mission_runs(sweep=f, seeds="5")) == 4
    (tmp_path / "bad.yaml").write_text("grids: {seed: [1]}\n")
    with pytest.raises(BatchError, match="grids"):
        plans.mission_runs(sweep=tmp_path / "bad.yaml")


def test_track_grid_synthetic_sequences_and_presets(tmp_path):
    runs = plans.track_runs(
        tmp_path, synthetic="shapes_6dof", duration=1.5, seeds="0:2", presets="default,paper"
    )
    assert len(runs) == 4
    assert {r.group for r in runs} == {"preset=default", "preset=paper"}
    assert {r.dataset for r in runs} == {
        str(tmp_path / "sequences" / f"shapes_6dof-1.5s-seed000{s}") for s in (0, 1)
    }
    assert runs[0].sequence == {"preset": "shapes_6dof", "duration": 1.5, "seed": 0}
    assert runs[0].config["preset"] == "default" and "binning" in runs[0].config
    with pytest.raises(BatchError, match="--datasets"):
        plans.track_runs(tmp_path, presets="default")
    with pytest.raises(BatchError, match="binning.events_per_bin"):
        plans.track_runs(tmp_path, datasets=str(tmp_path), sets=["binning.events_per_bin=0"])


def test_wilson_interval_known_values():
    lo, hi = report.wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)
    lo, hi = report.wilson_interval(0, 3)
    assert lo == pytest.approx(0.0, abs=1e-12) and round(hi, 4) == 0.5615


def _row(run, status="ok", success=True, reason="arrived", err=0.05):
    value = {
        "summary": {"success": success, "reason": reason, "marker_position_error_m": err},
        "worker": "h:1",
    }
    out = Outcome(status, value if status == "ok" else None, None if status == "ok" else reason, 1.0)
    return make_row(run, out, run_dir=grid.Path("/r") / run.run_id, config_path=grid.Path("/c.json"))


def test_results_table_parquet_csv_journal_and_resume(tmp_path):
    import pyarrow.parquet as pq

    runs = plans.mission_runs(seeds="0:3")
    t = ResultsTable(tmp_path)
    t.add(_row(runs[0]))
    t.add(_row(runs[1], status="timeout", success=False, reason="timeout"))
    with open(tmp_path / "results.jsonl", "a") as f:
        f.write('{"run_id": "torn')  # a batch killed while writing its journal
    back = ResultsTable(tmp_path)
    assert back.done() == {runs[0].run_id, runs[1].run_id}
    assert back.done(retry_failed=True) == {runs[0].run_id}
    table = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert [r["status"] for r in table] == ["ok", "timeout"]
    assert table[1]["reason"] == "timeout" and table[0]["marker_position_error_m"] == 0.05
    assert json.loads(table[0]["config_json"])["seed"] == 0
    assert (tmp_path / "results.csv").read_text().count("\n") == 3


def test_summary_groups_rates_and_failure_reasons(tmp_path):
    runs = plans.mission_runs(seeds="0:4", profiles="sim,real-robot")
    rows = [
        _row(r, success=r.seed < 3, reason="arrived" if r.seed < 3 else "budget", err=0.01 * r.seed)
        for r in runs
    ]
    rows[-1] = _row(runs[-1], status="error", success=False, reason="error: SimError: bad world file")
    s = report.summarise(rows)
    assert list(s) == ["camera.profile=real-robot", "camera.profile=sim"]
    sim = s["camera.profile=sim"]
    assert (sim["runs"], sim["successes"], sim["failure_reasons"]) == (4, 3, {"budget": 1})
    assert s["camera.profile=real-robot"]["failure_reasons"] == {"error: SimError": 1}
    assert sim["marker_position_error_m"]["median"] == pytest.approx(0.015)
    files = report.write_summary(s, rows, tmp_path)
    assert [f.name for f in files] == ["summary.json", "success_by_group.png", "distributions.png"]
    assert all(f.stat().st_size > 0 for f in files)
    assert "3/4 succeeded" in report.text(s)
