"""What limits the paper's pipeline: the tracker on a synthetic sequence with exact ground truth, for the ``paper``
preset, the ``default`` preset, the paper preset with each of the default's changes alone, and the default with the
paper's §5 proposals (adaptive binning, the overlapping-patch check) alone and together.

    .venv/bin/python benchmarks/tracker_ablation.py [--preset shapes_6dof] [--duration 5] [--seed 0] [--rows default]

Reuses (or generates) the sequence under out/bench/; prints a table of te_5 / age_5 / tracks per variant and, last,
one JSON object with all rows.

``--suite`` scores one-change variants of the ``default`` preset on simulated and real data at once: the four
synthetic presets, seeds 11 and 12, 2 s each (their mean), shapes_6dof 5 s seed 0, and the real DAVIS346 excerpt
with the flicker filter against both KLT references of ``benchmarks/tracker_real.py`` (independent corners, and KLT
started at the tracks). ``--variant NAME=KEY=VALUE[,KEY=VALUE]`` (repeatable) replaces the built-in list
(:data:`SUITE`).

    .venv/bin/python benchmarks/tracker_ablation.py --suite
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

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


# one change each, on the default preset (--suite)
SUITE = {
    "default": [],
    "overlap check (drop, 1 px)": ["tracking.overlap_check=true"],
    "overlap check, follow": ["tracking.overlap_check=true", "tracking.overlap_action=follow"],
    "overlap check, 2 px": ["tracking.overlap_check=true", "tracking.overlap_tolerance=2.0"],
    "adaptive binning": ["binning.mode=adaptive"],
    "edge distance 1 px": ["tracking.edge_distance=1.0"],
    "edge distance 0.5 px": ["tracking.edge_distance=0.5"],
    "6 starved frames": ["tracking.max_starved_frames=6"],
    "10 starved frames": ["tracking.max_starved_frames=10"],
    "rigid ICP": ["icp.transform=rigid"],
}
SUITE_SYNTHETIC = ("shapes_translation", "shapes_rotation", "shapes_6dof", "boxes")
SUITE_SEEDS = (11, 12)


def _sequence(name: str, duration: float, seed: int) -> Path:
    seq = Path("out/bench") / f"{name}_{duration:g}s_seed{seed}"
    if not (seq / "gt_tracks.txt").is_file():
        from sim.sequences import generate_sequence

        generate_sequence(name, duration, seed, seq, progress=False)
    return seq


def _exact(cfg: TrackerConfig, seq: Path) -> tuple[float, float]:
    s = evaluate_tracks(
        track_dataset(read_dataset(seq), cfg).tracks, read_tracks(seq / "gt_tracks.txt")
    ).summary()
    return s["te_5"], s["age_5"]


def suite(variants: dict[str, list[str]]) -> int:
    """The --suite table (module doc): simulated and real data for each variant."""
    import numpy as np
    import tracker_real as real

    from tracker.config import apply_overrides, parse_set
    from tracker.formats import load_dataset

    davis = load_dataset(real.REAL / "davis346_aestream")
    frames = [(f.t, f.load()) for f in davis.frames]
    klt = real.klt_reference(davis.frames)
    print(
        f"{'variant':>28} | {'simulated, mean of 8':>20} | {'shapes_6dof 5 s':>15} | {'real DAVIS, KLT':>15} | "
        f"{'real, KLT from tracks':>21}   (te_5 px / age_5)"
    )
    rows = {}
    for name, sets in variants.items():
        cfg = apply_overrides(preset("default"), parse_set(sets)) if sets else preset("default")
        syn = [_exact(cfg, _sequence(p, 2.0, s)) for p in SUITE_SYNTHETIC for s in SUITE_SEEDS]
        mean = tuple(float(v) for v in np.nanmean(np.array(syn), axis=0))
        long = _exact(cfg, _sequence("shapes_6dof", 5.0, 0))
        _, tracks = real.run_one(davis, real.with_filters(cfg, real.FILTERS["flicker"]))
        ind, own = real.score(tracks, klt), real.own_klt_score(frames, tracks)
        rows[name] = {
            "set": sets,
            "synthetic_mean": mean,
            "synthetic": {
                f"{p}/{s}": v
                for (p, s), v in zip([(p, s) for p in SUITE_SYNTHETIC for s in SUITE_SEEDS], syn)
            },
            "shapes_6dof_5s_seed0": long,
            "real_davis_flicker_klt": (ind["te_5"], ind["age_5"]),
            "real_davis_flicker_own_klt": (own["te_5_own_klt"], own["age_5_own_klt"]),
        }
        r = rows[name]
        cells = [r["synthetic_mean"], long, r["real_davis_flicker_klt"], r["real_davis_flicker_own_klt"]]
        print(f"{name:>28} | " + " | ".join(f"{a:9.3f} / {b:5.3f}" for a, b in cells), flush=True)
    print(json.dumps({"suite": rows}, default=float))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="shapes_6dof")
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--rows", nargs="+", metavar="NAME", help="only the variants whose name starts with one of these"
    )
    ap.add_argument(
        "--suite", action="store_true", help="one-change variants on simulated and real data (see above)"
    )
    ap.add_argument(
        "--variant", action="append", default=[], metavar="NAME=KEY=VALUE[,KEY=VALUE]", help="a --suite row"
    )
    args = ap.parse_args()
    if args.suite:
        chosen = SUITE
        if args.variant:
            chosen = {}
            for v in args.variant:
                name, _, sets = v.partition("=")
                chosen[name] = [x for x in sets.split(",") if x]
        return suite(chosen)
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
