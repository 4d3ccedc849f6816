"""Data points (§3.3.1) and ICP registration (§3.3.2), the paper's reference backend: open3d, one call per feature.

The tracker keeps its live features in a :class:`FeatureBank` (arrays); a backend registers all of them for one event
frame and returns a :class:`BatchRegistration`. The per-feature backends (``open3d``, ``numpy``) are wrapped by
:func:`register_bank_per_feature`; ``fast`` (:mod:`tracker.fast`) registers the bank directly. :mod:`tracker.backends`
picks one by name.

Each data point is paired with its nearest model point (§3.3.2), so the data points are open3d's *source* and the
model points its *target*; the estimated transform is inverted to move the model points and the corner onto the data.
All points live in the image plane (z = 0); a solution that mirrors the plane is rejected.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from tracker.config import IcpConfig, TrackingConfig
from tracker.detection import patch_points


class Feature(NamedTuple):
    id: int
    center: np.ndarray  # (2,) x y
    model: np.ndarray  # M x 2 model points in image coordinates


class Registration(NamedTuple):
    T: np.ndarray  # 3 x 3 homogeneous 2-D rigid transform moving the model onto the data
    n_data: int  # data points after the 3 px filter
    ok: bool  # False: too few data points or a degenerate / mirrored solution
    fitness: float
    rmse: float


IDENTITY = np.eye(3)


def data_points(
    event_image: np.ndarray, feature: Feature, half: int, max_model_distance: float
) -> np.ndarray:
    """Event pixels of the patch around the feature, minus those more than ``max_model_distance`` from every model
    point (§3.3.1)."""
    pts = patch_points(event_image, feature.center, half)
    if len(pts) == 0 or len(feature.model) == 0:
        return pts[:0]
    d, _ = cKDTree(feature.model).query(pts, k=1, distance_upper_bound=max_model_distance + 1e-9)
    return pts[np.isfinite(d)]


COLLINEAR_VAR = 1e-6  # px^2: data points whose spread across their main direction is below this lie on a line


def collinear(pts: np.ndarray) -> bool:
    """True when the points lie on one line (smaller eigenvalue of their covariance <= COLLINEAR_VAR).

    Such data points leave the motion along the line undetermined, and the planar point-to-point estimate is then
    ambiguous between a rotation and a reflection (open3d returns either, depending on rounding), so a rigid
    registration is counted as failed, like too few data points (§3.4), by every backend. (A translation has no
    such ambiguity.)"""
    d = pts - pts.mean(axis=0)
    a, b, c = float(d[:, 0] @ d[:, 0]), float(d[:, 0] @ d[:, 1]), float(d[:, 1] @ d[:, 1])
    n = len(pts)
    lam = 0.5 * (a + c) - np.hypot(0.5 * (a - c), b)
    return lam / n <= COLLINEAR_VAR


#: a cross-covariance whose |determinant| is at most this times its squared norm is singular to rounding
SINGULAR_DET = 1e-12


def singular_start(data: np.ndarray, model: np.ndarray, max_distance: float) -> bool:
    """True when the cross-covariance of ICP's first correspondences (from the identity: each data point and its
    nearest model point closer than ``max_distance``) is singular to rounding (|det| <= :data:`SINGULAR_DET` times
    its squared norm), computed about the means of the matched points.

    A rotation and a reflection then fit equally well and open3d returns either, depending on the rounding of its
    SVD (a reflection is rejected as mirrored), so the backends would part ways on the same data: one or two
    distinct model points matched, or event pixels in a symmetric arrangement (e.g. a parallelogram of four pixels
    whose middle two share a model point). A rigid registration that starts so is counted as failed, like collinear
    data points, by every backend."""
    if len(data) == 0 or len(model) == 0:
        return True
    d, idx = cKDTree(model).query(data, k=1, distance_upper_bound=max_distance)
    ok = d < max_distance
    if not ok.any():
        return True
    x, q = data[ok], model[idx[ok]]
    m = (q - q.mean(axis=0)).T @ (x - x.mean(axis=0))
    return abs(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]) <= SINGULAR_DET * float((m * m).sum())


def _to3(p: np.ndarray) -> np.ndarray:
    return np.column_stack([p, np.zeros(len(p))])


def icp_open3d(source: np.ndarray, target: np.ndarray, cfg: IcpConfig, init: np.ndarray | None = None):
    """open3d point-to-point ICP of 2-D points; returns (3x3 transform moving source onto target, fitness, rmse)."""
    import open3d as o3d

    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_to3(source)))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_to3(target)))
    T0 = np.eye(4)
    if init is not None:
        T0[:2, :2], T0[:2, 3] = init[:2, :2], init[:2, 2]
    res = o3d.pipelines.registration.registration_icp(
        src,
        tgt,
        cfg.max_correspondence_distance,
        T0,
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(
            relative_fitness=cfg.relative_fitness,
            relative_rmse=cfg.relative_rmse,
            max_iteration=cfg.max_iterations,
        ),
    )
    T4 = np.asarray(res.transformation)
    T = np.eye(3)
    T[:2, :2], T[:2, 2] = T4[:2, :2], T4[:2, 3]
    mirrored = T4[2, 2] < 0 or np.linalg.det(T4[:2, :2]) < 0
    return T, float(res.fitness), float(res.inlier_rmse), mirrored


def icp_numpy(source: np.ndarray, target: np.ndarray, cfg: IcpConfig, init: np.ndarray | None = None):
    """Point-to-point ICP of 2-D points in numpy with open3d's convergence semantics (relative fitness and rmse
    change, max iterations, max correspondence distance); rigid (Kabsch) or translation-only (``cfg.transform``).
    Returns (3x3 transform moving source onto target, fitness, rmse, mirrored=False)."""
    T = np.eye(3) if init is None else init.copy()
    tree = cKDTree(target)

    def match(T):
        src = source @ T[:2, :2].T + T[:2, 2]
        dist, idx = tree.query(src, k=1, distance_upper_bound=cfg.max_correspondence_distance)
        ok = np.isfinite(dist)
        fit = ok.mean() if len(ok) else 0.0
        rmse = float(np.sqrt(np.mean(dist[ok] ** 2))) if ok.any() else 0.0
        return src[ok], target[idx[ok]], fit, rmse

    p, q, fitness, rmse = match(T)
    for _ in range(cfg.max_iterations):
        if len(p) < 2:
            break
        if cfg.transform == "translation":
            D = np.eye(3)
            D[:2, 2] = (q - p).mean(axis=0)
        else:
            pc, qc = p.mean(axis=0), q.mean(axis=0)
            U, _, Vt = np.linalg.svd((p - pc).T @ (q - qc))
            Rm = Vt.T @ U.T
            if np.linalg.det(Rm) < 0:
                Vt[1] *= -1
                Rm = Vt.T @ U.T
            D = np.eye(3)
            D[:2, :2], D[:2, 2] = Rm, qc - Rm @ pc
        T = D @ T
        p, q, fit_new, rmse_new = match(T)
        converged = abs(fit_new - fitness) < cfg.relative_fitness and abs(rmse_new - rmse) < cfg.relative_rmse
        fitness, rmse = fit_new, rmse_new
        if converged:
            break
    return T, float(fitness), float(rmse), False


#: px: the offset of a model point on the pixel lattice (see :func:`tie_break`)
TIE_BREAK_PX = 1e-5


def tie_break(points: np.ndarray) -> np.ndarray:
    """Model points with every point on the pixel lattice (integer x and y) moved by a fixed offset of at most
    :data:`TIE_BREAK_PX` in each coordinate, a hash of its pixel; other points as they are.

    Data points are event pixels, so against integer model points (Canny edge pixels, the paper's model points) many
    data points are exactly as far from two model points, and the cross-covariance of ICP's first correspondences is
    often exactly singular (matched model points on one row or column). Each backend then answers by the order of its
    own search structure (open3d's k-d tree, the fast backend's candidate lists) or by the rounding of its SVD, and
    the backends part ways. With the offsets no two model points are at the same distance from an event pixel and no
    cross-covariance is exactly singular (by margins far above rounding: distances differ by about 1e-5 px, against
    1e-13 px of rounding), so the nearest model point and the rotation are the same in every backend; the offsets
    move a model point by at most 1.5e-5 px. Sub-pixel points (``detection.subpixel_edges``) are left alone: they
    have no such ties."""
    p = np.array(points, dtype=np.float64).reshape(-1, 2)
    lattice = np.all(p == np.round(p), axis=1)
    if not lattice.any():
        return p
    q = p[lattice].astype(np.int64).view(np.uint64)
    with np.errstate(over="ignore"):
        h = q[:, 0] * np.uint64(0x9E3779B97F4A7C15) + q[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
        h ^= h >> np.uint64(30)  # splitmix64's finaliser
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(27)
        h *= np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(31)
    u = np.column_stack([h >> np.uint64(32), h & np.uint64(0xFFFFFFFF)]).astype(np.float64) / 2.0**32
    p[lattice] += TIE_BREAK_PX * (2.0 * u - 1.0)
    return p


def apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 3x3 homogeneous 2-D transform to N x 2 points (or one (2,) point)."""
    p = np.asarray(pts, dtype=np.float64)
    return p @ T[:2, :2].T + T[:2, 2]


def register_per_feature(
    event_image: np.ndarray,
    features: list[Feature],
    half: int,
    tracking: TrackingConfig,
    icp: IcpConfig,
    solver=icp_open3d,
) -> list[Registration]:
    """Algorithm 1, lines 8-11 for one event frame: data points and one ICP per feature."""
    out = []
    for f in features:
        data = data_points(event_image, f, half, tracking.max_model_distance)
        rigid = icp.transform == "rigid"
        if len(data) < tracking.min_data_points or (
            rigid and (collinear(data) or singular_start(data, f.model, icp.max_correspondence_distance))
        ):
            out.append(Registration(IDENTITY, len(data), False, 0.0, 0.0))
            continue
        T_dm, fitness, rmse, mirrored = solver(data, f.model, icp)
        if mirrored or fitness == 0.0:
            out.append(Registration(IDENTITY, len(data), False, fitness, rmse))
            continue
        out.append(Registration(np.linalg.inv(T_dm), len(data), True, fitness, rmse))
    return out


def register_open3d(event_image, features, half, tracking, icp) -> list[Registration]:
    """The paper's backend: one open3d point-to-point ICP per feature (§3.3.2)."""
    return register_per_feature(event_image, features, half, tracking, icp, icp_open3d)


def register_numpy(event_image, features, half, tracking, icp) -> list[Registration]:
    """The same per-feature loop with the numpy ICP (rigid or translation-only)."""
    return register_per_feature(event_image, features, half, tracking, icp, icp_numpy)


class BatchRegistration(NamedTuple):
    """The registrations of all K live features of one event frame (the fields of :class:`Registration`)."""

    T: np.ndarray  # K x 3 x 3, identity where not ok
    n_data: np.ndarray  # K int64
    ok: np.ndarray  # K bool
    fitness: np.ndarray  # K
    rmse: np.ndarray  # K

    @classmethod
    def from_list(cls, regs: list[Registration]) -> BatchRegistration:
        if not regs:
            return cls(
                np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0), np.zeros(0)
            )
        return cls(
            np.array([r.T for r in regs]),
            np.array([r.n_data for r in regs], dtype=np.int64),
            np.array([r.ok for r in regs], dtype=bool),
            np.array([r.fitness for r in regs], dtype=np.float64),
            np.array([r.rmse for r in regs], dtype=np.float64),
        )

    def to_list(self) -> list[Registration]:
        return [
            Registration(
                self.T[k], int(self.n_data[k]), bool(self.ok[k]), float(self.fitness[k]), float(self.rmse[k])
            )
            for k in range(len(self.ok))
        ]


