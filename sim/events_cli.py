"""``eventbot-events``: synthetic event-camera recordings, and conversion between event-camera formats.

eventbot-events sequence --preset shapes_6dof --duration 5 --seed 0 --out out/shapes_6dof
eventbot-events convert davis.aedat4 out/davis          (any supported format -> the RPG text layout)
eventbot-events convert out/davis out/davis.raw         (the RPG layout -> EVT 3.0; also .dat, .h5, .npz, a bag)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from eventbot.cli import add_version, run
from sim.sequence_presets import PRESETS

PROG = "eventbot-events"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser(
        "sequence", help="render a preset and write an RPG-layout dataset with exact ground truth"
    )
    s.add_argument("--preset", required=True, choices=PRESETS)
    s.add_argument("--duration", type=float, default=5.0, help="seconds (default 5)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True, help="output folder (replaced whole once the dataset is complete)")
    s.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --out folder that no eventbot command wrote",
    )
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    c = sub.add_parser(
        "convert",
        help="convert a recording between formats (aedat4, evt3/evt2 .raw, .dat, .h5, ROS 2 bag, .npy/.npz, RPG)",
        description="Read IN (format from its extension, or --format) and write OUT: a folder without extension "
        "gets the RPG text layout (events.txt, images/, imu.txt, t0_us.txt); .raw (EVT 3.0, or --to evt2), .dat, "
        ".h5, .npz, .npy write that format; --to rosbag writes a ROS 2 bag folder (EventPacket, evt3).",
    )
    c.add_argument("input", help="recording file or folder")
    c.add_argument("output", help="output file or folder")
    c.add_argument("--format", default=None, help="format of IN (default: from its extension)")
    c.add_argument("--to", default=None, help="format of OUT (default: from its extension; none: RPG folder)")
    c.add_argument("--sort-events", action="store_true", help="sort out-of-order events instead of failing")
    c.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing OUT folder that no eventbot command wrote (a file OUT is replaced whole anyway)",
    )
    return p


def _sequence(args, parser) -> int:
    if args.duration <= 0:
        parser.error(f"--duration must be positive, got {args.duration}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    from sim.sequences import generate_sequence

    info = generate_sequence(
        args.preset,
        args.duration,
        args.seed,
        args.out,
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    summary = {k: (str(v) if k == "out" else v) for k, v in info._asdict().items()}
    print(
        f"{info.preset}: {info.n_events} events in {info.duration:g} s ({info.events_per_s:,.0f} events/s), "
        f"{info.n_frames} frames, {info.n_gt_tracks} ground-truth tracks; rendering {info.render_time:.2f} s, "
        f"events {info.event_time:.2f} s, total {info.total_time:.2f} s -> {info.out}"
    )
    print(json.dumps(summary))
    return 0


def _output_format(out: Path, to: str | None) -> str:
    from tracker.formats import EXTENSIONS

    fmt = to or (EXTENSIONS.get(out.suffix.lower(), "") if out.suffix else "rpg")
    return "evt3" if fmt == "raw" else fmt


def _write_converted(out: Path, rec, fmt: str, args) -> Path:
    """Write OUT whole or not at all: a folder (RPG layout, ROS 2 bag) through the run-folder contract, a file
    through a temporary sibling renamed into place; a failed or interrupted conversion leaves OUT as it was."""
    import os

    from eventbot.run_folder import RunFolder
    from tracker.formats import write_recording

    if fmt in ("rpg", "rosbag"):
        with RunFolder(
            out, command="eventbot-events convert", overwrite=args.overwrite, inputs=[args.input]
        ) as f:
            if fmt == "rosbag":
                f.path.rmdir()  # the bag writer makes its own folder
            write_recording(f.path, rec, fmt)
        return out
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}{out.suffix}")
    try:
        write_recording(tmp, rec, fmt)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _convert(args) -> int:
    from tracker.formats import read_recording

    rec = read_recording(args.input, args.format, sort=args.sort_events)
    out = Path(args.output)
    out = _write_converted(out, rec, _output_format(out, args.to), args)
    summary = {
        "input": str(args.input),
        "format": rec.format,
        "output": str(out),
        "events": int(rec.events.size),
        "sensor_size": list(rec.sensor_size) if rec.sensor_size else None,
        "frames": len(rec.frames),
        "imu_samples": 0 if rec.imu is None else len(rec.imu),
        "t0_us": rec.t0_us,
        "events_sorted": rec.repaired,
    }
    print(json.dumps(summary))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "convert":
        return run(PROG, lambda: _convert(args))
    return run(PROG, lambda: _sequence(args, parser))


if __name__ == "__main__":
    raise SystemExit(main())
