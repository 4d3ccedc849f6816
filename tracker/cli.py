"""``eventbot-track``: track features through an RPG-layout event dataset; ``eventbot-track eval`` scores tracks."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    """One flag per config value (``--binning.events-per-bin 2000``), built from the dataclasses."""
    from tracker.config import TrackerConfig

    def walk(cls, prefix):
        for f in fields(cls):
            default = f.default_factory() if callable(f.default_factory) else f.default  # type: ignore[misc]
            if is_dataclass(default):
                walk(type(default), f"{prefix}{f.name}.")
            else:
                key = f"{prefix}{f.name}"
                p.add_argument(
                    "--" + key.replace("_", "-"),
                    dest="cfg:" + key,
                    metavar=type(default).__name__.upper(),
                    default=None,
                    help=f"(preset value: {default})",
                )

    walk(TrackerConfig, "")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventbot-track",
        description="Event-based feature tracking with ICP on a dataset in the RPG Event Camera Dataset layout "
        "(events.txt, images.txt, calib.txt). `eventbot-track eval TRACKS --gt GT --out FILE.json` scores tracks.",
    )
    p.add_argument("dataset", type=Path, help="dataset folder (events.txt, images.txt + images/, calib.txt)")
    p.add_argument(
        "--out", type=Path, required=True, help="output folder (tracks.txt, summary.json, config.json)"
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

    from tracker.config import ConfigError, build_config, parse_set
    from tracker.io import DatasetError
    from tracker.run import run_tracking

    overrides = {k[4:]: v for k, v in vars(args).items() if k.startswith("cfg:") and v is not None}
    try:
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
        )
    except (ConfigError, DatasetError, ValueError) as exc:
        print(f"eventbot-track: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"eventbot-track: error: {exc.filename or args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("eventbot-track: interrupted", file=sys.stderr)
        return 130
    print(
        json.dumps({k: summary[k] for k in ("tracks", "features", "reinitialisations", "events_per_second")})
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
