"""Detector settings (:class:`ArucoConfig`): OpenCV's DetectorParameters unless stated, each with its reason."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2

from perception.aruco.dictionaries import apriltag_family, get_dictionary
from perception.aruco.errors import ArucoError

REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


POSE_POINTS = ("corners", "pattern")
BACKENDS = ("auto", "opencv", "apriltag")


@dataclass(frozen=True)
class ArucoConfig:
    """Detector settings. Defaults: OpenCV's DetectorParameters unless stated."""

    dictionary: str = "DICT_ARUCO_ORIGINAL"  # aruco_ros' default dictionary
    marker_size: float | None = None  # metres, side of the black square; None: no pose
    refinement: str = "subpix"  # corner refinement: none | subpix | contour | apriltag
    subpix_window: int = 5  # OpenCV cornerRefinementWinSize
    subpix_max_iterations: int = 30  # OpenCV cornerRefinementMaxIterations
    subpix_min_accuracy: float = 0.01  # px; OpenCV's default 0.1 stops early, 0.01 costs little
    # After OpenCV's refinement: fit a straight line to sub-pixel edge points of each side (in undistorted
    # coordinates when a camera model is given) and intersect neighbours, as AprilTag's quad fit does (Olson 2011).
    # cornerSubPix is biased at the convex corner of a square; see benchmarks/aruco_accuracy.py for the figures.
    edge_refinement: bool = True
    edge_iterations: int = 2
    # Ambiguity: the reprojection error decides, even against the previous pose, when the lower/higher error ratio
    # is below decisive_ratio and the errors differ by more than decisive_gap_px (differences below ~0.2 px are
    # corner noise); otherwise the solution consistent with the previous pose of the same id wins. Measured in the
    # simulator (270 views, 1 and 3x3 samples per pixel, 10-60 deg, 0.5-4 m): no wrong lowest-error pick passed both
    # tests; 106 of the 123 right picks with a ratio below 0.2 did.
    decisive_ratio: float = 0.2
    decisive_gap_px: float = 0.2
    # Previous pose kept per id for this long (seconds of the ``t`` passed to detect; when t is None, until reset()).
    track_max_age: float = 1.0
    # A previous pose only decides when one solution is within this rotation of it (degrees).
    track_max_angle_deg: float = 30.0
    # Plausibility filter (off by default): shortest side in pixels, largest deviation of a corner angle from 90 deg.
    min_side_px: float = 0.0
    max_skew_deg: float = 90.0
    detect_inverted: bool = False  # OpenCV detectInvertedMarker
    # OpenCV's default 3 px loses markers whose quiet zone reaches the image edge (seen in the simulator, 0.5 m)
    min_distance_to_border: int = 1
    # Reading the bits: each candidate is warped to this many pixels per cell and only the middle of each cell counts
    # (OpenCV's perspectiveRemovePixelPerCell / perspectiveRemoveIgnoredMarginPerCell, defaults 4 and 0.13). On
    # blurred, gamma-encoded frames of cells of 3-4 px the defaults misread a bit: 0.15 m marker at 2-3 m, blur
    # 0.8 px, encoding 1/2.2: 3 of 12 views read with the defaults, 9 of 12 with 10 and 0.3.
    bit_pixels_per_cell: int = 10
    bit_cell_margin: float = 0.3
    # Points the pose is fitted to: "pattern" (the IPPE pose refined by Gauss-Newton on sub-pixel edge points of every
    # black/white cell boundary of the marker's bit grid, quiet zone included: about 25x the points, which is what
    # pins the tilt of a marker seen square-on at range) or "corners" (IPPE on the 4 outer corners only). Markers
    # whose cells are narrower than pattern_min_cell_px fall back to the corners. Figures: benchmarks/aruco_accuracy.py.
    pose_points: str = "pattern"
    # "pattern": cell boundaries are only sampled when a cell is at least this many pixels wide (profiles need room)
    pattern_min_cell_px: float = 2.0
    # "pattern", then, for markers whose cells are at most photometric_max_cell_px wide (where blur and neighbouring
    # edges bias the edge points): the pose refined photometrically, the whole cell pattern rendered through the
    # camera with a fitted blur, gamma and uneven lighting (perception.aruco.photometric). False: edge points only.
    photometric: bool = True
    # 7 px, not 6: on a real phone photo of a ChArUco board (JPEG, denoising: small white cells shrink and round) a
    # marker of 6.1 px cells is 1.2 % of range off on its edge points and 0.5 % photometrically; with 7 every marker
    # of the real board photos is within 0.7 % (benchmarks/aruco_real.py)
    photometric_max_cell_px: float = 7.0
    # Width of the black border in cells (OpenCV markerBorderBits): 2 for Kalibr-style AprilTag grids.
    marker_border_bits: int = 1
    # OpenCV's detector-parameters file (YAML/XML as readDetectorParameters reads it, e.g. what a dataset ships):
    # the keys it names override the settings above; the others keep their values here.
    detector_params: str | None = None
    # Who finds the quads: "opencv" (cv2.aruco), "apriltag" (the AprilTag 3 library, pupil-apriltags; AprilTag
    # families only), or "auto": the AprilTag library for AprilTag families (on real tag36h11 photos it decodes tags
    # OpenCV's defaults miss: benchmarks/aruco_real.py), OpenCV otherwise. Pose and refinement are the same after.
    backend: str = "auto"
    # AprilTag library: the least black/white difference (grey levels) of a region it segments, as this fraction of
    # the frame's grey range (1st to 99th percentile), instead of the library's fixed 5. Low-contrast texture (a
    # floor, sensor noise) is then never clustered and fitted: on the 640 x 480 real frame with three tags that is
    # 2/3 of the library's time (16 -> 5.5 ms). On the real tag36h11 frames the first tag or corner changes at 0.34
    # of the range (a shadowed tag turned 70 deg), the others at 0.48-0.75: with 0.25 every frame gives the library's
    # own ids and corners (benchmarks/aruco_real.py). Tags fainter than about this share of the frame's range (deep
    # shadow in a bright frame) are lost; 0 keeps the library's 5 grey levels.
    apriltag_min_contrast: float = 0.25
    # The ids whose poses are refined (pattern, photometric); None: every marker. The others keep the pose of their
    # (edge-refined) corners: refinement is the cost of a frame, spend it on the markers whose pose is used.
    pose_ids: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        get_dictionary(self.dictionary)
        if self.backend not in BACKENDS:
            raise ArucoError(f"unknown backend '{self.backend}'; valid: {', '.join(BACKENDS)}")
        if self.backend == "apriltag" and apriltag_family(self.dictionary) is None:
            raise ArucoError(f"backend 'apriltag' needs an AprilTag dictionary, got {self.dictionary}")
        if not (math.isfinite(self.apriltag_min_contrast) and 0.0 <= self.apriltag_min_contrast < 1.0):
            raise ArucoError(f"apriltag_min_contrast must be in [0, 1), got {self.apriltag_min_contrast}")
        if self.marker_border_bits < 1:
            raise ArucoError(f"marker_border_bits must be >= 1, got {self.marker_border_bits}")
        if self.detector_params is not None and not os.path.isfile(self.detector_params):
            raise ArucoError(f"{self.detector_params}: no such detector-parameters file")
        if not (math.isfinite(self.min_side_px) and self.min_side_px >= 0):
            raise ArucoError(f"min_side_px must be a finite number of pixels >= 0, got {self.min_side_px}")
        if not (math.isfinite(self.max_skew_deg) and 0 <= self.max_skew_deg <= 90):
            raise ArucoError(f"max_skew_deg must be in [0, 90] degrees, got {self.max_skew_deg}")
        if self.refinement not in REFINEMENTS:
            raise ArucoError(
                f"unknown corner refinement '{self.refinement}'; valid: {', '.join(REFINEMENTS)}"
            )
        if self.marker_size is not None and not (math.isfinite(self.marker_size) and self.marker_size > 0):
            raise ArucoError(f"marker_size must be positive finite metres or None, got {self.marker_size}")
        if not 0.0 < self.decisive_ratio <= 1.0:
            raise ArucoError(f"decisive_ratio must be in (0, 1], got {self.decisive_ratio}")
        if self.decisive_gap_px < 0:
            raise ArucoError(f"decisive_gap_px must be >= 0, got {self.decisive_gap_px}")
        if self.edge_iterations < 0:
            raise ArucoError(f"edge_iterations must be >= 0, got {self.edge_iterations}")
        if self.pose_points not in POSE_POINTS:
            raise ArucoError(f"unknown pose_points '{self.pose_points}'; valid: {', '.join(POSE_POINTS)}")
        if self.bit_pixels_per_cell < 1 or not 0.0 <= self.bit_cell_margin < 0.5:
            raise ArucoError(
                f"bit_pixels_per_cell must be >= 1 and bit_cell_margin in [0, 0.5), got {self.bit_pixels_per_cell}, "
                f"{self.bit_cell_margin}"
            )
        if self.subpix_window < 1:
            raise ArucoError(f"subpix_window must be >= 1, got {self.subpix_window}")
