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
(:mod:`perception.aruco_photometric`: the whole pattern rendered through the camera with a fitted blur, intensity
exponent and uneven lighting), which is what keeps the tilt within a few degrees at 3-4 m and under optical blur.

Frames: ``T_cam_marker`` maps marker coordinates to the OpenCV camera frame (x right, y down, z forward). The marker
frame is OpenCV's ArUco one: origin at the centre, x to the right and y up on the printed face, z out of the face.
Corners are in OpenCV's order: top-left, top-right, bottom-right, bottom-left of the printed marker.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from perception.camera import CameraModel
from perception.errors import PerceptionError

# Every predefined dictionary by its OpenCV name (upper-case spellings; the AprilTag mixed-case aliases also resolve).
DICTIONARIES: dict[str, int] = {
    name: getattr(cv2.aruco, name)
    for name in sorted(dir(cv2.aruco))
    if name.startswith("DICT_") and name == name.upper()
}
_ALIASES = {name.upper(): name for name in DICTIONARIES}

REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


POSE_POINTS = ("corners", "pattern")
_PATTERN_MAX_TURN_DEG = 15.0  # a pattern refinement turning the IPPE rotation further than this is discarded
# The other solution's edge residual (RMS px) must be below this fraction of the chosen one's to override it. Seen in
# the simulator (1-2.5 m, 0-15 deg, 32 views): right/wrong residual ratios 0.22-0.87, never above 1.
_PATTERN_DECISIVE_RATIO = 0.8
# ... and below this fraction when the chosen one is also the one consistent with the previous pose of the same id:
# at range both mirrored poses fit the edges almost equally (the planar ambiguity is the whole plane's, not only its
# corners'), so a frame's residuals must be clearly better to overturn the sequence.
_PATTERN_TRACKED_RATIO = 0.5
_PHOTOMETRIC_MAX_TURN_DEG = 12.0  # a photometric refinement turning the pose further than this is discarded


class ArucoError(PerceptionError):
    """Invalid ArUco configuration or input (unknown dictionary, bad id, wrong image)."""


def dictionary_id(name: str) -> int:
    """OpenCV's constant for a predefined dictionary name such as ``DICT_4X4_50`` (case-insensitive)."""
    key = _ALIASES.get(str(name).upper())
    if key is None:
        raise ArucoError(f"unknown ArUco dictionary '{name}'; valid names: {', '.join(DICTIONARIES)}")
    return DICTIONARIES[key]


def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(dictionary_id(name))


def dictionary_size(name: str) -> int:
    """Number of markers in a dictionary (valid ids are 0 .. size - 1)."""
    return int(get_dictionary(name).bytesList.shape[0])


def marker_bits(name: str) -> int:
    """Bits per side of the marker's data grid (without the one-bit black border)."""
    return int(get_dictionary(name).markerSize)


def generate_marker(dictionary: str, marker_id: int, side_px: int, border_bits: int = 1) -> np.ndarray:
    """The marker image (uint8, black border included, no quiet zone) of ``side_px`` x ``side_px`` pixels."""
    d = get_dictionary(dictionary)
    n = int(d.bytesList.shape[0])
    if not 0 <= int(marker_id) < n:
        raise ArucoError(f"marker id {marker_id} is outside {dictionary} (valid ids: 0..{n - 1})")
    if side_px < d.markerSize + 2 * border_bits:
        raise ArucoError(
            f"side_px {side_px} is too small for {dictionary} (needs >= {d.markerSize + 2 * border_bits})"
        )
    return cv2.aruco.generateImageMarker(d, int(marker_id), int(side_px), borderBits=border_bits)


