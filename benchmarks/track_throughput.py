"""Tracker throughput: the ``fast`` backend against the paper's open3d per-patch loop on a synthetic shapes_6dof sequence.

Generates (or reuses, under ``--out``) a ``shapes_6dof`` recording, then runs both backends in this process, single
threaded, in rigid mode, on the same events and frames (parsed and decoded beforehand: file parsing is not timed;
binning, detection, data points and registration are). Prints events/s of each, their ratio, real-time factors
(recording duration / wall time), the mean difference of the two backends' tracks (rows matched by id and time), te_5
of both against the exact ground truth, and the fast backend's real-time factor on the project's ``default`` preset.

    .venv/bin/python benchmarks/track_throughput.py --duration 5 --seed 0

The main comparison uses the paper's preset with sub-pixel model points and corners (``--set`` changes it): on integer
edge pixels nearest-neighbour ties are broken by the k-d tree's internal order. The same comparison on the paper's
integer model points is printed too (``paper_int_*``).

``mean_track_diff_px`` compares the rows of the same feature (tracks that start at the same time and corner in both
runs, the n-th such track with the n-th) at the same time. Ids are running numbers: once one reinitialisation of the
two runs adopts a different number of features (one feature kept a frame longer is enough to move a reinitialisation
to another intensity frame), every later id names a different feature, so the figure by id and time
(``mean_track_diff_px_by_id``) compares unrelated features from there on; it is printed for reference. The last line
printed is one JSON object.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DEFAULT_SET = ["detection.subpixel_edges=true", "detection.subpixel_corners=true"]


def sequence(out: Path, duration: float, seed: int) -> Path:
    """The cached recording folder, generated when missing."""
    root = out / f"shapes_6dof_{duration:g}s_seed{seed}"
    meta = root / "sequence.json"
    if meta.is_file():
        s = json.loads(meta.read_text())["summary"]
        if s["preset"] == "shapes_6dof" and float(s["duration"]) == duration and int(s["seed"]) == seed:
            return root
    from sim.sequences import generate_sequence

    generate_sequence("shapes_6dof", duration, seed, root, progress=False)
    return root


def track_diff(a: np.ndarray, b: np.ndarray) -> dict:
    """Distance between the rows of two track sets with the same id and time."""
    ka = {(int(r[0]), round(float(r[1]), 9)): r[2:] for r in a}
    d = np.array([np.hypot(*(ka[k] - r[2:])) for r in b if (k := (int(r[0]), round(float(r[1]), 9))) in ka])
    return {
        "rows_a": len(a),
        "rows_b": len(b),
        "rows_matched": int(d.size),
        "mean_px": float(d.mean()) if d.size else float("nan"),
        "p99_px": float(np.percentile(d, 99)) if d.size else float("nan"),
        "max_px": float(d.max()) if d.size else float("nan"),
    }


def feature_diff(a: np.ndarray, b: np.ndarray) -> dict:
    """Distance between the rows of tracks that start at the same time and corner in both sets (the same detected
    feature, whatever its id), at their common times."""
    from tracker.tracks import split_tracks

    def by_start(
        tracks,
    ):  # the same frame may be detected on again: the n-th track from a start is keyed by n
        out, seen = {}, {}
        for _, v in sorted(split_tracks(tracks).items()):
            start = (round(float(v[0, 0]), 9), round(float(v[0, 1]), 6), round(float(v[0, 2]), 6))
            seen[start] = seen.get(start, -1) + 1
            out[start + (seen[start],)] = v
        return out

    sa, sb = by_start(a), by_start(b)
    d = []
    for key, va in sa.items():
        if (vb := sb.get(key)) is not None:
            at = {round(float(r[0]), 9): r[1:] for r in va}
            d += [np.hypot(*(at[k] - r[1:])) for r in vb if (k := round(float(r[0]), 9)) in at]
    d = np.array(d)
    return {
        "tracks_a": len(sa),
        "tracks_b": len(sb),
        "tracks_common": len(set(sa) & set(sb)),
        "rows_matched": int(d.size),
        "mean_px": float(d.mean()) if d.size else float("nan"),
        "p99_px": float(np.percentile(d, 99)) if d.size else float("nan"),
    }


def run(cfg, events, frames, sensor_size, gt, duration: float) -> dict:
    from tracker.metrics import evaluate_tracks
    from tracker.pipeline import ArrayFrame, ListFrameSource, track_events

    src = ListFrameSource([ArrayFrame(t, img) for t, img in frames])
    t0, c0 = time.perf_counter(), time.process_time()
    res = track_events(events, src, sensor_size, cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    summ = evaluate_tracks(res.tracks, gt).summary() if len(res.tracks) else {}
    return {
        "tracks": res.tracks,
        "wall_s": wall,
        "events_per_s": events.size / wall,
        "rtf": duration / wall,
        "cpu_s": cpu,
        "rtf_cpu": duration / cpu,
        "te_5": summ.get("te_5", float("nan")),
        "age_5": summ.get("age_5", float("nan")),
        "initialisations": res.stats["initialisations"],
        "seconds": res.stats["seconds"],
    }


def compare(label: str, cfg, events, frames, sensor_size, gt, duration: float) -> dict:
    o3d_run = run(replace(cfg, backend="open3d"), events, frames, sensor_size, gt, duration)
    fast_run = run(replace(cfg, backend="fast"), events, frames, sensor_size, gt, duration)
    diff = track_diff(o3d_run["tracks"], fast_run["tracks"])
    fdiff = feature_diff(o3d_run["tracks"], fast_run["tracks"])
    for name, r in (("open3d", o3d_run), ("fast", fast_run)):
        print(
            f"[{label}] {name:6s}: {r['wall_s']:7.3f} s wall ({r['cpu_s']:.3f} s CPU), {r['events_per_s']:12,.0f} "
            f"events/s, RTF {r['rtf']:7.2f} (CPU time: {r['rtf_cpu']:.2f}), "
            f"te_5 {r['te_5']:.4f} px, age_5 {r['age_5']:.3f}, {r['initialisations']} initialisations, "
            f"stage seconds {r['seconds']}"
        )
    ratio = fast_run["events_per_s"] / o3d_run["events_per_s"]
    print(f"[{label}] ratio fast/open3d {ratio:.1f}; track difference by id and t {diff}; by feature {fdiff}")
    return {
        "ratio": ratio,
        "fast_rtf": fast_run["rtf"],
        "open3d_rtf": o3d_run["rtf"],
        "fast_events_per_s": fast_run["events_per_s"],
        "open3d_events_per_s": o3d_run["events_per_s"],
        "mean_track_diff_px": fdiff["mean_px"],
        "rows_matched": fdiff["rows_matched"],
        "tracks_common": fdiff["tracks_common"],
        "mean_track_diff_px_by_id": diff["mean_px"],
        "rows_matched_by_id": diff["rows_matched"],
        "fast_rtf_cpu": fast_run["rtf_cpu"],
        "open3d_rtf_cpu": o3d_run["rtf_cpu"],
        "rows_open3d": diff["rows_a"],
        "rows_fast": diff["rows_b"],
        "te_5_open3d": o3d_run["te_5"],
        "te_5_fast": fast_run["te_5"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--duration", type=float, default=5.0, help="seconds of shapes_6dof (>= 5 for the figures)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/bench", help="where the recording is cached")
    ap.add_argument("--set", nargs="*", default=DEFAULT_SET, help="tracker overrides on the paper preset")
    ap.add_argument("--no-paper-int", action="store_true", help="skip the run on integer model points")
    args = ap.parse_args(argv)

    import open3d as o3d

    from tracker.config import apply_overrides, parse_set, preset
    from tracker.io import read_dataset
    from tracker.pipeline import ArrayFrame, ListFrameSource, track_events
    from tracker.tracks import read_tracks

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    root = sequence(Path(args.out), args.duration, args.seed)
    ds = read_dataset(root)
    events = ds.events
    frames = [(f.t, f.load()) for f in ds.frames]
    gt = read_tracks(root / "gt_tracks.txt")
    duration = args.duration
    print(f"{root}: {events.size:,} events over {duration} s, {len(frames)} frames")

    # compile / load the kernels before timing
    warm = events[events["t"] < events["t"][0] + 0.05]
    for be in ("fast", "open3d"):
        track_events(warm, ListFrameSource([ArrayFrame(t, i) for t, i in frames]), ds.sensor_size,
                     replace(preset("paper"), backend=be))  # fmt: skip

    cfg = apply_overrides(preset("paper"), parse_set(args.set))
    out = compare("rigid", cfg, events, frames, ds.sensor_size, gt, duration)
    if not args.no_paper_int:
        extra = compare("paper_int", preset("paper"), events, frames, ds.sensor_size, gt, duration)
        out |= {f"paper_int_{k}": v for k, v in extra.items()}
    d = run(replace(preset("default"), backend="fast"), events, frames, ds.sensor_size, gt, duration)
    print(
        f"[default preset, translation, fast] {d['wall_s']:.3f} s, RTF {d['rtf']:.2f}, te_5 {d['te_5']:.4f} px"
    )
    out |= {"default_fast_rtf": d["rtf"], "default_fast_te_5": d["te_5"]}
    out |= {"events": int(events.size), "duration_s": duration, "config_set": args.set}
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
