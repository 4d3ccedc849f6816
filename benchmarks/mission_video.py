"""What watching a run costs: the same mission with and without --video and --view, real-time factor each.

Runs ``eventbot-mission`` (simulated default world, seed 0, the default 640x480 30 Hz camera) as a subprocess in
four ways, ``--rounds`` times interleaved (base, --video, --view, --video --view): the run's real-time factor
(sim time / wall time) and its CPU-time based one (``real_time_factor_cpu`` in summary.json: sim time / the
mission process's CPU time, less sensitive to neighbours on a shared machine), and the CPU time of the whole
process tree (the mission and the ffmpeg encoder it pipes to) from ``RUSAGE_CHILDREN``. No browser is
connected to the live view (its server buffers the run). Ratios are each setting's factor over the base's,
medians over the rounds. Target: --video (and --view) keep >= 0.8 of the base's real-time factor. Last line JSON.

    .venv/bin/python benchmarks/mission_video.py [--max-sim-time 40] [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {
    "base": [],
    "video": ["--video"],
    "view": ["--view", "--view-port", "0"],
    "video+view": ["--video", "--view", "--view-port", "0"],
}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(name: str, flags: list[str], max_sim_time: float, out: Path) -> dict:
    cmd = [sys.executable, "-m", "behaviors.cli", "--world", "default", "--seed", "0", "--quiet"]
    cmd += ["--max-sim-time", str(max_sim_time), "--out", str(out), "--overwrite", *flags]
    cpu0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall, tree_cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{name}: eventbot-mission exited {proc.returncode}\n{proc.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    return {
        "setting": name,
        "sim_time_s": s["sim_time_s"],
        "real_time_factor": s["real_time_factor"],
        "real_time_factor_cpu": s["real_time_factor_cpu"],
        "mission_cpu_s": s["cpu_time_s"],
        "process_tree_cpu_s": round(tree_cpu, 3),  # the mission, its start-up and ffmpeg
        "process_wall_s": round(wall, 3),
        "video_frames": s.get("video", {}).get("frames"),
        "success": s["success"],
    }


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--max-sim-time", type=float, default=40.0)
    p.add_argument("--rounds", type=int, default=2)
    a = p.parse_args(argv)
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for name, flags in SETTINGS.items():
                row = run_once(name, flags, a.max_sim_time, Path(tmp) / f"{name}_{r}")
                row["round"] = r
                rows.append(row)
                print(json.dumps(row), flush=True)
    med = {
        name: {
            k: statistics.median(x[k] for x in rows if x["setting"] == name)
            for k in ("real_time_factor", "real_time_factor_cpu", "mission_cpu_s", "process_tree_cpu_s")
        }
        for name in SETTINGS
    }
    base = med["base"]
    result = {
        "data": "simulated (default world, seed 0, 640x480 camera at 30 Hz)",
        "max_sim_time_s": a.max_sim_time,
        "rounds": a.rounds,
        "load_average_before": [round(v, 2) for v in load0],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
        "median": med,
        "rtf_ratio": {k: round(v["real_time_factor"] / base["real_time_factor"], 3) for k, v in med.items()},
        "rtf_cpu_ratio": {
            k: round(v["real_time_factor_cpu"] / base["real_time_factor_cpu"], 3) for k, v in med.items()
        },
        "tree_cpu_ratio": {
            k: round(v["process_tree_cpu_s"] / base["process_tree_cpu_s"], 3) for k, v in med.items()
        },
    }
    result["target_0.8_met_cpu"] = all(v >= 0.8 for v in result["rtf_cpu_ratio"].values())
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
