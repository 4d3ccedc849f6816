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

**The floor** (``floor_*``): the least work any tracker of this kind must do on the same events, one compiled pass
(numba, one thread) over the same structured event array: read each event's x and y, set its pixel of a binary frame,
and every 1000 events (the paper's bin) scan 30 patches of 19×19 px (fixed centres on a 6×5 grid inside the sensor)
counting the event pixels in them, then clear the pixels set. It does no detection, no data-point filter and no ICP: it
is a lower bound on the cost, not a tracker. It is measured in this run, interleaved with the tracker runs it is
compared with (floor, tracker, floor, tracker, ...), on CPU time (``time.process_time``: on the shared machine the
wall clock also counts the time other processes hold the core) and wall time. ``fraction_of_floor_*`` is the tracker's
events/s over the floor's, each the median of ``--repeats`` runs, for the ``default`` preset (``fast`` backend) and the
paper preset on the ``fast`` backend; the load average is printed with them.

``--profile`` prints, for the default and paper presets on the fast backend, the compiled kernel (runs of event
frames registered from the events) replayed alone, the registration stage around it, the reinitialisations' cost,
and a cProfile of one run, then stops.

**Backend agreement** (``paper_agree_*``): the paper preset exactly (integer corners and model points), open3d against
fast, compared row by row by id and time: the same set of (id, t) rows, and the mean and largest distance over them.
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
from numba import njit  # noqa: E402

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
        "same_rows": len(a) == len(b) == int(d.size),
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


FLOOR_BIN = 1000  # events per frame (the paper's bin)
FLOOR_GRID = (6, 5)  # patch centres across x, y: 30 patches
FLOOR_HALF = 9  # 19 x 19 px patches


@njit(cache=True)
def _floor_pass(x, y, w, h, n_bin, cx, cy, half):
    """Bin the events into binary frames of n_bin events and count the event pixels of every patch, one pass."""
    img = np.zeros((h, w), np.uint8)
    total = 0
    for s in range(0, len(x) - n_bin + 1, n_bin):
        for i in range(s, s + n_bin):
            img[y[i], x[i]] = 255
        for k in range(len(cx)):
            for yy in range(cy[k] - half, cy[k] + half + 1):
                for xx in range(cx[k] - half, cx[k] + half + 1):
                    if img[yy, xx]:
                        total += 1
        for i in range(s, s + n_bin):
            img[y[i], x[i]] = 0
    return total


def floor_centres(sensor_size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    w, h = sensor_size
    gx, gy = np.meshgrid(
        np.linspace(FLOOR_HALF, w - 1 - FLOOR_HALF, FLOOR_GRID[0]).astype(np.int64),
        np.linspace(FLOOR_HALF, h - 1 - FLOOR_HALF, FLOOR_GRID[1]).astype(np.int64),
    )
    return gx.ravel().copy(), gy.ravel().copy()


def floor_run(events: np.ndarray, sensor_size: tuple[int, int]) -> dict:
    """One timed pass of the floor over ``events`` (the structured array, as the tracker reads it)."""
    cx, cy = floor_centres(sensor_size)
    w, h = sensor_size
    t0, c0 = time.perf_counter(), time.process_time()
    total = _floor_pass(events["x"], events["y"], w, h, FLOOR_BIN, cx, cy, FLOOR_HALF)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"events_per_s": events.size / wall, "events_per_s_cpu": events.size / cpu, "pixels": int(total)}


def floor_and_trackers(events, frames, sensor_size, gt, duration: float, repeats: int) -> dict:
    """The floor and the fast tracker (default preset, paper preset), interleaved, ``repeats`` times each; medians."""
    from tracker.config import preset

    cfgs = {"default": preset("default"), "paper_fast": replace(preset("paper"), backend="fast")}
    floor_run(events[: 2 * FLOOR_BIN], sensor_size)  # compile / load the floor before timing
    floors, runs = [floor_run(events, sensor_size)], {k: [] for k in cfgs}
    for _ in range(repeats):
        for name, cfg in cfgs.items():
            runs[name].append(run(cfg, events, frames, sensor_size, gt, duration))
            floors.append(floor_run(events, sensor_size))
    load = os.getloadavg()
    med = {k: float(np.median([f[k] for f in floors])) for k in ("events_per_s", "events_per_s_cpu")}
    out = {"floor_events_per_s": med["events_per_s"], "floor_events_per_s_cpu": med["events_per_s_cpu"]}
    print(
        f"[floor] bin {FLOOR_BIN} events, scan {len(floor_centres(sensor_size)[0])} patches of "
        f"{2 * FLOOR_HALF + 1}x{2 * FLOOR_HALF + 1}, one compiled pass: {med['events_per_s_cpu']:,.0f} events/s "
        f"(CPU time), {med['events_per_s']:,.0f} (wall); {len(floors)} runs; load average {load[0]:.2f} "
        f"{load[1]:.2f} {load[2]:.2f}"
    )
    for name, rs in runs.items():
        eps_cpu = float(np.median([events.size / r["cpu_s"] for r in rs]))
        eps = float(np.median([r["events_per_s"] for r in rs]))
        frac_cpu, frac = eps_cpu / med["events_per_s_cpu"], eps / med["events_per_s"]
        print(
            f"[floor] {name:10s} fast: {eps_cpu:12,.0f} events/s CPU ({100 * frac_cpu:.1f} % of the floor), "
            f"{eps:12,.0f} wall ({100 * frac:.1f} %); stage seconds of the last run {rs[-1]['seconds']}"
        )
        out |= {f"{name}_events_per_s_cpu": eps_cpu, f"{name}_events_per_s": eps}
        out |= {f"fraction_of_floor_{name}_cpu": frac_cpu, f"fraction_of_floor_{name}": frac}
    out["load_average"] = [round(v, 2) for v in load]
    return out


def _replay(kernel, calls) -> float:
    """CPU seconds of ``kernel`` over recorded argument lists (best of three; its in-place arguments copied anew
    before each pass, outside the timing)."""
    best = float("inf")
    for _ in range(3):
        fresh = [[a.copy() if isinstance(a, np.ndarray) else a for a in args] for args in calls]
        c0 = time.process_time()
        for args in fresh:
            kernel(*args)
        best = min(best, time.process_time() - c0)
    return best


def profile_stages(events, frames, sensor_size, name: str = "default") -> None:
    """cProfile of one run of the fast tracker (preset ``name``), then its compiled kernel (runs of event frames,
    :func:`tracker.fast._run_frames`) replayed alone, against the registration stage around it (the Python of the
    runs, the frames registered one by one while a reinitialisation frame is due); reinitialisation (detection,
    adoption and the search grids) timed around its calls. CPU time."""
    import cProfile
    import pstats

    from tracker import fast
    from tracker.config import preset
    from tracker.pipeline import ArrayFrame, ListFrameSource, Tracker, track_events

    cfg = replace(preset(name), backend="fast")
    src = lambda: ListFrameSource([ArrayFrame(t, i) for t, i in frames])  # noqa: E731
    calls, spent = [], {"adopt": 0.0, "grids": 0.0, "run_frames": 0.0}
    kernel, wrapper, build, adopt = fast._run_frames, fast.run_frames, fast._build_index, Tracker._adopt

    def record(*args):  # the arguments as the call found them (the kernel moves the features in place)
        before = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        out = kernel(*args)
        before[6] = out[0]  # j1: the frames this call did
        calls.append(before)
        return out

    def timed(key, f):
        def g(*a, **k):
            c0 = time.process_time()
            out = f(*a, **k)
            spent[key] += time.process_time() - c0
            return out

        return g

    fast._run_frames = record
    fast._build_index, Tracker._adopt = timed("grids", build), timed("adopt", adopt)
    try:
        res = track_events(events, src(), sensor_size, cfg)
    finally:
        fast._run_frames, fast._build_index, Tracker._adopt = kernel, build, adopt
    fast.run_frames = timed("run_frames", wrapper)
    try:
        c0 = time.process_time()
        track_events(events, src(), sensor_size, cfg)
        total = time.process_time() - c0
    finally:
        fast.run_frames = wrapper
    n = sum(a[6] for a in calls)
    live = float(res.live[:, 1].mean()) if len(res.live) else 0.0
    full = _replay(kernel, calls)
    frames_run = res.stats["event_frames"]
    print(
        f"[profile {name}] {frames_run} event frames, {n} of them in {len(calls)} compiled runs: kernel "
        f"{1e6 * full / max(n, 1):.1f} us per frame ({live:.1f} live features a frame), "
        f"{full:.3f} s; the runs with their Python {spent['run_frames']:.3f} s; whole tracker {total:.3f} s CPU; "
        f"{res.stats['initialisations']} (re)initialisations: detection {res.stats['seconds']['detection']:.3f} s "
        f"wall, adoption {spent['adopt']:.3f} s CPU, search grids {spent['grids']:.3f} s CPU"
    )
    prof = cProfile.Profile()
    prof.enable()
    track_events(events, src(), sensor_size, cfg)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(12)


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
        "max_track_diff_px_by_id": diff["max_px"],
        "same_rows_by_id": diff["same_rows"],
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
    ap.add_argument("--no-rigid", action="store_true", help="skip the open3d/fast run with --set")
    ap.add_argument("--repeats", type=int, default=3, help="tracker runs per preset against the floor")
    ap.add_argument("--profile", action="store_true", help="profile the fast tracker's stages, then stop")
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

    if args.profile:
        for name in ("default", "paper"):
            profile_stages(events, frames, ds.sensor_size, name)
        return 0
    out = floor_and_trackers(events, frames, ds.sensor_size, gt, duration, args.repeats)
    if not args.no_rigid:
        cfg = apply_overrides(preset("paper"), parse_set(args.set))
        out |= compare("rigid", cfg, events, frames, ds.sensor_size, gt, duration)
    if not args.no_paper_int:
        extra = compare("paper_int", preset("paper"), events, frames, ds.sensor_size, gt, duration)
        out |= {f"paper_int_{k}": v for k, v in extra.items()}
        agree = extra["same_rows_by_id"] and extra["mean_track_diff_px_by_id"] <= 0.01
        print(
            f"[paper preset] open3d and fast: same (id, t) rows {extra['same_rows_by_id']}, mean difference "
            f"{extra['mean_track_diff_px_by_id']:.3g} px, max {extra['max_track_diff_px_by_id']:.3g} px: "
            f"{'agree' if agree else 'DIFFER'}"
        )
        out["paper_backends_agree"] = bool(agree)
    out |= {"events": int(events.size), "duration_s": duration, "config_set": args.set}
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
