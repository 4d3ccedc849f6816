"""Pose-based 2-D lidar SLAM: point-to-point ICP of each scan against a keyframe submap, seeded by odometry.

One :meth:`ScanMatchingSlam.process_scan` reads like the pipeline: predict the pose from wheel odometry, express
the scan in the base frame, register it (ICP) against the points of the last keyframes, accept the correction
if it is plausible (else keep the odometry prediction), insert a keyframe when the robot moved far enough, and
integrate the scan into the occupancy grid at the corrected pose. The correction is kept as ``T_map_odom``, so
the pose at any past time (a delayed camera image) is ``T_map_odom * odom(t)``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from perception.errors import PerceptionError
from perception.mapping import OccupancyGrid
from perception.pose_graph import PoseGraph


class SlamError(PerceptionError):
    """Bad SLAM input."""


# --- SE(2) helpers: poses are (x, y, yaw) tuples / arrays -----------------------------------------------------
def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def se2_matrix(pose) -> np.ndarray:
    x, y, t = (float(v) for v in pose)
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_from_matrix(T: np.ndarray) -> np.ndarray:
    return np.array([T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0])])


def se2_compose(a, b) -> np.ndarray:
    return se2_from_matrix(se2_matrix(a) @ se2_matrix(b))


def se2_inverse(a) -> np.ndarray:
    return se2_from_matrix(np.linalg.inv(se2_matrix(a)))


def se2_from_se3(T: np.ndarray) -> np.ndarray:
    """Planar part (x, y, yaw) of a 4 x 4 transform."""
    T = np.asarray(T, dtype=np.float64)
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])


def extrude(points: np.ndarray, heights=(-0.2, -0.1, 0.0, 0.1, 0.2)) -> np.ndarray:
    """N x 2 planar points as 5N x 3 points of vertical walls (a 3-D matcher's input: flat points have no
    surface normal in the plane)."""
    pts = np.asarray(points, dtype=np.float64)
    return np.concatenate([np.column_stack([pts, np.full(len(pts), z)]) for z in heights])


def se3_from_se2(pose, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = se2_matrix(pose)[:2, :2]
    T[0, 3], T[1, 3], T[2, 3] = float(pose[0]), float(pose[1]), z
    return T


# --- ICP ---------------------------------------------------------------------------------------------------------
class Degeneracy(NamedTuple):
    """Eigen-decomposition of a point-to-line Hessian J^T J (Zhang, Kaess & Singh 2016), with the rotation
    expressed as the arc (m) it moves a point at ``scale`` m (the RMS range of the scan), so that the three
    eigenvalues compare: each is the number of points with a unit normal along its direction (point-equivalents).
    Directions with an eigenvalue below the threshold are the ones the scan does not constrain."""

    eigenvalues: np.ndarray  # (3,), ascending
    directions: np.ndarray  # 3 x 3, column i: unit eigenvector of eigenvalue i in (x, y, scale * yaw)
    degenerate: np.ndarray  # (3,) bool: eigenvalue below the threshold
    scale: float  # m

    @property
    def n_degenerate(self) -> int:
        return int(self.degenerate.sum())


class IcpResult(NamedTuple):
    T: np.ndarray  # 3 x 3, maps source points into the target frame
    rmse: float  # of the inlier correspondences (m)
    inlier_fraction: float
    iterations: int
    converged: bool
    # point-to-line only: J^T J of the last iteration's inliers (per unit of lidar variance), for a pose change
    # (dx, dy, dyaw) in target-frame axes about the matched pose's position; None for point-to-point
    information: np.ndarray | None = None
    degeneracy: Degeneracy | None = None


def _kabsch_2d(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    ms, md = src.mean(0), dst.mean(0)
    H = (src - ms).T @ (dst - md)
    U, _, Vt = np.linalg.svd(H)
    R = Vt.T @ U.T
    if np.linalg.det(R) < 0:
        Vt[1] *= -1
        R = Vt.T @ U.T
    T = np.eye(3)
    T[:2, :2] = R
    T[:2, 2] = md - R @ ms
    return T


def point_to_line_system(
    src: np.ndarray, dst: np.ndarray, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J, J^T r) of sum (n . (R p + t - q))^2 linearised at the identity, for (dx, dy, dtheta)."""
    a = normals[:, 1] * src[:, 0] - normals[:, 0] * src[:, 1]  # d/dtheta of n . (R p) at theta = 0
    J = np.stack([normals[:, 0], normals[:, 1], a], axis=1)
    r = np.einsum("ij,ij->i", normals, dst - src)
    return J.T @ J, J.T @ r


def degeneracy(H: np.ndarray, threshold: float, scale: float) -> Degeneracy:
    """The directions of a point-to-line Hessian ``H`` (for (dx, dy, dtheta)) with fewer than ``threshold``
    point-equivalents of information; ``scale`` (m) turns the rotation into an arc length."""
    D = np.diag([1.0, 1.0, 1.0 / max(scale, 1e-6)])
    lam, V = np.linalg.eigh(D @ H @ D)
    return Degeneracy(lam, V, lam < threshold, float(scale))


def _remap_degenerate(delta: np.ndarray, e: np.ndarray, deg: Degeneracy) -> np.ndarray:
    """Solution remapping: the components of ``delta`` along the degenerate directions replaced by the prior's
    (the step ``-e`` that goes back to the odometry prediction); the constrained ones kept."""
    D = np.array([1.0, 1.0, deg.scale])  # (x, y, yaw) -> (x, y, scale * yaw)
    x, prior = delta * D, -np.asarray(e) * D
    for i in np.flatnonzero(deg.degenerate):
        v = deg.directions[:, i]
        x = x + v * (v @ prior - v @ x)
    return x / D


