"""``eventbot-aruco``: detect ArUco markers in images, folders and videos; generate printable markers."""

from __future__ import annotations

import argparse
import math
import sys

from eventbot.cli import add_version, run
from perception.aruco.errors import ArucoError


def _add_detect(sub) -> None:
    d = sub.add_parser(
        "detect", help="detect markers (and their poses, with a calibration) in images or videos"
    )
    d.add_argument("inputs", nargs="+", metavar="INPUT", help="images, folders of images, or videos")
    d.add_argument(
        "--dict",
        default="DICT_ARUCO_ORIGINAL",
        help="dictionary name (DICT_4X4_50, DICT_APRILTAG_36h11, ...) or OpenCV's dictionary file (dict.yml)",
    )
    d.add_argument(
        "--detector-params",
        default=None,
        metavar="FILE",
        help="OpenCV detector-parameters YAML; the keys it names override the defaults",
    )
    d.add_argument(
        "--border-bits", type=int, default=1, help="black border width in cells (2: Kalibr AprilTag grids)"
    )
    d.add_argument(
        "--backend",
        default="auto",
        choices=["auto", "opencv", "apriltag"],
        help="quad finder: auto = the AprilTag library for AprilTag families, OpenCV otherwise",
    )
    d.add_argument(
        "--target-ids",
        default=None,
        metavar="ID,ID",
        help="refine only these markers' poses (the others keep their corner pose); default: all",
    )
    d.add_argument(
        "--board",
        default=None,
        metavar="BOARD.yaml",
        help="a GridBoard/ChArUco board file: its dictionary, and its pose as one pose per frame (with --calib)",
    )
    d.add_argument("--marker-size", type=float, default=None, help="side of the black square, metres")
    d.add_argument("--calib", default=None, help="OpenCV YAML/XML, ROS camera_info YAML or RPG calib.txt")
    d.add_argument("--out", required=True, help="output folder (replaced whole once the run is complete)")
    d.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --out folder that no eventbot command wrote",
    )
    d.add_argument("--refinement", default="subpix", choices=["none", "subpix", "contour", "apriltag"])
    d.add_argument("--no-edge-refinement", action="store_true", help="keep OpenCV's corners as they are")
    d.add_argument(
        "--pose-points",
        default="pattern",
        choices=["pattern", "corners"],
        help="fit the pose to every cell edge of the marker (default; steadier tilt at range) or to its 4 corners",
    )
    d.add_argument(
        "--no-photometric",
        action="store_true",
        help="do not refine the pose of small markers (cells up to 7 px) on the whole rendered pattern",
    )
    d.add_argument(
        "--min-side", type=float, default=0.0, help="drop markers with a side shorter than this (px)"
    )
    d.add_argument(
        "--max-skew", type=float, default=90.0, help="drop markers with a corner angle off 90 by more (deg)"
    )
    d.add_argument(
        "--sequence", action="store_true", help="images are frames of one sequence (keep pose memory)"
    )
    d.add_argument("--no-annotate", action="store_true", help="write detections only, no annotated frames")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventbot-aruco", description=__doc__)
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)

    _add_detect(sub)

    c = sub.add_parser(
        "calibrate",
        help="calibrate a camera from images of a ChArUco board; writes OpenCV's calibration YAML",
    )
    c.add_argument("inputs", nargs="+", metavar="IMAGES", help="images or folders of images of the board")
    c.add_argument("--board", required=True, metavar="BOARD.yaml", help="the ChArUco board file")
    c.add_argument(
        "--out", required=True, metavar="camera.yaml", help="calibration to write (read by --calib)"
    )

    g = sub.add_parser("generate", help="write a printable marker (PNG at a stated DPI and a true-size PDF)")
    g.add_argument("--dict", default="DICT_ARUCO_ORIGINAL", help="dictionary name, e.g. DICT_4X4_50")
    g.add_argument("--id", type=int, required=True, help="marker id")
    g.add_argument("--size-mm", type=float, required=True, help="side of the black square, millimetres")
    g.add_argument("--out", required=True, help="output file (.png/.pdf are both written)")
    g.add_argument("--dpi", type=int, default=600, help="PNG resolution (default 600)")
    g.add_argument(
        "--quiet-zone", type=float, default=1.0, help="white margin in modules (default 1, the minimum)"
    )
    return p


MAX_PNG_SIDE_PX = 30000  # 900 Mpx: well beyond any printer's page at 4800 dpi


def _check_generate(args: argparse.Namespace) -> None:
    """ValueError naming the option when --size-mm, --dpi or --quiet-zone cannot give a printable marker."""
    from perception.aruco import marker_bits

    if not 50 <= args.dpi <= 4800:
        raise ArucoError(f"--dpi {args.dpi}: expected 50..4800")
    if not (math.isfinite(args.size_mm) and args.size_mm > 0):
        raise ArucoError(f"--size-mm {args.size_mm}: expected a positive finite size in millimetres")
    if not (math.isfinite(args.quiet_zone) and 1 <= args.quiet_zone <= 10):
        raise ArucoError(
            f"--quiet-zone {args.quiet_zone}: expected 1..10 modules (the detector needs at least one)"
        )
    modules = marker_bits(args.dict) + 2
    side_px = round(args.size_mm / 25.4 * args.dpi)
    if side_px < modules:
        raise ArucoError(
            f"--size-mm {args.size_mm:g} at --dpi {args.dpi} is {side_px} px, fewer than the {modules} modules "
            f"of {args.dict}: expected at least {modules * 25.4 / args.dpi:.2f} mm"
        )
    total_px = side_px * (1 + 2 * args.quiet_zone / modules)
    if total_px > MAX_PNG_SIDE_PX:
        raise ArucoError(
            f"--size-mm {args.size_mm:g} at --dpi {args.dpi} with --quiet-zone {args.quiet_zone:g} gives a PNG "
            f"{total_px:.0f} px wide: expected at most {MAX_PNG_SIDE_PX} (lower --dpi or --size-mm)"
        )


