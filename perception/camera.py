"""Pinhole camera models (intrinsics, OpenCV distortion, image size) and their loaders.

Pixel convention as OpenCV's: integer (u, v) at pixel centres, v downwards; camera frame x right, y down, z forward.
Loaders: OpenCV calibration files (YAML/XML written by ``cv::FileStorage``, as OpenCV's calibration sample does),
ROS ``camera_info`` YAML, the RPG ``calib.txt``; and :meth:`CameraModel.from_projection_matrix` inverts the
OpenGL projection matrix that pybullet's TinyRenderer renders with (the inverse of ``sim.camera.projection_matrix``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eventbot.errors import quote, shorten
from perception.errors import PerceptionError

# OpenCV camera axes in a forward-looking body frame (x forward, y left, z up): z_cam = x, x_cam = -y, y_cam = -z.
R_FORWARD_CV = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def forward_camera_mount(xyz, pitch_deg: float = 0.0) -> np.ndarray:
    """4 x 4 pose on the base of a forward-looking camera's OpenCV frame (x right, y down, z forward) at ``xyz``,
    its optical axis pitched down by ``pitch_deg``."""
    import math

    p = math.radians(pitch_deg)
    tilt = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    T = np.eye(4)
    T[:3, :3] = tilt @ R_FORWARD_CV
    T[:3, 3] = xyz
    return T


# ROS camera_info distortion models that OpenCV's pinhole functions (projectPoints, solvePnP) understand.
OPENCV_DISTORTION_MODELS = ("plumb_bob", "rational_polynomial")


class CameraError(PerceptionError):
    """A camera model or calibration file is invalid. The message names the file and the key where it applies."""


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Pinhole intrinsics ``K`` (3x3), OpenCV distortion coefficients, and the image size (None if unknown)."""

    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64)
        if K.shape != (3, 3):
            raise CameraError(f"CameraModel: K must be a finite 3x3 matrix, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            bad = "NaN" if np.isnan(K).any() else "infinite values"
            raise CameraError(f"CameraModel: K must be a finite 3x3 matrix, it holds {bad}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CameraError(f"CameraModel: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
        if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise CameraError(f"CameraModel: K must be upper triangular with K[2,2] = 1, got {K.tolist()}")
        dist = np.array(self.dist, dtype=np.float64).reshape(-1)
        if dist.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise CameraError(
                f"CameraModel: expected 4, 5, 8, 12 or 14 finite distortion coefficients, got {dist.tolist()}"
            )
        if dist.size == 0:
            dist = np.zeros(5)
        for name in ("width", "height"):
            v = getattr(self, name)
            try:
                bad = v is not None and (isinstance(v, bool) or int(v) != v or v <= 0)
            except (TypeError, ValueError):
                bad = True
            if bad:
                raise CameraError(f"CameraModel: {name} must be a positive integer or None, got {quote(v)}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        for name in ("width", "height"):
            v = getattr(self, name)
            object.__setattr__(self, name, None if v is None else int(v))

    fx = property(lambda self: float(self.K[0, 0]))
    fy = property(lambda self: float(self.K[1, 1]))
    cx = property(lambda self: float(self.K[0, 2]))
    cy = property(lambda self: float(self.K[1, 2]))

    @property
    def size(self) -> tuple[int, int] | None:
        """(width, height), or None when the size is unknown."""
        return None if self.width is None or self.height is None else (self.width, self.height)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project N x 3 points given in the camera frame to N x 2 pixels (with distortion)."""
        import cv2

        pts = np.ascontiguousarray(np.atleast_2d(points_cam), dtype=np.float64).reshape(-1, 1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        return uv.reshape(-1, 2)

    def to_dict(self) -> dict:
        """Plain-value form (JSON-able)."""
        return {
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "width": self.width,
            "height": self.height,
        }

    # ------------------------------------------------------------------------------------------- constructors

    @classmethod
    def from_intrinsics(
        cls, fx: float, fy: float, cx: float, cy: float, dist=(), width: int | None = None, height=None
    ) -> CameraModel:
        return cls(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), np.asarray(dist), width, height)

    @classmethod
    def from_projection_matrix(cls, projection, width: int, height: int) -> CameraModel:
        """Camera from an OpenGL projection matrix as pybullet takes it (16 floats, column-major) or as a 4x4 array
        (row-major, mathematical form), for images rendered by pybullet's TinyRenderer.

        Inverts ``sim.camera.projection_matrix``: P[0,0] = 2 fx / w, P[1,1] = 2 fy / h, P[0,2] = 1 - 2 cx / w,
        P[1,2] = 2 (cy + 1) / h - 1 (TinyRenderer samples column i at window x = i and row j at window
        y = h - 1 - j). Also reads matrices made by ``pybullet.computeProjectionMatrixFOV``.
        """
        arr = np.asarray(projection, dtype=np.float64)
        if arr.shape == (16,):
            P = arr.reshape(4, 4).T  # pybullet lists are column-major
        elif arr.shape == (4, 4):
            P = arr
        else:
            raise CameraError(
                f"from_projection_matrix: expected 16 floats or a 4x4 matrix, got shape {arr.shape}"
            )
        if width <= 0 or height <= 0:
            raise CameraError(f"from_projection_matrix: image size must be positive, got {width} x {height}")
        if P[0, 0] <= 0 or P[1, 1] <= 0:
            raise CameraError(
                f"from_projection_matrix: P[0,0] and P[1,1] must be positive, got {P[0, 0]}, {P[1, 1]}"
            )
        if P[0, 1] != 0 or P[1, 0] != 0 or not np.allclose(P[3], [0.0, 0.0, -1.0, 0.0]):
            raise CameraError(
                "from_projection_matrix: not a perspective projection without skew "
                f"(P[0,1]={P[0, 1]}, P[1,0]={P[1, 0]}, last row {P[3].tolist()}, expected [0, 0, -1, 0])"
            )
        fx = P[0, 0] * width / 2.0
        fy = P[1, 1] * height / 2.0
        cx = (1.0 - P[0, 2]) * width / 2.0
        cy = (1.0 + P[1, 2]) * height / 2.0 - 1.0
        return cls.from_intrinsics(fx, fy, cx, cy, width=width, height=height)


# ----------------------------------------------------------------------------------------------------- loaders


def load_camera(path: str | os.PathLike, width: int | None = None, height: int | None = None) -> CameraModel:
    """Load a calibration file, recognising its kind: ``.xml`` or ``%YAML:1.0`` files are OpenCV's, other YAML
    is ROS ``camera_info``, anything else the RPG ``calib.txt`` (whose size, not stored, can be given)."""
    path = Path(path)
    if not path.is_file():
        raise CameraError(f"{path}: calibration file not found")
    suffix = path.suffix.lower()
    if suffix in (".xml", ".yml", ".yaml"):
        with open(path, errors="replace") as f:
            head = f.read(4096)
        if suffix == ".xml" or head.lstrip().startswith("%YAML") or "!!opencv-matrix" in head:
            return load_opencv_calibration(path)
        return load_ros_camera_info(path)
    return load_rpg_calib(path, width, height)


def load_opencv_calibration(path: str | os.PathLike) -> CameraModel:
    """OpenCV calibration YAML/XML: ``camera_matrix``, ``distortion_coefficients``, ``image_width``, ``image_height``."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise CameraError(f"{path}: calibration file not found")
    from eventbot.yaml_loading import MAX_BYTES

    if path.stat().st_size > MAX_BYTES:  # OpenCV parses the whole file into memory first
        raise CameraError(
            f"{path}: the calibration file is {path.stat().st_size:,} bytes, more than {MAX_BYTES:,}"
        )
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:  # the binding wraps parse errors in SystemError
        cause = e.__cause__ or e.__context__ or e
        raise CameraError(
            f"{path}: not a readable OpenCV FileStorage file ({str(cause).strip()[:200]})"
        ) from None
    if not fs.isOpened():
        raise CameraError(f"{path}: not a readable OpenCV FileStorage file")
    try:

        def node(key: str):
            n = fs.getNode(key)
            if n.empty() or n.isNone():
                raise CameraError(
                    f"{path}: missing key '{key}' (an OpenCV calibration file needs camera_matrix, "
                    "distortion_coefficients, image_width, image_height)"
                )
            return n

        try:
            K = node("camera_matrix").mat()
            D = node("distortion_coefficients").mat()
        except cv2.error as e:  # a matrix node OpenCV cannot read (no dt, text data, ...)
            msg = shorten(" ".join(str(e).split()), 200)
            raise CameraError(f"{path}: a calibration matrix cannot be read ({msg})") from None
        if K is None:
            raise CameraError(f"{path}: key 'camera_matrix' is not a matrix")
        if D is None:
            raise CameraError(f"{path}: key 'distortion_coefficients' is not a matrix")
        w, h = node("image_width").real(), node("image_height").real()
    finally:
        fs.release()
    try:
        return CameraModel(np.asarray(K), np.asarray(D).reshape(-1), int(w), int(h))
    except CameraError as e:
        raise CameraError(f"{path}: {e}") from None


def load_ros_camera_info(path: str | os.PathLike) -> CameraModel:
    """ROS ``camera_info`` YAML (camera_calibration_parsers): ``image_width``, ``image_height``,
    ``camera_matrix.data`` (9 values), ``distortion_model``, ``distortion_coefficients.data``."""
    from eventbot.yaml_loading import load_yaml

    path = Path(path)
    if not path.is_file():
        raise CameraError(f"{path}: calibration file not found")
    doc = load_yaml(
        path, error=CameraError, what="calibration file"
    )  # bounded size and aliases, no duplicates
    if not isinstance(doc, dict):
        raise CameraError(f"{path}: expected a YAML mapping with camera_info keys, got {type(doc).__name__}")

    def get(key: str):
        cur = doc
        for part in key.split("."):
            if not isinstance(cur, dict) or part not in cur:
                raise CameraError(
                    f"{path}: missing key '{key}' (a ROS camera_info file needs image_width, "
                    "image_height, camera_matrix.data, distortion_model, distortion_coefficients.data)"
                )
            cur = cur[part]
        return cur

    def numbers(key: str, value=None) -> np.ndarray:
        value = get(key) if value is None else value
        try:
            return np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise CameraError(f"{path}: key '{key}' must hold numbers, got {quote(value)}") from None

    def integer(key: str) -> int:
        v = get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v or v <= 0:
            raise CameraError(f"{path}: key '{key}' must be a positive integer, got {quote(v)}")
        return int(v)

    w, h = integer("image_width"), integer("image_height")
    K = numbers("camera_matrix.data")
    if K.size != 9:
        raise CameraError(f"{path}: key 'camera_matrix.data' must hold 9 numbers, got {K.size}")
    model = get("distortion_model")
    if model not in OPENCV_DISTORTION_MODELS:
        raise CameraError(
            f"{path}: key 'distortion_model' is {quote(model)}; supported: {', '.join(OPENCV_DISTORTION_MODELS)}"
        )
    D = numbers("distortion_coefficients.data", get("distortion_coefficients.data") or [])
    try:
        return CameraModel(K.reshape(3, 3), D, w, h)
    except CameraError as e:
        raise CameraError(f"{path}: {e}") from None


def load_rpg_calib(
    path: str | os.PathLike, width: int | None = None, height: int | None = None
) -> CameraModel:
    """RPG dataset ``calib.txt`` (``fx fy cx cy [k1 k2 p1 p2 [k3]]``); it stores no image size."""
    from tracker.io import read_calib

    c = read_calib(path)
    return CameraModel.from_intrinsics(c.fx, c.fy, c.cx, c.cy, c.dist, width, height)
