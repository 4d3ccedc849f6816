"""ArUco / AprilTag marker detection and pose estimation with the planar ambiguity resolved.

Detection is OpenCV's ``cv2.aruco.ArucoDetector``; the pose of each marker comes from
``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)``, which returns the two poses a planar square admits (the true one and
its mirror about the line of sight). Both are kept. The one reported is the one with the lower reprojection error
when that error is decisively lower (``ArucoConfig.decisive_ratio`` and ``decisive_gap_px``); otherwise, in a
sequence, the one whose rotation is closer to the previous pose of the same id (state the detector holds; :meth:`ArucoDetector.reset`
clears it), and only failing that the lower error.

With ``ArucoConfig.pose_points = "pattern"`` (the default) the chosen pose (and, when the corners did not decide, the
other one) is then refined on sub-pixel points of every black/white cell boundary of the marker's own bit pattern
(:func:`pattern_edges`, :func:`pattern_edge_points`, :func:`refine_pose_by_pattern`): four corners of a 20-60 px
square pin the tilt of a square-on marker only to several degrees; the ~25x more edge points pin it to about one.
A frame's edge residuals overturn the sequence's choice only when clearly lower (``_PATTERN_TRACKED_RATIO``).
Markers whose cells are at most ``photometric_max_cell_px`` wide are then refined photometrically
(:mod:`perception.aruco.photometric`: the whole pattern rendered through the camera with a fitted blur, intensity
exponent and uneven lighting), which is what keeps the tilt within a few degrees at 3-4 m and under optical blur.

Frames: ``T_cam_marker`` maps marker coordinates to the OpenCV camera frame (x right, y down, z forward). The marker
frame is OpenCV's ArUco one: origin at the centre, x to the right and y up on the printed face, z out of the face.
Corners are in OpenCV's order: top-left, top-right, bottom-right, bottom-left of the printed marker.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from perception.aruco.config import REFINEMENTS, ArucoConfig
from perception.aruco.corners import refine_corners_by_edges
from perception.aruco.dictionaries import apriltag_family, generate_marker, get_dictionary, marker_bits
from perception.aruco.errors import ArucoError
from perception.aruco.geometry import _NEXT, quad_shape, rotation_angle_deg, square_object_points
from perception.aruco.pattern_pose import (
    edge_continuations,
    pattern_edge_points,
    pattern_edges,
    refine_pose_by_pattern,
)
from perception.camera import CameraModel

_PATTERN_MAX_TURN_DEG = 15.0  # a pattern refinement turning the IPPE rotation further than this is discarded
# The other solution's edge residual (RMS px) must be below this fraction of the chosen one's to override it. Seen in
# the simulator (1-2.5 m, 0-15 deg, 32 views): right/wrong residual ratios 0.22-0.87, never above 1.
_PATTERN_DECISIVE_RATIO = 0.8
# ... and below this fraction when the chosen one is also the one consistent with the previous pose of the same id:
# at range both mirrored poses fit the edges almost equally (the planar ambiguity is the whole plane's, not only its
# corners'), so a frame's residuals must be clearly better to overturn the sequence.
_PATTERN_TRACKED_RATIO = 0.5
_PHOTOMETRIC_MAX_TURN_DEG = 12.0  # a photometric refinement turning the pose further than this is discarded


@dataclass(frozen=True, eq=False)
class PoseSolution:
    """One pose of the marker: rotation vector, translation (metres) and the 4x4 camera-from-marker transform."""

    rvec: np.ndarray
    tvec: np.ndarray
    T_cam_marker: np.ndarray
    reprojection_error: float  # RMS over the 4 corners, pixels

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.tvec))


@dataclass(frozen=True, eq=False)
class MarkerDetection:
    """One detected marker. Pose fields are None without a camera model or marker size."""

    id: int
    corners: np.ndarray  # 4 x 2 pixels, TL TR BR BL
    t: float | None = None
    rvec: np.ndarray | None = None
    tvec: np.ndarray | None = None
    T_cam_marker: np.ndarray | None = None
    reprojection_error: float | None = None  # px, RMS, of the chosen solution
    ambiguity_ratio: float | None = None  # chosen / other reprojection error: near 0 clear, near 1 ambiguous
    alternatives: tuple[PoseSolution, ...] = ()  # the other IPPE solution(s)
    # how the solution was chosen: "error" (lowest reprojection error, decisively or agreeing with the previous pose),
    # "previous" (the previous pose of this id overrode the lower error), "error-ambiguous" (lowest error, no memory),
    # "pattern" (pose_points "pattern": the other solution's clearly lower residual on the cell edges overrode)
    choice: str | None = None
    area: float = 0.0  # px^2
    min_side: float = 0.0  # px
    skew_deg: float = 0.0  # largest deviation of a corner angle from 90 degrees

    @property
    def has_pose(self) -> bool:
        return self.T_cam_marker is not None

    @property
    def center(self) -> np.ndarray:
        return self.corners.mean(axis=0)

    def to_dict(self) -> dict:
        """Plain-value form (JSON-able)."""
        out = {
            "id": self.id,
            "t": self.t,
            "corners": self.corners.tolist(),
            "area": self.area,
            "min_side": self.min_side,
            "skew_deg": self.skew_deg,
        }
        if self.has_pose:
            out.update(
                rvec=self.rvec.tolist(),
                tvec=self.tvec.tolist(),
                T_cam_marker=self.T_cam_marker.tolist(),
                reprojection_error=self.reprojection_error,
                ambiguity_ratio=self.ambiguity_ratio,
                choice=self.choice,
                alternatives=[
                    {
                        "rvec": a.rvec.tolist(),
                        "tvec": a.tvec.tolist(),
                        "reprojection_error": a.reprojection_error,
                    }
                    for a in self.alternatives
                ],
            )
        return out


def _to_gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ArucoError(f"detect: expected a uint8 image, got dtype {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    raise ArucoError(f"detect: expected a gray (H x W) or BGR (H x W x 3) image, got shape {img.shape}")


# AprilTag library: a decoded tag is kept with at most this many corrected bits (tag16h5, 2 bits: dozens of false
# tags on the real-image set, none with 0) and at least this decision margin (true tags on the real photos: 22-100)
_APRILTAG_MAX_HAMMING = {"tag16h5": 0}
_APRILTAG_MIN_MARGIN = 10.0


def detector_parameters(config: ArucoConfig) -> cv2.aruco.DetectorParameters:
    """OpenCV's DetectorParameters from the config; then the keys of ``config.detector_params`` (OpenCV's
    detector-parameters YAML), which override."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = REFINEMENTS[config.refinement]
    params.cornerRefinementWinSize = int(config.subpix_window)
    params.cornerRefinementMaxIterations = int(config.subpix_max_iterations)
    params.cornerRefinementMinAccuracy = float(config.subpix_min_accuracy)
    params.detectInvertedMarker = bool(config.detect_inverted)
    params.minDistanceToBorder = int(config.min_distance_to_border)
    params.perspectiveRemovePixelPerCell = int(config.bit_pixels_per_cell)
    params.perspectiveRemoveIgnoredMarginPerCell = float(config.bit_cell_margin)
    params.markerBorderBits = int(config.marker_border_bits)
    if config.detector_params is not None:
        read_detector_parameters(config.detector_params, params)
    return params


