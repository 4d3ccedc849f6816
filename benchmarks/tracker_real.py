"""The tracker on real recordings (and on synthetic ones, as a control), scored against what each recording allows.

    .venv/bin/python benchmarks/tracker_real.py [FOLDER_OR_RECORDING ...] [--synthetic shapes_6dof]
        [--duration 5] [--seed 0] [--preset default] [--set binning.mode=adaptive ...]

With no argument: the three recordings of ../shared/data/events_real plus the synthetic shapes_6dof (5 s, seed 0).

- A recording with intensity frames (the DAVIS346): reference tracks from KLT on the frames (Shi-Tomasi corners,
  pyramidal LK, kept where the forward-backward error is < 0.3 px), and te_5 / feature age of the tracker against
  them, for each filter setting (none, hot-pixels, flicker, both: events removed and the effect on the tracks);
  and te_5 / age_5 against KLT started at the tracker's own tracks (``*_own_klt``: the protocol of
  uzh-rpg/rpg_feature_tracking_analysis, which EKLT's evaluation uses), which leaves out the offset between the
  tracker's corners and the independent KLT corners that the first figure counts as error.
- A recording without frames (Prophesee): the tracker with ``init.source: events``: features, mean track length,
  events/s, for no filter and both filters.
- A synthetic sequence (exact ground truth, gt_tracks.txt): te_5 / age_5 against the ground truth with APS init and
  with event init, side by side, and against the KLT reference like a real recording.

Prints one line per run and, last, one JSON object with every row.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tracker.config import build_config, parse_set, preset  # noqa: E402
from tracker.formats import load_dataset  # noqa: E402
from tracker.gt_estimate import KltConfig, estimate_gt_tracks_klt, klt_tracks_from  # noqa: E402
from tracker.metrics import MetricsError, evaluate_tracks  # noqa: E402
from tracker.pipeline import ListFrameSource, track_events  # noqa: E402
from tracker.sources import tracking_inputs  # noqa: E402
from tracker.tracks import read_tracks, split_tracks  # noqa: E402

REAL = ROOT.parent / "shared" / "data" / "events_real"
FB_MAX_PX = 0.3  # forward-backward error a reference track may have (README of events_real)
FILTERS = {
    "none": {},
    "hot-pixels": {"hot_pixels": True},
    "flicker": {"flicker": True},
    "both": {"hot_pixels": True, "flicker": True},
}


def klt_reference(frames) -> np.ndarray:
    """KLT tracks through the frames, kept where tracking back from the last frame returns within 0.3 px."""
    imgs = [(f.t, f.load()) for f in frames]
    fwd = estimate_gt_tracks_klt(imgs, KltConfig())
    tr = split_tracks(fwd)
    full = {i: t for i, t in tr.items() if len(t) == len(imgs)}
    if not full:
        return np.zeros((0, 4))
    ids = np.array(sorted(full))
    last = np.array([full[i][-1, 1:] for i in ids])
    back = estimate_gt_tracks_klt([(-t, im) for t, im in reversed(imgs)], KltConfig(), initial=last)
    bt = split_tracks(back)
    rows = []
    for k, i in enumerate(ids):
        b = bt.get(k)
        if b is None or len(b) != len(imgs):
            continue
        if np.hypot(*(b[-1, 1:] - full[i][0, 1:])) < FB_MAX_PX:
            rows.append(np.column_stack([np.full(len(imgs), i), full[i]]))
    return np.concatenate(rows) if rows else np.zeros((0, 4))


def run_one(ds, cfg) -> tuple[dict, np.ndarray]:
    t0 = time.perf_counter()
    inp = tracking_inputs(ds, cfg)
    res = track_events(inp.events, ListFrameSource(inp.frames), ds.sensor_size, cfg)
    wall = time.perf_counter() - t0
    tracks = res.tracks
    lengths = [float(t[-1, 0] - t[0, 0]) for t in split_tracks(tracks).values()] if len(tracks) else []
    filt = inp.stats.get("filters", {})
    row = {
        "events_in": int(ds.events.size),
        "events_removed": int(sum(filt.get("removed", {}).values())),
        "features": res.stats["features_total"],
        "tracks": len(lengths),
        "mean_track_length_s": float(np.mean(lengths)) if lengths else 0.0,
        "reinitialisations": res.stats["reinitialisations"],
        "events_per_s": ds.events.size / wall if wall > 0 else None,
    }
    return row, tracks


def score(tracks: np.ndarray, ref: np.ndarray) -> dict:
    if len(ref) == 0 or len(tracks) == 0:
        return {"te_5": None, "age_5": None, "matched": 0}
    try:
        s = evaluate_tracks(tracks, ref).summary()
    except MetricsError:
        return {"te_5": None, "age_5": None, "matched": 0}
    return {"te_5": s["te_5"], "age_5": s["age_5"], "matched": s["n_matched"]}


def own_klt_score(frames, tracks: np.ndarray) -> dict:
    """te_5 / age_5 against KLT started at the tracker's own tracks (rpg_feature_tracking_analysis's protocol, kept
    where the forward-backward error is < 0.3 px): the tracking alone, without the offset between the tracker's
    corners and the independent KLT reference's."""
    ref = klt_tracks_from(frames, tracks, KltConfig(), fb_max=FB_MAX_PX) if len(tracks) else np.zeros((0, 4))
    s = score(tracks, ref)
    return {"te_5_own_klt": s["te_5"], "age_5_own_klt": s["age_5"], "matched_own_klt": s["matched"]}


