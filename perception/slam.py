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


def se3_from_se2(pose, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = se2_matrix(pose)[:2, :2]
    T[0, 3], T[1, 3], T[2, 3] = float(pose[0]), float(pose[1]), z
    return T


# --- ICP --------------------------------------------------------------------------------------------------------
class IcpResult(NamedTuple):
    T: np.ndarray  # 3 x 3, maps source points into the target frame
    rmse: float  # of the inlier correspondences (m)
    inlier_fraction: float
    iterations: int
    converged: bool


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


def _point_to_line_step(
    src: np.ndarray, dst: np.ndarray, normals: np.ndarray, prior: tuple[float, np.ndarray] | None = None
) -> np.ndarray:
    """Linearised least squares for (dx, dy, dtheta) minimising sum (n . (R p + t - q))^2.

    With ``prior`` = (weight, e): plus weight * |delta + e|^2, a pull of the pose towards a prediction that lies
    at -e from the current estimate (coordinates centred on the robot, so delta is the pose change itself)."""
    a = normals[:, 1] * src[:, 0] - normals[:, 0] * src[:, 1]  # d/dtheta of n . (R p) at theta = 0
    J = np.stack([normals[:, 0], normals[:, 1], a], axis=1)
    r = np.einsum("ij,ij->i", normals, dst - src)
    H = J.T @ J + 1e-9 * np.eye(3)
    g = J.T @ r
    if prior is not None:
        w, e = prior
        H = H + w * np.eye(3)
        g = g - w * np.asarray(e)
    dx, dy, th = np.linalg.solve(H, g)
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, dx], [s, c, dy], [0.0, 0.0, 1.0]])