def _point_to_line_step(
    src: np.ndarray,
    dst: np.ndarray,
    normals: np.ndarray,
    prior: tuple[float, np.ndarray] | None = None,
    degeneracy_threshold: float = 0.0,
    remap: bool = True,
) -> tuple[np.ndarray, np.ndarray, Degeneracy | None]:
    """Linearised least squares for (dx, dy, dtheta) minimising sum (n . (R p + t - q))^2; returns the step (3 x 3),
    the scan's J^T J and, with ``degeneracy_threshold`` > 0, its degeneracy.

    With ``prior`` = (weight, e): plus weight * |delta + e|^2, a pull of the pose towards a prediction that lies
    at -e from the current estimate (coordinates centred on the robot, so delta is the pose change itself).
    With ``degeneracy_threshold`` > 0 and ``remap`` the step along the directions the scan does not constrain is
    the prior's (the prediction's), whatever the weight."""
    H_scan, g = point_to_line_system(src, dst, normals)
    H = H_scan + 1e-9 * np.eye(3)
    e = np.zeros(3) if prior is None else np.asarray(prior[1], dtype=np.float64)
    if prior is not None:
        H = H + prior[0] * np.eye(3)
        g = g - prior[0] * e
    delta = np.linalg.solve(H, g)
    deg = None
    if degeneracy_threshold > 0:
        deg = degeneracy(H_scan, degeneracy_threshold, float(np.sqrt(np.mean(np.sum(src**2, axis=1)))))
        if remap and deg.degenerate.any():
            delta = _remap_degenerate(delta, e, deg)
    dx, dy, th = delta
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, dx], [s, c, dy], [0.0, 0.0, 1.0]]), H_scan, deg


