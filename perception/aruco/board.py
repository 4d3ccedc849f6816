"""Boards: GridBoard and ChArUco geometry from a YAML file, the board's pose as one pose, ChArUco calibration.

A board file names its layout in the terms of OpenCV's board classes (lengths in metres)::

    type: charuco            # or grid
    dictionary: DICT_4X4_100 # a registry name or a dictionary file
    size: [9, 7]             # squares (charuco) or markers (grid) along x and y
    square_length: 0.04      # charuco: chessboard square side
    marker_length: 0.02      # side of each marker's black square
    marker_separation: 0.01  # grid: gap between markers
    legacy_pattern: false    # charuco: OpenCV's pre-4.6 layout (white top-left square)
    first_id: 0              # optional: ids run from here

The board's pose (:func:`board_pose`) is fitted to every point the image shows (the chessboard corners of a
ChArUco board, the four corners of each grid marker) with ``solvePnP`` and ``solvePnPRefineLM``: one pose for the
whole board, far steadier than any single marker's. :func:`calibrate_charuco` calibrates a camera from ChArUco
images and :func:`write_calibration` writes OpenCV's calibration YAML, which ``--calib`` reads back.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception.aruco.dictionaries import dictionary_size, get_dictionary
from perception.aruco.errors import ArucoError
from perception.camera import CameraModel

BOARD_TYPES = ("grid", "charuco")
_KEYS = {
    "type",
    "dictionary",
    "size",
    "square_length",
    "marker_length",
    "marker_separation",
    "legacy_pattern",
    "first_id",
}


@dataclass(frozen=True)
class BoardSpec:
    type: str
    dictionary: str
    size: tuple[int, int]
    marker_length: float
    square_length: float | None = None
    marker_separation: float | None = None
    legacy_pattern: bool = False
    first_id: int = 0

    @property
    def markers(self) -> int:
        sx, sy = self.size
        return sx * sy if self.type == "grid" else (sx * sy) // 2


class BoardPose:
    """The board's pose: ``T_cam_board`` (4 x 4), the points it was fitted to and their RMS reprojection error."""

    def __init__(self, rvec: np.ndarray, tvec: np.ndarray, points: int, rms_px: float) -> None:
        self.rvec, self.tvec = np.asarray(rvec, float).reshape(3), np.asarray(tvec, float).reshape(3)
        self.T_cam_board = np.eye(4)
        self.T_cam_board[:3, :3] = cv2.Rodrigues(self.rvec)[0]
        self.T_cam_board[:3, 3] = self.tvec
        self.points, self.rms_px = int(points), float(rms_px)

    def to_dict(self) -> dict:
        return {
            "rvec": self.rvec.tolist(),
            "tvec": self.tvec.tolist(),
            "T_cam_board": self.T_cam_board.tolist(),
            "points": self.points,
            "reprojection_rms_px": self.rms_px,
        }


def _positive(path, key: str, value) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ArucoError(
            f"{path}: {key}: expected a positive finite length in metres, got {str(value)[:60]!r}"
        )
    return float(value)


def load_board(path: str | os.PathLike) -> BoardSpec:
    """The board described by a YAML file (see the module's docstring); ArucoError naming the file and key."""
    from eventbot.yaml_loading import load_yaml

    doc = load_yaml(path, error=ArucoError, what="board file")
    if not isinstance(doc, dict):
        raise ArucoError(f"{path}: expected a mapping of board keys ({', '.join(sorted(_KEYS))})")
    unknown = sorted(str(k) for k in doc if k not in _KEYS)
    if unknown:
        raise ArucoError(f"{path}: {unknown[0][:60]}: unknown key; valid: {', '.join(sorted(_KEYS))}")
    for k in ("type", "dictionary", "size", "marker_length"):
        if k not in doc:
            raise ArucoError(f"{path}: {k}: missing")
    kind = str(doc["type"]).lower()
    if kind not in BOARD_TYPES:
        raise ArucoError(
            f"{path}: type: expected one of {', '.join(BOARD_TYPES)}, got {str(doc['type'])[:60]!r}"
        )
    size = doc["size"]
    if not (
        isinstance(size, list) and len(size) == 2 and all(type(v) is int and 1 <= v <= 1000 for v in size)
    ):
        raise ArucoError(f"{path}: size: expected [columns, rows], two integers 1..1000")
    dictionary = str(doc["dictionary"])
    if dictionary.lower().endswith((".yml", ".yaml", ".json", ".xml")) and not os.path.isabs(dictionary):
        dictionary = str(Path(path).parent / dictionary)  # relative to the board file
    get_dictionary(dictionary)
    need = ("square_length",) if kind == "charuco" else ("marker_separation",)
    for k in need:
        if k not in doc:
            raise ArucoError(f"{path}: {k}: missing (a {kind} board needs it)")
    spec = BoardSpec(
        type=kind,
        dictionary=dictionary,
        size=(size[0], size[1]),
        marker_length=_positive(path, "marker_length", doc["marker_length"]),
        square_length=_positive(path, "square_length", doc["square_length"]) if kind == "charuco" else None,
        marker_separation=_positive(path, "marker_separation", doc["marker_separation"])
        if kind == "grid"
        else None,
        legacy_pattern=bool(doc.get("legacy_pattern", False)),
        first_id=int(doc.get("first_id", 0)),
    )
    if spec.type == "charuco" and not spec.marker_length < spec.square_length:
        raise ArucoError(f"{path}: marker_length must be smaller than square_length")
    if not (0 <= spec.first_id and spec.first_id + spec.markers <= dictionary_size(dictionary)):
        raise ArucoError(
            f"{path}: the board's {spec.markers} markers from id {spec.first_id} do not fit in {dictionary} "
            f"({dictionary_size(dictionary)} ids)"
        )
    return spec