def _check_detect(args: argparse.Namespace) -> None:
    """ValueError naming the option when --marker-size, --min-side or --max-skew is not a usable number (NaN and
    infinity pass ``x > 0`` style checks, then fail on every image inside OpenCV)."""
    if args.marker_size is not None and not (math.isfinite(args.marker_size) and args.marker_size > 0):
        raise ArucoError(f"--marker-size {args.marker_size}: expected a positive finite side in metres")
    if not (math.isfinite(args.min_side) and args.min_side >= 0):
        raise ArucoError(f"--min-side {args.min_side}: expected a finite side >= 0 in pixels")
    if not (math.isfinite(args.max_skew) and 0 <= args.max_skew <= 90):
        raise ArucoError(f"--max-skew {args.max_skew}: expected 0..90 degrees")


def _target_ids(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ArucoError(f"--target-ids {text[:80]!r}: expected comma-separated integers") from None


def _calibrate(args: argparse.Namespace) -> int:
    import cv2

    from perception.aruco.board import calibrate_charuco, load_board, write_calibration
    from perception.aruco.media import expand_inputs, is_video, read_image

    spec = load_board(args.board)
    files = [f for f in expand_inputs(args.inputs) if not is_video(f)]
    images, names = [], []
    for f in files:
        if not f.exists():
            print(f"eventbot-aruco: error: {f}: no such file or folder", file=sys.stderr)
            continue
        images.append(cv2.cvtColor(read_image(f, ignore_orientation=True), cv2.COLOR_BGR2GRAY))
        names.append(str(f))
    cal = calibrate_charuco(images, spec, names)
    path = write_calibration(args.out, cal)
    k = cal.camera
    print(
        f"{cal.images} of {len(files)} images, {cal.corners} corners: RMS {cal.rms_px:.3f} px, fx {k.fx:.1f} "
        f"fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}; wrote {path}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """The project's errors end in one line and exit 2, Ctrl-C 130, SIGTERM 143 (:func:`eventbot.cli.run`)."""
    args = _parser().parse_args(argv)
    return run("eventbot-aruco", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if args.command == "generate":
        from perception.aruco.printable import write_printable_marker

        _check_generate(args)
        res = write_printable_marker(
            args.dict, args.id, args.size_mm, args.out, dpi=args.dpi, quiet_zone_modules=args.quiet_zone
        )
        print(
            f"wrote {res.png} ({args.dpi} dpi) and {res.pdf} ({res.total_mm:.1f} mm square with quiet zone)"
        )
        return 0

    if args.command == "calibrate":
        return _calibrate(args)

    from perception.aruco import ArucoConfig
    from perception.aruco.media import detect_media, no_pose_note
    from perception.camera import load_camera

    _check_detect(args)
    board = None
    if args.board:
        from perception.aruco.board import load_board, make_board

        spec = load_board(args.board)
        board = make_board(spec)
        args.dict = spec.dictionary
        if args.marker_size is None:
            args.marker_size = spec.marker_length
    config = ArucoConfig(
        dictionary=args.dict,
        marker_size=args.marker_size,
        refinement=args.refinement,
        edge_refinement=not args.no_edge_refinement,
        pose_points=args.pose_points,
        photometric=not args.no_photometric,
        min_side_px=args.min_side,
        max_skew_deg=args.max_skew,
        marker_border_bits=args.border_bits,
        detector_params=args.detector_params,
        backend=args.backend,
        pose_ids=_target_ids(args.target_ids),
    )
    camera = load_camera(args.calib) if args.calib else None
    note = no_pose_note(camera, args.marker_size)
    if note:
        print(f"note: {note}: detecting markers only, no poses", file=sys.stderr)
    from eventbot.run_folder import RunFolder

    folder = RunFolder(
        args.out, command="eventbot-aruco detect", overwrite=args.overwrite, inputs=args.inputs
    )
    with folder as staged:  # staged beside --out, swapped in whole: no stale frames of an earlier run survive
        s = detect_media(
            args.inputs,
            config,
            staged.path,
            camera,
            annotate=not args.no_annotate,
            sequence=args.sequence,
            progress=True,
            board=board,
        )
    for fail in s.failed:
        print(f"eventbot-aruco: error: {fail.error}", file=sys.stderr)
    print(
        f"{s.frames} frames from {s.sources} inputs: {s.detections} markers in {s.frames_with_markers} frames, "
        f"ids {s.ids}; poses: {'yes' if s.pose else 'no'}; wrote {folder.out / 'detections.jsonl'}"
    )
    if s.failed:
        print(
            f"eventbot-aruco: {len(s.failed)} of {s.sources} inputs failed (listed in "
            f"{folder.out / 'summary.json'}); the others were processed",
            file=sys.stderr,
        )
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
