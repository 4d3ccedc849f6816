"""Kill runs at random times into folders holding an earlier complete result: the earlier result stays intact or the
new one is complete, never a mix.

For each command (``eventbot-track``, ``eventbot-events sequence``, ``eventbot-mission``) and each signal (SIGINT,
SIGTERM, SIGKILL), ``--runs`` times: copy an earlier complete result (run with other parameters) to ``--out``, start
the command with new parameters into it, send the signal at a seeded random time between 0 and 1.1 times the
command's measured duration, then classify ``--out``:

- ``earlier``: byte for byte the earlier result;
- ``new``: the new run's complete folder (the same file names as a reference run with the new parameters, with the
  run-folder marker saying ``complete``; timings inside the files differ between runs, so names are compared);
- ``stopped``: a folder the killed run committed on its way out, marked ``interrupted`` or ``terminated`` (the
  mission writes its summary with the reason when stopped);

A folder counts as written by the killed run when every file in it is newer than the run's start (the earlier
result is copied with its files' older times).
- ``mixed``: anything else (the failure this benchmark looks for).

Also counted: exit statuses, and staging folders left beside ``--out`` (only SIGKILL can leave one; the next run
into the same ``--out`` removes it). Inputs are simulated (a shapes_translation sequence, the default world).

    .venv/bin/python benchmarks/kill_runs.py --runs 10 --seed 0 > out/kill_runs.txt

Prints a table and, as its last line, the figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

BIN = Path(sys.executable).parent
MARKER = ".eventbot-run.json"
SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGKILL": signal.SIGKILL}


@dataclass(frozen=True)
class Command:
    name: str
    earlier: list[str]  # arguments of the earlier complete run (before --out)
    new: list[str]  # arguments of the run that is killed


SEQUENCE = [str(BIN / "eventbot-events"), "sequence", "--preset", "shapes_translation", "--no-progress"]


def commands(work: Path) -> dict[str, Command]:
    ds = work / "input_dataset"
    seq = SEQUENCE
    track = [str(BIN / "eventbot-track"), str(ds), "--quiet", "--no-cache"]
    mission = [str(BIN / "eventbot-mission"), "--world", "default", "--quiet"]
    return {
        "track": Command("track", [*track, "--binning.events-per-bin", "700"], [*track, "--plots"]),
        "sequence": Command(
            "sequence", [*seq, "--duration", "0.2", "--seed", "1"], [*seq, "--duration", "0.4", "--seed", "2"]
        ),
        "mission": Command(
            "mission",
            [*mission, "--seed", "1", "--max-sim-time", "4"],
            [*mission, "--seed", "2", "--max-sim-time", "8"],
        ),
    }


def snapshot(folder: Path) -> dict[str, bytes]:
    if not folder.is_dir():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def run_once(argv: list[str], out: Path) -> tuple[int, float]:
    t0 = time.perf_counter()
    p = subprocess.run([*argv, "--out", str(out)], capture_output=True, text=True)
    if p.returncode not in (0, 1):
        raise SystemExit(f"reference run failed ({p.returncode}): {' '.join(argv)}\n{p.stderr[-2000:]}")
    return p.returncode, time.perf_counter() - t0


def classify(out: Path, earlier: dict[str, bytes], new_names: set[str], started: float) -> tuple[str, str]:
    """("earlier" | "new" | "stopped" | "mixed", what is wrong with a mix). ``started``: when the killed run began;
    the earlier result's files were copied with their older times, so a file's mtime tells which run wrote it."""
    now = snapshot(out)
    if now == earlier:
        return "earlier", ""
    marker = now.get(MARKER)
    old = sorted(n for n in now if (out / n).stat().st_mtime < started)
    fresh = marker is not None and not old  # every file written by the killed run, marker included
    if fresh and b'"complete"' in marker and set(now) == new_names:
        return "new", ""
    if fresh and (b'"terminated"' in marker or b'"interrupted"' in marker):
        return (
            "stopped",
            "",
        )  # a run that writes its folder when stopped (the mission: summary with the reason)
    return (
        "mixed",
        f"marker {marker[:60] if marker else None}; files of the earlier run {old[:3]}; {len(now)} files",
    )


def leftovers(out: Path) -> int:
    return sum(1 for p in out.parent.glob(f".{out.name}.*") if p.is_dir())


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def kill_one(argv: list[str], out: Path, sig: int, delay: float) -> tuple[int, float]:
    """(exit status, start time) of ``argv --out out`` sent ``sig`` after ``delay`` s (if still running)."""
    started = time.time()
    with open(out.parent / "stderr.txt", "w") as err:
        p = subprocess.Popen(
            [*argv, "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=err,
            preexec_fn=_default_sigint,  # a shell's background job inherits SIGINT ignored; a user's Ctrl-C is not
        )
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            p.send_signal(sig)
        try:
            return p.wait(timeout=120), started
        except subprocess.TimeoutExpired:
            p.kill()  # this process only: it ignored the signal for two minutes
            p.wait()
            return -999, started


def bench(cmd: Command, work: Path, runs: int, rng: random.Random) -> list[dict]:
    ref_old, ref_new = work / f"{cmd.name}_earlier", work / f"{cmd.name}_new"
    run_once(cmd.earlier, ref_old)
    _, duration = run_once(cmd.new, ref_new)
    earlier, new_names = snapshot(ref_old), set(snapshot(ref_new))
    rows = []
    for sig_name, sig in SIGNALS.items():
        counts = {"earlier": 0, "new": 0, "stopped": 0, "mixed": 0}
        mixes: list[str] = []
        bugs: list[str] = []
        statuses: dict[str, int] = {}
        left = 0
        for _ in range(runs):
            out = work / f"{cmd.name}_out"
            for stale in out.parent.glob(f".{out.name}.*"):
                shutil.rmtree(stale)  # leftovers of the previous kill are counted, then cleared
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(ref_old, out)
            delay = rng.uniform(0.0, 1.1 * duration)
            status, started = kill_one(cmd.new, out, sig, delay)
            statuses[str(status)] = statuses.get(str(status), 0) + 1
            if status == 1 and cmd.name != "mission":  # 1 is a bug here (a mission returns 1 when it fails)
                bugs.append(f"t={delay:.2f}s: {(work / 'stderr.txt').read_text()[-300:]}")
            kind, detail = classify(out, earlier, new_names, started)
            counts[kind] += 1
            if detail:
                mixes.append(f"t={delay:.2f}s: {detail}")
            left += leftovers(out)
        rows.append(
            {
                "command": cmd.name,
                "signal": sig_name,
                "runs": runs,
                **counts,
                "exit_statuses": statuses,
                "staging_left": left,
                "full_run_s": round(duration, 2),
                "mixes": mixes,
                "tracebacks": bugs,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="kills per command and signal (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    ap.add_argument("--commands", default="track,sequence,mission", help="comma-separated subset")
    ap.add_argument("--work", type=Path, default=Path("out/kill_runs"), help="scratch folder (emptied first)")
    args = ap.parse_args(argv)
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    cmds = commands(args.work)
    subprocess.run(
        [*SEQUENCE, "--duration", "0.3", "--seed", "0", "--out", str(args.work / "input_dataset")],
        check=True,
        capture_output=True,
    )
    rng = random.Random(args.seed)
    rows = []
    for name in args.commands.split(","):
        rows += bench(cmds[name], args.work, args.runs, rng)
    head = f"{'command':9} {'signal':8} {'runs':>4} {'earlier':>7} {'new':>4} {'stopped':>7} {'mixed':>5} {'left':>4}"
    print(head + "  exit statuses")
    for r in rows:
        print(
            f"{r['command']:9} {r['signal']:8} {r['runs']:4d} {r['earlier']:7d} {r['new']:4d} {r['stopped']:7d} "
            f"{r['mixed']:5d} {r['staging_left']:4d}  {r['exit_statuses']}"
        )
        for m in r["mixes"]:
            print(f"    mixed: {m}")
        for b in r["tracebacks"]:
            print(f"    exit 1: {b!r}")
    total = {k: sum(r[k] for r in rows) for k in ("runs", "earlier", "new", "stopped", "mixed")}
    print(json.dumps({"data": "simulated", "seed": args.seed, "rows": rows, "total": total}))
    return 0 if total["mixed"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
