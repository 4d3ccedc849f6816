"""The mission with and without the event camera: tracker accuracy against the reprojection ground truth and speed.

Runs ``eventbot-mission`` in a world (default: the default world) once without and once with ``--event-camera`` and
reports, for the event run, ``te_5`` (px), ``age_5``, the tracker's throughput (events per second of processing), the
sensor's event rate, the tracker load (processing wall and CPU time / sim time of the events processed) and whether
it keeps up (on CPU time); for both runs the real-time factor (wall and CPU). Last line: one JSON object.

    .venv/bin/python benchmarks/event_mission.py                 # default world, both runs
    .venv/bin/python benchmarks/event_mission.py --seeds 0 1 2 --world random --only-events
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _run(world: str, seed: int, events: bool, out: Path, max_sim_time: float) -> dict:
    from behaviors.mission import MissionConfig, run_mission

    cfg = MissionConfig(seed=seed, max_sim_time=max_sim_time).with_overrides(
        {"world.source": world, "events.enabled": events}
    )
    return run_mission(cfg, out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", default="default")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--max-sim-time", type=float, default=300.0)
    p.add_argument("--only-events", action="store_true", help="skip the runs without the event camera")
    p.add_argument("--out", default="out/bench_event_mission")
    a = p.parse_args(argv)
    rows = []
    for seed in a.seeds:
        row: dict = {"seed": seed}
        if not a.only_events:
            s = _run(a.world, seed, False, Path(a.out) / f"plain_{seed}", a.max_sim_time)
            row["plain"] = {
                k: s[k] for k in ("success", "sim_time_s", "real_time_factor", "real_time_factor_cpu")
            }
        s = _run(a.world, seed, True, Path(a.out) / f"events_{seed}", a.max_sim_time)
        e = s["event_camera"]
        row["events"] = {
            k: s[k] for k in ("success", "sim_time_s", "real_time_factor", "real_time_factor_cpu")
        }
        row["tracker"] = {
            k: e.get(k)
            for k in (
                "te_5",
                "age_5",
                "inliers_5",
                "n_matched",
                "features_total",
                "events",
                "event_rate_hz",
                "events_per_second",
                "events_per_cpu_second",
                "processing_time_s",
                "processing_cpu_s",
                "sim_time_of_events_s",
                "tracker_load",
                "tracker_load_cpu",
                "keeps_up",
                "tracker_backend",
            )
        }
        row["sensor"] = e.get("sensor")
        print(json.dumps(row), flush=True)
        rows.append(row)

    def known(key: str) -> list:
        """The runs' values of a tracker metric, without the runs that have none (no events, no tracks)."""
        return [r["tracker"][key] for r in rows if r["tracker"].get(key) is not None]

    def mean(vals: list) -> float | None:
        return sum(vals) / len(vals) if vals else None

    keeps = [r["tracker"]["keeps_up"] for r in rows]
    summary = {
        "world": a.world,
        "seeds": a.seeds,
        "te_5_mean": mean(known("te_5")),
        "age_5_mean": mean(known("age_5")),
        "keeps_up_all": None if None in keeps else all(keeps),  # on the tracker's CPU time
        "tracker_load_max": max(known("tracker_load"), default=None),
        "tracker_load_cpu_max": max(known("tracker_load_cpu"), default=None),
        "events_per_second_mean": mean(known("events_per_second")),
        "events_per_cpu_second_mean": mean(known("events_per_cpu_second")),
        "rtf_events_mean": sum(r["events"]["real_time_factor"] for r in rows) / len(rows),
        "rtf_plain_mean": (
            None if a.only_events else sum(r["plain"]["real_time_factor"] for r in rows) / len(rows)
        ),
        "success_events": sum(r["events"]["success"] for r in rows),
        "runs": rows,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
