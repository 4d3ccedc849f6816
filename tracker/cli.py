"""``eventbot-track``: track features through an RPG-layout event dataset; ``eventbot-track eval`` scores tracks."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path

from eventbot.cli import add_version, run


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    """One flag per config value (``--binning.events-per-bin 2000``), built from the dataclasses; the help shows the
    value the ``default`` preset resolves to."""
    from tracker.config import preset

    def walk(cfg, prefix):
        for f in fields(cfg):
            value = getattr(cfg, f.name)
            if is_dataclass(value):
                walk(value, f"{prefix}{f.name}.")
            else:
                key = f"{prefix}{f.name}"
                p.add_argument(
                    "--" + key.replace("_", "-"),
                    dest="cfg:" + key,
                    metavar=type(value).__name__.upper(),
                    default=None,
                    help=f"(default preset: {value})",
                )

    walk(preset("default"), "")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventbot-track",
        description="Event-based feature tracking with ICP on a dataset in the RPG Event Camera Dataset layout "
        "(events.txt, images.txt) or a camera's recording (AEDAT 4, Prophesee .raw/.dat, HDF5, ROS 2 bag, NumPy). "
        "`eventbot-track eval TRACKS --gt GT --out FILE.json` scores tracks.",
    )
    add_version(p)
    p.add_argument(
        "dataset",
        type=Path,
        help="dataset folder (events.txt, images.txt + images/) or a recording: .aedat4, .raw (EVT 3.0/2.0), .dat, "
        ".h5/.hdf5, a ROS 2 bag (folder, .db3, .mcap), .npy/.npz",
    )
    p.add_argument(
        "--format", default=None, help="format of DATASET when its extension does not say (e.g. evt2)"
    )
    p.add_argument(
        "--init-from",
        choices=("aps", "events"),
        default=None,
        help="(re)initialise features on the intensity frames (aps) or on frames built from the events, for "
        "sensors without frames (init.source; options init.*, docs/tracker.md)",
    )
    p.add_argument(
        "--filter",
        default=None,
        metavar="LIST",
        help="real-sensor filters before tracking, a comma list of hot-pixels, flicker (filters.*)",
    )
    p.add_argument(
        "--out", type=Path, required=True, help="output folder (tracks.txt, summary.json, config.json)"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --out folder that no eventbot command wrote (the new run is swapped in whole)",
    )
    p.add_argument(
        "--preset",
        default=None,
        help="'default' (tuned; used unless the --config file names a preset) or 'paper' (the paper's choices exactly)",
    )
    p.add_argument("--config", type=Path, help="YAML/TOML/JSON file of config keys (overrides the preset)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override one key (repeatable)"
    )
    p.add_argument(
        "--plots", action="store_true", help="write the figures (bins, corners, edges, patches, ICP, tracks)"
    )
    p.add_argument(
        "--sort-events", action="store_true", help="sort out-of-order events instead of failing (counted)"
    )
    p.add_argument("--t-start", type=float, default=None, help="ignore events before this time [s]")
    p.add_argument("--t-end", type=float, default=None, help="ignore events after this time [s]")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the events.npy cache")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("config values (dotted keys of the resolved config)")
    _add_config_flags(g)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "eval":
        from tracker.eval_cli import main as eval_main

        return eval_main(argv[1:])
    args = build_parser().parse_args(argv)
    return run("eventbot-track", lambda: _track(args))


def _track(args: argparse.Namespace) -> int:
    from tracker.config import build_config, parse_set
    from tracker.run import run_tracking

    overrides = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:") and v is not None}
    if args.init_from:
        overrides["init.source"] = args.init_from
    if args.filter:
        from tracker.filters import parse_filter_list

        overrides.update(parse_filter_list(args.filter))
    overrides.update(parse_set(args.set))
    cfg = build_config(args.preset, args.config, overrides)
    summary = run_tracking(
        args.dataset,
        args.out,
        cfg,
        plots=args.plots,
        sort_events=args.sort_events,
        t_range=(args.t_start, args.t_end),
        cache=not args.no_cache,
        progress=not args.quiet,
        preset_name=args.preset or "",
        overwrite=args.overwrite,
        fmt=args.format,
    )
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "tracks",
                    "features",
                    "reinitialisations",
                    "mean_track_length_s",
                    "events_per_second",
                )
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
