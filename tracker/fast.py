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
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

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


@njit(cache=True, inline="always")
def _feature(pix, npix, k, A, s, rf2, rc2, max_iter, rel_fit, rel_rmse, translation, min_data, grid, inv_cell,
             sx, sy, jm, acc):  # fmt: skip
    """Data points (§3.3.1) and ICP (§3.3.2) of live feature k, whose model is in slot s and moved by ``A[k]``: the
    event pixels of its patch are ``pix[:npix]`` (``y * w + x``, in increasing order: row by row, as a scan of the
    patch reads them; ``(y << 16) | x``, shifts instead of divisions). Returns (ok, the 2 x 3 transform model -> data in the current frame as six numbers, data
    points, fitness, rmse, ICP iterations)."""
    origin, dims, cell_base, start, cxy = grid
    o0, o1, nx, ny, base = origin[s, 0], origin[s, 1], dims[s, 0], dims[s, 1], cell_base[s]
    a00, a01, a10, a11 = A[k, 0, 0], A[k, 0, 1], A[k, 1, 0], A[k, 1, 1]
    ta0, ta1 = A[k, 0, 2], A[k, 1, 2]
    det_a = a00 * a11 - a01 * a10
    b00, b01, b10, b11 = a11 / det_a, -a01 / det_a, -a10 / det_a, a00 / det_a  # A^-1 (not A^T: A drifts)
    # §3.3.1: event pixels of the patch, those within rf of a model point, in the model's detection frame
    n = 0
    nc = 0
    err = 0.0
    for i in range(8):
        acc[i] = 0.0
    for q in range(npix):
        y = pix[q] >> 16
        x = pix[q] & 0xFFFF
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
    if n < min_data or (
        not translation and (_collinear(sx, sy, n) or _singular_start(sx, sy, jm, cxy, n, o0, o1))
    ):
        return False, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, n, 0.0, 0.0, 0
    # §3.3.2: ICP from the identity, data points onto model points
    fitness = nc / n
    rmse = np.sqrt(err / nc) if nc > 0 else 0.0
    r00, r01, r10, r11, t0, t1, fitness, rmse, it = _icp(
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
    if r00 * r11 - r01 * r10 < 0 or fitness == 0.0:  # mirrored, or nothing matched
        return False, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, n, fitness, rmse, it
    # model -> data in the current frame: A T0^-1 A^-1, with T0 = (R, t) found in the detection frame
    i00, i01, i10, i11 = r00, r10, r01, r11  # R^-1 = R^T (R is built from cos / sin)
    j0 = -(i00 * t0 + i01 * t1)
    j1 = -(i10 * t0 + i11 * t1)
    # C = R_A T0^-1 (linear part), then C A^-1
    c00 = a00 * i00 + a01 * i10
    c01 = a00 * i01 + a01 * i11
    c10 = a10 * i00 + a11 * i10
    c11 = a10 * i01 + a11 * i11
    # translation: R_A (T0^-1 (-A^-1 t_A)) + t_A = C (-A_lin^-1 t_A) + R_A j + t_A
    g0 = -(b00 * ta0 + b01 * ta1)
    g1 = -(b10 * ta0 + b11 * ta1)
    return (
        True,
        c00 * b00 + c01 * b10,
        c00 * b01 + c01 * b11,
        c00 * g0 + c01 * g1 + a00 * j0 + a01 * j1 + ta0,
        c10 * b00 + c11 * b10,
        c10 * b01 + c11 * b11,
        c10 * g0 + c11 * g1 + a10 * j0 + a11 * j1 + ta1,
        n,
        fitness,
        rmse,
        it,
    )


@njit(cache=True)
def _scratch(half):
    """Work arrays for one feature's data points and ICP at a time: its patch's event pixels, the data points (x, y),
    their correspondences, and the ICP sums."""
    n_max = (2 * half + 1) * (2 * half + 1)
    return np.empty(n_max, np.int64), np.empty(n_max), np.empty(n_max), np.empty(n_max, np.int64), np.empty(8)


@njit(cache=True)
def _register(image, centers, A, slots, half, rf2, rc2, max_iter, rel_fit, rel_rmse, translation, min_data, grid,
              inv_cell):  # fmt: skip
    """Data points and ICP of every feature on an event image; returns the fields of a BatchRegistration and the
    ICP iterations."""
    n_k = len(centers)
    h, w = image.shape
    T_out = np.zeros((n_k, 3, 3))
    n_data = np.zeros(n_k, np.int64)
    ok = np.zeros(n_k, np.bool_)
    fit_out = np.zeros(n_k)
    rmse_out = np.zeros(n_k)
    pix, sx, sy, jm, acc = _scratch(half)
    n_iter = np.zeros(n_k, np.int64)
    for k in range(n_k):
        cx = int(np.rint(centers[k, 0]))
        cy = int(np.rint(centers[k, 1]))
        npix = 0
        for y in range(max(cy - half, 0), min(cy + half + 1, h)):
            for x in range(max(cx - half, 0), min(cx + half + 1, w)):
                if image[y, x] != 0:
                    pix[npix] = (y << 16) | x
                    npix += 1
        ok[k], t00, t01, t02, t10, t11, t12, n_data[k], fit_out[k], rmse_out[k], n_iter[k] = _feature(
            pix, npix, k, A, slots[k], rf2, rc2, max_iter, rel_fit, rel_rmse, translation, min_data, grid,
            inv_cell, sx, sy, jm, acc,
        )  # fmt: skip
        T_out[k, 0, 0], T_out[k, 0, 1], T_out[k, 0, 2] = t00, t01, t02
        T_out[k, 1, 0], T_out[k, 1, 1], T_out[k, 1, 2] = t10, t11, t12
        T_out[k, 2, 2] = 1.0
    return T_out, n_data, ok, fit_out, rmse_out, n_iter


@intrinsic
def _trailing_zeros(typingctx, v):
    """Count of trailing zero bits of a uint64 (LLVM's cttz; v != 0)."""

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return types.uint64(types.uint64), codegen


@njit(cache=True, inline="always")
def _patch_pixels(bits, cx_f, cy_f, half, w, h, pix):
    """The event pixels of the patch around (cx_f, cy_f) (rounded, clipped to the image), read from the bit image
    ``bits`` row by row and left to right into ``pix`` as ``(y << 16) | x``; returns their number."""
    cx = int(np.rint(cx_f))
    cy = int(np.rint(cy_f))
    x0, x1 = max(cx - half, 0), min(cx + half, w - 1)
    last = bits.shape[1] - 1
    n = 0
    for y in range(max(cy - half, 0), min(cy + half + 1, h)):
        for xs in range(x0, x1 + 1, 32):  # up to 32 pixels of the row at a time, any patch size
            word = xs >> 6
            off = np.uint64(xs & 63)
            v = bits[y, word] >> off
            if off > 0 and word < last:
                v |= bits[y, word + 1] << (np.uint64(64) - off)
            v &= (np.uint64(1) << np.uint64(min(x1 - xs + 1, 32))) - np.uint64(1)
            while v:
                pix[n] = (y << 16) | (xs + int(_trailing_zeros(v)))
                n += 1
                v &= v - np.uint64(1)
    return n


@njit(cache=True)
def _run_frames(x, y, starts, t, t_end, j0, j1, w, h, centers, A, starved, slots, ids, n_live, half, rf2, rc2,
                max_iter, rel_fit, rel_rmse, translation, min_data, grid, inv_cell, m, max_step, max_starved,
                min_live, stop_t, bits, out_ids, out_xy, row_end, dropped):  # fmt: skip
    """Event frames ``j0 .. j1 - 1`` of one block of events (frame j: events ``starts[j]:starts[j + 1]`` of ``x``,
    ``y``, stamped ``t[j]``), registered and discarded (§3.3, §3.4) one after the other in one call, straight from
    the events: no event image is built.

    The live features are the first ``n_live`` entries of ``centers``, ``A``, ``starved``, ``slots`` and ``ids``,
    moved and compacted in place frame by frame. The rows of the survivors of frame j (id, corner) are appended to
    ``out_ids`` / ``out_xy``, ``row_end[j - j0]`` ends them; ``dropped`` adds the discards by reason (data points,
    step, border). The run stops before a frame ending at or after ``stop_t`` (a reinitialisation frame is then
    due), and after a frame that leaves no feature or fewer than ``min_live``. Returns (frames done, live features).

    A frame's events are set as bits of ``bits`` (H x ceil(W / 64) uint64, zero, zeroed again after the frame):
    each feature reads its patch's event pixels from there row by row, as a scan of the event image would, for
    the same numbers as :func:`_register` on :func:`tracker.binning.event_image` and
    :func:`tracker.discard.move_and_discard_arrays`, bit for bit."""
    pix, sx, sy, jm, acc = _scratch(half)
    r = 0
    done = 0
    K = n_live
    for j in range(j0, j1):
        if t_end[j] >= stop_t:
            break
        for i in range(starts[j], starts[j + 1]):  # the frame's event pixels as bits
            xi = np.uint64(x[i])
            bits[y[i], xi >> np.uint64(6)] |= np.uint64(1) << (xi & np.uint64(63))
        # registration and §3.4, the survivors compacted in place
        kept = 0
        for k in range(K):
            n = _patch_pixels(bits, centers[k, 0], centers[k, 1], half, w, h, pix)
            ok, t00, t01, t02, t10, t11, t12, _, _, _, _ = _feature(
                pix, n, k, A, slots[k], rf2, rc2, max_iter, rel_fit, rel_rmse, translation, min_data, grid,
                inv_cell, sx, sy, jm, acc,
            )  # fmt: skip
            x0, y0 = centers[k, 0], centers[k, 1]
            xn = t00 * x0 + t01 * y0 + t02
            yn = t10 * x0 + t11 * y0 + t12
            st = 0 if ok else starved[k] + 1
            if not ok and st > max_starved:
                dropped[0] += 1
                continue
            if ok and max_step > 0 and np.hypot(xn - x0, yn - y0) > max_step:
                dropped[1] += 1
                continue
            if ok and (xn < m or xn > w - 1 - m or yn < m or yn > h - 1 - m):
                dropped[2] += 1
                continue
            for b in range(3):  # T A, T's last row (0, 0, 1), term by term as move_and_discard_arrays
                a0, a1, a2 = A[k, 0, b], A[k, 1, b], A[k, 2, b]
                A[kept, 0, b] = t00 * a0 + t01 * a1 + t02 * a2
                A[kept, 1, b] = t10 * a0 + t11 * a1 + t12 * a2
                A[kept, 2, b] = 0.0 * a0 + 0.0 * a1 + 1.0 * a2
            centers[kept, 0], centers[kept, 1] = xn, yn
            starved[kept], slots[kept], ids[kept] = st, slots[k], ids[k]
            out_ids[r] = ids[kept]
            out_xy[r, 0], out_xy[r, 1] = xn, yn
            r += 1
            kept += 1
        K = kept
        for i in range(starts[j], starts[j + 1]):
            bits[y[i], np.uint64(x[i]) >> np.uint64(6)] = 0
        row_end[j - j0] = r
        done += 1
        if K == 0 or K < min_live:
            break
    return done, K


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


class FrameRun(NamedTuple):
    """What :func:`run_frames` did: ``frames`` event frames; frame i's rows (the ids and corners of its survivors) are
    ``ids[row_end[i - 1]:row_end[i]]`` and ``xy[...]``; the features it discarded, by reason."""

    frames: int
    ids: np.ndarray
    xy: np.ndarray
    row_end: np.ndarray
    dropped: Discarded


def run_frames(
    block: np.ndarray,
    starts: np.ndarray,
    t: np.ndarray,
    t_end: np.ndarray,
    bank: FeatureBank,
    half: int,
    tracking: TrackingConfig,
    icp: IcpConfig,
    sensor_size: tuple[int, int],
    bits: np.ndarray,
    min_live: float,
    stop_t: float,
) -> FrameRun:
    """Consecutive event frames of one event ``block`` (frame j: ``block[starts[j]:starts[j + 1]]`` stamped
    ``t[j]``, ending at ``t_end[j]``) registered and discarded in one compiled call (:func:`_run_frames`), until a
    frame leaves no feature or fewer than ``min_live``, or before the first frame ending at or after ``stop_t``.
    The bank ends as the per-frame path (:func:`register_and_discard_fast` on each frame's image) leaves it; its
    arrays are replaced, never changed in place. ``bits`` is a zeroed H x ceil(W / 64) uint64 scratch (kept zeroed)."""
    n_frames = len(t)
    k = len(bank)
    if n_frames == 0 or k == 0:
        return FrameRun(0, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, np.int64), Discarded(0, 0, 0))
    *params, radius = _params(half, tracking, icp)
    w, h = sensor_size
    centers, A = bank.centers.copy(), bank.A.copy()
    starved, slots, ids = bank.starved.copy(), bank.slots.copy(), bank.ids.copy()
    out_ids = np.empty(n_frames * k, np.int64)
    out_xy = np.empty((n_frames * k, 2))
    row_end = np.zeros(n_frames, np.int64)
    dropped = np.zeros(3, np.int64)
    m, _, _, max_step, max_starved = rule_args(tracking, half, sensor_size)
    done, k = _run_frames(
        block["x"], block["y"], starts, t, t_end, 0, n_frames, int(w), int(h), centers, A, starved, slots, ids, k,
        *params, _index(bank, radius), 1.0 / CELL, m, max_step, max_starved, float(min_live), float(stop_t), bits,
        out_ids, out_xy, row_end, dropped,
    )  # fmt: skip
    bank.centers, bank.A, bank.starved = centers[:k], A[:k], starved[:k]
    bank.slots, bank.ids = slots[:k], ids[:k]
    rows = int(row_end[done - 1]) if done else 0
    return FrameRun(
        done, out_ids[:rows], out_xy[:rows], row_end[:done], Discarded(*(int(v) for v in dropped))
    )


@njit(cache=True)
def _events_valid(x, y, t, p, w, h):
    """One pass over the events: finite times that never go back, polarity -1 or +1, and (w > 0) pixels inside a
    w x h sensor."""
    n = len(t)
    if not (np.isfinite(t[0]) and np.isfinite(t[n - 1])):
        return False
    for i in range(n):
        if (i > 0 and not t[i] >= t[i - 1]) or (p[i] != 1 and p[i] != -1):
            return False
        if w > 0 and (x[i] >= w or y[i] >= h):
            return False
    return True


def events_valid(events: np.ndarray, sensor_size: tuple[int, int] | None) -> bool:
    """:func:`tracker.events.all_valid_numpy` in one compiled pass instead of six numpy passes over the event fields
    (shapes_6dof, 1.7 M events: ~14 ms a run in numpy)."""
    w, h = sensor_size if sensor_size is not None else (0, 0)
    return bool(_events_valid(events["x"], events["y"], events["t"], events["p"], int(w), int(h)))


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
