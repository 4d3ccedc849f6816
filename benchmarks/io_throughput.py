"""Event file throughput: text parsing (events/s), cached loading (events/s), peak memory of a parse relative to the
event array. Writes a synthetic RPG events.txt of N events (default 5 M) under out/bench/, measures, prints a table;
the last line is one JSON object.

    python benchmarks/io_throughput.py [--events 5000000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

CHILD = """
import resource, sys, time, json
from tracker.io import parse_events_txt, load_events
path, mode = sys.argv[1], sys.argv[2]
import numpy as np, os, tempfile  # noqa
tiny = os.path.join(tempfile.mkdtemp(), "warm.txt")
open(tiny, "w").write("0.0 1 2 1" + chr(10))
parse_events_txt(tiny)  # load the compiled parser before measuring
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
if mode == "parse":
    ev, _ = parse_events_txt(path)
else:
    ev, _ = load_events(path)
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"n": int(ev.size), "seconds": dt, "rss_growth_bytes": (peak - base) * 1024, "array_bytes": ev.nbytes}))
"""


def _child(path: Path, mode: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), mode], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=5_000_000)
    ap.add_argument("--dir", type=Path, default=Path("out/bench/io"))
    args = ap.parse_args()
    from tracker.events import make_events
    from tracker.io import write_events_txt

    args.dir.mkdir(parents=True, exist_ok=True)
    txt = args.dir / "events.txt"
    n = args.events
    if not txt.is_file() or txt.stat().st_size < n * 20:
        rng = np.random.default_rng(0)
        ev = make_events(
            rng.integers(0, 240, n),
            rng.integers(0, 180, n),
            np.sort(rng.uniform(0, 60, n)),
            rng.integers(0, 2, n),
        )
        print(f"writing {n} events to {txt} ...", flush=True)
        write_events_txt(txt, ev)
    for p in (args.dir / "events.txt.cache.npy", args.dir / "events.txt.cache.json"):
        p.unlink(missing_ok=True)
    # warm the compiled parser and the page cache
    _child(txt, "parse")
    parse = min((_child(txt, "parse") for _ in range(2)), key=lambda r: r["seconds"])
    _child(txt, "load")  # writes the cache
    cached = min((_child(txt, "load") for _ in range(3)), key=lambda r: r["seconds"])
    res = {
        "events": parse["n"],
        "text_mb": round(txt.stat().st_size / 1e6, 1),
        "parse_events_per_s": parse["n"] / parse["seconds"],
        "cached_events_per_s": cached["n"] / cached["seconds"],
        "parse_peak_over_array": parse["rss_growth_bytes"] / parse["array_bytes"],
        "array_mb": round(parse["array_bytes"] / 1e6, 1),
    }
    print(
        f"{'events':>28}: {res['events']:,} ({res['text_mb']} MB of text, {res['array_mb']} MB as an array)"
    )
    print(f"{'text parsing':>28}: {res['parse_events_per_s'] / 1e6:.2f} M events/s (target >= 2)")
    print(f"{'cached loading':>28}: {res['cached_events_per_s'] / 1e6:.1f} M events/s (target >= 50)")
    print(f"{'parse peak memory / array':>28}: {res['parse_peak_over_array']:.2f}x (target <= 2)")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
