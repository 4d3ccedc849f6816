"""One batch into its folder: the runs not done yet as Ray tasks, each row written as its run ends.

The batch folder ``OUT`` holds ``batch.json`` (what wrote it), ``configs/<run_id>.json`` (every run's resolved
config, written before the run starts: ``eventbot-mission --config OUT/configs/<run_id>.json`` replays the run, even
one that timed out), ``runs/<run_id>/`` (each run's folder, by the project's run-folder contract), the results
table (:mod:`behaviors.batch.results`) and, for tracking, ``sequences/`` (the synthetic sequences, generated once
and shared by the runs on them). Paths are absolute, and the workers write there: on a cluster, ``OUT`` should be on
storage every node shares; without one, each run's summary and config reach the head node with its row and are
written into ``runs/<run_id>/`` there (other outputs stay on the worker's node).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

from behaviors.batch import runner, tasks
from behaviors.batch.errors import BatchError
from behaviors.batch.grid import Run
from behaviors.batch.results import ResultsTable, make_row
from behaviors.batch.runner import Outcome

MARKER = "batch.json"


class BatchOutcome(NamedTuple):
    table: ResultsTable
    rows: list[dict[str, Any]]  # the rows of this batch's runs (done now or earlier)
    ran: int
    skipped: int


def _open_folder(out: Path, kind: str) -> None:
    """Create ``out`` or reuse a batch folder of the same kind; refuse any other non-empty folder."""
    marker = out / MARKER
    if marker.is_file():
        try:
            earlier = json.loads(marker.read_text(encoding="utf-8")).get("kind")
        except (json.JSONDecodeError, AttributeError):
            earlier = None
        if earlier != kind:
            raise BatchError(f"{out}: a batch folder of {earlier!r} runs, not {kind!r}: choose another --out")
        return
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise BatchError(
            f"{out}: exists and is not an eventbot-batch folder (no {MARKER}): choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps({"command": "eventbot-batch", "kind": kind}) + "\n", encoding="utf-8")


def run_batch(
    runs: list[Run],
    out: str | Path,
    *,
    timeout: float = 1800.0,
    keep_outputs: bool = False,
    retry_failed: bool = False,
    cpus_per_run: float = 1.0,
    progress: bool = True,
    address: str | None = None,
    num_cpus: int | None = None,
) -> BatchOutcome:
    """Run the runs of ``runs`` not yet in ``out``'s table on Ray (:func:`runner.ray_session` with ``address``
    and ``num_cpus``, started only when there is a run to do; a Ray the caller started is used as it is)."""
    from tqdm import tqdm

    if not runs:
        raise BatchError("the grid has no run")
    out = Path(out).resolve()
    kind = runs[0].kind
    _open_folder(out, kind)
    table = ResultsTable(out)
    done = table.done(retry_failed)
    todo = [r for r in runs if r.run_id not in done]
    (out / "configs").mkdir(exist_ok=True)
    for r in todo:
        _config_path(out, r).write_text(json.dumps(r.config, indent=2) + "\n", encoding="utf-8")
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), unit="run", desc=kind, disable=not progress)
    counts: dict[str, int] = {}

    def record(run: Run, outcome: Outcome) -> None:
        run_dir = out / "runs" / run.run_id
        if outcome.status == "ok":
            _mirror(run_dir, outcome.value)
        table.add(make_row(run, outcome, run_dir, _config_path(out, run)))
        key = "ok" if outcome.status == "ok" else "failed"
        counts[key] = counts.get(key, 0) + 1
        bar.update(1)
        bar.set_postfix(counts)

    try:
        if todo:
            with runner.ray_session(address, num_cpus):
                _execute(todo, out, record, timeout, cpus_per_run, keep_outputs)
    finally:
        bar.close()
    ids = {r.run_id for r in runs}
    rows = [row for k, row in table.rows.items() if k in ids]
    return BatchOutcome(table, rows, len(todo), len(runs) - len(todo))


def _execute(
    todo: list[Run], out: Path, record, timeout: float, cpus_per_run: float, keep_outputs: bool
) -> None:
    if todo[0].kind == "track":
        todo = _sequences(todo, record, timeout, cpus_per_run)
    fn = runner.remote(
        tasks.mission_task if todo and todo[0].kind == "mission" else tasks.track_task, cpus_per_run
    )
    runner.run_tasks(
        todo,
        lambda r: _submit(fn, r, out, keep_outputs),
        record,
        timeout=timeout,
        slots=runner.cpu_slots(cpus_per_run),
    )


def _config_path(out: Path, run: Run) -> Path:
    return out / "configs" / f"{run.run_id}.json"


def _submit(fn, run: Run, out: Path, keep_outputs: bool):
    folder = str(out / "runs" / run.run_id)
    f = fn.options(name=f"{run.kind}-{run.run_id}")
    if run.kind == "mission":
        return f.remote(run.config, folder, keep_outputs, run.hook)
    return f.remote(run.dataset, run.config, folder, keep_outputs, run.hook)


def _mirror(run_dir: Path, value: dict) -> None:
    """A run whose worker wrote its folder on another node: its summary and config here (module doc)."""
    if (run_dir / "summary.json").is_file():
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "summary.json").write_text(json.dumps(value.get("summary"), indent=2) + "\n", encoding="utf-8")
    (run_dir / "config.json").write_text(json.dumps(value.get("config"), indent=2) + "\n", encoding="utf-8")
    if value.get("metrics") is not None:
        (run_dir / "metrics.json").write_text(json.dumps(value["metrics"], indent=2) + "\n", encoding="utf-8")


def _sequences(todo: list[Run], record, timeout: float, cpus_per_run: float) -> list[Run]:
    """Generate the synthetic sequences the runs need (each once; those already there are reused); the runs on a
    sequence that could not be generated are recorded as errors and left out."""
    from eventbot.run_folder import MARKER as RUN_MARKER

    need = {
        r.dataset: r.sequence for r in todo if r.sequence and not (Path(r.dataset) / RUN_MARKER).is_file()
    }
    failed: dict[str, Outcome] = {}

    def done(item, outcome: Outcome) -> None:
        if outcome.status != "ok":
            failed[item[0]] = outcome._replace(reason=f"sequence: {outcome.reason}")

    fn = runner.remote(tasks.sequence_task, cpus_per_run)
    runner.run_tasks(
        list(need.items()),
        lambda item: fn.remote(item[1]["preset"], item[1]["duration"], item[1]["seed"], item[0]),
        done,
        timeout=timeout,
        slots=runner.cpu_slots(cpus_per_run),
    )
    for r in todo:
        if r.dataset in failed:
            record(r, failed[r.dataset])
    return [r for r in todo if r.dataset not in failed]
