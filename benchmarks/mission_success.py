"""Mission success over seeded random worlds, for both camera profiles.

Runs ``eventbot-mission --world random --seed S`` for S in [first, first + n) with each camera profile and reports
the success rate, sim time to detection and arrival, marker position error, standoff error and real-time factor.
Each run's folder goes under --out (with --resume, runs whose summary.json exists are read instead of re-run).
A run that raises counts as a failure with the exception as its reason ("crashes" in the report; no summary.json,
so --resume runs it again). Last line: one JSON object.

    .venv/bin/python benchmarks/mission_success.py --n 20            # 40 missions, long on a shared machine
    .venv/bin/python benchmarks/mission_success.py --n 5 --profiles sim
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _stats(values) -> dict:
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if len(v) == 0:
        return {"n": 0}
    return {
        "n": int(len(v)),
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "max": float(v.max()),
        "min": float(v.min()),
    }


def _num(x, fmt: str, width: int = 0) -> str:
    return f"{'-' if x is None else format(x, fmt):>{width}}"


def _crashed(seed: int, prof: str, exc: BaseException) -> dict:
    """The summary of a run that raised: a failure with the exception as its reason."""
    return {
        "success": False,
        "crashed": True,
        "reason": f"crashed: {type(exc).__name__}: {exc}",
        "seed": seed,
        "camera_profile": prof,
        "sim_time_s": None,
        "sim_time_to_detection": None,
        "sim_time_to_arrival": None,
        "marker_position_error_m": None,
        "standoff_error_m": None,
        "heading_error_deg": None,
        "slam_drift_m": None,
        "real_time_factor": None,
        "real_time_factor_cpu": None,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=20, help="number of random worlds (seeds first .. first + n - 1)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--profiles", nargs="+", default=["sim", "real-robot"], choices=["sim", "real-robot"])
    p.add_argument("--max-sim-time", type=float, default=300.0)
    p.add_argument("--out", default="out/bench_mission")
    p.add_argument("--resume", action="store_true", help="reuse runs that already have a summary.json")
    a = p.parse_args(argv)

    from behaviors.mission import MissionConfig, run_mission

    out = Path(a.out)
    results: dict[str, list[dict]] = {prof: [] for prof in a.profiles}
    for prof in a.profiles:
        for seed in range(a.first_seed, a.first_seed + a.n):
            run_dir = out / prof / f"seed_{seed:03d}"
            if a.resume and (run_dir / "summary.json").exists():
                s = json.loads((run_dir / "summary.json").read_text())
            else:
                cfg = MissionConfig(seed=seed, max_sim_time=a.max_sim_time).with_overrides(
                    {"world.source": "random", "camera.profile": prof}
                )
                try:
                    s = run_mission(cfg, run_dir)
                except Exception as exc:  # one crashing world must not lose the others' results
                    s = _crashed(seed, prof, exc)
            results[prof].append(s)
            print(
                f"{prof:10s} seed {seed:3d}  {'OK  ' if s['success'] else 'FAIL'}  "
                f"sim {_num(s.get('sim_time_s'), '.1f', 6)} s  "
                f"detect {_num(s.get('sim_time_to_detection'), '.1f', 6)}  "
                f"marker err {_num(s.get('marker_position_error_m'), '.4f')}  "
                f"standoff err {_num(s.get('standoff_error_m'), '.4f')}  "
                f"RTF {_num(s.get('real_time_factor'), '.2f')} (CPU {_num(s.get('real_time_factor_cpu'), '.2f')})  "
                f"{'' if s['success'] else s['reason']}",
                flush=True,
            )
    report = {}
    for prof, rs in results.items():
        ok = [r for r in rs if r["success"]]
        report[prof] = {
            "runs": len(rs),
            "successes": len(ok),
            "crashes": sum(bool(r.get("crashed")) for r in rs),
            "success_rate": len(ok) / len(rs) if rs else 0.0,
            "sim_time_to_detection_s": _stats(r.get("sim_time_to_detection") for r in rs),
            "sim_time_to_arrival_s": _stats(r["sim_time_to_arrival"] for r in ok),
            "marker_position_error_m": _stats(r["marker_position_error_m"] for r in ok),
            "abs_standoff_error_m": _stats(abs(r["standoff_error_m"]) for r in ok),
            "heading_error_deg": _stats(r["heading_error_deg"] for r in ok),
            "slam_drift_m": _stats(r.get("slam_drift_m") for r in rs),
            "real_time_factor": _stats(r.get("real_time_factor") for r in rs),
            "real_time_factor_cpu": _stats(r.get("real_time_factor_cpu") for r in rs),
            "failures": {r["seed"]: r["reason"] for r in rs if not r["success"]},
        }
        m = report[prof]
        print(
            f"{prof}: {m['successes']}/{m['runs']} succeeded ({m['crashes']} crashed); marker error max {m['marker_position_error_m'].get('max')}, "
            f"|standoff error| max {m['abs_standoff_error_m'].get('max')}, RTF min {m['real_time_factor'].get('min')} (CPU {m['real_time_factor_cpu'].get('min')})"
        )
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