def square_object_points(marker_size: float) -> np.ndarray:
    """The marker's corners in its own frame, in the order SOLVEPNP_IPPE_SQUARE requires (= ArUco's TL TR BR BL)."""
    h = marker_size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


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
    # camera with a fitted blur, gamma and uneven lighting (perception.aruco_photometric). False: edge points only.
    photometric: bool = True
    photometric_max_cell_px: float = 6.0

    def __post_init__(self) -> None:
        dictionary_id(self.dictionary)
        if self.refinement not in REFINEMENTS:
            raise ArucoError(
                f"unknown corner refinement '{self.refinement}'; valid: {', '.join(REFINEMENTS)}"
            )
        if self.marker_size is not None and not self.marker_size > 0:
            raise ArucoError(f"marker_size must be positive metres or None, got {self.marker_size}")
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


def quad_shape(corners: np.ndarray) -> tuple[float, float, float]:
    """(area px^2, shortest side px, largest |corner angle - 90| degrees) of a 4 x 2 quadrilateral."""
    c = np.asarray(corners, dtype=np.float64)
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    edges = np.roll(c, -1, axis=0) - c
    sides = np.linalg.norm(edges, axis=1)
    a, b = -np.roll(edges, 1, axis=0), edges  # at each corner: to the previous corner, to the next
    with np.errstate(invalid="ignore", divide="ignore"):
        cosang = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    ang = np.degrees(np.arccos(np.clip(np.nan_to_num(cosang, nan=1.0), -1.0, 1.0)))
    return area, float(sides.min()), float(np.max(np.abs(ang - 90.0)))


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle between two rotation matrices, degrees."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _edge_points(
    g: np.ndarray, a: np.ndarray, b: np.ndarray, outward: np.ndarray, reach: float
) -> np.ndarray:
    """Sub-pixel points of the dark-to-light edge between corners a and b (the middle 70 % of the side): along the
    outward normal, where the intensity profile crosses halfway between its inner and outer ends."""
    step = 0.25
    length = float(np.linalg.norm(b - a))
    m = max(4, int(0.7 * length))
    base = a + np.linspace(0.15, 0.85, m)[:, None] * (b - a)
    offs = np.arange(-reach, reach + 1e-9, step)
    pts = (base[:, None, :] + offs[None, :, None] * outward).astype(np.float32)
    prof = cv2.remap(g, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lo, hi = prof[:, 0], prof[:, -1]
    mid = 0.5 * (lo + hi)
    above = prof >= mid[:, None]
    j = np.clip(np.argmax(above, axis=1), 1, len(offs) - 1)
    rows = np.arange(m)
    p0, p1 = prof[rows, j - 1], prof[rows, j]
    ok = (hi - lo > 10.0) & above[rows, j] & ~above[rows, j - 1]
    frac = (mid - p0) / np.maximum(p1 - p0, 1e-6)
    s = offs[j - 1] + np.clip(frac, 0.0, 1.0) * step
    return (base + s[:, None] * outward)[ok]


def _fit_line(pts: np.ndarray) -> np.ndarray | None:
    """Homogeneous line (a, b, c), a^2 + b^2 = 1, by total least squares with one round of outlier rejection."""
    for _ in range(2):
        if len(pts) < 3:
            return None
        mu = pts.mean(axis=0)
        d = pts - mu
        normal = np.linalg.eigh(d.T @ d)[1][:, 0]  # the scatter's least direction: the line's normal
        res = (pts - mu) @ normal
        scale = 1.4826 * np.median(np.abs(res))
        keep = np.abs(res) <= 3.0 * scale + 1e-12
        if keep.all():
            break
        pts = pts[keep]
    return np.array([normal[0], normal[1], -normal @ mu])


def refine_corners_by_edges(
    gray: np.ndarray, corners: np.ndarray, bits: int, camera: CameraModel | None = None
) -> np.ndarray:
    """Corners as intersections of lines fitted to the four sides' sub-pixel edge points. With a camera model the
    lines are fitted in undistorted normalised coordinates (sides are straight there). Returns the input corners
    when the fit fails or moves a corner further than a module."""
    g = gray if gray.dtype == np.float32 else gray.astype(np.float32)
    c = np.asarray(corners, dtype=np.float64)
    module = float(np.mean(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1))) / bits
    reach = float(np.clip(0.45 * module, 0.75, 3.0))  # stay within the one-module black border
    centre = c.mean(axis=0)
    lines = []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        n = np.array([-d[1], d[0]])
        if np.dot(n, 0.5 * (a + b) - centre) < 0:
            n = -n
        pts = _edge_points(g, a, b, n, reach)
        if camera is not None and len(pts):
            pts = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
        line = _fit_line(pts)
        if line is None:
            return c
        lines.append(line)
    out = np.empty((4, 2))
    for i in range(4):
        p = np.cross(lines[i - 1], lines[i])
        if abs(p[2]) < 1e-12:
            return c
        out[i] = p[:2] / p[2]
    if camera is not None:
        out = camera.project(np.column_stack([out, np.ones(4)]))
    if not np.all(np.isfinite(out)) or np.max(np.linalg.norm(out - c, axis=1)) > max(1.5, module):
        return c
    return out


