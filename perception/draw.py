"""Drawing detected markers, running the detector over images, folders and videos, and printable markers.

:func:`draw_detections` draws outlines, ids and axes (``cv2.drawFrameAxes``) on a copy of an image.
:func:`detect_media` runs an :class:`~perception.aruco.ArucoDetector` over files and writes ``detections.jsonl``
(one line per marker: source, frame, t, id, corners and, with a calibration, the pose), annotated images or videos and
``summary.json``. :func:`write_printable_marker` writes a marker with its white quiet zone as a PNG (at a stated DPI)
and a PDF page of the true physical size.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from perception.aruco import ArucoConfig, ArucoDetector, MarkerDetection, generate_marker, marker_bits
from perception.camera import CameraModel
from perception.errors import PerceptionError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pbm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")


def no_pose_note(camera: CameraModel | None, marker_size: float | None) -> str | None:
    """Why no pose is estimated (naming what is missing: --calib, --marker-size or both), or None."""
    missing = [
        what
        for what, absent in (
            ("no --calib (a pose needs a camera calibration)", camera is None),
            ("no --marker-size (a pose needs the side of the black square)", marker_size is None),
        )
        if absent
    ]
    return "; ".join(missing) or None


class MediaError(PerceptionError):
    """An input image or video is missing, unreadable or shorter than its header says."""


# ------------------------------------------------------------------------------------------------------ drawing


def draw_detections(
    image: np.ndarray,
    detections: Sequence[MarkerDetection],
    camera: CameraModel | None = None,
    axis_length: float | None = None,
    note: str | None = None,
) -> np.ndarray:
    """A BGR copy of ``image`` with each marker's outline (first corner marked), id, distance and axes
    (x red, y green, z blue; drawn when the detection has a pose and a camera and ``axis_length`` are given)."""
    img = np.asarray(image)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img[:, :, :3].copy()
    scale = max(1.0, max(out.shape[:2]) / 640.0)
    thick = max(1, round(1.5 * scale))
    for det in detections:
        pts = det.corners.reshape(-1, 1, 2)
        cv2.polylines(out, [np.round(pts).astype(np.int32)], True, (0, 255, 0), thick, cv2.LINE_AA)
        c0 = tuple(int(round(v)) for v in det.corners[0])
        cv2.circle(out, c0, max(2, round(3 * scale)), (0, 0, 255), -1, cv2.LINE_AA)
        label = f"id {det.id}"
        if det.has_pose:
            label += f"  {np.linalg.norm(det.tvec):.2f} m"
            if camera is not None and axis_length:
                cv2.drawFrameAxes(out, camera.K, camera.dist, det.rvec, det.tvec, axis_length, thick)
        org = (int(det.corners[:, 0].min()), int(det.corners[:, 1].min()) - round(6 * scale))
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 255, 255), thick, cv2.LINE_AA)
    if note:
        org = (round(8 * scale), round(20 * scale))
        cv2.putText(out, note, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, note, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 200, 255), thick, cv2.LINE_AA)
    return out


def render_marker_view(
    dictionary: str,
    marker_id: int,
    marker_size: float,
    K: np.ndarray,
    T_cam_marker: np.ndarray,
    width: int,
    height: int,
    *,
    dist: np.ndarray | None = None,
    supersample: int = 4,
    px_per_module: int = 24,
    quiet_zone_modules: float = 2.0,
    background: int = 110,
) -> np.ndarray:
    """Synthetic gray view of a marker (black square ``marker_size`` metres, white quiet zone, grey elsewhere) seen
    from ``T_cam_marker`` through ``K`` (and OpenCV distortion ``dist``), area-averaged over ``supersample``^2
    samples per pixel. Exact geometry, for tests and benchmarks."""
    bits = marker_bits(dictionary) + 2
    n = bits * px_per_module
    q = round(quiet_zone_modules * px_per_module)
    tex = np.full((n + 2 * q, n + 2 * q), 255, np.uint8)
    tex[q : q + n, q : q + n] = generate_marker(dictionary, marker_id, n)
    s = marker_size / n  # metres per texture pixel; texture pixel centres at integers
    # marker plane (X right, Y up, metres) -> texture pixel
    X_to_tex = np.array([[1 / s, 0, q - 0.5 + n / 2], [0, -1 / s, q - 0.5 + n / 2], [0, 0, 1]])
    f = int(supersample)
    Kh = np.array(K, dtype=np.float64).copy()
    Kh[0, 0] *= f
    Kh[1, 1] *= f
    Kh[0, 1] *= f
    Kh[0, 2] = f * (Kh[0, 2] + 0.5) - 0.5
    Kh[1, 2] = f * (Kh[1, 2] + 0.5) - 0.5
    R, t = np.asarray(T_cam_marker)[:3, :3], np.asarray(T_cam_marker)[:3, 3]
    size = (width * f, height * f)
    if dist is None or not np.any(dist):
        H = Kh @ np.column_stack([R[:, 0], R[:, 1], t]) @ np.linalg.inv(X_to_tex)  # texture -> image
        hi = cv2.warpPerspective(tex, H, size, flags=cv2.INTER_LINEAR, borderValue=background)
    else:
        u, v = np.meshgrid(np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64))
        pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        xy = cv2.undistortPoints(pix, Kh, np.asarray(dist, dtype=np.float64)).reshape(-1, 2)
        rays = np.column_stack([xy, np.ones(len(xy))])
        normal = R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (normal @ t) / (rays @ normal)
        P = rays * depth[:, None] - t  # camera-frame offset from the marker centre
        XY = P @ R[:, :2]
        tx = XY @ X_to_tex[:2, :2].T + X_to_tex[:2, 2]
        tx[~(depth > 0)] = -1e6
        mx = tx[:, 0].reshape(size[1], size[0]).astype(np.float32)
        my = tx[:, 1].reshape(size[1], size[0]).astype(np.float32)
        hi = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    return cv2.resize(hi, (width, height), interpolation=cv2.INTER_AREA) if f > 1 else hi


# ------------------------------------------------------------------------------------------------------- inputs


def expand_inputs(inputs: Sequence[str | os.PathLike]) -> list[Path]:
    """Files named directly (images or videos) and the image and video files in named folders (sorted, not
    recursive; a sub-folder named like an image is not an input)."""
    files: list[Path] = []
    for raw in inputs:
        p = Path(raw)
        if p.is_dir():
            inside = sorted(
                q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES + VIDEO_SUFFIXES and q.is_file()
            )
            if not inside:
                raise MediaError(
                    f"{p}: the folder holds no images or videos ({', '.join(IMAGE_SUFFIXES)} ...)"
                )
            files.extend(inside)
        elif p.is_file():
            if p.suffix.lower() not in IMAGE_SUFFIXES + VIDEO_SUFFIXES:
                raise MediaError(
                    f"{p}: not an image or video by its extension (images: {', '.join(IMAGE_SUFFIXES)}; "
                    f"videos: {', '.join(VIDEO_SUFFIXES)})"
                )
            files.append(p)
        else:
            raise MediaError(f"{p}: no such file or folder")
    if not files:
        raise MediaError("no input files given")
    return files


def is_video(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def read_image(path: str | os.PathLike, *, ignore_orientation: bool = False) -> np.ndarray:
    """BGR uint8 image; MediaError if it cannot be decoded.

    OpenCV turns a JPEG by its EXIF orientation tag by default (a phone photo tagged 6 is read as 600 x 800
    although its sensor wrote 800 x 600). ``ignore_orientation`` keeps the pixels as the sensor wrote them: a
    camera calibration describes the sensor, so the detector reads images that way when it has one."""
    flags = cv2.IMREAD_COLOR | (cv2.IMREAD_IGNORE_ORIENTATION if ignore_orientation else 0)
    img = cv2.imread(str(path), flags)
    if img is None:
        raise MediaError(f"{path}: cannot read the image (missing, empty, corrupt or unsupported format)")
    return img


class VideoInfo(NamedTuple):
    frames: int  # announced by the container; 0 when unknown
    fps: float  # 0 when unknown
    width: int
    height: int


def video_info(path: str | os.PathLike) -> VideoInfo:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise MediaError(f"{path}: cannot open the video (corrupt or unsupported codec)")
        return VideoInfo(
            max(0, int(cap.get(cv2.CAP_PROP_FRAME_COUNT))),
            max(0.0, float(cap.get(cv2.CAP_PROP_FPS))),
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
    finally:
        cap.release()


def iter_video(path: str | os.PathLike) -> Iterator[tuple[int, float | None, np.ndarray]]:
    """(index, t seconds from the frame rate, BGR frame); MediaError when the video ends before the frame count
    its header announces (after yielding the frames it has)."""
    info = video_info(path)
    cap = cv2.VideoCapture(str(path))
    try:
        i = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield i, (i / info.fps if info.fps > 0 else None), frame
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise MediaError(f"{path}: the video has no readable frame")
    if info.frames and i < info.frames:
        raise MediaError(
            f"{path}: the video ended early, after {i} of the {info.frames} frames its header announces"
        )


# ------------------------------------------------------------------------------------------------------ running


class InputFailure(NamedTuple):
    source: str
    error: str  # the message, naming the source


class DetectSummary(NamedTuple):
    out_dir: Path
    sources: int
    frames: int
    frames_with_markers: int
    detections: int
    ids: list[int]
    pose: bool  # whether poses were estimated
    failed: list[InputFailure]  # inputs skipped (or cut short) by an error, in input order


def _unique(path: Path, used: set[Path]) -> Path:
    cand, k = path, 1
    while cand in used:
        cand = path.with_name(f"{path.stem}_{k}{path.suffix}")
        k += 1
    used.add(cand)
    return cand


def detect_media(
    inputs: Sequence[str | os.PathLike],
    config: ArucoConfig,
    out_dir: str | os.PathLike,
    camera: CameraModel | None = None,
    *,
    annotate: bool = True,
    sequence: bool = False,
    progress: bool = False,
) -> DetectSummary:
    """Detect markers in images, folders and videos; write ``detections.jsonl``, ``summary.json`` and annotated
    frames (``annotated/<name>.png``, or ``annotated/<name>.mp4`` for a video) to ``out_dir``.

    The pose memory of the detector is reset for each video and, unless ``sequence``, for each image (photos are
    independent; frames of one sequence in a folder are not). With a camera, images are read without their EXIF
    rotation (see :func:`read_image`).

    An input that cannot be read or does not fit the camera is skipped (a video that ends early keeps the
    frames it had) and listed in ``failed`` and in ``summary.json``; the run goes on with the other inputs."""
    from tqdm import tqdm

    files = expand_inputs(inputs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ann_dir = out / "annotated"
    if annotate:
        ann_dir.mkdir(exist_ok=True)
    det = ArucoDetector(config, camera)
    note = no_pose_note(camera, config.marker_size)
    axis = 0.5 * config.marker_size if config.marker_size else None
    total = sum(_announced_frames(f) for f in files)
    failed: list[InputFailure] = []
    n_frames = n_marked = n_det = 0
    ids: set[int] = set()
    used: set[Path] = set()
    bar = tqdm(total=total or None, disable=not progress, unit="frame", desc="aruco")

    with open(out / "detections.jsonl", "w") as jf:

        def handle(source: Path, index: int, t: float | None, frame: np.ndarray) -> np.ndarray:
            nonlocal n_frames, n_marked, n_det
            dets = det.detect(frame, t)
            n_frames += 1
            n_marked += bool(dets)
            n_det += len(dets)
            for d in dets:
                ids.add(d.id)
                jf.write(json.dumps({"source": str(source), "frame": index, **d.to_dict()}) + "\n")
            bar.update(1)
            return draw_detections(frame, dets, camera, axis, note) if annotate else frame

        def run_video(f: Path) -> None:
            det.reset()
            writer = None
            try:
                for i, t, frame in iter_video(f):
                    drawn = handle(f, i, t, frame)
                    if annotate:
                        if writer is None:
                            writer = _open_writer(_unique(ann_dir / (f.stem + ".mp4"), used), f, drawn)
                        writer.write(drawn)
            finally:
                if writer is not None:
                    writer.release()

        def run_image(f: Path) -> None:
            if not sequence:
                det.reset()
            drawn = handle(f, 0, None, read_image(f, ignore_orientation=camera is not None))
            if annotate:
                path = _unique(ann_dir / (f.stem + ".png"), used)
                if not cv2.imwrite(str(path), drawn):
                    raise OSError(f"{path}: cannot write the annotated image")

        try:
            for f in files:
                try:
                    run_video(f) if is_video(f) else run_image(f)
                except (ValueError, cv2.error) as e:
                    msg = str(e).strip()
                    failed.append(InputFailure(str(f), msg if msg.startswith(str(f)) else f"{f}: {msg}"))
        finally:
            bar.close()

    summary = DetectSummary(
        out, len(files), n_frames, n_marked, n_det, sorted(ids), det.can_estimate_pose, failed
    )
    doc = {
        "inputs": [str(f) for f in files],
        "failed": [f._asdict() for f in failed],
        "config": asdict(config),
        "camera": camera.to_dict() if camera is not None else None,
        "frames": n_frames,
        "frames_with_markers": n_marked,
        "detections": n_det,
        "ids": sorted(ids),
        "pose": det.can_estimate_pose,
        "note": note,
    }
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
    return summary


def _announced_frames(f: Path) -> int:
    """Frames an input announces (for the progress bar); a video that cannot be opened fails later, in the run."""
    if not is_video(f):
        return 1
    try:
        return video_info(f).frames
    except MediaError:
        return 0


def _open_writer(path: Path, source: Path, first: np.ndarray) -> cv2.VideoWriter:
    fps = video_info(source).fps or 30.0
    h, w = first.shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise MediaError(f"{path}: cannot open a video writer (mp4v) for the annotated video")
    return writer


# ----------------------------------------------------------------------------------------------------- printing


class PrintableMarker(NamedTuple):
    png: Path
    pdf: Path
    marker_px: int  # side of the black square in the PNG
    total_mm: float  # side of the printed square including the quiet zone


def write_printable_marker(
    dictionary: str,
    marker_id: int,
    size_mm: float,
    out: str | os.PathLike,
    *,
    dpi: int = 600,
    quiet_zone_modules: float = 1.0,
) -> PrintableMarker:
    """Write ``<out>.png`` (at ``dpi``, stored in the file) and ``<out>.pdf`` (page of the true physical size) of
    a marker whose black square is ``size_mm`` wide, inside a white quiet zone of ``quiet_zone_modules`` modules
    (the detector needs at least one white module around the border), with a caption below it in the PDF."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state
    from matplotlib.patches import Rectangle

    if not (math.isfinite(size_mm) and size_mm > 0):
        raise ValueError(f"size_mm must be positive and finite, got {size_mm}")
    if not 50 <= dpi <= 4800:
        raise ValueError(f"dpi must be in 50..4800, got {dpi}")
    if not (math.isfinite(quiet_zone_modules) and quiet_zone_modules >= 1):
        raise ValueError(
            f"quiet_zone_modules must be >= 1 (a white module around the border), got {quiet_zone_modules}"
        )
    base = Path(out)
    if base.suffix.lower() in (".png", ".pdf"):
        base = base.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    bits = marker_bits(dictionary) + 2
    quiet_mm = quiet_zone_modules * size_mm / bits
    total_mm = size_mm + 2 * quiet_mm
    side_px = round(size_mm / 25.4 * dpi)
    marker = generate_marker(dictionary, marker_id, side_px)
    q = round(quiet_mm / 25.4 * dpi)
    page = np.full((side_px + 2 * q, side_px + 2 * q), 255, np.uint8)
    page[q : q + side_px, q : q + side_px] = marker

    png, pdf = base.with_suffix(".png"), base.with_suffix(".pdf")
    from PIL import Image  # matplotlib's own dependency

    Image.fromarray(page).save(png, dpi=(dpi, dpi))

    band_mm = 8.0
    w_in, h_in = total_mm / 25.4, (total_mm + band_mm) / 25.4
    fig = Figure(figsize=(w_in, h_in))
    ax = fig.add_axes((0.0, band_mm / (total_mm + band_mm), 1.0, total_mm / (total_mm + band_mm)))
    ax.imshow(
        marker,
        cmap="gray",
        vmin=0,
        vmax=255,
        interpolation="none",
        extent=(quiet_mm, quiet_mm + size_mm, quiet_mm, quiet_mm + size_mm),
    )
    ax.set_xlim(0, total_mm)
    ax.set_ylim(0, total_mm)
    ax.add_patch(Rectangle((0, 0), total_mm, total_mm, fill=False, lw=0.3, ec="0.75"))
    ax.set_axis_off()
    fig.text(
        0.5,
        0.5 * band_mm / (total_mm + band_mm),
        f"{dictionary} id {marker_id}  |  marker {size_mm:g} mm (black square)  |  print at 100 %",
        ha="center",
        va="center",
        fontsize=min(7.0, 2.2 * w_in),
        color="0.4",
    )
    fig.savefig(pdf, dpi=dpi)
    return PrintableMarker(png, pdf, side_px, total_mm)
