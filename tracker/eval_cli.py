"""``eventbot-track eval TRACKS --gt GT --out FILE.json``: score feature tracks against ground truth.

TRACKS and GT are ``id t x y`` files (GT may also be a dataset folder holding ``gt_tracks.txt``). Writes the metrics
JSON (te_5, age_5, inliers, expected_age, age_mu, per-threshold curves, per-track rows) and, with ``--plots DIR``,
``errors.png`` and ``age_vs_threshold.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from eventbot.cli import add_version, run


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventbot-track eval", description=__doc__.splitlines()[0])
    add_version(p)
    p.add_argument("tracks", help="estimated tracks file (id t x y)")
    p.add_argument("--gt", required=True, help="ground-truth tracks file, or a folder with gt_tracks.txt")
    p.add_argument("--out", required=True, help="metrics JSON to write")
    p.add_argument("--radius", type=float, default=4.0, help="association radius in px (default 4)")
    p.add_argument(
        "--mode",
        choices=("gt", "sync"),
        default="gt",
        help="relative age against the gt track's remaining duration (gt, default) or the estimate's own span (sync)",
    )
    p.add_argument(
        "--border",
        type=float,
        default=0.0,
        help="end gt tracks this many px from the image edge (default 0; needs --sensor-size or a dataset folder)",
    )
    p.add_argument("--sensor-size", type=int, nargs=2, metavar=("W", "H"), default=None)
    p.add_argument("--plots", default=None, help="folder for errors.png and age_vs_threshold.png")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.radius <= 0:
        parser.error(f"--radius must be positive, got {args.radius}")
    return run("eventbot-track eval", lambda: _evaluate(args))


def _gt_path_and_size(gt: str, sensor_size: tuple[int, int] | None, border: float):
    """The gt tracks file (GT, or GT/gt_tracks.txt for a dataset folder) and the sensor size (from the dataset's first
    frame when --border needs it and --sensor-size is not given)."""
    gt_path = Path(gt)
    if gt_path.is_dir():
        if sensor_size is None and border > 0 and (gt_path / "images.txt").is_file():
            from tracker.io import read_images_txt

            frames = read_images_txt(gt_path / "images.txt")
            if frames:
                h, w = frames[0].load().shape[:2]
                sensor_size = (w, h)
        gt_path = gt_path / "gt_tracks.txt"
    return gt_path, sensor_size


def _evaluate(args: argparse.Namespace) -> int:
    from tracker.metrics import MetricsError, evaluate_tracks, plot_age_vs_threshold, plot_errors
    from tracker.tracks import read_tracks

    sensor_size = tuple(args.sensor_size) if args.sensor_size else None
    gt_path, sensor_size = _gt_path_and_size(args.gt, sensor_size, args.border)
    if args.border > 0 and sensor_size is None:
        raise MetricsError(
            "--border needs --sensor-size W H, or --gt given as a dataset folder with images.txt"
        )
    result = evaluate_tracks(
        read_tracks(args.tracks, allow_empty=True),
        read_tracks(gt_path),
        radius=args.radius,
        mode=args.mode,
        border=args.border,
        sensor_size=sensor_size,
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    result.to_json(out)
    if args.plots:
        d = Path(args.plots)
        d.mkdir(parents=True, exist_ok=True)
        plot_errors(result, d / "errors.png")
        plot_age_vs_threshold(result, d / "age_vs_threshold.png")
    s = result.summary()
    print(
        f"{s['n_matched']} of {s['n_estimated']} tracks matched ({s['n_gt']} gt): te_5 {s.get('te_5', float('nan')):.3f} px, "
        f"age_5 {s.get('age_5', float('nan')):.3f}, expected_age {s['expected_age']:.3f}, inliers {s['inliers']:.3f} -> {out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