def estimate_normals(points: np.ndarray, tree: cKDTree, k: int = 6) -> np.ndarray:
    """Unit normals of 2-D points from the PCA of their ``k`` nearest neighbours."""
    k = min(k, len(points))
    _, idx = tree.query(points, k=k)
    nb = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    return vecs[:, :, 0]  # eigenvector of the smallest eigenvalue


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
) -> IcpResult:
    """ICP of N x 2 ``source`` onto ``target``; the gate shrinks from max to min correspondence.

    Point-to-point (Kabsch step) by default; point-to-line when ``target_normals`` are given (Censi's PL-ICP
    metric, much less biased on sparse wall samples). ``prior_weight`` > 0 (point-to-line only) keeps the pose
    near ``init`` where the scan does not constrain it (a corridor along its axis): the weight is
    (lidar noise / prior standard deviation)^2 per unit of the summed squared residuals."""
    T = np.eye(3) if init is None else np.asarray(init, dtype=np.float64).copy()
    src = np.asarray(source, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 2 or len(src) < 3:
        raise SlamError(f"icp_2d: source must be N x 2 with N >= 3, got {src.shape}")
    gate = max_correspondence
    rmse, frac, converged, it = np.inf, 0.0, False, 0
    for it in range(1, max_iterations + 1):  # noqa: B007
        moved = src @ T[:2, :2].T + T[:2, 2]
        d, idx = target_tree.query(moved, distance_upper_bound=gate)
        ok = np.isfinite(d)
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
            if prior_weight > 0 and init is not None:
                e = np.array([c[0] - init[0, 2], c[1] - init[1, 2], 0.0])
                e[2] = float(wrap_angle(np.arctan2(T[1, 0], T[0, 0]) - np.arctan2(init[1, 0], init[0, 0])))
                prior = (prior_weight, e)
            dl = _point_to_line_step(moved[ok] - c, target[idx[ok]] - c, n, prior)
            dT = dl.copy()
            dT[:2, 2] = dl[:2, 2] + c - dl[:2, :2] @ c  # back to map coordinates
            rmse = float(np.sqrt(np.mean(np.einsum("ij,ij->i", n, target[idx[ok]] - moved[ok]) ** 2)))
        T = dT @ T
        step = np.hypot(dT[0, 2], dT[1, 2]) + abs(np.arctan2(dT[1, 0], dT[0, 0]))
        gate = max(min_correspondence, 0.7 * gate)
        if step < tolerance and gate <= min_correspondence:
            converged = True
            break
    return IcpResult(T, rmse, frac, it, converged)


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
    min_range: float = 0.15  # m, returns closer than this are the robot itself


class SlamUpdate(NamedTuple):
    t: float
    pose: np.ndarray  # (x, y, yaw) of the base in the map frame
    odom_pose: np.ndarray
    matched: bool
    rmse: float
    keyframe: bool


class Keyframe(NamedTuple):
    t: float
    pose: np.ndarray
    points_map: np.ndarray  # N x 2


def _voxel_down(points: np.ndarray, voxel: float) -> np.ndarray:
    if len(points) == 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


class ScanMatchingSlam:
    """Scan-to-submap ICP SLAM that also maintains an occupancy grid from the corrected poses."""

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
        self._normals: np.ndarray | None = None
        if self.config.metric not in ("point_to_point", "point_to_line"):
            raise SlamError(
                f"SlamConfig.metric must be point_to_point or point_to_line, got {self.config.metric!r}"
            )
        self._voxels: set[tuple[int, int]] = set()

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
        pose, matched, rmse = predicted, False, float("nan")
        if self._tree is not None and len(pts) >= c.min_points:  # 3. register against the submap
            res = icp_2d(
                pts,
                self._tree,
                self._target,
                init=se2_matrix(predicted),
                max_correspondence=c.max_correspondence,
                min_correspondence=c.min_correspondence,
                max_iterations=c.max_iterations,
                target_normals=self._normals,
                prior_weight=c.prior_weight,
            )
            cand = se2_from_matrix(res.T)
            corr = se2_compose(se2_inverse(predicted), cand)  # 4. accept only plausible corrections
            if (
                res.inlier_fraction >= c.min_inlier_fraction
                and np.hypot(corr[0], corr[1]) <= c.max_correction_translation
                and abs(corr[2]) <= c.max_correction_rotation
            ):
                pose, matched, rmse = cand, True, res.rmse
                self.T_map_odom = se2_compose(pose, se2_inverse(odom))
        is_kf = self._need_keyframe(pose) and len(pts) >= c.min_points
        if is_kf:  # 5. keyframe
            pts_map = pts @ se2_matrix(pose)[:2, :2].T + pose[:2]
            self.keyframes.append(Keyframe(float(t), pose.copy(), pts_map))
            self._rebuild_target()
        if self.grid is not None:  # 6. map from the corrected pose
            sensor = se2_compose(pose, se2_from_se3(T_base_lidar))
            self.grid.integrate_scan(sensor, angles, ranges, range_max, range_min)
        upd = SlamUpdate(float(t), pose.copy(), odom, matched, rmse, is_kf)
        self.history.append(upd)
        return upd

    def _need_keyframe(self, pose: np.ndarray) -> bool:
        if not self.keyframes:
            return True
        last = self.keyframes[-1].pose
        d = np.hypot(pose[0] - last[0], pose[1] - last[1])
        return (
            d >= self.config.keyframe_distance
            or abs(wrap_angle(pose[2] - last[2])) >= self.config.keyframe_angle
        )

    def _rebuild_target(self) -> None:
        if self.config.submap_keyframes > 0:
            kfs = self.keyframes[-self.config.submap_keyframes :]
            self._map_points = _voxel_down(np.concatenate([k.points_map for k in kfs]), self.config.voxel)
        else:  # add the new keyframe's points only where the map has no point yet
            new = _voxel_down(self.keyframes[-1].points_map, self.config.voxel)
            keys = [tuple(k) for k in np.floor(new / self.config.voxel).astype(np.int64)]
            fresh = [i for i, k in enumerate(keys) if k not in self._voxels]
            self._voxels.update(keys[i] for i in fresh)
            self._map_points = np.concatenate([self._map_points, new[fresh]])
        pose = self.keyframes[-1].pose
        near = np.hypot(*(self._map_points - pose[:2]).T) <= self.config.submap_radius
        self._target = self._map_points[near]
        self._tree = cKDTree(self._target)
        self._normals = (
            estimate_normals(self._target, self._tree) if self.config.metric == "point_to_line" else None
        )