def with_filters(cfg, flags: dict):
    return replace(cfg, filters=replace(cfg.filters, **flags))


def events_init(cfg):
    return replace(cfg, init=replace(cfg.init, source="events"))


def bench_recording(path: Path, base, name: str) -> list[dict]:
    ds = load_dataset(path)
    rows = []
    gt = read_tracks(path / "gt_tracks.txt") if path.is_dir() and (path / "gt_tracks.txt").is_file() else None
    ref = klt_reference(ds.frames) if len(ds.frames) >= 2 else None
    if gt is not None:  # synthetic: exact ground truth, APS init against event init
        for init in ("aps", "events"):
            cfg = base if init == "aps" else events_init(base)
            row, tracks = run_one(ds, cfg)
            rows.append(
                {
                    "recording": name,
                    "init": init,
                    "filters": "none",
                    "against": "ground truth",
                    **row,
                    **score(tracks, gt),
                }
            )
            rows.append({**rows[-1], "against": "KLT reference", **score(tracks, ref)})
        return rows
    if ref is not None:
        n_ref = len(np.unique(ref[:, 0]))
        frames = [(f.t, f.load()) for f in ds.frames]
        for fname, flags in FILTERS.items():
            row, tracks = run_one(ds, with_filters(base, flags))
            rows.append(
                {
                    "recording": name,
                    "init": "aps",
                    "filters": fname,
                    "against": f"KLT reference ({n_ref} tracks)",
                    **row,
                    **score(tracks, ref),
                    **own_klt_score(frames, tracks),
                }
            )
        return rows
    for fname in ("none", "both"):
        row, _ = run_one(ds, with_filters(events_init(base), FILTERS[fname]))
        rows.append(
            {"recording": name, "init": "events", "filters": fname, "against": "none (no frames)", **row}
        )
    return rows


def _fmt(v, spec):
    return format(v, spec) if isinstance(v, (int, float)) and v is not None else "-"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="*", type=Path, help="RPG folders or recording files")
    ap.add_argument(
        "--synthetic", default="shapes_6dof", help="a synthetic preset to run as a control ('' for none)"
    )
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="default", help="tracker preset")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)"
    )
    args = ap.parse_args()
    recs = list(args.recordings) or [p for p in sorted(REAL.iterdir()) if (p / "events.txt").is_file()]
    if args.synthetic:
        seq = ROOT / "out" / "bench" / f"{args.synthetic}_{args.duration:g}s_seed{args.seed}"
        if not (seq / "gt_tracks.txt").is_file():
            from sim.sequences import generate_sequence

            generate_sequence(args.synthetic, args.duration, args.seed, seq, progress=False)
        recs.append(seq)
    base = build_config(args.preset, overrides=parse_set(args.set)) if args.set else preset(args.preset)
    warm = load_dataset(recs[0])  # compile the kernels before anything is timed
    warm.events = warm.events[:20_000]
    run_one(warm, events_init(base))
    rows = []
    print(
        f"{'recording':>40} {'init':>6} {'filters':>10} {'removed':>8} {'feat':>5} {'tracks':>6} {'len s':>6} {'te_5':>6} {'age_5':>6} {'ev/s':>9}  against; [te_5 / age_5 / matched against KLT from the tracks]"
    )
    for path in recs:
        for r in bench_recording(path, base, path.name):
            rows.append(r)
            print(
                f"{r['recording'][:40]:>40} {r['init']:>6} {r['filters']:>10} {r['events_removed']:8d} {r['features']:5d} "
                f"{r['tracks']:6d} {r['mean_track_length_s']:6.3f} {_fmt(r.get('te_5'), '6.3f'):>6} "
                f"{_fmt(r.get('age_5'), '6.3f'):>6} {_fmt(r['events_per_s'], '9.0f'):>9}  {r['against']}"
                + (
                    f"; [{_fmt(r['te_5_own_klt'], '.3f')} / {_fmt(r['age_5_own_klt'], '.3f')} / {r['matched_own_klt']}]"
                    if "te_5_own_klt" in r
                    else ""
                ),
                flush=True,
            )
    print(json.dumps({"preset": args.preset, "set": args.set, "rows": rows}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