def pattern_edges(dictionary: str, marker_id: int, marker_size: float) -> np.ndarray:
    """The straight black/white boundaries of a marker's cell grid, quiet zone (white) included, one cell long each:
    N x 2 x 3 marker-frame end points (metres, z = 0), oriented so that black is on the left of a -> b seen with
    x right and y up (i.e. the right-hand normal of a -> b points into the white cell)."""
    bits = marker_bits(dictionary) + 2
    black = np.zeros((bits + 2, bits + 2), bool)  # with a one-cell white ring (the quiet zone)
    black[1:-1, 1:-1] = generate_marker(dictionary, marker_id, bits) < 128  # one pixel per cell
    cell = marker_size / bits
    h = marker_size / 2.0

    def xy(row: int, col: int) -> list[float]:  # grid vertex (row, col) of the marker's own grid, 0..bits
        return [-h + col * cell, h - row * cell, 0.0]

    segs = []
    for r in range(bits + 1):  # horizontal line between grid rows r-1 and r (extended indices r, r+1)
        for c in range(bits):
            up, down = black[r, c + 1], black[r + 1, c + 1]
            if up != down:  # a -> b along +x; black above (left of +x with y up) or swap
                a, b = xy(r, c), xy(r, c + 1)
                segs.append((a, b) if up else (b, a))
    for c in range(bits + 1):  # vertical line between grid columns c-1 and c
        for r in range(bits):
            left, right = black[r + 1, c], black[r + 1, c + 1]
            if left != right:  # a -> b along -y (downwards); its left (x right, y up) is +x
                a, b = xy(r, c), xy(r + 1, c)
                segs.append((a, b) if right else (b, a))
    return np.array(segs, dtype=np.float64).reshape(-1, 2, 3)


def edge_continuations(edges: np.ndarray) -> np.ndarray:
    """N x 2 bools: whether segment i of :func:`pattern_edges` continues straight, with the same black side, past its
    start a (column 0) and its end b (column 1)."""
    key = np.round(edges[:, :, :2] * 1e6).astype(np.int64)
    d = key[:, 1] - key[:, 0]
    starts = {(tuple(k[0]), tuple(dd)) for k, dd in zip(key, d)}
    ends = {(tuple(k[1]), tuple(dd)) for k, dd in zip(key, d)}
    return np.array(
        [[(tuple(k[0]), tuple(dd)) in ends, (tuple(k[1]), tuple(dd)) in starts] for k, dd in zip(key, d)]
    )


