"""One tracking run with its output folder: load, track, write tracks.txt / summary.json / config.json / figures.

The folder follows the project's run-folder contract (:mod:`eventbot.run_folder`): everything is written into a
staging sibling and swapped in when complete, so a failed or interrupted run leaves an earlier result whole."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from eventbot.run_folder import RunFolder
from tracker.config import TrackerConfig
from tracker.formats import load_dataset
from tracker.io import DatasetError
from tracker.pipeline import track_dataset
from tracker.tracks import write_tracks


def run_tracking(
    dataset_dir: Path,
    out_dir: Path,
    cfg: TrackerConfig,
    *,
    plots: bool = False,
    sort_events: bool = False,
    t_range: tuple[float | None, float | None] = (None, None),
    cache: bool = True,
    progress: bool = True,
    preset_name: str = "",
    overwrite: bool = False,
    fmt: str | None = None,
) -> dict:
    """Track ``dataset_dir`` into ``out_dir``; returns the summary (also written as summary.json).

    ``out_dir`` is replaced as a whole once the run is complete; an existing folder not written by an eventbot
    command is refused unless ``overwrite`` (:class:`eventbot.run_folder.RunFolderError`)."""
    with RunFolder(out_dir, command="eventbot-track", overwrite=overwrite, inputs=[dataset_dir]) as run:
        return _track_into(
            run.path, dataset_dir, cfg, plots, sort_events, t_range, cache, progress, preset_name, fmt
        )


def _mean_track_length(tracks: np.ndarray) -> float:
    """Mean time span of the tracks [s] (0 without tracks)."""
    if not len(tracks):
        return 0.0
    ids, inv = np.unique(tracks[:, 0], return_inverse=True)
    t_min = np.full(len(ids), np.inf)
    t_max = np.full(len(ids), -np.inf)
    np.minimum.at(t_min, inv, tracks[:, 1])
    np.maximum.at(t_max, inv, tracks[:, 1])
    return float(np.mean(t_max - t_min))


def _track_into(
    out_dir, dataset_dir, cfg, plots, sort_events, t_range, cache, progress, preset_name, fmt
) -> dict:
    t_load = time.perf_counter()
    # any recording format (tracker.formats); the tracker does not use a calibration, so none is required
    ds = load_dataset(dataset_dir, fmt, sort_events=sort_events, cache=cache, require_calib=False)
    load_s = time.perf_counter() - t_load
    t0, t1 = t_range
    if t0 is not None or t1 is not None:
        ev = ds.events
        lo = np.searchsorted(ev["t"], t0) if t0 is not None else 0
        hi = np.searchsorted(ev["t"], t1) if t1 is not None else ev.size
        ds.events = ev[lo:hi]
        if ds.events.size == 0:
            raise DatasetError(f"{dataset_dir}: no events between t={t0} and t={t1} s")
    bar = None
    cb = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=int(ds.events.size), unit="ev", unit_scale=True, desc="tracking", mininterval=0.5)

        def cb(n: int) -> None:
            bar.update(n - bar.n)

    try:
        result = track_dataset(ds, cfg, progress=cb)
    finally:
        if bar is not None:
            bar.close()
    (out_dir / "config.json").write_text(json.dumps({"preset": preset_name, **cfg.to_dict()}, indent=2))
    write_tracks(out_dir / "tracks.txt", result.tracks)
    n_ids = int(np.unique(result.tracks[:, 0]).size) if len(result.tracks) else 0
    summary = {
        "dataset": str(dataset_dir),
        "preset": preset_name,
        "config": cfg.to_dict(),
        "sensor_size": list(ds.sensor_size),
        "events": int(ds.events.size),
        "duration_s": ds.duration,
        "repairs": ds.repairs,
        "load_seconds": round(load_s, 4),
        "tracks": n_ids,
        "track_rows": int(len(result.tracks)),
        "mean_track_length_s": _mean_track_length(result.tracks),
        "format": ds.format,
        "features": result.stats["features_total"],
        "reinitialisations": result.stats["reinitialisations"],
        "warnings": [] if len(result.tracks) else ["no feature was tracked (no usable intensity frame?)"],
        "events_per_second": result.stats["events_per_second_wall"],
        "real_time_factor": (ds.duration / result.wall_seconds) if result.wall_seconds > 0 else None,
        "stats": result.stats,
        "python": platform.python_version(),
    }
    if plots:
        from dataclasses import replace

        from tracker.plots import write_figures
        from tracker.sources import tracking_inputs

        # the events and frames the tracker saw (filtered; frames built from the events)
        inputs = tracking_inputs(ds, cfg)
        shown = replace(ds, events=inputs.events, frames=inputs.frames)
        summary["figures"] = [str(p.name) for p in write_figures(shown, result, cfg, out_dir / "figures")]
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary
