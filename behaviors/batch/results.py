"""The results table of a batch: one row per run, written as the runs finish, read back to resume.

``OUT/results.jsonl`` is the journal: a row is appended (and flushed to disk) when its run ends, so a batch
stopped by Ctrl-C, a crash or SIGKILL keeps every row it had (a torn last line is ignored). After each row the
table is written again whole as ``OUT/results.parquet`` and ``OUT/results.csv`` (each to a temporary file, then
renamed into place). A run's latest row counts; a run of the same command is skipped when its row is there (with
``retry_failed``, rows whose status is not ``ok`` are run again).

Columns: ``run_id``, ``kind``, ``group``, ``status`` (ok, error, timeout, crashed), ``success`` (missions),
``reason``, ``seed``, the grid's values (one column per key, as text), the run's metrics, ``run_dir``, ``config``
(the path of the resolved config that replays the run), ``worker``, ``elapsed_s``, ``finished_at`` (UTC), and
``summary_json`` / ``config_json`` (the run's whole summary and resolved config as JSON text).
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import os
from pathlib import Path
from typing import Any

from behaviors.batch.grid import Run
from behaviors.batch.runner import Outcome

MISSION_METRICS = (
    "world",
    "camera_profile",
    "sim_time_s",
    "sim_time_to_detection",
    "sim_time_to_arrival",
    "marker_position_error_m",
    "standoff_error_m",
    "goal_position_error_m",
    "heading_error_deg",
    "path_length_m",
    "slam_drift_m",
    "recoveries",
    "wall_time_s",
    "real_time_factor",
    "cpu_time_s",
    "real_time_factor_cpu",
)
TRACK_SUMMARY = ("events", "duration_s", "tracks", "features", "events_per_second", "real_time_factor")
TRACK_METRICS = ("te_5", "age_5", "expected_age", "inliers", "n_matched", "n_gt")


def make_row(run: Run, outcome: Outcome, run_dir: Path, config_path: Path) -> dict[str, Any]:
    """The row of one run's outcome."""
    value = outcome.value or {}
    summary = value.get("summary") or {}
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "kind": run.kind,
        "group": run.group,
        "status": outcome.status,
        "success": bool(summary.get("success")) if run.kind == "mission" else outcome.status == "ok",
        "reason": summary.get("reason", "") if outcome.status == "ok" else outcome.reason,
        "seed": run.seed,
    }
    if run.kind == "track":
        row["dataset"] = run.dataset
        row["preset"] = run.config.get("preset", "")
        row.update({k: summary.get(k) for k in TRACK_SUMMARY})
        row.update({k: (value.get("metrics") or {}).get(k) for k in TRACK_METRICS})
    else:
        row.update({k: summary.get(k) for k in MISSION_METRICS})
    for k, v in run.values.items():
        row.setdefault(k, v if isinstance(v, str) else json.dumps(v))
    row.update(
        run_dir=str(run_dir) if outcome.status == "ok" else "",
        config=str(config_path),
        worker=value.get("worker", ""),
        elapsed_s=round(outcome.elapsed_s, 3),
        finished_at=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        summary_json=json.dumps(
            {**summary, **({"metrics": value["metrics"]} if value.get("metrics") else {})}
        ),
        config_json=json.dumps(value.get("config") or run.config),
    )
    return row


class ResultsTable:
    """The rows of the batch in ``out`` (module doc)."""

    def __init__(self, out: str | os.PathLike):
        self.out = Path(out)
        self.journal = self.out / "results.jsonl"
        self.rows: dict[str, dict[str, Any]] = {}
        if self.journal.is_file():
            for line in self.journal.read_text(encoding="utf-8").splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:  # the torn last line of a killed batch
                    continue
                if isinstance(row, dict) and "run_id" in row:
                    self.rows[row["run_id"]] = row

    def done(self, retry_failed: bool = False) -> set[str]:
        """The ids of the runs not to run again."""
        return {k for k, r in self.rows.items() if not retry_failed or r.get("status") == "ok"}

    def add(self, row: dict[str, Any]) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        with open(self.journal, "a", encoding="utf-8") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows[row["run_id"]] = row
        self.write_tables()

    def write_tables(self) -> None:
        """``results.parquet`` and ``results.csv``, whole, replacing the earlier ones in one rename each."""
        rows = list(self.rows.values())
        columns = _columns(rows)
        tmp = self.out / ".results.csv.tmp"
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            w.writeheader()
            w.writerows({k: ("" if r.get(k) is None else r.get(k)) for k in columns} for r in rows)
        os.replace(tmp, self.out / "results.csv")
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({c: _arrow_column(pa, [r.get(c) for r in rows]) for c in columns})
        tmp = self.out / ".results.parquet.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.out / "results.parquet")


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    cols: list[str] = []
    seen: set[str] = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


def _arrow_column(pa, values: list[Any]):
    """One typed column: booleans, integers, numbers, else text (a value of another type as JSON)."""
    present = [v for v in values if v is not None]
    if all(isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.bool_())
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.int64())
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    return pa.array(
        [v if v is None or isinstance(v, str) else json.dumps(v) for v in values], type=pa.string()
    )