def estimate_normals(points: np.ndarray, tree: cKDTree, k: int = 6) -> np.ndarray:
    """Unit normals of 2-D points from the PCA of their ``k`` nearest neighbours."""
    k = min(k, len(points))
    _, idx = tree.query(points, k=k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    return vecs[:, :, 0]  # eigenvector of the smallest eigenvalue


def orient_normals(points: np.ndarray, normals: np.ndarray, views: np.ndarray) -> np.ndarray:
    """``normals`` flipped to point towards ``views`` (N x 2: where each point was seen from), the side of the
    surface the lidar saw: the two faces of a thin wall then have opposite normals."""
    flip = np.einsum("ij,ij->i", normals, views - points) < 0
    return np.where(flip[:, None], -normals, normals)


def _prior_offset(T: np.ndarray, init: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of the current estimate ``T`` minus the prediction ``init`` (the prior's e)."""
    e = np.array([T[0, 2] - init[0, 2], T[1, 2] - init[1, 2], 0.0])
    e[2] = float(wrap_angle(np.arctan2(T[1, 0], T[0, 0]) - np.arctan2(init[1, 0], init[0, 0])))
    return e


def icp_2d(
    source: np.ndarray,
    target_tree: cKDTree,
    target: np.ndarray,
    init: np.ndarray | None = None,
    max_correspondence: float = 0.3,
    min_correspondence: float = 0.08,
    max_iterations: int = 30,
    tolerance: float = 1e-5,
    target_normals: np.ndarray | None = None,
    prior_weight: float = 0.0,
    degeneracy_threshold: float = 0.0,
    remap_degenerate: bool = True,
    oriented_normals: bool = False,
) -> IcpResult:
    """ICP of N x 2 ``source`` onto ``target``; the gate shrinks from max to min correspondence.

    Point-to-point (Kabsch step) by default; point-to-line when ``target_normals`` are given (Censi's PL-ICP
    metric, much less biased on sparse wall samples). ``prior_weight`` > 0 (point-to-line only) keeps the pose
    near ``init`` where the scan does not constrain it (a corridor along its axis): the weight is
    (lidar noise / prior standard deviation)^2 per unit of the summed squared residuals.
    ``degeneracy_threshold`` > 0 (point-to-line only): the directions with fewer point-equivalents of
    information than that (see :class:`Degeneracy`) are found (``IcpResult.degeneracy``) and, with
    ``remap_degenerate``, taken from ``init`` alone (solution remapping).
    ``oriented_normals`` (point-to-line only): the target normals point to the side their surface was seen from
    (:func:`orient_normals`), and a correspondence whose normal faces away from the source's origin (the sensor,
    at the current estimate) is dropped: the scan cannot see that face (the far side of a thin wall)."""
    T = np.eye(3) if init is None else np.asarray(init, dtype=np.float64).copy()
    T0 = T.copy()
    src = np.asarray(source, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2 or len(src) < 3:
        raise SlamError(f"icp_2d: source must be N x 2 with N >= 3, got {src.shape}")
    gate = max_correspondence
    rmse, frac, converged, it = np.inf, 0.0, False, 0
    info, deg = None, None
    for it in range(1, max_iterations + 1):  # noqa: B007
        moved = src @ T[:2, :2].T + T[:2, 2]
        d, idx = target_tree.query(moved, distance_upper_bound=gate)
        ok = np.isfinite(d)
        if oriented_normals and target_normals is not None:
            i = np.flatnonzero(ok)
            ok[i] = np.einsum("ij,ij->i", target_normals[idx[i]], T[:2, 2] - target[idx[i]]) > 0
        frac = float(ok.mean())
        if ok.sum() < 3:
            break
        if target_normals is None:
            dT = _kabsch_2d(moved[ok], target[idx[ok]])
            rmse = float(np.sqrt(np.mean(d[ok] ** 2)))
        else:
            n = target_normals[idx[ok]]
            c = T[:2, 2].copy()  # centre on the robot: the increment is then the pose change itself
            prior = None
            if (prior_weight > 0 and init is not None) or degeneracy_threshold > 0:
                prior = (prior_weight if init is not None else 0.0, _prior_offset(T, T0))
            dl, info, deg = _point_to_line_step(
                moved[ok] - c, target[idx[ok]] - c, n, prior, degeneracy_threshold, remap_degenerate
            )
            dT = dl.copy()
            dT[:2, 2] = dl[:2, 2] + c - dl[:2, :2] @ c  # back to map coordinates
            rmse = float(np.sqrt(np.mean(np.einsum("ij,ij->i", n, target[idx[ok]] - moved[ok]) ** 2)))
        T = dT @ T
        step = np.hypot(dT[0, 2], dT[1, 2]) + abs(np.arctan2(dT[1, 0], dT[0, 0]))
        gate = max(min_correspondence, 0.7 * gate)
        if step < tolerance and gate <= min_correspondence:
            converged = True
            break
    return IcpResult(T, rmse, frac, it, converged, info, deg)


# --- SLAM -------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SlamConfig:
    keyframe_distance: float = (
        0.3  # m travelled before a new keyframe (slam_toolbox minimum_travel_distance 0.5)
    )
    keyframe_angle: float = np.radians(
        20.0
    )  # rad turned before a new keyframe (slam_toolbox minimum_travel_heading)
    # Registration target: the points of all keyframes, one per voxel, the earliest observation of a voxel kept
    # (so that revisited places are matched against the map as first seen, which bounds the drift), limited to
    # ``submap_radius`` around the predicted pose. ``submap_keyframes`` > 0 uses only the last that many instead.
    submap_keyframes: int = 0
    # "point_to_point" (Besl & McKay) or "point_to_line" (Censi 2008); point-to-point against 5 cm map samples
    # leaves ~0.5 deg of yaw noise per match, which the map then inherits, so point-to-line is the default
    metric: str = "point_to_line"
    # the per-scan matcher: "icp" (this module's, with the prior, degeneracy and slip handling above) or
    # "small_gicp" (the library's GICP, MIT, on the scan and submap extruded to 3-D walls, seeded by the same
    # prediction and judged by the same gates): the anchor for benchmarks/mission_success.py. The keyframe matches
    # of the loop closure use this module's ICP either way.
    matcher: str = "icp"
    # odometry prior of the point-to-line solve, (lidar noise 0.01 m / prediction std)^2: the prediction (last
    # correction + one scan of wheel odometry) is good to ~1.5 mm, and the prior holds the pose where the scan is
    # degenerate (a corridor along its axis, where sampled walls otherwise pull it back to the keyframe). 0: off.
    prior_weight: float = 50.0
    submap_radius: float = 9.0  # m, lidar range 8 m plus the motion between scans
    voxel: float = 0.05  # m, downsampling of the submap (grid resolution)
    max_correspondence: float = 0.3  # m, initial ICP gate (covers odometry error between scans)
    min_correspondence: float = 0.08  # m, final ICP gate
    max_iterations: int = 30
    min_points: int = 30  # fewer valid returns: skip matching, use odometry
    min_inlier_fraction: float = 0.5  # of scan points within the final gate to accept the match
    max_correction_translation: float = 0.25  # m, reject corrections larger than this w.r.t. odometry
    max_correction_rotation: float = np.radians(10.0)
    # wheel slip (see ScanMatchingSlam._register): a correction beyond these (the prediction is good to ~1.5 mm
    # and ~0.1 deg a scan without slip) re-solves with the weaker prior; a rejected match is retried from the
    # prediction turned by these offsets (rad), accepting up to slip_max_rotation (rad) of correction
    slip_rotation: float = np.radians(1.0)
    slip_translation: float = 0.03
    slip_prior_weight: float = 2.0
    slip_yaw_offsets: tuple[float, ...] = tuple(np.radians([-6.0, 6.0, -12.0, 12.0]).tolist())
    slip_max_rotation: float = np.radians(20.0)
    min_range: float = 0.15  # m, returns closer than this are the robot itself
    # point-to-line matches against normals oriented to the side they were seen from, dropping correspondences
    # whose surface faces away from the lidar: a 10 cm wall's far face, in the map from the other corridor, is
    # within the final gate of the near face's first returns after a fraction of a degree at 4-6 m, and pulled
    # the heading while turning round a wall end in the mazes (docs/slam.md)
    reject_back_faces: bool = True
    # Degeneracy-aware matching (Zhang, Kaess & Singh 2016, solution remapping): the directions of a match's
    # point-to-line Hessian with fewer point-equivalents of information than this (rotation as arc length at the
    # scan's RMS range) are unconstrained: the keyframe matches of the pose graph take them from the odometry
    # prediction and their edges carry no information along them (so a loop closure moves the keyframes where
    # the scans did not fix them). A scan along a featureless corridor has ~5 along the axis (normal noise
    # alone), a room 70 or more in every direction; 15 still counts a door jamb or two as unconstrained. 0: off.
    degeneracy_threshold: float = 15.0
    # remap the per-scan match too (the pose the robot uses). Off by default: benchmarks/slam_drift.py measured
    # it ~5x worse online in a 30 m corridor with alcoves (mean error 3.9 vs 0.8 cm: their weak constraints are
    # right, the 1 %-off odometry is not) for 20 % better in a ring corridor (5.6 vs 7.1 cm); the odometry prior
    # (prior_weight) already holds such scans
    degeneracy_remap: bool = False
    # Loop closure: every keyframe is matched against the keyframes before it (the sequential edge's information;
    # its relative pose is the keyframes' own, see ScanMatchingSlam._sequential_edge) and against
    # earlier keyframes near its pose but far along the path (the loop edges, kept if the fit verifies); the
    # keyframe pose graph is optimised with GTSAM, and the submap and the grid are rebuilt from the corrected
    # keyframes (the grid from every scan, stored with its pose relative to its keyframe).
    loop_closure: bool = True
    loop_search_radius: float = 1.5  # m between the poses: drift larger than this is not looked for
    loop_min_path: float = 5.0  # m of path between the two keyframes (nearer ones are the local map's)
    loop_local_keyframes: int = 4  # keyframes each side of a candidate (before a new keyframe) in its submap
    loop_max_correspondence: float = (
        0.5  # m, initial gate of the verification ICP (the drift it can take back)
    )
    loop_min_inlier_fraction: float = (
        0.7  # of the scan's points within the final gate (the place is the same)
    )
    loop_max_rmse: float = 0.03  # m, point-to-line RMS of the fit (lidar noise 0.01 m)
    # information of a match edge: J^T J / sigma^2, sigma inflated from the lidar's 0.01 m because the residuals
    # of neighbouring points on a wall are correlated (the map's own sampling), not independent
    loop_match_sigma: float = 0.05
    # the sequential edge also carries the odometry's information (what holds it where the match is degenerate):
    # standard deviations per metre travelled (Kobuki-like odometry: ~1-2 % of distance, ~1 deg per metre)
    odom_sigma_per_m: float = 0.02
    odom_yaw_sigma_per_m: float = np.radians(1.0)
    odom_sigma_floor: float = 0.005  # m / rad, added: an edge of no travel is not exact
    # a keyframe that moves less than this (m, or rad) in the optimisation does not move (no rebuild for noise)
    loop_apply_threshold: float = 0.01
    # Cauchy kernel on the loop edges, in standard deviations of their noise (0: plain Gaussian). A verified
    # edge's residual before the optimisation is the drift itself, tens of standard deviations: a small scale
    # would discount exactly the closures that matter
    loop_robust_scale: float = 0.0


class SlamUpdate(NamedTuple):
    t: float
    pose: np.ndarray  # (x, y, yaw) of the base in the map frame
    odom_pose: np.ndarray
    matched: bool
    rmse: float
    keyframe: bool
    degenerate: int = 0  # unconstrained directions of the scan match (SlamConfig.degeneracy_threshold)
    loop_closed: bool = False  # a loop closure moved the keyframes (and the pose) at this scan


class Keyframe(NamedTuple):
    t: float
    pose: np.ndarray
    points_map: np.ndarray  # N x 2
    points_base: np.ndarray | None = None  # N x 2, the same points in the base frame (moved with the pose)


class LoopClosure(NamedTuple):
    t: float
    old: int  # index of the earlier keyframe
    new: int  # index of the keyframe that revisited it
    relative: np.ndarray  # verified pose of the new keyframe in the frame of the old one
    rmse: float


class _StoredScan(NamedTuple):
    """One scan as the grid needs it again after a correction: its pose relative to its keyframe."""

    keyframe: int  # index into keyframes (-1: before the first keyframe, ``relative`` is in the map frame)
    relative: np.ndarray  # (x, y, yaw) of the base in the keyframe's frame
    angles: np.ndarray  # float32
    ranges: np.ndarray  # float32
    range_max: float
    range_min: float
    lidar: np.ndarray  # (x, y, yaw) of the lidar in the base frame


def _voxel_down(points: np.ndarray, voxel: float) -> np.ndarray:
    if len(points) == 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def _points_and_views(keyframes, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The keyframes' points, one per voxel (the earliest observation kept), and where each was seen from."""
    pts = [_voxel_down(k.points_map, voxel) for k in keyframes]
    views = np.concatenate(
        [np.broadcast_to(k.pose[:2], (len(p), 2)) for k, p in zip(keyframes, pts, strict=True)]
    )
    pts = np.concatenate(pts)
    _, first = np.unique(np.floor(pts / voxel).astype(np.int64), axis=0, return_index=True)
    first = np.sort(first)
    return pts[first], views[first]


def _transform(points: np.ndarray, pose) -> np.ndarray:
    return points @ se2_matrix(pose)[:2, :2].T + np.asarray(pose, dtype=np.float64)[:2]


def match_information(res: IcpResult, pose, sigma: float) -> np.ndarray:
    """Information (3 x 3) of the pose a point-to-line match ``res`` found, in the body frame of ``pose`` (the
    tangent space of GTSAM's Pose2): J^T J / sigma^2 with the degenerate directions' information removed (they
    came from the initial guess, not from the scan)."""
    H = np.asarray(res.information, dtype=np.float64)
    deg = res.degeneracy
    if deg is not None and deg.degenerate.any():
        D = np.array([1.0, 1.0, 1.0 / max(deg.scale, 1e-6)])
        Hs = H * D[:, None] * D[None, :]
        for i in np.flatnonzero(deg.degenerate):
            v = deg.directions[:, i]
            Hs = Hs - (v @ Hs @ v) * np.outer(v, v)
        H = Hs / D[:, None] / D[None, :]
    A = np.eye(3)
    A[:2, :2] = se2_matrix(pose)[:2, :2]  # body -> map axes
    return A.T @ H @ A / sigma**2 + 1e-6 * np.eye(3)


class ScanMatchingSlam:
    """Scan-to-submap ICP SLAM that also maintains an occupancy grid from the corrected poses; with
    ``SlamConfig.loop_closure`` a keyframe pose graph (GTSAM) takes the drift back when a place is revisited."""

    def __init__(
        self,
        config: SlamConfig | None = None,
        grid: OccupancyGrid | None = None,
        initial_pose=(0.0, 0.0, 0.0),
    ):
        """``initial_pose``: the map-frame pose at the first odometry reading; None: the map frame is the
        odometry frame."""
        self.config = config or SlamConfig()
        self.grid = grid
        self.initial_pose = None if initial_pose is None else np.asarray(initial_pose, dtype=np.float64)
        self.T_map_odom: np.ndarray | None = None
        self.keyframes: list[Keyframe] = []
        self.history: list[SlamUpdate] = []
        self._odom_t: list[float] = []
        self._odom: list[np.ndarray] = []
        self._tree: cKDTree | None = None
        self._target: np.ndarray | None = None
        self._map_points = np.zeros((0, 2))
        self._map_views = np.zeros((0, 2))  # where each map point was seen from (its keyframe's position)
        self._normals: np.ndarray | None = None
        if self.config.metric not in ("point_to_point", "point_to_line"):
            raise SlamError(
                f"SlamConfig.metric must be point_to_point or point_to_line, got {self.config.metric!r}"
            )
        if self.config.matcher not in ("icp", "small_gicp"):
            raise SlamError(f"slam.matcher must be icp or small_gicp, got {self.config.matcher!r}")
        self._gicp_target = None  # the submap preprocessed for small_gicp (matcher "small_gicp")
        self._voxels: set[tuple[int, int]] = set()
        #: the keyframe pose graph (None without loop closure), its verified loop edges and the optimisations
        #: that moved the keyframes
        self.graph = (
            PoseGraph(robust_scale=self.config.loop_robust_scale) if self.config.loop_closure else None
        )
        self.loop_closures: list[LoopClosure] = []
        self.corrections = 0
        self.slip_matches = 0  # matches solved again with the weaker prior (the odometry off: slip)
        self.slip_recoveries = 0  # rejected matches recovered from a turned start
        self._path: list[float] = []  # path length (m) at each keyframe
        self._scans: list[_StoredScan] = []

    # --- odometry history ------------------------------------------------------------------------------------
    def add_odometry(self, t: float, pose) -> None:
        """Record a wheel-odometry pose (x, y, yaw in the odometry frame) at time ``t``."""
        if self._odom_t and t < self._odom_t[-1]:
            raise SlamError(f"odometry time went backwards: {t} after {self._odom_t[-1]}")
        self._odom_t.append(float(t))
        self._odom.append(np.asarray(pose, dtype=np.float64))
        if self.T_map_odom is None:
            if self.initial_pose is None:
                self.T_map_odom = np.zeros(3)
            else:
                self.T_map_odom = se2_compose(self.initial_pose, se2_inverse(self._odom[-1]))

    def odom_at(self, t: float) -> np.ndarray:
        if not self._odom_t:
            raise SlamError("no odometry recorded yet")
        i = bisect.bisect_left(self._odom_t, t)
        if i <= 0:
            return self._odom[0].copy()
        if i >= len(self._odom_t):
            return self._odom[-1].copy()
        t0, t1 = self._odom_t[i - 1], self._odom_t[i]
        a = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        p0, p1 = self._odom[i - 1], self._odom[i]
        yaw = p0[2] + a * float(wrap_angle(p1[2] - p0[2]))
        return np.array([p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), yaw])

    def pose_at(self, t: float) -> np.ndarray:
        """Map-frame pose at time ``t`` (odometry at ``t`` corrected by the latest scan match)."""
        return se2_compose(self.T_map_odom, self.odom_at(t))

    @property
    def pose(self) -> np.ndarray:
        """Latest map-frame pose of the base."""
        if not self._odom:
            return np.zeros(3) if self.initial_pose is None else self.initial_pose.copy()
        return se2_compose(self.T_map_odom, self._odom[-1])

    # --- scans -----------------------------------------------------------------------------------------------
    def scan_points_base(self, angles, ranges, range_max: float, T_base_lidar: np.ndarray) -> np.ndarray:
        angles = np.asarray(angles, dtype=np.float64)
        ranges = np.asarray(ranges, dtype=np.float64)
        ok = np.isfinite(ranges) & (ranges < range_max) & (ranges > self.config.min_range)
        pl = np.stack([ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])], axis=1)
        bl = se2_from_se3(T_base_lidar)
        return pl @ se2_matrix(bl)[:2, :2].T + bl[:2]

    def process_scan(
        self, t: float, angles, ranges, range_max: float, T_base_lidar: np.ndarray, range_min: float = 0.0
    ) -> SlamUpdate:
        """Register one lidar scan taken at time ``t``; returns the corrected pose."""
        c = self.config
        if self.T_map_odom is None:
            raise SlamError("process_scan before any odometry: call add_odometry first")
        odom = self.odom_at(t)
        predicted = se2_compose(self.T_map_odom, odom)  # 1. predict from wheel odometry
        pts = self.scan_points_base(angles, ranges, range_max, T_base_lidar)  # 2. scan in the base frame
        pts = _voxel_down(pts, c.voxel)
        pose, matched, rmse, n_deg = self._register(pts, predicted, odom)  # 3-4. register, accept
        is_kf = self._need_keyframe(pose) and len(pts) >= c.min_points
        closed = False
        if is_kf:  # 5. keyframe (and loop closure: may move the keyframes and the pose)
            closed = self._add_keyframe(float(t), pose, pts)
            pose = se2_compose(self.T_map_odom, odom)
        if self.grid is not None:  # 6. map from the corrected pose
            lidar = se2_from_se3(T_base_lidar)
            self.grid.integrate_scan(se2_compose(pose, lidar), angles, ranges, range_max, range_min)
            if self.graph is not None:
                self._store_scan(pose, angles, ranges, range_max, range_min, lidar)
        upd = SlamUpdate(float(t), pose.copy(), odom, matched, rmse, is_kf, n_deg, closed)
        self.history.append(upd)
        return upd

    def _register(self, pts: np.ndarray, predicted: np.ndarray, odom: np.ndarray):
        """ICP of the scan against the submap from the prediction; (pose, matched, rmse, degenerate directions).
        An accepted match updates ``T_map_odom``.

        Wheel slip (the odometry off by degrees within one scan) is handled in two ways. A match whose correction
        of the prediction is larger than the odometry's noise (``slip_rotation``, ``slip_translation``) is solved
        again with the weaker prior ``slip_prior_weight`` from where it ended (the full prior held back about a
        tenth of a 7-degree slip error, every scan of the burst). A rejected match is tried again from the
        prediction turned by each of ``slip_yaw_offsets`` (the match from a slip's wrong heading falls short of the
        inlier gate), accepting up to ``slip_max_rotation`` of correction; the best fit that passes is taken."""
        c = self.config
        if self._tree is None or len(pts) < c.min_points:
            return predicted, False, float("nan"), 0
        res, cand, ok = self._match(
            pts, se2_matrix(predicted), predicted, c.prior_weight, c.max_correction_rotation
        )
        if ok and c.slip_prior_weight < c.prior_weight:
            corr = se2_compose(se2_inverse(predicted), cand)
            if abs(corr[2]) > c.slip_rotation or np.hypot(corr[0], corr[1]) > c.slip_translation:
                res2, cand2, ok2 = self._match(
                    pts, res.T, predicted, c.slip_prior_weight, c.max_correction_rotation
                )
                if ok2:
                    res, cand = res2, cand2
                    self.slip_matches += 1
        if not ok and c.slip_yaw_offsets:
            best = None
            for off in c.slip_yaw_offsets:
                start = predicted + np.array([0.0, 0.0, off])
                r2, cand2, ok2 = self._match(
                    pts, se2_matrix(start), predicted, c.slip_prior_weight, c.slip_max_rotation
                )
                if ok2 and (
                    best is None or (r2.inlier_fraction, -r2.rmse) > (best[0].inlier_fraction, -best[0].rmse)
                ):
                    best = (r2, cand2)
            if best is not None:
                (res, cand), ok = best, True
                self.slip_recoveries += 1
        n_deg = res.degeneracy.n_degenerate if res.degeneracy is not None else 0
        if ok:
            self.T_map_odom = se2_compose(cand, se2_inverse(odom))
            return cand, True, res.rmse, n_deg
        return predicted, False, float("nan"), n_deg

    def _match(self, pts, init: np.ndarray, predicted: np.ndarray, prior_weight: float, max_rotation: float):
        """One ICP from ``init`` (its prior centred there); (result, pose, accepted): the correction of
        ``predicted`` within the gates and enough inliers."""
        c = self.config
        if c.matcher == "small_gicp":
            res = self._match_small_gicp(pts, init)
        else:
            res = icp_2d(
                pts,
                self._tree,
                self._target,
                init=init,
                max_correspondence=c.max_correspondence,
                min_correspondence=c.min_correspondence,
                max_iterations=c.max_iterations,
                target_normals=self._normals,
                prior_weight=prior_weight,
                degeneracy_threshold=c.degeneracy_threshold if c.metric == "point_to_line" else 0.0,
                remap_degenerate=c.degeneracy_remap,
                oriented_normals=c.reject_back_faces and c.metric == "point_to_line",
            )
        cand = se2_from_matrix(res.T)
        corr = se2_compose(se2_inverse(predicted), cand)  # accept only plausible corrections
        ok = (
            (res.converged or c.matcher != "small_gicp")  # the library's own verdict counts too
            and res.inlier_fraction >= c.min_inlier_fraction
            and np.hypot(corr[0], corr[1]) <= c.max_correction_translation
            and abs(corr[2]) <= max_rotation
        )
        return res, cand, bool(ok)

    def _match_small_gicp(self, pts: np.ndarray, init: np.ndarray) -> IcpResult:
        """small_gicp's GICP of the scan onto the submap, both extruded to 3-D walls; its planar part."""
        import small_gicp

        c = self.config
        if self._gicp_target is None:
            self._gicp_target = small_gicp.preprocess_points(
                extrude(self._target), downsampling_resolution=c.voxel, num_neighbors=10
            )
        source, _ = small_gicp.preprocess_points(
            extrude(pts), downsampling_resolution=c.voxel, num_neighbors=10
        )
        target, tree = self._gicp_target
        res = small_gicp.align(
            target,
            source,
            tree,
            init_T_target_source=se3_from_se2(se2_from_matrix(init)),
            registration_type="GICP",
            max_correspondence_distance=c.max_correspondence,
            num_threads=1,
            max_iterations=c.max_iterations,
        )
        n = max(source.size(), 1)
        rmse = float(np.sqrt(2.0 * res.error / max(res.num_inliers, 1)))  # error: half the summed squares
        T = se2_matrix(se2_from_se3(res.T_target_source))
        return IcpResult(T, rmse, res.num_inliers / n, int(res.iterations), bool(res.converged))

    def _need_keyframe(self, pose: np.ndarray) -> bool:
        if not self.keyframes:
            return True
        last = self.keyframes[-1].pose
        d = np.hypot(pose[0] - last[0], pose[1] - last[1])
        return (
            d >= self.config.keyframe_distance
            or abs(wrap_angle(pose[2] - last[2])) >= self.config.keyframe_angle
        )

    # --- keyframes and the submap ----------------------------------------------------------------------------
    def _add_keyframe(self, t: float, pose: np.ndarray, pts: np.ndarray) -> bool:
        """Append a keyframe; with loop closure, add it to the pose graph. True if a closure moved the keyframes
        (the submap is then rebuilt whole, and the grid)."""
        if self.keyframes:
            prev = self.keyframes[-1].pose
            self._path.append(self._path[-1] + float(np.hypot(pose[0] - prev[0], pose[1] - prev[1])))
        else:
            self._path.append(0.0)
        self.keyframes.append(Keyframe(t, pose.copy(), _transform(pts, pose), pts))
        if self.graph is not None and self._update_graph(t):
            return True
        self._add_to_map(self.keyframes[-1])
        self._set_target(pose)
        return False

    def _add_to_map(self, kf: Keyframe) -> None:
        if self.config.submap_keyframes > 0:
            return
        # add the new keyframe's points only where the map has no point yet
        new = _voxel_down(kf.points_map, self.config.voxel)
        keys = [tuple(k) for k in np.floor(new / self.config.voxel).astype(np.int64)]
        fresh = [i for i, k in enumerate(keys) if k not in self._voxels]
        self._voxels.update(keys[i] for i in fresh)
        self._map_points = np.concatenate([self._map_points, new[fresh]])
        self._map_views = np.concatenate([self._map_views, np.broadcast_to(kf.pose[:2], (len(fresh), 2))])

    def _set_target(self, pose: np.ndarray) -> None:
        if self.config.submap_keyframes > 0:
            kfs = self.keyframes[-self.config.submap_keyframes :]
            self._map_points, self._map_views = _points_and_views(kfs, self.config.voxel)
        near = np.hypot(*(self._map_points - pose[:2]).T) <= self.config.submap_radius
        self._target = self._map_points[near]
        self._tree = cKDTree(self._target)
        self._gicp_target = None
        self._normals = None
        if self.config.metric == "point_to_line":
            self._normals = estimate_normals(self._target, self._tree)
            if self.config.reject_back_faces:
                self._normals = orient_normals(self._target, self._normals, self._map_views[near])

    def _rebuild_map(self) -> None:
        """The submap from all keyframes at their current poses, the earliest observation of each voxel kept."""
        if self.config.submap_keyframes > 0:
            return
        self._map_points, self._map_views = _points_and_views(self.keyframes, self.config.voxel)
        self._voxels = {tuple(k) for k in np.floor(self._map_points / self.config.voxel).astype(np.int64)}

    # --- loop closure ----------------------------------------------------------------------------------------
    def _update_graph(self, t: float) -> bool:
        k = self.graph.add_node()
        if k == 0:
            return False
        self._sequential_edge(k)
        loop = self._loop_edge(t, k)
        return loop and self._optimise()

    def _keyframe_submap(self, indices) -> tuple[np.ndarray, cKDTree, np.ndarray]:
        pts = _voxel_down(np.concatenate([self.keyframes[i].points_map for i in indices]), self.config.voxel)
        tree = cKDTree(pts)
        return pts, tree, estimate_normals(pts, tree)

    def _match_keyframe(self, k: int, indices, max_correspondence: float) -> IcpResult | None:
        """Point-to-line ICP of keyframe ``k``'s scan against the keyframes ``indices`` from its current pose."""
        c = self.config
        pts, tree, normals = self._keyframe_submap(indices)
        if len(pts) < c.min_points:
            return None
        return icp_2d(
            self.keyframes[k].points_base,
            tree,
            pts,
            init=se2_matrix(self.keyframes[k].pose),
            max_correspondence=max_correspondence,
            min_correspondence=c.min_correspondence,
            max_iterations=c.max_iterations,
            target_normals=normals,
            prior_weight=c.prior_weight if c.degeneracy_threshold <= 0 else 0.0,
            degeneracy_threshold=c.degeneracy_threshold,
        )

    def _sequential_edge(self, k: int) -> None:
        """Edge k-1 -> k: the relative pose of the two keyframes as the front end placed them (each matched
        against the whole map), with the information of keyframe k's match against the keyframes just before it
        (along the directions that match constrains) plus the odometry's.

        The relative pose is not the local match's own: composed along the path, matches against only the few
        keyframes before each drifted 2-6 cm from the first keyframe while the keyframes, matched against the map
        as first seen, stayed within 1 cm, and the first loop edge then pulled the map onto that chain (an office
        and a maze ended 9.4 / 9.5 cm off with loop closure, 0.4 / 1.3 cm without; docs/slam.md). So the graph
        moves the keyframes only as far as its loop edges disagree with them."""
        c = self.config
        prev = self.keyframes[k - 1].pose
        res = self._match_keyframe(k, range(max(0, k - c.loop_local_keyframes), k), c.max_correspondence)
        pose_k = self.keyframes[k].pose
        d = float(np.hypot(*(pose_k[:2] - prev[:2])))
        s_t, s_r = (
            c.odom_sigma_floor + c.odom_sigma_per_m * d,
            c.odom_sigma_floor + c.odom_yaw_sigma_per_m * d,
        )
        info = np.diag([s_t**-2, s_t**-2, s_r**-2])
        if res is not None and res.information is not None and res.inlier_fraction >= c.min_inlier_fraction:
            matched = se2_from_matrix(res.T)
            corr = se2_compose(se2_inverse(pose_k), matched)
            if np.hypot(corr[0], corr[1]) <= c.max_correction_translation:
                info = info + match_information(res, pose_k, c.loop_match_sigma)
        self.graph.add_edge(k - 1, k, se2_compose(se2_inverse(prev), pose_k), info)

    def _loop_candidates(self, k: int) -> np.ndarray:
        """Earlier keyframes near keyframe k's pose but at least ``loop_min_path`` behind it, nearest first."""
        c = self.config
        path = np.asarray(self._path)
        far = np.flatnonzero(path[k] - path[:k] >= c.loop_min_path)
        if len(far) == 0:
            return far
        poses = np.array([self.keyframes[i].pose[:2] for i in far])
        d = np.hypot(*(poses - self.keyframes[k].pose[:2]).T)
        near = d <= c.loop_search_radius
        return far[near][np.argsort(d[near])]

    def _loop_edge(self, t: float, k: int) -> bool:
        """Verify the nearest candidate by a scan match against its neighbourhood; add the loop edge if it fits."""
        c = self.config
        cand = self._loop_candidates(k)
        if len(cand) == 0:
            return False
        i = int(cand[0])
        n = c.loop_local_keyframes
        res = self._match_keyframe(k, range(max(0, i - n), min(k, i + n + 1)), c.loop_max_correspondence)
        if res is None or res.information is None:
            return False
        matched = se2_from_matrix(res.T)
        corr = se2_compose(se2_inverse(self.keyframes[k].pose), matched)
        if not (
            res.inlier_fraction >= c.loop_min_inlier_fraction
            and res.rmse <= c.loop_max_rmse
            and np.hypot(corr[0], corr[1]) <= c.loop_max_correspondence
            and abs(corr[2]) <= c.max_correction_rotation
        ):
            return False
        rel = se2_compose(se2_inverse(self.keyframes[i].pose), matched)
        self.graph.add_edge(i, k, rel, match_information(res, matched, c.loop_match_sigma), loop=True)
        self.loop_closures.append(LoopClosure(t, i, k, rel, res.rmse))
        return True

    def _optimise(self) -> bool:
        """Optimise the pose graph; if a keyframe moved by more than ``loop_apply_threshold``, move them all,
        the pose with the last, and rebuild the submap and the grid. True if they moved."""
        old = np.array([kf.pose for kf in self.keyframes])
        new = self.graph.optimise(old)
        moved = np.maximum(np.hypot(*(new[:, :2] - old[:, :2]).T), np.abs(wrap_angle(new[:, 2] - old[:, 2])))
        if moved.max() < self.config.loop_apply_threshold:
            return False
        corr = se2_compose(new[-1], se2_inverse(old[-1]))  # moves the latest keyframe (and the robot)
        self.T_map_odom = se2_compose(corr, self.T_map_odom)
        self.keyframes = [
            kf._replace(pose=p.copy(), points_map=_transform(kf.points_base, p))
            for kf, p in zip(self.keyframes, new, strict=True)
        ]
        self.corrections += 1
        self._rebuild_map()
        self._set_target(new[-1])
        self.rebuild_grid()
        return True

    # --- the grid from the corrected poses -------------------------------------------------------------------
    def _store_scan(self, pose, angles, ranges, range_max, range_min, lidar) -> None:
        k = len(self.keyframes) - 1
        rel = pose if k < 0 else se2_compose(se2_inverse(self.keyframes[k].pose), pose)
        a = np.asarray(angles, dtype=np.float32)
        if self._scans and np.array_equal(self._scans[-1].angles, a):
            a = self._scans[-1].angles  # the same beam angles: one array for all scans
        r = np.asarray(ranges, dtype=np.float32)
        self._scans.append(_StoredScan(k, rel, a, r, float(range_max), float(range_min), lidar))

    def scan_pose(self, scan: _StoredScan) -> np.ndarray:
        """Map-frame pose of the base at a stored scan, from its keyframe's current pose."""
        if scan.keyframe < 0:
            return scan.relative
        return se2_compose(self.keyframes[scan.keyframe].pose, scan.relative)

    def rebuild_grid(self) -> None:
        """Clear the grid and integrate every stored scan again at the pose its keyframe has now."""
        if self.grid is None or not self._scans:
            return
        self.grid.clear()
        for s in self._scans:
            sensor = se2_compose(self.scan_pose(s), s.lidar)
            self.grid.integrate_scan(
                sensor, s.angles.astype(np.float64), s.ranges.astype(np.float64), s.range_max, s.range_min
            )
