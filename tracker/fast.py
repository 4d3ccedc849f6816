"""The ``fast`` backend: data points (§3.3.1) and point-to-point ICP (§3.3.2) for all features of an event frame in one
compiled call, with open3d's convergence semantics.

Nearest model points come from a per-model candidate grid built once per (re)initialisation, in the frame where the
model was detected: every cell of side :data:`CELL` px lists the model points that can be the nearest one to some
point of the cell (within the search radius), so a query is exact and costs a handful of distance evaluations. Since
the model only moves by the accumulated rigid transform ``A`` of its feature, data points are mapped through
``A^-1`` into that frame, the ICP runs there, and the result is conjugated back; distances, fitness and rmse are
unchanged by the rigid change of frame.

Semantics follow ``open3d.pipelines.registration.registration_icp`` with ``TransformationEstimationPointToPoint``:
the data points are the source, the model points the target; correspondences at distance < the max correspondence
distance; fitness = matched / data points, rmse over the matched ones; each iteration estimates an update from the
current correspondences, re-matches, and stops when both fitness and rmse change by less than their relative
criteria, or after ``max_iterations``. In rigid mode the update is open3d's (Umeyama without scale, in the plane: the
orthogonal fit, a reflection when the cross-covariance has a negative determinant beyond rounding, below
-:data:`~tracker.registration.SINGULAR_DET` times its squared norm; a reflected result is rejected as mirrored, as
for open3d, whose SVD flips the plane in the same case); in translation mode it is the mean offset. A rigid
registration whose first correspondences have a cross-covariance singular to rounding fails in every backend
(:func:`tracker.registration.singular_start`: open3d would return a rotation or a reflection by rounding); should a
later iteration meet one, this backend takes the rotation. Model points on the pixel lattice (the paper's) carry the
offsets of :func:`tracker.registration.tie_break`, so that no event pixel is as far from two of them and matches on
one pixel row are not singular. Two shortcuts leave the result unchanged: the
data-point filter's nearest model points are the first correspondences (the ICP starts at the identity), and when an
iteration keeps every correspondence the next update would be the identity, so that last pass is not run.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from tracker.config import IcpConfig, TrackingConfig
from tracker.discard import Discarded, apply_discard, move_and_discard_arrays, rule_args
from tracker.registration import (
    COLLINEAR_VAR,
    SINGULAR_DET,
    BatchRegistration,
    Feature,
    FeatureBank,
    Registration,
)

CELL = 1.0  # px, side of the candidate-grid cells (smaller: fewer candidates per cell, more cells to build)
_EPS = 1e-9  # px, slack of the data-point filter, as the reference backend's cKDTree bound


@njit(cache=True)
def _build_index(points, offsets, radius, cell):
    """Candidate grids of all stored models. Returns origin (S x 2), dims (S x 2: nx, ny), cell_base (S + 1),
    start (C + 1) and cxy: the candidates of global cell c are cxy[start[c]:start[c + 1]] (point coordinates, in
    increasing point index, so that ties go to the lower index)."""
    n_s = len(offsets) - 1
    origin = np.zeros((n_s, 2))
    dims = np.zeros((n_s, 2), np.int64)
    cell_base = np.zeros(n_s + 1, np.int64)
    total = 0
    for s in range(n_s):
        a, b = offsets[s], offsets[s + 1]
        cell_base[s] = total
        if b == a:
            continue
        xmin, xmax = points[a, 0], points[a, 0]
        ymin, ymax = points[a, 1], points[a, 1]
        for i in range(a + 1, b):
            xmin = min(xmin, points[i, 0])
            xmax = max(xmax, points[i, 0])
            ymin = min(ymin, points[i, 1])
            ymax = max(ymax, points[i, 1])
        origin[s, 0] = xmin - radius
        origin[s, 1] = ymin - radius
        nx = int(np.floor((xmax - xmin + 2 * radius) / cell)) + 1
        ny = int(np.floor((ymax - ymin + 2 * radius) / cell)) + 1
        dims[s, 0], dims[s, 1] = nx, ny
        total += nx * ny
    cell_base[n_s] = total
    r2 = radius * radius
    upper = np.full(total, np.inf)  # per cell: min over points of the squared max distance to the cell
    count = np.zeros(total + 1, np.int64)
    for rep in range(3):  # 0: upper bounds, 1: counts, 2: fill
        if rep == 2:
            for c in range(total):
                count[c + 1] += count[c]
            cxy = np.empty((count[total], 2))
            fill = count[:-1].copy()
        else:
            cxy = np.empty((0, 2))
            fill = np.empty(0, np.int64)
        for s in range(n_s):
            ox, oy = origin[s, 0], origin[s, 1]
            nx, ny = dims[s, 0], dims[s, 1]
            base = cell_base[s]
            for i in range(offsets[s], offsets[s + 1]):
                qx, qy = points[i, 0], points[i, 1]
                ix0 = max(int(np.floor((qx - radius - ox) / cell)), 0)
                ix1 = min(int(np.floor((qx + radius - ox) / cell)), nx - 1)
                iy0 = max(int(np.floor((qy - radius - oy) / cell)), 0)
                iy1 = min(int(np.floor((qy + radius - oy) / cell)), ny - 1)
                for iy in range(iy0, iy1 + 1):
                    y0 = oy + iy * cell
                    y1 = y0 + cell
                    for ix in range(ix0, ix1 + 1):
                        x0 = ox + ix * cell
                        x1 = x0 + cell
                        c = base + iy * nx + ix
                        if rep == 0:
                            dx = max(qx - x0, x1 - qx)
                            dy = max(qy - y0, y1 - qy)
                            d2 = dx * dx + dy * dy
                            if d2 < upper[c]:
                                upper[c] = d2
                        else:
                            dx = max(x0 - qx, 0.0, qx - x1)
                            dy = max(y0 - qy, 0.0, qy - y1)
                            d2 = dx * dx + dy * dy
                            lim = min(upper[c], r2)
                            if d2 <= lim * (1 + 1e-9) + 1e-12:
                                if rep == 1:
                                    count[c + 1] += 1
                                else:
                                    cxy[fill[c], 0] = qx
                                    cxy[fill[c], 1] = qy
                                    fill[c] += 1
    return origin, dims, cell_base, count, cxy


@njit(cache=True, inline="always")
def _nearest(x, y, o0, o1, nx, ny, base, start, cxy, inv_cell):
    """(candidate index, squared distance) of the model point nearest to (x, y) within the grid's radius, or
    (-1, inf), in the grid of origin (o0, o1), nx x ny cells from global cell ``base``; ties go to the lower point
    index."""
    u = (x - o0) * inv_cell
    v = (y - o1) * inv_cell
    if not (u >= 0.0 and v >= 0.0):
        return -1, np.inf
    ix = int(u)
    iy = int(v)
    if ix >= nx or iy >= ny:
        return -1, np.inf
    c = base + iy * nx + ix
    best, bi = np.inf, -1
    for j in range(start[c], start[c + 1]):
        dx = cxy[j, 0] - x
        dy = cxy[j, 1] - y
        d2 = dx * dx + dy * dy
        if d2 < best:
            best, bi = d2, j
    return bi, best


@njit(cache=True)
def _collinear(sx, sy, n):
    """:func:`tracker.registration.collinear` of the first n points."""
    mx = my = 0.0
    for i in range(n):
        mx += sx[i]
        my += sy[i]
    mx /= n
    my /= n
    a = b = c = 0.0
    for i in range(n):
        dx = sx[i] - mx
        dy = sy[i] - my
        a += dx * dx
        b += dx * dy
        c += dy * dy
    lam = 0.5 * (a + c) - np.hypot(0.5 * (a - c), b)
    return lam / n <= COLLINEAR_VAR


@njit(cache=True)
def _singular_start(sx, sy, jm, cxy, n, o0, o1):
    """:func:`tracker.registration.singular_start` of the first correspondences ``jm`` (candidate indices, -1:
    none) of the n data points, about the means of the matched points (relative to the grid origin o0, o1)."""
    nc = 0
    xm0 = xm1 = qm0 = qm1 = 0.0
    for i in range(n):
        if jm[i] >= 0:
            nc += 1
            xm0 += sx[i] - o0
            xm1 += sy[i] - o1
            qm0 += cxy[jm[i], 0] - o0
            qm1 += cxy[jm[i], 1] - o1
    if nc == 0:
        return True
    xm0, xm1, qm0, qm1 = xm0 / nc, xm1 / nc, qm0 / nc, qm1 / nc
    m00 = m01 = m10 = m11 = 0.0
    for i in range(n):
        if jm[i] >= 0:
            dx0, dx1 = sx[i] - o0 - xm0, sy[i] - o1 - xm1
            dq0, dq1 = cxy[jm[i], 0] - o0 - qm0, cxy[jm[i], 1] - o1 - qm1
            m00 += dq0 * dx0
            m01 += dq0 * dx1
            m10 += dq1 * dx0
            m11 += dq1 * dx1
    scale = m00 * m00 + m01 * m01 + m10 * m10 + m11 * m11
    return abs(m00 * m11 - m01 * m10) <= SINGULAR_DET * scale


@njit(cache=True, inline="always")
def _accumulate(acc, x, y, q0, q1):
    acc[0] += x
    acc[1] += y
    acc[2] += q0
    acc[3] += q1
    acc[4] += q0 * x
    acc[5] += q0 * y
    acc[6] += q1 * x
    acc[7] += q1 * y


@njit(cache=True)
def _match(sx, sy, n, r00, r01, r10, r11, t0, t1, s, grid, inv_cell, rc2, acc, jm):
    """Correspondences of the n source points moved by (R, t), in one pass. Fills ``acc`` with the sums over the
    matched pairs (moved source x, target q, both relative to the slot's grid origin): [x0, x1, q0, q1, q0 x0,
    q0 x1, q1 x0, q1 x1] and ``jm`` with each source's candidate index (-1: unmatched). Returns (matched, fitness,
    rmse, changed): ``changed`` is False when every source kept its correspondence."""
    origin, dims, cell_base, start, cxy = grid
    o0, o1, nx, ny, base = origin[s, 0], origin[s, 1], dims[s, 0], dims[s, 1], cell_base[s]
    nc = 0
    err = 0.0
    changed = False
    for i in range(8):
        acc[i] = 0.0
    for i in range(n):
        x = r00 * sx[i] + r01 * sy[i] + t0
        y = r10 * sx[i] + r11 * sy[i] + t1
        j, d2 = _nearest(x, y, o0, o1, nx, ny, base, start, cxy, inv_cell)
        if not d2 < rc2:
            j = -1
        if j != jm[i]:
            changed = True
            jm[i] = j
        if j >= 0:
            nc += 1
            err += d2
            _accumulate(acc, x - o0, y - o1, cxy[j, 0] - o0, cxy[j, 1] - o1)
    if nc == 0:
        return 0, 0.0, 0.0, changed
    return nc, nc / n, np.sqrt(err / nc), changed


@njit(cache=True)
def _icp(
    sx, sy, n, nc, fitness, rmse, s, grid, inv_cell, rc2, max_iter, rel_fit, rel_rmse, translation, acc, jm
):
    """Point-to-point ICP of the n source points onto the model of slot s from the identity, open3d's loop; the
    identity's correspondences are given (nc, fitness, rmse, acc, jm as :func:`_match` leaves them).

    When an iteration leaves every correspondence as it was, the next update is the identity (the same pairs are
    already aligned optimally) and open3d's next check stops: that last, void pass is skipped.
    Returns (r00, r01, r10, r11, t0, t1, fitness, rmse, iterations)."""
    o0, o1 = grid[0][s, 0], grid[0][s, 1]
    r00, r01, r10, r11, t0, t1 = 1.0, 0.0, 0.0, 1.0, 0.0, 0.0
    it = 0
    while it < max_iter:
        it += 1
        u00, u01, u10, u11, v0, v1 = 1.0, 0.0, 0.0, 1.0, 0.0, 0.0
        if nc > 0:
            xm0, xm1, qm0, qm1 = acc[0] / nc, acc[1] / nc, acc[2] / nc, acc[3] / nc
            if not translation:
                # cross-covariance sum (q - qm)(x - xm)^T from the raw sums
                m00 = acc[4] - nc * qm0 * xm0
                m01 = acc[5] - nc * qm0 * xm1
                m10 = acc[6] - nc * qm1 * xm0
                m11 = acc[7] - nc * qm1 * xm1
                det = m00 * m11 - m01 * m10
                scale = m00 * m00 + m01 * m01 + m10 * m10 + m11 * m11
                if det < -SINGULAR_DET * scale:  # a reflection fits strictly better: open3d picks it too
                    phi = np.arctan2(m01 + m10, m00 - m11)
                    c, sn = np.cos(phi), np.sin(phi)
                    u00, u01, u10, u11 = c, sn, sn, -c
                elif scale > 0:
                    th = np.arctan2(m10 - m01, m00 + m11)
                    c, sn = np.cos(th), np.sin(th)
                    u00, u01, u10, u11 = c, -sn, sn, c
            # update in grid-relative coordinates, then moved to image coordinates: q = U (x - o) + v + o
            v0 = qm0 - (u00 * xm0 + u01 * xm1) + o0 - (u00 * o0 + u01 * o1)
            v1 = qm1 - (u10 * xm0 + u11 * xm1) + o1 - (u10 * o0 + u11 * o1)
        r00, r01, r10, r11 = (
            u00 * r00 + u01 * r10,
            u00 * r01 + u01 * r11,
            u10 * r00 + u11 * r10,
            u10 * r01 + u11 * r11,
        )
        t0, t1 = u00 * t0 + u01 * t1 + v0, u10 * t0 + u11 * t1 + v1
        nc, f2, r2, changed = _match(sx, sy, n, r00, r01, r10, r11, t0, t1, s, grid, inv_cell, rc2, acc, jm)
        converged = abs(f2 - fitness) < rel_fit and abs(r2 - rmse) < rel_rmse
        fitness, rmse = f2, r2
        if converged:
            break
        if not changed and it < max_iter:
            it += 1  # the void iteration
            break
    return r00, r01, r10, r11, t0, t1, fitness, rmse, it


@njit(cache=True)
def _register(image, centers, A, slots, half, rf2, rc2, max_iter, rel_fit, rel_rmse, translation, min_data, grid,
              inv_cell):  # fmt: skip
    """Data points and ICP of every feature; returns the fields of a BatchRegistration and the ICP iterations."""
    origin, dims, cell_base, start, cxy = grid
    n_k = len(centers)
    h, w = image.shape
    T_out = np.zeros((n_k, 3, 3))
    n_data = np.zeros(n_k, np.int64)
    ok = np.zeros(n_k, np.bool_)
    fit_out = np.zeros(n_k)
    rmse_out = np.zeros(n_k)
    n_max = (2 * half + 1) * (2 * half + 1)
    sx = np.empty(n_max)
    sy = np.empty(n_max)
    jm = np.empty(n_max, np.int64)
    acc = np.empty(8)
    n_iter = np.zeros(n_k, np.int64)
    for k in range(n_k):
        for i in range(3):
            T_out[k, i, i] = 1.0
        s = slots[k]
        o0, o1, nx, ny, base = origin[s, 0], origin[s, 1], dims[s, 0], dims[s, 1], cell_base[s]
        a00, a01, a10, a11 = A[k, 0, 0], A[k, 0, 1], A[k, 1, 0], A[k, 1, 1]
        ta0, ta1 = A[k, 0, 2], A[k, 1, 2]
        det_a = a00 * a11 - a01 * a10
        b00, b01, b10, b11 = a11 / det_a, -a01 / det_a, -a10 / det_a, a00 / det_a  # A^-1 (not A^T: A drifts)
        # §3.3.1: event pixels of the patch, those within rf of a model point, in the model's detection frame
        cx = int(np.rint(centers[k, 0]))
        cy = int(np.rint(centers[k, 1]))
        n = 0
        nc = 0
        err = 0.0
        for i in range(8):
            acc[i] = 0.0
        for y in range(max(cy - half, 0), min(cy + half + 1, h)):
            for x in range(max(cx - half, 0), min(cx + half + 1, w)):
                if image[y, x] == 0:
                    continue
                dx = x - ta0
                dy = y - ta1
                px = b00 * dx + b01 * dy
                py = b10 * dx + b11 * dy
                j, d2 = _nearest(px, py, o0, o1, nx, ny, base, start, cxy, inv_cell)
                if d2 < rf2:
                    sx[n] = px
                    sy[n] = py
                    # the nearest model point is also the ICP's first correspondence (it starts at the identity)
                    if d2 < rc2:
                        jm[n] = j
                        nc += 1
                        err += d2
                        _accumulate(acc, px - o0, py - o1, cxy[j, 0] - o0, cxy[j, 1] - o1)
                    else:
                        jm[n] = -1
                    n += 1
        n_data[k] = n
        if n < min_data or (
            not translation and (_collinear(sx, sy, n) or _singular_start(sx, sy, jm, cxy, n, o0, o1))
        ):
            continue
        # §3.3.2: ICP from the identity, data points onto model points
        fitness = nc / n
        rmse = np.sqrt(err / nc) if nc > 0 else 0.0
        r00, r01, r10, r11, t0, t1, fitness, rmse, n_iter[k] = _icp(
            sx,
            sy,
            n,
            nc,
            fitness,
            rmse,
            s,
            grid,
            inv_cell,
            rc2,
            max_iter,
            rel_fit,
            rel_rmse,
            translation,
            acc,
            jm,
        )
        fit_out[k] = fitness
        rmse_out[k] = rmse
        if r00 * r11 - r01 * r10 < 0 or fitness == 0.0:  # mirrored, or nothing matched
            continue
        ok[k] = True
        # model -> data in the current frame: A T0^-1 A^-1, with T0 = (R, t) found in the detection frame
        i00, i01, i10, i11 = r00, r10, r01, r11  # R^-1 = R^T (R is built from cos / sin)
        j0 = -(i00 * t0 + i01 * t1)
        j1 = -(i10 * t0 + i11 * t1)
        # C = R_A T0^-1 (linear part), then C A^-1
        c00 = a00 * i00 + a01 * i10
        c01 = a00 * i01 + a01 * i11
        c10 = a10 * i00 + a11 * i10
        c11 = a10 * i01 + a11 * i11
        T_out[k, 0, 0] = c00 * b00 + c01 * b10
        T_out[k, 0, 1] = c00 * b01 + c01 * b11
        T_out[k, 1, 0] = c10 * b00 + c11 * b10
        T_out[k, 1, 1] = c10 * b01 + c11 * b11
        # translation: R_A (T0^-1 (-A^-1 t_A)) + t_A = C (-A_lin^-1 t_A) + R_A j + t_A
        g0 = -(b00 * ta0 + b01 * ta1)
        g1 = -(b10 * ta0 + b11 * ta1)
        T_out[k, 0, 2] = c00 * g0 + c01 * g1 + a00 * j0 + a01 * j1 + ta0
        T_out[k, 1, 2] = c10 * g0 + c11 * g1 + a10 * j0 + a11 * j1 + ta1
    return T_out, n_data, ok, fit_out, rmse_out, n_iter


def _radius(tracking: TrackingConfig, icp: IcpConfig) -> float:
    return max(tracking.max_model_distance + _EPS, icp.max_correspondence_distance)


def _index(bank: FeatureBank, radius: float):
    key = ("fast", radius, CELL)
    idx = bank.cache.get(key)
    if idx is None:
        idx = _build_index(bank.points, bank.offsets, radius, CELL)
        bank.cache[key] = idx
    return idx


def register_fast_bank(
    event_image: np.ndarray, bank: FeatureBank, half: int, tracking: TrackingConfig, icp: IcpConfig
) -> BatchRegistration:
    """Data points and ICP of every live feature of ``bank`` on one event frame, in one compiled call."""
    if len(bank) == 0:
        return BatchRegistration(
            np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0), np.zeros(0)
        )
    *params, radius = _params(half, tracking, icp)
    out = _register(
        np.ascontiguousarray(event_image, dtype=np.uint8),
        np.ascontiguousarray(bank.centers),
        np.ascontiguousarray(bank.A),
        bank.slots,
        *params,
        _index(bank, radius),
        1.0 / CELL,
    )
    return BatchRegistration(*out[:5])


@lru_cache(maxsize=16)
def _params(half: int, tracking: TrackingConfig, icp: IcpConfig) -> tuple:
    """The scalar arguments of :func:`_register` from ``half`` to ``min_data``, then the grids' search radius
    (configs are frozen: computed once per configuration)."""
    rf = tracking.max_model_distance + _EPS
    return (
        int(half),
        rf * rf,
        float(icp.max_correspondence_distance) ** 2,
        int(icp.max_iterations),
        float(icp.relative_fitness),
        float(icp.relative_rmse),
        icp.transform == "translation",
        int(tracking.min_data_points),
        _radius(tracking, icp),  # not an argument of _register: the search radius of the grids
    )


def register_fast(
    event_image: np.ndarray, features: list[Feature], half: int, tracking: TrackingConfig, icp: IcpConfig
) -> list[Registration]:
    """The per-feature signature of :func:`tracker.backends.get_backend` (builds the search grids on each call)."""
    bank = FeatureBank()
    bank.add(
        [f.id for f in features],
        np.array([f.center for f in features]).reshape(-1, 2),
        [f.model for f in features],
    )
    return register_fast_bank(event_image, bank, half, tracking, icp).to_list()


def icp_fast(source: np.ndarray, target: np.ndarray, cfg: IcpConfig):
    """ICP of 2-D points with the compiled kernel; returns (3x3 transform moving source onto target, fitness, rmse,
    mirrored), like :func:`tracker.registration.icp_open3d`."""
    source = np.asarray(source, dtype=np.float64).reshape(-1, 2)
    target = np.ascontiguousarray(np.asarray(target, dtype=np.float64).reshape(-1, 2))
    if len(source) == 0 or len(target) == 0:
        return np.eye(3), 0.0, 0.0, False
    rc = float(cfg.max_correspondence_distance)
    grid = _build_index(target, np.array([0, len(target)], np.int64), rc, CELL)
    n = len(source)
    sx, sy = np.ascontiguousarray(source[:, 0]), np.ascontiguousarray(source[:, 1])
    acc, jm = np.empty(8), np.full(n, -2, np.int64)
    nc, fitness, rmse, _ = _match(
        sx, sy, n, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0, grid, 1.0 / CELL, rc * rc, acc, jm
    )
    r00, r01, r10, r11, t0, t1, fitness, rmse, _ = _icp(
        sx, sy, n, nc, fitness, rmse, 0, grid, 1.0 / CELL, rc * rc, int(cfg.max_iterations),
        float(cfg.relative_fitness), float(cfg.relative_rmse), cfg.transform == "translation", acc, jm,
    )  # fmt: skip
    T = np.array([[r00, r01, t0], [r10, r11, t1], [0.0, 0.0, 1.0]])
    return T, float(fitness), float(rmse), bool(r00 * r11 - r01 * r10 < 0)


@njit(cache=True)
def fill_frames_compiled(images, x, y, starts):
    """:func:`tracker.binning.fill_frames` compiled: one pass over the events, no index arrays."""
    for j in range(len(starts) - 1):
        img = images[j]
        for i in range(starts[j], starts[j + 1]):
            img[y[i], x[i]] = 255


# §3.4 (tracker.discard), the same function compiled: ~10 us per event frame instead of ~80 us in numpy (60 features)
move_and_discard_compiled = njit(cache=True)(move_and_discard_arrays)


@njit(cache=True)
def _register_discard(image, centers, A, slots, starved, half, rf2, rc2, max_iter, rel_fit, rel_rmse, translation,
                      min_data, grid, inv_cell, m, w, h, max_step, max_starved):  # fmt: skip
    """:func:`_register` then the §3.4 rule (:data:`move_and_discard_compiled`) on its result, in one call."""
    T, n_data, ok, fit, rmse, n_iter = _register(
        image,
        centers,
        A,
        slots,
        half,
        rf2,
        rc2,
        max_iter,
        rel_fit,
        rel_rmse,
        translation,
        min_data,
        grid,
        inv_cell,
    )
    return move_and_discard_compiled(T, ok, centers, A, starved, m, w, h, max_step, max_starved)


def register_and_discard_fast(
    event_image: np.ndarray,
    bank: FeatureBank,
    half: int,
    tracking: TrackingConfig,
    icp: IcpConfig,
    sensor_size: tuple[int, int],
) -> Discarded:
    """:func:`register_fast_bank` and :func:`tracker.discard.move_and_discard` of one event frame in one compiled
    call (one dispatch per event frame instead of two, and no intermediate :class:`BatchRegistration`); the same
    numbers."""
    if len(bank) == 0:
        return Discarded(0, 0, 0)
    *params, radius = _params(half, tracking, icp)
    out = _register_discard(
        np.ascontiguousarray(event_image, dtype=np.uint8),
        np.ascontiguousarray(bank.centers),
        np.ascontiguousarray(bank.A),
        bank.slots,
        bank.starved,
        *params,
        _index(bank, radius),
        1.0 / CELL,
        *rule_args(tracking, half, sensor_size),
    )
    return apply_discard(bank, out)