def read_detector_parameters(path: str, params: cv2.aruco.DetectorParameters) -> cv2.aruco.DetectorParameters:
    """``params`` with the keys of OpenCV's detector-parameters file ``path`` (YAML/XML); ArucoError naming the
    file and the key whose value is not a number."""
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:  # the binding wraps parse errors in SystemError
        cause = e.__cause__ or e.__context__ or e
        raise ArucoError(
            f"{path}: not an OpenCV detector-parameters file ({str(cause).strip()[:200]})"
        ) from None
    try:
        root = fs.root()
        keys = root.keys()
        if not keys:
            raise ArucoError(f"{path}: no detector parameters in the file")
        # keys that are no DetectorParameters field are skipped, as OpenCV does: sample files of older versions
        # carry some (the opencv_contrib tutorial's detector_params.yml: adaptiveThreshWinSize, minMarkerDistance)
        for k in (k for k in keys if hasattr(params, k)):
            if not root.getNode(k).isReal() and not root.getNode(k).isInt():
                raise ArucoError(f"{path}: {k}: expected a number")
        if not params.readDetectorParameters(root):
            raise ArucoError(f"{path}: OpenCV could not read the detector parameters")
    except cv2.error as e:  # parsed, but not a mapping of parameters (a list, a bare value)
        msg = " ".join(str(e).split())[-160:]
        raise ArucoError(f"{path}: not an OpenCV detector-parameters file ({msg})") from None
    finally:
        fs.release()
    return params


_APRILTAG_DETECTORS: dict[str, object] = {}  # family -> the library's detector, made once per process
_APRILTAG_DEFAULT_WHITE_BLACK_DIFF = 5  # the library's own qtp.min_white_black_diff