def pattern_edge_points(
    gray: np.ndarray,
    corners: np.ndarray,
    edges: np.ndarray,
    bits: int,
    marker_size: float,
    min_cell_px: float = 2.5,
    max_per_cell: int = 6,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Sub-pixel points (N x 2 px) on the cell boundaries ``edges`` (:func:`pattern_edges`) and the index of the
    boundary of each, found along the boundaries' normals as ``project`` (marker-plane N x 2 metres -> N x 2 px, e.g.
    a pose through a distorting camera) predicts them, or, without it, the corners' homography; None when the cells
    along the shortest side are narrower than ``min_cell_px`` or fewer than 12 points are found."""
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    sides = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    cell_px = float(np.mean(sides)) / bits
    if float(sides.min()) / bits < min_cell_px:  # cells too narrow along the shortest side
        return None
    g = gray if gray.dtype == np.float32 else gray.astype(np.float32)
    obj4 = square_object_points(marker_size)
    Hm = cv2.getPerspectiveTransform(obj4[:, :2].astype(np.float32), c.astype(np.float32)).astype(np.float64)

    def homography(XY: np.ndarray) -> np.ndarray:
        q = np.column_stack([XY, np.ones(len(XY))]) @ Hm.T
        return q[:, :2] / q[:, 2:3]

    img_of = project if project is not None else homography
    # profiles reach the centres of the two cells the boundary separates, where the intensity has settled: a step
    # edge integrated over pixels and interpolated bilinearly is not flat until up to 1.5 px from the edge
    reach = float(np.clip(0.5 * cell_px, 0.75, 3.0))
    # sample along each segment, stopping short of an end where the edge turns (blur bends the profile there);
    # where the same edge continues in the next cell, sample up to the end
    m = int(np.clip(0.8 * cell_px, 2, max_per_cell))
    margin = float(np.clip(1.5 / cell_px, 0.25, 0.45))
    cont = edge_continuations(edges)
    lo_f = np.where(cont[:, 0], 0.0, margin)
    hi_f = np.where(cont[:, 1], 1.0, 1.0 - margin)
    fr = lo_f[:, None] + (hi_f - lo_f)[:, None] * ((np.arange(m) + 0.5) / m)[None, :]  # S x m
    nst = int(np.ceil(2 * reach / 0.25))
    offs = np.linspace(-reach, reach, nst + 1)
    step = float(offs[1] - offs[0])
    S = len(edges)
    a_xy, b_xy = edges[:, 0, :2], edges[:, 1, :2]
    P = (a_xy[:, None, :] + fr[:, :, None] * (b_xy - a_xy)[:, None, :]).reshape(-1, 2)  # S*m marker points
    t_xy = np.repeat((b_xy - a_xy) / np.linalg.norm(b_xy - a_xy, axis=1, keepdims=True), m, axis=0)
    eps = 1e-4 * marker_size
    img3 = img_of(np.concatenate([P, P - eps * t_xy, P + eps * t_xy])).reshape(3, -1, 2)
    d = img3[2] - img3[1]  # the boundary's image direction at each sample (curved under distortion)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    nn = np.column_stack(
        [-d[:, 1], d[:, 0]]
    )  # image left of a -> b (y down): the white side (marker y up flips)
    base = img3[0].reshape(S, m, 2)
    prof_pts = base[:, :, None, :] + offs[None, None, :, None] * nn.reshape(S, m, 1, 2)  # S x m x O x 2
    flat = prof_pts.reshape(S * m, len(offs), 2).astype(np.float32)
    prof = cv2.remap(g, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lo, hi = prof[:, 0], prof[:, -1]
    mid = 0.5 * (lo + hi)
    above = prof >= mid[:, None]
    j = np.clip(np.argmax(above, axis=1), 1, len(offs) - 1)
    rows = np.arange(len(prof))
    ok = (hi - lo > 10.0) & above[rows, j] & ~above[rows, j - 1] & (above.sum(axis=1) == len(offs) - j)
    # the edge where a step of the same area would be (first moment): unlike the half-way crossing of the
    # interpolated profile, it does not depend on the edge's sub-pixel phase
    u = np.clip((prof - lo[:, None]) / np.maximum(hi - lo, 1e-6)[:, None], 0.0, 1.0)
    area = step * (u[:, 1:-1].sum(axis=1) + 0.5 * (u[:, 0] + u[:, -1]))
    s_off = offs[-1] - area
    found = base.reshape(-1, 2) + s_off[:, None] * nn
    seg = np.repeat(np.arange(S), m)
    if int(ok.sum()) < 12:
        return None
    return found[ok], seg[ok]


def refine_pose_by_pattern(
    points: np.ndarray,
    seg: np.ndarray,
    edges: np.ndarray,
    camera: CameraModel,
    rvec: np.ndarray,
    tvec: np.ndarray,
    iterations: int = 6,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Pose (rvec, tvec) refined from ``rvec``/``tvec`` by robust Gauss-Newton on the distances of the edge points
    (:func:`pattern_edge_points`) to their projected boundaries, with one more unknown: the apparent growth of
    the black cells (px). Returns (rvec, tvec, RMS point-to-line residual px) or None."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    f = float(camera.K[0, 0])
    und = cv2.undistortPoints(pts.reshape(-1, 1, 2), camera.K, camera.dist).reshape(-1, 2)
    seg = np.asarray(seg, dtype=np.intp)
    ends = edges[:, :, :3].reshape(-1, 3)  # the boundaries' end points, projected once per evaluation

    def residuals(X: np.ndarray) -> np.ndarray:
        """Residuals (k x N px) for k parameter vectors at once (the finite-difference Jacobian in one pass)."""
        R = np.stack([cv2.Rodrigues(x[:3])[0] for x in X])
        P = np.einsum("kij,nj->kni", R, ends) + X[:, None, 3:6]
        ab = (P[..., :2] / P[..., 2:3]).reshape(len(X), -1, 2, 2)
        dd = ab[:, :, 1] - ab[:, :, 0]
        nrm = (
            np.stack([-dd[..., 1], dd[..., 0]], axis=-1)
            / np.maximum(np.hypot(dd[..., 0], dd[..., 1]), 1e-12)[..., None]
        )
        off = np.sum(nrm * ab[:, :, 0], axis=-1)  # line: nrm . p = off
        return f * (np.sum(und[None] * nrm[:, seg], axis=-1) - off[:, seg]) - X[:, 6:7]

    # x: rvec, tvec, and the apparent growth of the black cells (px, towards white: blur, gamma, texture filtering)
    x = np.concatenate([np.asarray(rvec, float).reshape(3), np.asarray(tvec, float).reshape(3), [0.0]])
    w = np.ones(len(pts))
    for it in range(iterations):
        h = np.full(7, 1e-6)
        h[3:6] *= max(abs(x[5]), 1e-3)
        rr = residuals(np.vstack([x, x + np.diag(h)]))
        r = rr[0]
        J = ((rr[1:] - r) / h[:, None]).T
        if it >= 1:  # Huber weights after the first step
            scale = max(1.4826 * float(np.median(np.abs(r))), 0.05)
            w = np.minimum(1.0, 2.5 * scale / np.maximum(np.abs(r), 1e-12))
        Jw = J * w[:, None]
        try:
            step_x = np.linalg.solve(Jw.T @ J + 1e-9 * np.eye(7), -(Jw.T @ r))
        except np.linalg.LinAlgError:
            return None
        x = x + step_x
        if np.abs(step_x[:3]).max() < 1e-6:
            break
    r = residuals(x[None])[0]
    if not np.all(np.isfinite(x)):
        return None
    return x[:3].copy(), x[3:6].copy(), float(np.sqrt(np.mean(r**2)))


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


class ArucoDetector:
    """Detects markers of one dictionary; with a camera model and marker size, estimates their poses."""

    def __init__(self, config: ArucoConfig = ArucoConfig(), camera: CameraModel | None = None) -> None:
        self.config = config
        self.camera = camera
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = REFINEMENTS[config.refinement]
        params.cornerRefinementWinSize = int(config.subpix_window)
        params.cornerRefinementMaxIterations = int(config.subpix_max_iterations)
        params.cornerRefinementMinAccuracy = float(config.subpix_min_accuracy)
        params.detectInvertedMarker = bool(config.detect_inverted)
        params.minDistanceToBorder = int(config.min_distance_to_border)
        params.perspectiveRemovePixelPerCell = int(config.bit_pixels_per_cell)
        params.perspectiveRemoveIgnoredMarginPerCell = float(config.bit_cell_margin)
        self._detector = cv2.aruco.ArucoDetector(get_dictionary(config.dictionary), params)
        self._bits = marker_bits(config.dictionary) + 2
        self._object_points = (
            square_object_points(config.marker_size) if config.marker_size is not None else None
        )
        self._previous: dict[int, tuple[float | None, np.ndarray]] = {}  # id -> (t, R_cam_marker)
        self._pattern_edges: dict[int, np.ndarray] = {}  # id -> pattern_edges(...)
        self._white_grids: dict[int, np.ndarray] = {}  # id -> aruco_photometric.white_grid(...)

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
        corners_list, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return []
        out = []
        pattern = self.config.pose_points == "pattern" and self.can_estimate_pose
        g = gray.astype(np.float32) if (self.config.edge_refinement or pattern) else gray
        for c, mid in sorted(zip(corners_list, ids.reshape(-1)), key=lambda p: int(p[1])):
            corners = np.asarray(c, dtype=np.float64).reshape(4, 2)
            if self.config.edge_refinement:
                for _ in range(self.config.edge_iterations):
                    corners = refine_corners_by_edges(g, corners, self._bits, cam)
            _, min_side, skew = quad_shape(corners)
            if min_side < self.config.min_side_px or skew > self.config.max_skew_deg:
                continue
            det = self.from_corners(int(mid), corners, t)
            if pattern and det.has_pose:
                det = self._refine_by_pattern(g, det)
                if self.config.photometric:
                    det = self._refine_photometric(gray, det)
            out.append(det)
        return out

    def _refine_by_pattern(self, g: np.ndarray, det: MarkerDetection) -> MarkerDetection:
        """Both IPPE poses refined on the marker's cell edges (:func:`refine_pose_by_pattern`). A refinement that
        fails or turns its rotation further than ``_PATTERN_MAX_TURN_DEG`` (left its basin) keeps the IPPE pose.
        When the 4-corner errors did not decide (choice not decisive), the other solution wins if its edge residual
        is below ``_PATTERN_DECISIVE_RATIO`` times the chosen one's (choice "pattern"), or below
        ``_PATTERN_TRACKED_RATIO`` times when the chosen one is the one consistent with this id's previous pose."""
        edges = self._pattern_edges.get(det.id)
        if edges is None:
            edges = pattern_edges(self.config.dictionary, det.id, self.config.marker_size)
            self._pattern_edges[det.id] = edges
        cands = [
            PoseSolution(det.rvec, det.tvec, det.T_cam_marker, det.reprojection_error),
            *det.alternatives,
        ]
        gap = min((a.reprojection_error for a in det.alternatives), default=np.inf) - det.reprojection_error
        decisive = (
            det.choice == "error"
            and (det.ambiguity_ratio or 0.0) < self.config.decisive_ratio
            and gap > self.config.decisive_gap_px
        )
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

    def _refine_photometric(self, gray: np.ndarray, det: MarkerDetection) -> MarkerDetection:
        """The pose refined by :func:`perception.aruco_photometric.refine_pose_photometric` when the marker's cells
        are at most ``photometric_max_cell_px`` wide; kept only when the fit lowered its residual and moved the pose
        by less than ``_PHOTOMETRIC_MAX_TURN_DEG`` and 2 % of the distance (otherwise the pose stays)."""
        from perception.aruco_photometric import refine_pose_photometric, white_grid

        cell_px = float(np.mean(np.linalg.norm(np.roll(det.corners, -1, axis=0) - det.corners, axis=1)))
        if cell_px / self._bits > self.config.photometric_max_cell_px:
            return det
        grid = self._white_grids.get(det.id)
        if grid is None:
            grid = white_grid(generate_marker(self.config.dictionary, det.id, self._bits) < 128)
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
