"""ArUco / AprilTag markers: the dictionary registry, detection, pose with the planar ambiguity resolved, refinement.

Modules, each named for its job:

- :mod:`~perception.aruco.dictionaries`: the project's only dictionary registry (names, sizes, OpenCV objects);
  numpy and OpenCV only, so that the simulator can import it cheaply.
- :mod:`~perception.aruco.config`: :class:`ArucoConfig`, the detector's settings.
- :mod:`~perception.aruco.detector`: :class:`ArucoDetector` (OpenCV detection, IPPE pose and its choice).
- :mod:`~perception.aruco.corners`: corner refinement on the sides' edge points.
- :mod:`~perception.aruco.pattern_pose`: pose refinement on every cell boundary of the bit pattern.
- :mod:`~perception.aruco.photometric`: pose refinement on the whole rendered pattern (numba; imported on first use).
- :mod:`~perception.aruco.geometry`: object points, quadrilateral shape, rotation distance.
- :mod:`~perception.aruco.media`: the detector over images, folders and videos, with ``detections.jsonl`` out.
- :mod:`~perception.aruco.overlay`: annotated frames; :mod:`~perception.aruco.synthetic`: exact synthetic views;
  :mod:`~perception.aruco.printable`: printable markers.

The names below are importable from ``perception.aruco`` itself; the media, overlay, synthetic, printable and
photometric modules are imported from their own module paths.
"""

from perception.aruco.config import POSE_POINTS, REFINEMENTS, ArucoConfig
from perception.aruco.corners import refine_corners_by_edges
from perception.aruco.detector import ArucoDetector, MarkerDetection, PoseSolution
from perception.aruco.dictionaries import (
    DICTIONARIES,
    dictionary_id,
    dictionary_size,
    generate_marker,
    get_dictionary,
    marker_bits,
)
from perception.aruco.errors import ArucoError
from perception.aruco.geometry import quad_shape, rotation_angle_deg, square_object_points
from perception.aruco.pattern_pose import (
    edge_continuations,
    pattern_edge_points,
    pattern_edges,
    refine_pose_by_pattern,
)

__all__ = [
    "DICTIONARIES",
    "POSE_POINTS",
    "REFINEMENTS",
    "ArucoConfig",
    "ArucoDetector",
    "ArucoError",
    "MarkerDetection",
    "PoseSolution",
    "dictionary_id",
    "dictionary_size",
    "edge_continuations",
    "generate_marker",
    "get_dictionary",
    "marker_bits",
    "pattern_edge_points",
    "pattern_edges",
    "quad_shape",
    "refine_corners_by_edges",
    "refine_pose_by_pattern",
    "rotation_angle_deg",
    "square_object_points",
]
