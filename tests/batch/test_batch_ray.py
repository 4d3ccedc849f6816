"""The batch on a local Ray with 2 CPUs: very short missions equal to in-process runs, resume, and runs that raise,
hang or lose their worker recorded while the batch goes on."""

from __future__ import annotations

import dataclasses
import json

import pytest

from behaviors.batch import plans, runner
from behaviors.batch.execution import run_batch

ray = pytest.importorskip("ray")

WALL_CLOCK = {"wall_time_s", "real_time_factor", "cpu_time_s", "real_time_factor_cpu"}
SHORT = ["max_sim_time=1.5", "camera.size=160x120"]


@pytest.fixture(scope="module")
def local_ray():
    with runner.ray_session(num_cpus=2):
        yield


def _same(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK}


def test_ray_runs_equal_in_process_runs_and_resume_skips_them(local_ray, tmp_path):
    from behaviors.config import load_mission_config
    from behaviors.mission import run_mission

    runs = plans.mission_runs(families="apartment", seeds="0:2", sets=SHORT)
    res = run_batch(runs, tmp_path / "B", progress=False)
    assert (res.ran, res.skipped) == (2, 0)
    rows = {r["seed"]: r for r in res.rows}
    assert [rows[s]["status"] for s in (0, 1)] == ["ok"] * 2
    assert len({rows[s]["worker"] for s in (0, 1)}) == 2  # a process of its own per run
    for s in (0, 1):
        folder = tmp_path / "B" / "runs" / rows[s]["run_id"]
        assert sorted(p.name for p in folder.iterdir()) == [
            ".eventbot-run.json",
            "config.json",
            "summary.json",
            "tree_final.txt",
        ]
        # the recorded config replays the run in this process: the same summary, wall-clock fields aside
        replay = load_mission_config(tmp_path / "B" / "configs" / f"{rows[s]['run_id']}.json")
        here = run_mission(replay, tmp_path / f"here{s}")
        assert _same(json.loads((folder / "summary.json").read_text())) == _same(json.loads(json.dumps(here)))
        assert json.loads((folder / "config.json").read_text()) == json.loads(
            (tmp_path / f"here{s}" / "config.json").read_text()
        )
        assert json.loads(rows[s]["summary_json"])["seed"] == s
    again = run_batch(
        runs + plans.mission_runs(families="apartment", seeds="2", sets=SHORT), tmp_path / "B", progress=False
    )
    assert (again.ran, again.skipped) == (1, 2)
    import pyarrow.parquet as pq

    seeds = pq.read_table(tmp_path / "B" / "results.parquet").column("seed").to_pylist()
    assert sorted(seeds) == [0, 1, 2]


def test_a_run_that_raises_or_loses_its_worker_is_recorded_and_the_batch_goes_on(local_ray, tmp_path):
    bad_world = tmp_path / "broken.yaml"
    bad_world.write_text("walls: [[0, 0\n")
    runs = plans.mission_runs(seeds="0:4", sets=SHORT)
    broken = plans.mission_runs(worlds=str(bad_world), sets=SHORT)[0]
    batch = [
        dataclasses.replace(runs[0], hook="raise"),
        dataclasses.replace(runs[1], hook="kill"),
        dataclasses.replace(runs[3], hook="kill-worker"),
        broken,
        runs[2],
    ]
    res = run_batch(batch, tmp_path / "B", progress=False)
    rows = {r["run_id"]: r for r in res.rows}
    assert rows[runs[0].run_id]["status"] == "error"
    assert rows[runs[0].run_id]["reason"].startswith("error: InjectedFailure: injected failure")
    assert rows[runs[1].run_id]["status"] == "crashed"
    assert rows[runs[1].run_id]["reason"] == "worker died: the run's process was killed by SIGKILL"
    assert rows[runs[3].run_id]["status"] == "crashed"
    assert rows[runs[3].run_id]["reason"].startswith("worker died: ")  # Ray's error: the worker itself died
    assert rows[broken.run_id]["status"] == "error" and "broken.yaml" in rows[broken.run_id]["reason"]
    assert rows[runs[2].run_id]["status"] == "ok"
    # the failed runs count as done for a re-run of the command (retry_failed runs them again)
    assert run_batch(batch, tmp_path / "B", progress=False).ran == 0
    assert (tmp_path / "B" / "configs" / f"{broken.run_id}.json").is_file()


def test_a_hanging_run_is_killed_at_its_time_limit(local_ray, tmp_path):
    runs = plans.mission_runs(seeds="0", sets=SHORT)
    res = run_batch([dataclasses.replace(runs[0], hook="hang")], tmp_path / "B", timeout=4.0, progress=False)
    (row,) = res.rows
    assert (row["status"], row["reason"], row["success"]) == ("timeout", "timeout", False)
    assert 4.0 <= row["elapsed_s"] < 30.0
    assert not (tmp_path / "B" / "runs" / runs[0].run_id).exists()


def test_a_tracking_batch_generates_its_sequence_once_and_scores_the_tracks(local_ray, tmp_path):
    runs = plans.track_runs(
        tmp_path / "T", synthetic="shapes_6dof", duration=0.3, seeds="0", presets="default,paper"
    )
    res = run_batch(runs, tmp_path / "T", progress=False)
    assert [r["status"] for r in res.rows] == ["ok", "ok"], [r["reason"] for r in res.rows]
    (seq,) = (tmp_path / "T" / "sequences").iterdir()
    assert (seq / "gt_tracks.txt").is_file()
    for row in res.rows:
        metrics = json.loads((tmp_path / "T" / "runs" / row["run_id"] / "metrics.json").read_text())
        assert row["te_5"] == metrics["te_5"] and 0 < row["te_5"] < 5
        assert row["events"] > 0 and row["events_per_second"] > 0
        assert not (tmp_path / "T" / "runs" / row["run_id"] / "tracks.txt").exists()  # pruned
    assert {r["preset"] for r in res.rows} == {"default", "paper"}
