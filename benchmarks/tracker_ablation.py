"""What limits the paper's pipeline: the tracker on a synthetic sequence with exact ground truth, for the ``paper``
preset, the ``default`` preset, the paper preset with each of the default's changes alone, and the default with the
paper's §5 proposals (adaptive binning, the overlapping-patch check) alone and together.

    .venv/bin/python benchmarks/tracker_ablation.py [--preset shapes_6dof] [--duration 5] [--seed 0] [--rows default]

Reuses (or generates) the sequence under out/bench/; prints a table of te_5 / age_5 / tracks per variant and, last,
one JSON object with all rows.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tracker.config import TrackerConfig, preset  # noqa: E402
from tracker.io import read_dataset  # noqa: E402
from tracker.metrics import evaluate_tracks  # noqa: E402
from tracker.pipeline import track_dataset  # noqa: E402
from tracker.tracks import read_tracks  # noqa: E402


def variants() -> dict[str, TrackerConfig]:
    p, d = preset("paper"), preset("default")
    return {
        "paper": p,
        "+translation ICP": replace(p, backend="numpy", icp=replace(p.icp, transform="translation")),
        "+sub-pixel corners/edges": replace(
            p, detection=replace(p.detection, subpixel_corners=True, subpixel_edges=True)
        ),
        "+patches clipped at edge": replace(p, tracking=replace(p.tracking, edge_distance=2.0)),
        "+3 starved frames, 4 px step": replace(
            p, tracking=replace(p.tracking, max_starved_frames=3, max_step=4.0)
        ),
        "+keep survivors, next frame": replace(p, reinit=replace(p.reinit, keep_tracks=True, frame="next")),
        "default": d,
        # the paper's §5 proposals, on top of the default (off there: docs/tracker.md)
        "default +adaptive binning": replace(d, binning=replace(d.binning, mode="adaptive")),
        "default +overlap check": replace(d, tracking=replace(d.tracking, overlap_check=True)),
        "default +both": replace(
            d, binning=replace(d.binning, mode="adaptive"), tracking=replace(d.tracking, overlap_check=True)
        ),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="shapes_6dof")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--rows", nargs="+", metavar="NAME", help="only the variants whose name starts with one of these"
    )
    args = ap.parse_args()
    seq = Path("out/bench") / f"{args.preset}_{args.duration:g}s_seed{args.seed}"
    if not (seq / "gt_tracks.txt").is_file():
        from sim.sequences import generate_sequence

        generate_sequence(args.preset, args.duration, args.seed, seq, progress=True)
    ds = read_dataset(seq)
    gt = read_tracks(seq / "gt_tracks.txt")
    rows = {}
    print(f"{'variant':>32} {'te_5 px':>8} {'age_5':>6} {'tracks':>6} {'ev/s':>9}")
    for name, cfg in variants().items():
        if args.rows and not name.startswith(tuple(args.rows)):
            continue
        res = track_dataset(ds, cfg)
        s = evaluate_tracks(res.tracks, gt).summary()
        rows[name] = {
            "te_5": s["te_5"],
            "age_5": s["age_5"],
            "tracks": s["n_estimated"],
            "events_per_s": res.stats["events_per_second_wall"],
        }
        r = rows[name]
        print(
            f"{name:>32} {r['te_5']:8.3f} {r['age_5']:6.3f} {r['tracks']:6d} {r['events_per_s']:9.0f}",
            flush=True,
        )
    print(json.dumps({"sequence": str(seq), "rows": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