def make_board(spec: BoardSpec):
    """The OpenCV board object (``cv2.aruco.GridBoard`` or ``cv2.aruco.CharucoBoard``)."""
    d = get_dictionary(spec.dictionary)
    ids = np.arange(spec.first_id, spec.first_id + spec.markers, dtype=np.int32)
    if spec.type == "charuco":
        board = cv2.aruco.CharucoBoard(spec.size, spec.square_length, spec.marker_length, d, ids)
        board.setLegacyPattern(spec.legacy_pattern)
        return board
    return cv2.aruco.GridBoard(spec.size, spec.marker_length, spec.marker_separation, d, ids)


def _charuco_points(gray: np.ndarray, board, params: cv2.aruco.DetectorParameters):
    det = cv2.aruco.CharucoDetector(board, detectorParams=params)
    corners, ids, _, _ = det.detectBoard(gray)
    if ids is None or len(ids) < 4:
        return None, None
    return corners, ids


def board_pose(
    gray: np.ndarray,
    board,
    camera: CameraModel,
    marker_corners: list[np.ndarray] | None = None,
    marker_ids: list[int] | None = None,
    params: cv2.aruco.DetectorParameters | None = None,
) -> BoardPose | None:
    """The board's pose from all its visible points: a ChArUco board's chessboard corners (OpenCV's
    CharucoDetector), a grid's marker corners (``marker_corners``/``marker_ids``, e.g. the detector's refined
    ones); ``solvePnP`` then ``solvePnPRefineLM``. None when fewer than 4 points (or 1 grid marker) are seen."""
    if isinstance(board, cv2.aruco.CharucoBoard):
        corners, ids = _charuco_points(gray, board, params or cv2.aruco.DetectorParameters())
        if ids is None:
            return None
        obj, img = board.matchImagePoints(corners, ids)
    else:
        if not marker_ids:
            return None
        c = [np.asarray(x, np.float32).reshape(1, 4, 2) for x in marker_corners]
        obj, img = board.matchImagePoints(c, np.asarray(marker_ids, np.int32).reshape(-1, 1))
    if obj is None or len(obj) < 4:
        return None
    ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.dist)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.K, camera.dist, rvec, tvec)
    proj = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)[0].reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((proj - img.reshape(-1, 2)) ** 2, axis=1))))
    return BoardPose(rvec, tvec, len(obj), rms)


@dataclass(frozen=True)
class Calibration:
    camera: CameraModel
    rms_px: float  # RMS reprojection error over all corners of all images
    images: int  # images used
    corners: int  # chessboard corners used


def calibrate_charuco(
    images: list[np.ndarray], spec: BoardSpec, names: list[str] | None = None
) -> Calibration:
    """Camera intrinsics (K, 5 distortion coefficients) from gray images of a ChArUco board
    (``cv2.calibrateCamera`` on the matched chessboard corners). ArucoError when the images differ in size, or
    fewer than two show at least 6 corners."""
    if spec.type != "charuco":
        raise ArucoError("calibrate needs a ChArUco board (type: charuco)")
    board = make_board(spec)
    names = names or [f"image {i}" for i in range(len(images))]
    obj_pts, img_pts, size = [], [], None
    for img, name in zip(images, names):
        if size is not None and img.shape[::-1] != size:
            raise ArucoError(
                f"{name}: {img.shape[1]} x {img.shape[0]}, the other images are {size[0]} x {size[1]}"
            )
        size = img.shape[::-1]
        corners, ids = _charuco_points(img, board, cv2.aruco.DetectorParameters())
        if ids is None or len(ids) < 6:
            continue
        obj, pts = board.matchImagePoints(corners, ids)
        obj_pts.append(obj.astype(np.float32))
        img_pts.append(pts.astype(np.float32))
    if len(obj_pts) < 2:
        raise ArucoError(
            f"calibrate: {len(obj_pts)} of {len(images)} images show the board (at least 2 needed)"
        )
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    cam = CameraModel(K, dist.reshape(-1), size[0], size[1])
    return Calibration(cam, float(rms), len(obj_pts), int(sum(len(p) for p in obj_pts)))


def write_calibration(path: str | os.PathLike, cal: Calibration) -> Path:
    """OpenCV's calibration YAML (camera_matrix, distortion_coefficients, image_width, image_height,
    avg_reprojection_error), as OpenCV's calibration samples write it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise OSError(f"{path}: cannot write the calibration")
    fs.write("image_width", int(cal.camera.width))
    fs.write("image_height", int(cal.camera.height))
    fs.write("camera_matrix", cal.camera.K)
    fs.write("distortion_coefficients", cal.camera.dist.reshape(1, -1))
    fs.write("avg_reprojection_error", cal.rms_px)
    fs.write("num_images", cal.images)
    fs.release()
    return path
