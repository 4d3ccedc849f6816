"""Mission success over world families x camera profiles x fault profiles, N seeded random worlds each.

Every cell (a world family, a camera profile, a fault profile) runs its seeds as one ``eventbot-batch missions``
batch on a local Ray (``--num-cpus``, parallel runs; each run in a process of its own), so the folder ``--out`` is a
batch folder: ``OUT/results.csv`` has one row per run, ``OUT/configs/<run_id>.json`` replays any of them with
``eventbot-mission --config``, and the same command run again resumes (the runs done are not run again). Printed
per cell: successes (the tree reported arrival and the robot truly stands within ``ARRIVAL_TOLERANCE`` of
the ideal standoff; with the Wilson 95 % interval), marker position error over the successes (median / max), SLAM
drift as % of path length (median / max over the runs that moved), sim time to arrival (median), and the failure
reasons counted; and whether the cell meets the mission targets (faults none and mild: at least 95 % successes,
marker error <= 5 cm in every success, drift median <= 0.3 % of path; harsh: at least 80 % successes and every
failure's reason naming a fault). Any other config key can be an axis too: ``--set slam.loop_closure=true,false``
adds it to every cell (e.g. the SLAM variants side by side). Last line: one JSON object.

    .venv/bin/python benchmarks/mission_success.py                        # 4 x 2 x 3 cells of 20 seeds: long
    .venv/bin/python benchmarks/mission_success.py --families maze --profiles sim --faults none,mild --n 5
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

import numpy as np

TARGETS = {  # fault profile -> (least success fraction, marker error cap m, drift median cap % or None)
    "none": (0.95, 0.05, 0.3),
    "mild": (0.95, 0.05, 0.3),
    "harsh": (0.80, None, None),
}
# m between the robot's true final position and the ideal standoff point (the marker's true pose): a run whose
# tree reports arrival farther than this arrived at the wrong place (its SLAM lost) and counts as a failure
ARRIVAL_TOLERANCE = 0.25
FAULT_WORDS = ("stale", "camera", "lidar", "odometry", "slip", "fault", "outage", "sensor")
CELL_KEYS = ("world", "camera_profile", "faults")


def _quant(values) -> dict:
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if len(v) == 0:
        return {"n": 0, "median": None, "max": None}
    return {"n": int(len(v)), "median": float(np.median(v)), "max": float(v.max())}


def _num(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _drift_percent(row: dict) -> float | None:
    path, drift = row.get("path_length_m"), row.get("slam_drift_m")
    if path is None or drift is None or not path > 1.0:
        return None
    return 100.0 * drift / path


def _goal_error(row: dict) -> float | None:
    e = row.get("goal_position_error_m")
    return None if e is None or e != e else float(e)  # NaN (a CSV's empty cell) as None


def _arrived(row: dict) -> bool:
    """The tree reported arrival and the robot truly stands at the standoff (within ``ARRIVAL_TOLERANCE``)."""
    e = _goal_error(row)
    return bool(row["success"]) and (e is None or e <= ARRIVAL_TOLERANCE)


def _reason(row: dict) -> str:
    if row["success"] and not _arrived(row):
        return f"false arrival (more than {ARRIVAL_TOLERANCE:g} m from the true standoff)"
    return row["reason"]


def cell_report(rows: list[dict], faults: str) -> dict:
    """The figures of one cell (module doc) and whether it meets its targets."""
    from behaviors.batch.report import wilson_interval

    ok = [r for r in rows if _arrived(r)]
    fails = [r for r in rows if not _arrived(r)]
    marker = _quant(r.get("marker_position_error_m") for r in ok)
    drift = _quant(_drift_percent(r) for r in rows)
    least, marker_cap, drift_cap = TARGETS.get(faults, (0.0, None, None))
    checks = {"successes": len(ok) >= least * len(rows)}
    if marker_cap is not None:
        checks["marker_error"] = all((r.get("marker_position_error_m") or 0.0) <= marker_cap for r in ok)
    if drift_cap is not None:
        checks["drift"] = drift["median"] is not None and drift["median"] <= drift_cap
    if faults == "harsh":
        checks["failures_name_a_fault"] = all(
            any(w in _reason(r).lower() for w in FAULT_WORDS) for r in fails
        )
    return {
        "runs": len(rows),
        "successes": len(ok),
        "success_interval": [round(x, 3) for x in wilson_interval(len(ok), len(rows))],
        "marker_position_error_m": marker,
        "slam_drift_percent_of_path": drift,
        "sim_time_to_arrival_s": _quant(r.get("sim_time_to_arrival") for r in ok),
        "failure_reasons": dict(Counter(_reason(r) for r in fails)),
        "meets_targets": all(checks.values()),
        "checks": checks,
    }


def _row_line(name: str, c: dict) -> str:
    m, d, t = c["marker_position_error_m"], c["slam_drift_percent_of_path"], c["sim_time_to_arrival_s"]
    lo, hi = c["success_interval"]
    return (
        f"{name:44s} {c['successes']:3d}/{c['runs']:<3d} [{lo:.2f}, {hi:.2f}]  "
        f"{_num(m['median'] and 100 * m['median'], '.1f'):>5s} / {_num(m['max'] and 100 * m['max'], '.1f'):>5s} cm  "
        f"{_num(d['median'], '.2f'):>5s} / {_num(d['max'], '.2f'):>5s} %  {_num(t['median'], '.0f'):>4s} s  "
        f"{'yes' if c['meets_targets'] else 'NO '}  "
        + "; ".join(f"{k} x{n}" for k, n in c["failure_reasons"].items())
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--families", default="apartment,office,maze,hall", help="world families (comma-separated)"
    )
    p.add_argument("--profiles", default="sim,real-robot", help="camera profiles (comma-separated)")
    p.add_argument("--faults", default="none,mild,harsh", help="fault profiles (comma-separated)")
    p.add_argument("--n", type=int, default=20, help="seeds per cell (first .. first + n - 1)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--max-sim-time", type=float, default=300.0)
    p.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2", help="another axis"
    )
    p.add_argument("--num-cpus", type=int, default=None, help="local Ray CPUs (default: the machine's)")
    p.add_argument("--timeout", type=float, default=1800.0, help="s per run")
    p.add_argument("--out", default="out/bench_mission")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: report the runs of the grid already in --out (e.g. while the batch still runs)",
    )
    a = p.parse_args(argv)

    from behaviors.batch import plans
    from behaviors.batch.execution import run_batch

    runs = plans.mission_runs(
        families=a.families,
        profiles=a.profiles,
        seeds=f"{a.first_seed}:{a.first_seed + a.n}",
        sets=[f"faults.profile={a.faults}", f"max_sim_time={a.max_sim_time}", *a.sets],
    )
    # seed-major order: a batch stopped part way (or still running) has the same seeds done in every cell
    runs = sorted(runs, key=lambda r: r.config["seed"])
    if a.report_only:
        from behaviors.batch.results import ResultsTable

        rows = list(ResultsTable(a.out).rows.values())
        print(f"report only: {len(_rows_by_run(runs, rows))} of the grid's {len(runs)} runs are in {a.out}")
    else:
        res = run_batch(runs, a.out, timeout=a.timeout, num_cpus=a.num_cpus)
        res.table.write_tables()
        rows = res.rows
    cells: dict[str, tuple[str, list[dict]]] = {}  # name -> (fault profile, rows)
    for run, row in _rows_by_run(runs, rows):
        cells.setdefault(_cell_name(run), (run.config["faults"]["profile"], []))[1].append(row)
    print(
        f"{'cell':44s} {'ok':>7s} {'Wilson 95 %':14s} {'marker err med/max':>19s} {'drift % med/max':>16s} "
        f"{'arrive':>6s}  targets  failures"
    )
    report = {}
    for name, (faults, rows) in cells.items():
        report[name] = cell_report(rows, faults)
        print(_row_line(name, report[name]), flush=True)
    report["all_cells_meet_targets"] = all(c["meets_targets"] for c in report.values())
    print(json.dumps(report))
    return 0


def _cell_name(run) -> str:
    """``maze sim faults=mild`` (+ the other axes' values)."""
    from behaviors.batch.grid import FAMILIES

    c = run.config
    world = {v: k for k, v in FAMILIES.items()}.get(c["world"]["source"], c["world"]["source"])
    extra = " ".join(f"{k}={v}" for k, v in sorted(run.values.items()) if k not in _AXES)
    return f"{world} {c['camera']['profile']} faults={c['faults']['profile']} {extra}".strip()


_AXES = {"world.source", "camera.profile", "faults.profile", "seed", "max_sim_time"}


def _rows_by_run(runs, rows):
    by_id = {r["run_id"]: r for r in rows}
    return [(run, by_id[run.run_id]) for run in runs if run.run_id in by_id]


if __name__ == "__main__":
    sys.exit(main())
