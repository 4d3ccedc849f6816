"""eventbot-batch: grids of missions or tracker runs on Ray, on this machine or a cluster (docs/batch.md).

  eventbot-batch missions --families apartment --seeds 0:8 --profiles sim,real-robot --out out/batch
  eventbot-batch missions --worlds default,random --seeds 0:4 --set tree.standoff=0.3,0.4 --out out/standoff
  eventbot-batch track --synthetic shapes_6dof --duration 2 --seeds 0:4 --presets default,paper --out out/trk

Each run is one Ray task, in a process of its own forked from a warm one, with a time limit (--timeout; a run past it is killed and
recorded with reason "timeout"). Rows go to OUT/results.{jsonl,parquet,csv} as runs end; running the same command
again skips the runs done. OUT/configs/RUN_ID.json replays any run (eventbot-mission --config FILE). The summary
per group is printed and written to OUT/summary.json, the figures to OUT/figures/. Exit status: 0 when every run
ended (a mission that failed its task is a result), 1 when a run raised, timed out or lost its worker.
"""

from __future__ import annotations

import argparse
import sys

from eventbot.arguments import positive_float
from eventbot.cli import add_version, run

PROG = "eventbot-batch"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="batch folder (results table, summary, figures, runs/)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="an axis over any config key (repeatable; the grid is the product of the axes)",
    )
    p.add_argument("--sweep", help="YAML/TOML/JSON sweep file: base, grid, runs (docs/batch.md)")
    p.add_argument("--seeds", help="seeds: A:B (A..B-1), N, or a comma list (e.g. 0:8)")
    p.add_argument(
        "--address", help="Ray cluster: auto (on a cluster node) or ray://HOST:10001 (default: local)"
    )
    p.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all of this machine's)")
    p.add_argument("--cpus-per-run", type=positive_float, default=1.0, help="CPUs one run takes (default 1)")
    p.add_argument(
        "--timeout", type=positive_float, default=1800.0, help="seconds a run may take (default 1800)"
    )
    p.add_argument(
        "--keep-outputs",
        action="store_true",
        help="keep each run's whole folder (map, tick log, overlays, tracks); default: summary and config only",
    )
    p.add_argument("--retry-failed", action="store_true", help="run again the runs that raised or timed out")
    p.add_argument("--dry-run", action="store_true", help="list the runs and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("missions", help="a grid of eventbot-mission runs")
    m.add_argument("--config", help="base mission config file (YAML/TOML/JSON), under every run's values")
    m.add_argument(
        "--families",
        help="random world families, comma list: apartment (world random), office, maze, hall (random:FAMILY)",
    )
    m.add_argument("--worlds", help="world.source values, comma list: default, random, world YAML files")
    m.add_argument("--profiles", help="camera.profile values, comma list: sim, real-robot")
    _common(m)
    t = sub.add_parser("track", help="a grid of eventbot-track runs, scored against ground truth")
    t.add_argument("--config", help="base tracker config file (YAML/TOML/JSON)")
    t.add_argument("--presets", help="tracker presets, comma list: default, paper")
    t.add_argument("--datasets", help="dataset folders or recordings, comma list")
    t.add_argument(
        "--synthetic", help="synthetic sequence presets, comma list (e.g. shapes_6dof), one per seed"
    )
    t.add_argument("--duration", type=positive_float, help="seconds of each synthetic sequence (default 2)")
    _common(t)
    return p


def _runs(a: argparse.Namespace):
    from behaviors.batch import plans

    if a.command == "missions":
        return plans.mission_runs(
            config=a.config,
            families=a.families,
            worlds=a.worlds,
            seeds=a.seeds,
            profiles=a.profiles,
            sets=a.set,
            sweep=a.sweep,
        )
    return plans.track_runs(
        a.out,
        config=a.config,
        presets=a.presets,
        datasets=a.datasets,
        synthetic=a.synthetic,
        duration=a.duration,
        seeds=a.seeds,
        sets=a.set,
        sweep=a.sweep,
    )


def _body(a: argparse.Namespace) -> int:
    from pathlib import Path

    from behaviors.batch import report
    from behaviors.batch.execution import run_batch

    runs = _runs(a)
    if a.dry_run:
        for r in runs:
            print(f"{r.run_id}  {r.group}  {r.values}")
        print(f"{len(runs)} runs")
        return 0
    res = run_batch(
        runs,
        a.out,
        timeout=a.timeout,
        keep_outputs=a.keep_outputs,
        retry_failed=a.retry_failed,
        cpus_per_run=a.cpus_per_run,
        progress=not a.quiet,
        address=a.address,
        num_cpus=a.num_cpus,
    )
    summary = report.summarise(res.rows)
    files = report.write_summary(summary, res.rows, Path(a.out))
    print(report.text(summary))
    print(f"{res.ran} runs ran, {res.skipped} were done already; results: {Path(a.out) / 'results.parquet'}")
    print(f"summary: {files[0]}; figures: {', '.join(str(f) for f in files[1:])}")
    return 0 if all(r["status"] == "ok" for r in res.rows) else 1


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.num_cpus is not None and a.num_cpus < 1:
        build_parser().error(f"--num-cpus must be >= 1, got {a.num_cpus}")
    return run(PROG, lambda: _body(a))


if __name__ == "__main__":
    sys.exit(main())
