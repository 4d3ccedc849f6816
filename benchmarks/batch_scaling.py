"""The same missions serial (in one process, ``run_mission`` one after another) and through Ray on this machine.

Runs N short missions (random apartments, seeds 0..N-1, ``max_sim_time`` and ``camera.size`` below) serially, then
as one ``eventbot-batch`` batch on a local Ray with ``--num-cpus`` CPUs, checks that every seed's summary is the same
both ways (wall-clock fields aside: wall_time_s, real_time_factor, cpu_time_s, real_time_factor_cpu) and reports the
speed-up: serial wall time / batch wall time (Ray's start-up counted apart, and once with it); Ray's workers run at
the niceness of the serial runs (Ray's default is 15, below every other process). The machine's load
average (``os.getloadavg``, as ``uptime`` shows it) is printed before and after: on a machine shared with other
work, fewer cores are free than there are and the speed-up is smaller. The project's sources are hashed before, between
and after the two halves: a checkout edited meanwhile gives other results for that reason alone
(``sources_unchanged_during_run``). Last line: one JSON object.

    .venv/bin/python benchmarks/batch_scaling.py                 # 8 missions of 25 s sim time, 2 CPUs
    .venv/bin/python benchmarks/batch_scaling.py --n 4 --max-sim-time 10
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

WALL_CLOCK = {"wall_time_s", "real_time_factor", "cpu_time_s", "real_time_factor_cpu"}


def _same(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK}


def _sources_digest() -> str:
    """A hash of the project's Python sources: a checkout edited while the benchmark runs gives other results."""
    import hashlib

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for pkg in ("eventbot", "tracker", "perception", "sim", "behaviors"):
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _differences(a: dict, b: dict) -> dict:
    return {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _serial(runs, out: Path) -> tuple[float, dict[int, dict]]:
    from behaviors.config import load_mission_config
    from behaviors.mission import run_mission

    t0 = time.perf_counter()
    results = {}
    for r in runs:
        folder = out / f"seed_{r.seed:03d}"
        run_mission(load_mission_config(None, r.config), folder, overwrite=True)
        results[r.seed] = json.loads((folder / "summary.json").read_text())  # as eventbot-mission writes it
        print(f"serial seed {r.seed}: {results[r.seed]['reason']}", flush=True)
    return time.perf_counter() - t0, results


def _batch(runs, out: Path, num_cpus: int) -> tuple[float, float, dict[int, dict]]:
    from behaviors.batch import runner
    from behaviors.batch.execution import run_batch

    t0 = time.perf_counter()
    with runner.ray_session(num_cpus=num_cpus):
        t1 = time.perf_counter()
        res = run_batch(runs, out, progress=False)
        t2 = time.perf_counter()
    bad = [r for r in res.rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"batch runs did not end: {[(r['seed'], r['reason']) for r in bad]}")
    results = {r["seed"]: json.loads(r["summary_json"]) for r in res.rows}
    return t1 - t0, t2 - t1, results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=8, help="missions (seeds 0 .. n-1)")
    p.add_argument("--max-sim-time", type=float, default=25.0)
    p.add_argument("--camera-size", default="320x240")
    p.add_argument("--num-cpus", type=int, default=2)
    p.add_argument("--out", default="out/bench_batch_scaling")
    a = p.parse_args(argv)

    # Ray runs its workers at nice 15; on a machine shared with other work that alone would slow them against the
    # serial runs (nice 0): both run at the same niceness here
    os.environ.setdefault("RAY_worker_niceness", str(os.nice(0)))
    from behaviors.batch import plans

    runs = plans.mission_runs(
        families="apartment",
        seeds=f"0:{a.n}",
        sets=[f"max_sim_time={a.max_sim_time}", f"camera.size={a.camera_size}"],
    )
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)  # every run runs: nothing is resumed
    load_before = os.getloadavg()
    print(f"load average before: {load_before} on {os.cpu_count()} CPUs", flush=True)
    digests = [_sources_digest()]
    serial_s, serial = _serial(runs, out / "serial")
    digests.append(_sources_digest())
    ray_start_s, batch_s, batch = _batch(runs, out / "batch", a.num_cpus)
    digests.append(_sources_digest())
    load_after = os.getloadavg()
    differ = sorted(s for s in serial if _same(serial[s]) != _same(batch.get(s, {})))
    for s in differ:
        print(f"seed {s} differs (serial, Ray): {_differences(_same(serial[s]), _same(batch.get(s, {})))}")
    report = {
        "missions": a.n,
        "max_sim_time_s": a.max_sim_time,
        "camera_size": a.camera_size,
        "num_cpus": a.num_cpus,
        "serial_wall_s": round(serial_s, 2),
        "ray_start_s": round(ray_start_s, 2),
        "batch_wall_s": round(batch_s, 2),
        "speedup": round(serial_s / batch_s, 3),
        "speedup_with_ray_start": round(serial_s / (batch_s + ray_start_s), 3),
        "same_results_per_seed": not differ,
        "seeds_that_differ": differ,
        "sources_unchanged_during_run": len(set(digests)) == 1,
        "successes": sum(bool(s["success"]) for s in serial.values()),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in load_after],
        "cpus": os.cpu_count(),
    }
    print(
        f"serial {serial_s:.1f} s, Ray {batch_s:.1f} s (+ {ray_start_s:.1f} s start-up) on {a.num_cpus} CPUs: "
        f"speed-up {report['speedup']:.2f}x ({report['speedup_with_ray_start']:.2f}x with start-up); "
        f"same results per seed: {not differ}; load average {load_before[0]:.1f} -> {load_after[0]:.1f}"
    )
    print(json.dumps(report))
    return 0 if not differ else 1


if __name__ == "__main__":
    sys.exit(main())
