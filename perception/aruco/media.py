"""Running the detector over media: images, folders and videos in; ``detections.jsonl``, ``summary.json`` and
annotated frames out.

:func:`detect_media` runs an :class:`~perception.aruco.ArucoDetector` over files and writes ``detections.jsonl``
(one line per marker: source, frame, t, id, corners and, with a calibration, the pose), annotated images or videos
(:func:`perception.aruco.overlay.draw_detections`) and ``summary.json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from perception.aruco.config import ArucoConfig
from perception.aruco.detector import ArucoDetector
from perception.aruco.overlay import draw_detections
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


def expand_inputs(inputs: Sequence[str | os.PathLike]) -> list[Path]:
    """Files named directly (images or videos) and the image and video files in named folders (sorted, not
    recursive; a sub-folder named like an image is not an input). A path that does not exist is kept: the run
    reports it (:func:`detect_media`, ``failed``) and processes the others."""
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
        else:  # kept: the run names it and skips it like an unreadable file, and goes on with the others
            files.append(p)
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


class _MediaRun:
    """One run of the detector over a list of files: counts, ids, the JSON lines and the annotated output."""

    def __init__(
        self,
        config: ArucoConfig,
        camera: CameraModel | None,
        out: Path,
        annotate: bool,
        sequence: bool,
        board,
    ):
        self.det = ArucoDetector(config, camera)
        self.board = board  # a cv2.aruco board whose pose is fitted per frame (with a camera), or None
        self.board_poses = 0
        self.camera = camera
        self.note = no_pose_note(camera, config.marker_size)
        self.axis = 0.5 * config.marker_size if config.marker_size else None
        self.annotate, self.sequence = annotate, sequence
        self.ann_dir = out / "annotated"
        if annotate:
            self.ann_dir.mkdir(exist_ok=True)
        self.frames = self.marked = self.detections = 0
        self.ids: set[int] = set()
        self.used: set[Path] = set()
        self.jf = None  # the open detections.jsonl
        self.bar = None  # the progress bar

    def handle(self, source: Path, index: int, t: float | None, frame: np.ndarray) -> np.ndarray:
        dets = self.det.detect(frame, t)
        self.frames += 1
        self.marked += bool(dets)
        self.detections += len(dets)
        for d in dets:
            self.ids.add(d.id)
            self.jf.write(json.dumps({"source": str(source), "frame": index, **d.to_dict()}) + "\n")
        if self.board is not None and self.camera is not None:
            from perception.aruco.board import board_pose

            gray = frame if frame.ndim == 2 else cv2.cvtColor(frame[:, :, :3], cv2.COLOR_BGR2GRAY)
            bp = board_pose(gray, self.board, self.camera, [d.corners for d in dets], [d.id for d in dets])
            if bp is not None:
                self.board_poses += 1
                self.jf.write(
                    json.dumps({"source": str(source), "frame": index, "board": bp.to_dict()}) + "\n"
                )
        self.bar.update(1)
        return draw_detections(frame, dets, self.camera, self.axis, self.note) if self.annotate else frame

    def run_video(self, f: Path) -> None:
        if not f.exists():
            raise MediaError(f"{f}: no such file or folder")
        self.det.reset()
        writer = None
        try:
            for i, t, frame in iter_video(f):
                drawn = self.handle(f, i, t, frame)
                if self.annotate:
                    if writer is None:
                        writer = _open_writer(_unique(self.ann_dir / (f.stem + ".mp4"), self.used), f, drawn)
                    writer.write(drawn)
        finally:
            if writer is not None:
                writer.release()

    def run_image(self, f: Path) -> None:
        if not f.exists():
            raise MediaError(f"{f}: no such file or folder")
        if not self.sequence:
            self.det.reset()
        drawn = self.handle(f, 0, None, read_image(f, ignore_orientation=self.camera is not None))
        if self.annotate:
            path = _unique(self.ann_dir / (f.stem + ".png"), self.used)
            if not cv2.imwrite(str(path), drawn):
                raise OSError(f"{path}: cannot write the annotated image")


def detect_media(
    inputs: Sequence[str | os.PathLike],
    config: ArucoConfig,
    out_dir: str | os.PathLike,
    camera: CameraModel | None = None,
    *,
    annotate: bool = True,
    sequence: bool = False,
    progress: bool = False,
    board=None,
) -> DetectSummary:
    """Detect markers in images, folders and videos; write ``detections.jsonl``, ``summary.json`` and annotated
    frames (``annotated/<name>.png``, or ``annotated/<name>.mp4`` for a video) to ``out_dir``.

    The pose memory of the detector is reset for each video and, unless ``sequence``, for each image (photos are
    independent; frames of one sequence in a folder are not). With a camera, images are read without their EXIF
    rotation (see :func:`read_image`).

    An input that cannot be read or does not fit the camera is skipped (a video that ends early keeps the
    frames it had) and listed in ``failed`` and in ``summary.json``; the run goes on with the other inputs.

    With ``board`` (a ``cv2.aruco`` GridBoard or CharucoBoard, :func:`perception.aruco.board.make_board`) and a
    camera, each frame where the board is seen adds a line ``{"source", "frame", "board": {T_cam_board, ...}}``:
    the board's pose as one pose, fitted to all its visible corners."""
    from tqdm import tqdm

    files = expand_inputs(inputs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = _MediaRun(config, camera, out, annotate, sequence, board)
    failed: list[InputFailure] = []
    total = sum(_announced_frames(f) for f in files)
    run.bar = tqdm(total=total or None, disable=not progress, unit="frame", desc="aruco")
    with open(out / "detections.jsonl", "w") as run.jf:
        try:
            for f in files:
                try:
                    run.run_video(f) if is_video(f) else run.run_image(f)
                except (ValueError, cv2.error) as e:
                    msg = str(e).strip()
                    failed.append(InputFailure(str(f), msg if msg.startswith(str(f)) else f"{f}: {msg}"))
        finally:
            run.bar.close()
    pose = run.det.can_estimate_pose
    ids = sorted(run.ids)
    doc = {
        "inputs": [str(f) for f in files],
        "failed": [f._asdict() for f in failed],
        "config": asdict(config),
        "camera": camera.to_dict() if camera is not None else None,
        "frames": run.frames,
        "frames_with_markers": run.marked,
        "detections": run.detections,
        "ids": ids,
        "pose": pose,
        "note": run.note,
        "board_poses": run.board_poses if board is not None else None,
    }
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
    return DetectSummary(out, len(files), run.frames, run.marked, run.detections, ids, pose, failed)


def _announced_frames(f: Path) -> int:
    """Frames an input announces (for the progress bar); a video that cannot be opened fails later, in the run."""
    if not is_video(f) or not f.exists():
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