def _quad_thresh_params(det):
    """The library's quad-threshold parameters (``apriltag_quad_thresh_params``, the struct after the fields
    pupil-apriltags wraps) as a ctypes structure to write, or None when what is there is not the library's defaults
    (another layout: then they are left alone)."""
    import ctypes

    from pupil_apriltags.bindings import _ApriltagDetector

    class _QuadThreshParams(ctypes.Structure):
        _fields_ = [
            ("min_cluster_pixels", ctypes.c_int),
            ("max_nmaxima", ctypes.c_int),
            ("critical_rad", ctypes.c_float),
            ("cos_critical_rad", ctypes.c_float),
            ("max_line_fit_mse", ctypes.c_float),
            ("min_white_black_diff", ctypes.c_int),
            ("deglitch", ctypes.c_int),
        ]

    class _Full(ctypes.Structure):
        _fields_ = [*_ApriltagDetector._fields_, ("qtp", _QuadThreshParams)]

    try:
        q = ctypes.cast(det.tag_detector_ptr, ctypes.POINTER(_Full)).contents.qtp
    except (AttributeError, TypeError, ValueError):
        return None
    defaults = (q.min_cluster_pixels, q.max_nmaxima, q.min_white_black_diff, q.deglitch)
    return q if defaults == (5, 10, _APRILTAG_DEFAULT_WHITE_BLACK_DIFF, 0) else None


def grey_range(gray: np.ndarray) -> int:
    """The frame's grey range: 99th minus 1st percentile, from the histogram of every 4th pixel of every 4th row
    (30 us for 640 x 480; the whole frame's: 150 us)."""
    sample = np.ascontiguousarray(gray[::4, ::4]) if min(gray.shape[:2]) >= 64 else gray
    h = cv2.calcHist([sample], [0], None, [256], [0, 256]).ravel().cumsum()
    return int(np.searchsorted(h, 0.99 * h[-1])) - int(np.searchsorted(h, 0.01 * h[-1]))


def _apriltag_detector(family: str):
    """The AprilTag 3 library's detector (pupil-apriltags) for ``family``: full resolution (quad_decimate 1, as
    the real-image answers were checked), one thread, edges refined by the library. One per family for the
    process, never freed: with several families, freeing one corrupted the heap (glibc aborts, seen with
    pupil-apriltags 1.0.4 over the real-image set, at the next allocation or at exit)."""
    det = _APRILTAG_DETECTORS.get(family)
    if det is None:
        from pupil_apriltags import Detector

        class _KeptDetector(Detector):
            def __del__(self) -> None:  # never freed: the library's destructor corrupts the heap (see above)
                pass

        det = _APRILTAG_DETECTORS[family] = _KeptDetector(
            families=family, nthreads=1, quad_decimate=1.0, refine_edges=True
        )
        det.quad_thresh = _quad_thresh_params(det)
    return det


