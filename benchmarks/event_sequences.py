"""Synthetic event sequences: generation speed, ground-truth estimates and the tracker against exact ground truth.

For each preset: generate ``--duration`` s (events/s, rendering time, event-model time and its real-time factor),
then score against the exact ``gt_tracks.txt``: the paper's §3.5 ground-truth estimate (Harris + SIFT + RANSAC
homographies on the frames), KLT on the frames, and the event tracker (presets ``default`` and ``paper``) if
``tracker.pipeline`` is importable. Besides te_5 / age_5 / expected_age (relative age against the gt tracks), each
row gives age_5_sync (deep_ev_tracker's synchronous variant: against the estimate's own span) and age_5_border9 (gt
tracks ended 9 px from the image edge). Also times 1 s of ``shapes_6dof`` (rendering included) on its own.

    .venv/bin/python benchmarks/event_sequences.py --duration 5 --out out/bench_events

The last line printed is one JSON object with all figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.sequences import PRESETS, generate_sequence  # noqa: E402
from tracker.gt_estimate import estimate_gt_tracks_klt, estimate_gt_tracks_paper  # noqa: E402
from tracker.io import read_dataset  # noqa: E402
from tracker.metrics import evaluate_tracks  # noqa: E402
from tracker.tracks import read_tracks, write_tracks  # noqa: E402

KEYS = ("te_5", "age_5", "expected_age", "inliers", "n_matched", "n_estimated")


def _short(summary: dict) -> dict:
    out = {}
    for k in KEYS:
        v = summary.get(k)
        out[k] = (round(v, 4) if math.isfinite(v) else None) if isinstance(v, float) else v
    return out


def _scores(est, gt) -> dict:
    """Metrics with the relative age against the gt tracks, plus age_5 of deep_ev_tracker's synchronous mode."""
    out = _short(evaluate_tracks(est, gt).summary())
    sync = evaluate_tracks(est, gt, mode="sync").summary()["age_5"]
    # gt tracks ended 9 px from the edge, where the paper's 19 x 19 patches (§3.2) leave the image
    bord = evaluate_tracks(est, gt, border=9, sensor_size=(240, 180)).summary()["age_5"]
    return out | {
        "age_5_sync": round(sync, 4) if math.isfinite(sync) else None,
        "age_5_border9": round(bord, 4) if math.isfinite(bord) else None,
    }


def _tracker():
    """(preset function, track_dataset) if the event tracker is available, else (None, reason)."""
    try:
        from tracker.config import preset
        from tracker.pipeline import track_dataset
    except Exception as exc:  # the tracker is optional here: report why it is missing
        return None, f"tracker.pipeline not importable ({type(exc).__name__}: {exc})"
    return (preset, track_dataset), None


def run_preset(name: str, duration: float, seed: int, root: Path, tracker) -> dict:
    out = root / name
    info = generate_sequence(name, duration, seed, out, progress=False)
    row = {
        "duration_s": duration,
        "events": info.n_events,
        "events_per_s": round(info.events_per_s),
        "samples": info.n_samples,
        "frames": info.n_frames,
        "gt_tracks": info.n_gt_tracks,
        "max_motion_px": round(info.max_motion_px, 3),
        "render_s": round(info.render_time, 3),
        "event_model_s": round(info.event_time, 3),
        "event_model_realtime_factor": round(info.event_time / duration, 4),
        "generate_total_s": round(info.total_time, 3),
    }
    ds = read_dataset(out)
    gt = read_tracks(out / "gt_tracks.txt")
    frames = [(f.t, f.load()) for f in ds.frames]
    t_first = frames[0][0]
    at_first = gt[np.isclose(gt[:, 1], t_first)]  # exact corners at the first frame (gt is sampled at t = 0)
    for label, fn in (("gt_paper", estimate_gt_tracks_paper), ("gt_klt", estimate_gt_tracks_klt)):
        t0 = time.perf_counter()
        est = fn(frames)
        write_tracks(out / f"{label}_tracks.txt", est)
        row[label] = _scores(est, gt) | {"seconds": round(time.perf_counter() - t0, 3)}
        # the same, started at the exact corners: what remains is the method's drift, not its detector's offset
        est0 = fn(frames, initial=at_first[:, 2:])
        row[label + "_exact_start"] = _scores(est0, gt)
    if tracker is not None:
        preset, track_dataset = tracker
        for cfg_name in ("default", "paper"):
            try:
                res = track_dataset(ds, preset(cfg_name))
            except Exception as exc:  # report a failing tracker instead of losing the other figures
                row[f"tracker_{cfg_name}"] = {"error": f"{type(exc).__name__}: {exc}"}
                continue
            write_tracks(out / f"tracker_{cfg_name}_tracks.txt", res.tracks)
            scores = (
                _scores(res.tracks, gt)
                if len(res.tracks)
                else _short({}) | {"age_5_sync": None, "age_5_border9": None}
            )
            row[f"tracker_{cfg_name}"] = scores | {"seconds": round(res.wall_seconds, 3)}
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
    ap.add_argument("--out", default="out/bench_events")
    ap.add_argument("--no-tracker", action="store_true", help="skip the event tracker")
    args = ap.parse_args(argv)
    root = Path(args.out)
    root.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    one = generate_sequence("shapes_6dof", 1.0, args.seed, root / "shapes_6dof_1s", progress=False)
    budget = {
        "shapes_6dof_1s_generate_s": round(time.perf_counter() - t0, 3),
        "render_s": round(one.render_time, 3),
        "event_model_s": round(one.event_time, 3),
        "events_per_s": round(one.events_per_s),
    }
    print(f"1 s of shapes_6dof: {budget['shapes_6dof_1s_generate_s']} s in all (budget 10 s), "
          f"rendering {budget['render_s']} s, event model {budget['event_model_s']} s")  # fmt: skip

    tracker, note = (None, "skipped (--no-tracker)") if args.no_tracker else _tracker()
    if note:
        print(f"tracker: {note}")
    results = {}
    for name in args.presets:
        row = run_preset(name, args.duration, args.seed, root, tracker)
        results[name] = row
        line = (
            f"{name:19s} {row['events_per_s']:>9,d} ev/s  render {row['render_s']:6.2f} s  "
            f"events {row['event_model_s']:5.2f} s (x{row['event_model_realtime_factor']:.3f} real time)  "
            f"total {row['generate_total_s']:6.2f} s"
        )
        print(line)
        for label in ("gt_paper", "gt_paper_exact_start", "gt_klt", "gt_klt_exact_start", "tracker_default",
                      "tracker_paper"):  # fmt: skip
            if label in row:
                r = row[label]
                if "error" in r:
                    print(f"    {label:20s} error: {r['error']}")
                    continue
                print(
                    f"    {label:20s} te_5 {r['te_5'] if r['te_5'] is not None else float('nan'):6.3f} px  "
                    f"age_5 {r['age_5'] if r['age_5'] is not None else float('nan'):5.3f}  "
                    f"expected_age {r['expected_age'] if r['expected_age'] is not None else float('nan'):5.3f}  "
                    f"age_5_sync {r['age_5_sync'] if r['age_5_sync'] is not None else float('nan'):5.3f}  "
                    f"age_5_border9 {r['age_5_border9'] if r['age_5_border9'] is not None else float('nan'):5.3f}  "
                    f"matched {r['n_matched']}/{r['n_estimated']}"
                )
    print(json.dumps({"duration_s": args.duration, "seed": args.seed, "budget": budget, "tracker_note": note,
                      "presets": results}))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
