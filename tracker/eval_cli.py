"""``eventbot-track eval TRACKS (--gt GT | --klt RECORDING) --out FILE.json``: score feature tracks against ground truth.

TRACKS and GT are ``id t x y`` files (GT may also be a dataset folder holding ``gt_tracks.txt``). Without ground
truth, ``--klt RECORDING`` (a folder with ``images.txt``, or a recording with frames) builds the reference as
uzh-rpg/rpg_feature_tracking_analysis does for frame cameras: KLT on the recording's frames, started at each track's
position at the first frame at or after its start, kept where the forward-backward error is < 0.3 px; it is written
beside the JSON as ``<name>_klt_reference.txt``. This scores the tracking, not where the tracker put its corners.
Writes the metrics JSON (te_5, age_5, inliers, expected_age, age_mu, per-threshold curves, per-track rows) and, with
``--plots DIR``, ``errors.png`` and ``age_vs_threshold.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from eventbot.cli import add_version, run


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventbot-track eval", description=__doc__.splitlines()[0])
    add_version(p)
    p.add_argument("tracks", help="estimated tracks file (id t x y)")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument("--gt", help="ground-truth tracks file, or a folder with gt_tracks.txt")
    ref.add_argument(
        "--klt",
        metavar="RECORDING",
        help="no ground truth: KLT on this recording's frames, started at each track (rpg_feature_tracking_analysis)",
    )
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


KLT_FB_MAX_PX = 0.3  # forward-backward error a KLT reference track may have


def _klt_reference(recording: str, tracks, sensor_size):
    """(reference tracks, sensor size) from KLT on the recording's frames, started at ``tracks``."""
    from tracker.gt_estimate import KltConfig, klt_tracks_from
    from tracker.metrics import MetricsError

    path = Path(recording)
    if path.is_dir() and (path / "images.txt").is_file():
        from tracker.io import read_images_txt

        frames = read_images_txt(path / "images.txt")
    else:
        from tracker.formats import load_dataset

        frames = load_dataset(path).frames
    if len(frames) < 2:
        raise MetricsError(f"--klt {recording}: KLT needs at least two intensity frames, found {len(frames)}")
    imgs = [(f.t, f.load()) for f in frames]
    if sensor_size is None:
        sensor_size = (imgs[0][1].shape[1], imgs[0][1].shape[0])
    return klt_tracks_from(imgs, tracks, KltConfig(), fb_max=KLT_FB_MAX_PX), sensor_size


def _evaluate(args: argparse.Namespace) -> int:
    from tracker.metrics import MetricsError, evaluate_tracks, plot_age_vs_threshold, plot_errors
    from tracker.tracks import read_tracks, write_tracks

    sensor_size = tuple(args.sensor_size) if args.sensor_size else None
    tracks = read_tracks(args.tracks, allow_empty=True)
    out = Path(args.out)
    if args.klt is not None:
        gt, sensor_size = _klt_reference(args.klt, tracks, sensor_size)
        if not len(gt):
            raise MetricsError(f"--klt {args.klt}: KLT kept no reference track for {args.tracks}")
        out.parent.mkdir(parents=True, exist_ok=True)
        write_tracks(out.parent / f"{out.stem}_klt_reference.txt", gt)
    else:
        gt_path, sensor_size = _gt_path_and_size(args.gt, sensor_size, args.border)
        gt = read_tracks(gt_path)
    if args.border > 0 and sensor_size is None:
        raise MetricsError(
            "--border needs --sensor-size W H, or --gt given as a dataset folder with images.txt"
        )
    result = evaluate_tracks(
        tracks,
        gt,
        radius=args.radius,
        mode=args.mode,
        border=args.border,
        sensor_size=sensor_size,
    )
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
