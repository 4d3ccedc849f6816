"""Data points (§3.3.1) and ICP registration (§3.3.2), the paper's reference backend: open3d, one call per feature.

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
        if len(data) < tracking.min_data_points:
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


BACKENDS = {"open3d": register_open3d, "numpy": register_numpy}


def get_backend(name: str):
    if name == "fast" and "fast" not in BACKENDS:
        from tracker import fast  # noqa: F401  (registers itself)
    if name not in BACKENDS:
        raise ValueError(
            f"unknown tracker backend {name!r}; expected one of {sorted(set(BACKENDS) | {'fast'})}"
        )
    return BACKENDS[name]
