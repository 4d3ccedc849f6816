"""``eventbot-events``: synthetic event-camera recordings.

eventbot-events sequence --preset shapes_6dof --duration 5 --seed 0 --out out/shapes_6dof
"""

from __future__ import annotations

import argparse
import json

from sim.sequence_presets import PRESETS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventbot-events", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser(
        "sequence", help="render a preset and write an RPG-layout dataset with exact ground truth"
    )
    s.add_argument("--preset", required=True, choices=PRESETS)
    s.add_argument("--duration", type=float, default=5.0, help="seconds (default 5)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.duration <= 0:
        build_parser().error(f"--duration must be positive, got {args.duration}")
    if args.seed < 0:
        build_parser().error(f"--seed must be >= 0, got {args.seed}")
    from sim.sequences import SequenceError, generate_sequence

    try:
        info = generate_sequence(
            args.preset, args.duration, args.seed, args.out, progress=not args.no_progress
        )
    except (SequenceError, OSError) as exc:
        print(f"eventbot-events: error: {exc}")
        return 2
    summary = {k: (str(v) if k == "out" else v) for k, v in info._asdict().items()}
    print(
        f"{info.preset}: {info.n_events} events in {info.duration:g} s ({info.events_per_s:,.0f} events/s), "
        f"{info.n_frames} frames, {info.n_gt_tracks} ground-truth tracks; rendering {info.render_time:.2f} s, "
        f"events {info.event_time:.2f} s, total {info.total_time:.2f} s -> {info.out}"
    )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