class ArucoDetector:
    """Detects markers of one dictionary; with a camera model and marker size, estimates their poses."""

    def __init__(self, config: ArucoConfig | None = None, camera: CameraModel | None = None) -> None:
        config = ArucoConfig() if config is None else config
        self.config = config
        self.camera = camera
        self._detector = cv2.aruco.ArucoDetector(
            get_dictionary(config.dictionary), detector_parameters(config)
        )
        # "auto": the AprilTag library for AprilTag families with their standard one-cell border (it decodes no
        # tag with a 2-cell border: the Kalibr grid of the real-image set)
        auto = config.backend == "auto" and config.marker_border_bits == 1
        family = apriltag_family(config.dictionary) if (auto or config.backend == "apriltag") else None
        self._family = family
        self._apriltag = _apriltag_detector(family) if family is not None else None
        self._bits = marker_bits(config.dictionary) + 2 * config.marker_border_bits
        self._object_points = (
            square_object_points(config.marker_size) if config.marker_size is not None else None
        )
        self._previous: dict[int, tuple[float | None, np.ndarray]] = {}  # id -> (t, R_cam_marker)
        self._pattern_edges: dict[int, tuple] = {}  # id -> (pattern_edges(...), edge_continuations(...))
        self._white_grids: dict[int, np.ndarray] = {}  # id -> photometric.white_grid(...)

    @property
    def can_estimate_pose(self) -> bool:
        return self.camera is not None and self._object_points is not None

    def reset(self) -> None:
        """Forget the previous poses (start of a new sequence)."""
        self._previous.clear()

    def detect(self, image: np.ndarray, t: float | None = None) -> list[MarkerDetection]:
        """Markers in a gray or BGR uint8 image, sorted by id; ``t`` (seconds) dates the per-id pose memory."""
        gray = _to_gray(image)
        cam = self.camera
        if cam is not None and cam.size is not None and cam.size != (gray.shape[1], gray.shape[0]):
            raise ArucoError(
                f"detect: the image is {gray.shape[1]} x {gray.shape[0]} but the camera model is "
                f"{cam.width} x {cam.height}"
            )
        found = self.find_quads(gray)
        cfg = self.config
        pattern = cfg.pose_points == "pattern" and self.can_estimate_pose
        g = gray.astype(np.float32) if (found and (cfg.edge_refinement or pattern)) else gray
        out = []
        for mid, corners in found:
            refine = cfg.pose_ids is None or mid in cfg.pose_ids
            if cfg.edge_refinement and refine:
                for _ in range(cfg.edge_iterations):
                    corners = refine_corners_by_edges(g, corners, self._bits, cam)
            _, min_side, skew = quad_shape(corners)
            if min_side < cfg.min_side_px or skew > cfg.max_skew_deg:
                continue
            det = self.from_corners(mid, corners, t)
            if pattern and det.has_pose and refine:
                if self._photometric_applies(det) and self._corners_decided(det):
                    # the corners chose the solution and the photometric fit will refine it: the edge-point fit
                    # would only move its start (the same figures, benchmarks/aruco_*.py); it stands in when the
                    # photometric fit is not kept
                    fit = self._refine_photometric(gray, det)
                    det = fit if fit is not det else self._refine_by_pattern(g, det)
                else:
                    det = self._refine_by_pattern(g, det)
                    if cfg.photometric:
                        det = self._refine_photometric(gray, det)
            out.append(det)
        return out

    def find_quads(self, gray: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """(id, 4 x 2 corners TL TR BR BL) of the decoded markers, sorted by id: OpenCV's detector, or the AprilTag
        library's for AprilTag families (``ArucoConfig.backend``)."""
        if self._apriltag is not None:
            qtp = self._apriltag.quad_thresh  # one detector per family for the process: set for every frame
            if qtp is not None:
                frac = self.config.apriltag_min_contrast
                floor = int(round(frac * grey_range(gray))) if frac > 0 else 0
                qtp.min_white_black_diff = max(_APRILTAG_DEFAULT_WHITE_BLACK_DIFF, floor)
            tags = self._apriltag.detect(gray)
            max_hamming = _APRILTAG_MAX_HAMMING.get(self._family, 2)
            # the library's corners start one corner off and run the other way round: reorder to
            # OpenCV's TL TR BR BL (checked against cv2.aruco on the same frames, tests/perception/test_aruco_real.py)
            found = [
                (int(d.tag_id), np.asarray(d.corners, dtype=np.float64)[[1, 0, 3, 2]])
                for d in tags
                if d.hamming <= max_hamming and d.decision_margin >= _APRILTAG_MIN_MARGIN
            ]
            return sorted(found, key=lambda p: p[0])
        corners_list, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return []
        found = [
            (int(i), np.asarray(c, dtype=np.float64).reshape(4, 2)) for c, i in zip(corners_list, ids.ravel())
        ]
        return sorted(found, key=lambda p: p[0])

    def _refine_by_pattern(self, g: np.ndarray, det: MarkerDetection) -> MarkerDetection:
        """Both IPPE poses refined on the marker's cell edges (:func:`refine_pose_by_pattern`). A refinement that
        fails or turns its rotation further than ``_PATTERN_MAX_TURN_DEG`` (left its basin) keeps the IPPE pose.
        When the 4-corner errors did not decide (choice not decisive), the other solution wins if its edge residual
        is below ``_PATTERN_DECISIVE_RATIO`` times the chosen one's (choice "pattern"), or below
        ``_PATTERN_TRACKED_RATIO`` times when the chosen one is the one consistent with this id's previous pose."""
        cached = self._pattern_edges.get(det.id)
        if cached is None:
            edges = pattern_edges(
                self.config.dictionary, det.id, self.config.marker_size, self.config.marker_border_bits
            )
            cached = self._pattern_edges[det.id] = (edges, edge_continuations(edges))
        edges, continuations = cached
        cands = [
            PoseSolution(det.rvec, det.tvec, det.T_cam_marker, det.reprojection_error),
            *det.alternatives,
        ]
        decisive = self._corners_decided(det)
        if decisive:
            cands = cands[:1]  # the corners decided: only the chosen pose is refined
        R0, t0 = det.T_cam_marker[:3, :3], det.T_cam_marker[:3, 3]

        def project(
            XY: np.ndarray,
        ) -> np.ndarray:  # marker plane -> pixels through the chosen pose and the camera
            return self.camera.project(XY @ R0[:, :2].T + t0)

        found = pattern_edge_points(
            g,
            det.corners,
            edges,
            self._bits,
            self.config.marker_size,
            self.config.pattern_min_cell_px,
            project=project,
            continuations=continuations,
        )
        if found is None:
            return det
        refined: list[tuple[PoseSolution, float]] = []
        for sol in cands:
            res = refine_pose_by_pattern(found[0], found[1], edges, self.camera, sol.rvec, sol.tvec)
            if res is None:
                refined.append((sol, np.inf))
                continue
            rvec, tvec, rms = res[0], res[1], res[2]
            R = cv2.Rodrigues(rvec)[0]
            if rotation_angle_deg(R, sol.T_cam_marker[:3, :3]) > _PATTERN_MAX_TURN_DEG or tvec[2] <= 0:
                refined.append((sol, np.inf))
                continue
            refined.append((self._pose_solution(rvec, R, tvec, det.corners), rms))
        if not np.isfinite(refined[0][1]):
            return det
        k, choice = 0, det.choice
        ratio = _PATTERN_DECISIVE_RATIO
        prev = self._fresh_previous(det)
        if prev is not None and len(refined) > 1:
            angles = [rotation_angle_deg(prev, r[0].T_cam_marker[:3, :3]) for r in refined]
            if int(np.argmin(angles)) == 0 and angles[0] <= self.config.track_max_angle_deg:
                ratio = _PATTERN_TRACKED_RATIO
        for i in range(1, len(refined)):
            if refined[i][1] < ratio * refined[k][1]:
                k, choice = i, "pattern"
        best = refined[k][0]
        others = tuple(r[0] for i, r in enumerate(refined) if i != k) if not decisive else det.alternatives
        return self._adopt_pose(det, best, others, choice)

    def _corners_decided(self, det: MarkerDetection) -> bool:
        """Whether the 4-corner reprojection errors chose the pose decisively (``decisive_ratio``, ``decisive_gap_px``)."""
        gap = min((a.reprojection_error for a in det.alternatives), default=np.inf) - det.reprojection_error
        return (
            det.choice == "error"
            and (det.ambiguity_ratio or 0.0) < self.config.decisive_ratio
            and gap > self.config.decisive_gap_px
        )

    def _photometric_applies(self, det: MarkerDetection) -> bool:
        """Whether the photometric refinement is on and the marker's cells are narrow enough for it."""
        cell_px = float(np.mean(np.linalg.norm(det.corners[_NEXT] - det.corners, axis=1))) / self._bits
        return self.config.photometric and cell_px <= self.config.photometric_max_cell_px

    def _refine_photometric(self, gray: np.ndarray, det: MarkerDetection) -> MarkerDetection:
        """The pose refined by :func:`perception.aruco.photometric.refine_pose_photometric` when the marker's cells
        are at most ``photometric_max_cell_px`` wide; kept only when the fit lowered its residual and moved the pose
        by less than ``_PHOTOMETRIC_MAX_TURN_DEG`` and 2 % of the distance (otherwise the pose stays)."""
        from perception.aruco.photometric import refine_pose_photometric, white_grid

        if not self._photometric_applies(det):
            return det
        grid = self._white_grids.get(det.id)
        if grid is None:
            border = self.config.marker_border_bits
            grid = white_grid(generate_marker(self.config.dictionary, det.id, self._bits, border) < 128)
            self._white_grids[det.id] = grid
        fit = refine_pose_photometric(gray, self.camera, grid, self.config.marker_size, det.rvec, det.tvec)
        if fit is None or not fit.rms < fit.rms_start or fit.tvec[2] <= 0:
            return det
        R = cv2.Rodrigues(fit.rvec)[0]
        if rotation_angle_deg(R, det.T_cam_marker[:3, :3]) > _PHOTOMETRIC_MAX_TURN_DEG or np.linalg.norm(
            fit.tvec - det.tvec
        ) > 0.02 * np.linalg.norm(det.tvec):
            return det
        best = self._pose_solution(fit.rvec, R, fit.tvec, det.corners)
        return self._adopt_pose(det, best, det.alternatives, det.choice)

    def _pose_solution(self, rvec, R, tvec, corners: np.ndarray) -> PoseSolution:
        """A refined pose with its 4 x 4 transform and its RMS reprojection error on the 4 corners (px)."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, tvec
        proj = cv2.projectPoints(self._object_points, rvec, tvec, self.camera.K, self.camera.dist)[0]
        err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - corners) ** 2, axis=1))))
        return PoseSolution(rvec, tvec, T, err)

    def from_corners(self, marker_id: int, corners: np.ndarray, t: float | None = None) -> MarkerDetection:
        """A detection (with pose when possible) from given corners (4 x 2, TL TR BR BL); updates the pose memory."""
        corners = np.asarray(corners, dtype=np.float64).reshape(4, 2)
        area, min_side, skew = quad_shape(corners)
        det = MarkerDetection(int(marker_id), corners, t, area=area, min_side=min_side, skew_deg=skew)
        return self._with_pose(det) if self.can_estimate_pose else det

    # ------------------------------------------------------------------------------------------------ pose

    def _solutions(self, corners: np.ndarray) -> list[PoseSolution]:
        """Both IPPE solutions, lowest reprojection error first. IPPE_SQUARE returns NaN for an exactly
        fronto-parallel square (then the two coincide): SQPNP's single solution stands in."""
        cam = self.camera
        img = np.ascontiguousarray(corners.reshape(4, 1, 2))
        sols = []
        for flags in (cv2.SOLVEPNP_IPPE_SQUARE, cv2.SOLVEPNP_SQPNP):
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
                self._object_points, img, cam.K, cam.dist, flags=flags
            )
            errs = np.asarray(errs, dtype=np.float64).reshape(-1)
            for i in range(int(n)):
                rvec = np.asarray(rvecs[i], dtype=np.float64).reshape(3)
                tvec = np.asarray(tvecs[i], dtype=np.float64).reshape(3)
                if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec)) and np.isfinite(errs[i])):
                    continue
                T = np.eye(4)
                T[:3, :3] = cv2.Rodrigues(rvec)[0]
                T[:3, 3] = tvec
                sols.append(PoseSolution(rvec, tvec, T, float(errs[i])))
            if sols:
                break
        return sorted(sols, key=lambda s: s.reprojection_error)

    def _with_pose(self, det: MarkerDetection) -> MarkerDetection:
        sols = self._solutions(det.corners)
        if not sols:
            return det
        cfg = self.config
        best = sols[0]  # lowest reprojection error
        decisive = True
        if len(sols) > 1:
            e0, e1 = sols[0].reprojection_error, sols[1].reprojection_error
            ratio = float(e0 / e1) if e1 > 0 else 1.0
            decisive = ratio < cfg.decisive_ratio and e1 - e0 > cfg.decisive_gap_px
        choice = "error"
        if not decisive:
            choice = "error-ambiguous"
            prev = self._fresh_previous(det)
            if prev is not None:
                angles = [rotation_angle_deg(prev, s.T_cam_marker[:3, :3]) for s in sols]
                k = int(np.argmin(angles))
                if angles[k] <= cfg.track_max_angle_deg:
                    best, choice = sols[k], ("error" if k == 0 else "previous")
        others = tuple(s for s in sols if s is not best)
        other_err = others[0].reprojection_error if others else 0.0
        amb = float(best.reprojection_error / other_err) if other_err > 0 else (1.0 if others else 0.0)
        return self._adopt_pose(det, best, others, choice, ambiguity_ratio=amb)

    def _fresh_previous(self, det: MarkerDetection) -> np.ndarray | None:
        """R_cam_marker of this id's previous pose when it is recent enough (``track_max_age``) to decide."""
        prev = self._previous.get(det.id)
        if prev is None:
            return None
        if det.t is None or prev[0] is None or abs(det.t - prev[0]) <= self.config.track_max_age:
            return prev[1]
        return None

    def _adopt_pose(self, det: MarkerDetection, best: PoseSolution, others: tuple, choice: str, **extra):
        """``det`` with the pose ``best`` (remembered for this id's next ambiguity decision)."""
        self._previous[det.id] = (det.t, best.T_cam_marker[:3, :3].copy())
        return dataclasses.replace(
            det,
            rvec=best.rvec,
            tvec=best.tvec,
            T_cam_marker=best.T_cam_marker,
            reprojection_error=best.reprojection_error,
            alternatives=others,
            choice=choice,
            **extra,
        )