def apply_batch(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply K 3x3 transforms to K points (K x 2)."""
    return np.einsum("kij,kj->ki", T[:, :2, :2], pts) + T[:, :2, 2]


class FeatureBank:
    """The live features as arrays.

    Each feature's model points are stored in the frame where they were detected, with the accumulated rigid
    transform ``A`` (K x 3 x 3) that moves them to the current frame: the estimated transforms move the model points
    and the corner for the next event frame (§3.3.2), and rigid motions keep distances, so per-model search structures
    built once per (re)initialisation stay valid (``cache``, cleared whenever the storage is rebuilt)."""

    def __init__(self) -> None:
        self.ids = np.zeros(0, np.int64)
        self.centers = np.zeros((0, 2))
        self.A = np.zeros((0, 3, 3))
        self.starved = np.zeros(0, np.int64)  # consecutive event frames without enough data points
        self.slots = np.zeros(0, np.int64)  # storage slot of each live feature's model
        self.points = np.zeros((0, 2))  # every stored model, packed, in its detection frame
        self.offsets = np.zeros(1, np.int64)  # slot s owns points[offsets[s]:offsets[s + 1]]
        self.cache: dict = {}

    def __len__(self) -> int:
        return len(self.ids)

    def model(self, k: int) -> np.ndarray:
        """Current model points (image coordinates) of live feature ``k``."""
        s = self.slots[k]
        return apply(self.A[k], self.points[self.offsets[s] : self.offsets[s + 1]])

    def features(self) -> list[Feature]:
        return [Feature(int(i), self.centers[k].copy(), self.model(k)) for k, i in enumerate(self.ids)]

    def add(self, ids: np.ndarray, centers: np.ndarray, models: list[np.ndarray]) -> None:
        """Append new features (their models in the current frame, lattice points offset by :func:`tie_break`); the
        storage is compacted to the live ones."""
        old = [self.points[self.offsets[s] : self.offsets[s + 1]] for s in self.slots]
        new = [np.asarray(m, dtype=np.float64).reshape(-1, 2) for m in models]
        if new:  # ties between backends broken the same way; one call for all new models
            new = np.split(tie_break(np.concatenate(new)), np.cumsum([len(m) for m in new])[:-1])
        stored = old + list(new)
        sizes = np.array([len(m) for m in stored], dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.points = np.ascontiguousarray(np.concatenate(stored)) if stored else np.zeros((0, 2))
        n = len(models)
        self.slots = np.arange(len(stored), dtype=np.int64)
        self.ids = np.concatenate([self.ids, np.asarray(ids, dtype=np.int64)])
        self.centers = np.concatenate([self.centers, np.asarray(centers, dtype=np.float64).reshape(-1, 2)])
        self.A = np.concatenate([self.A, np.broadcast_to(np.eye(3), (n, 3, 3))])
        self.starved = np.concatenate([self.starved, np.zeros(n, np.int64)])
        self.cache = {}

    def keep(self, mask: np.ndarray) -> None:
        """Keep the live features where ``mask`` is True (the storage and the cache stay valid)."""
        self.ids, self.centers, self.A = self.ids[mask], self.centers[mask], self.A[mask]
        self.starved, self.slots = self.starved[mask], self.slots[mask]

    def clear(self) -> None:
        self.keep(np.zeros(len(self), bool))

    def move(self, T: np.ndarray) -> None:
        """Move every live feature's corner and model by its transform (K x 3 x 3)."""
        self.centers = apply_batch(T, self.centers)
        self.A = T @ self.A


def register_bank_per_feature(
    event_image: np.ndarray, bank: FeatureBank, half: int, tracking: TrackingConfig, icp: IcpConfig, register
) -> BatchRegistration:
    """A per-feature backend (the list signature of :func:`tracker.backends.get_backend`) applied to a
    :class:`FeatureBank`."""
    return BatchRegistration.from_list(register(event_image, bank.features(), half, tracking, icp))
