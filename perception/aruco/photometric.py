"""Photometric refinement of a marker's pose: the whole cell pattern rendered through the camera and fitted to the image.

The edge-point fit (:func:`perception.aruco.pattern_pose.refine_pose_by_pattern`) measures each cell boundary on its own intensity
profile, which assumes the intensity has settled between neighbouring boundaries. With optical blur and cells of
2-4 px it has not: neighbouring edges leak into each other's profiles and bias them, which at range shows as tilt.
Here the image near the boundaries is modelled instead:

    I(p) = dark(p) + (light(p) - dark(p)) * W(p) ** gamma

where W(p) is the white fraction of the marker's cell grid (quiet zone ring included) seen through the pixel p's box
and a Gaussian blur of ``blur`` px, both mapped into the marker plane through the local Jacobian of the pose's
projection; dark and light are affine in the marker plane
(uneven lighting), solved linearly at every evaluation; gamma takes an encoded (non-linear) intensity response.
The pose (6), blur and gamma are fitted by Levenberg-Marquardt on the pixels whose model is neither black nor white.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from perception.camera import CameraModel


@dataclass(frozen=True)
class PhotometricFit:
    rvec: np.ndarray
    tvec: np.ndarray
    blur_px: float  # fitted Gaussian blur (std, px) beyond the pixel's own extent
    gamma: float  # fitted intensity exponent
    rms: float  # grey levels, over the fitted pixels
    rms_start: float  # the same at the starting pose (blur 0.5 px, gamma 1)
    pixels: int


# Phi and phi tabulated on [-_ZMAX, _ZMAX] (linear interpolation errs by < 1e-6): the kernel's cost is these lookups
_ZMAX, _ZSTEP = 8.0, 1.0 / 256.0
_ZGRID = np.arange(-_ZMAX, _ZMAX + _ZSTEP / 2, _ZSTEP)
_PHI_TABLE = np.array([0.5 * (1.0 + math.erf(z / math.sqrt(2.0))) for z in _ZGRID])
_PDF_TABLE = np.exp(-0.5 * _ZGRID**2) / math.sqrt(2.0 * math.pi)


@njit(cache=True, inline="always")
def _phi_pdf(z: float):
    """(Phi(z), phi(z)) from the tables."""
    if z <= -_ZMAX:
        return 0.0, 0.0
    if z >= _ZMAX:
        return 1.0, 0.0
    f = (z + _ZMAX) / _ZSTEP
    k = int(f)
    a = f - k
    return (
        _PHI_TABLE[k] + a * (_PHI_TABLE[k + 1] - _PHI_TABLE[k]),
        _PDF_TABLE[k] + a * (_PDF_TABLE[k + 1] - _PDF_TABLE[k]),
    )


@njit(cache=True)
def _box_phi(c: float, a: float, sigma: float):
    """(B, dB/dc, dB/dsigma): B is the mean of Phi((c - s) / sigma) over s in [-a, a], a step at c seen through a
    box of half-width a and a Gaussian of std sigma (F(z) = z Phi(z) + phi(z) is the antiderivative of Phi)."""
    zp, zm = (c + a) / sigma, (c - a) / sigma
    pp, gp = _phi_pdf(zp)
    pm, gm = _phi_pdf(zm)
    return sigma * (zp * pp + gp - zm * pm - gm) / (2.0 * a), (pp - pm) / (2.0 * a), (gp - gm) / (2.0 * a)


@njit(cache=True)
def _white_fraction(xm, ym, ax, ay, sx, sy, white, x_left, y_top, cell, out, dx, dy, ds):
    """White fraction of the cell grid ``white`` (rows from the top edge y_top down, columns from the left edge
    x_left right; outside the grid: white) seen through a box of half-widths (ax, ay) and a Gaussian (sx, sy), all in
    marker units, centred at each (xm, ym); its derivatives along x and y into ``dx``, ``dy`` and with respect to a
    common scale of both blurs (d/dk of W with (sx, sy) -> k (sx, sy), at k = 1) into ``ds``."""
    n_r, n_c = white.shape
    bx = np.empty(8)
    dbx = np.empty(8)
    by = np.empty(8)
    dby = np.empty(8)
    sbx = np.empty(8)
    sby = np.empty(8)
    for i in range(xm.shape[0]):
        j0 = int(math.floor((xm[i] - x_left) / cell))
        r0 = int(math.floor((y_top - ym[i]) / cell))
        kx = min(3, int(math.ceil((3.0 * sx[i] + ax[i]) / cell)))
        ky = min(3, int(math.ceil((3.0 * sy[i] + ay[i]) / cell)))
        # steps at the column boundaries x_left + c cell (c = j0 - kx .. j0 + kx + 1), as seen from the point:
        # B(boundary - x): the share of the blurred pixel left of the boundary; a column's weight is B(right) - B(left)
        for k in range(2 * kx + 2):
            b, d, e = _box_phi(x_left + (j0 - kx + k) * cell - xm[i], ax[i], sx[i])
            bx[k], dbx[k], sbx[k] = b, d, e * sx[i]
        for k in range(
            2 * ky + 2
        ):  # row boundaries from the top: y_top - r cell (r = r0 - ky .. r0 + ky + 1)
            b, d, e = _box_phi(y_top - (r0 - ky + k) * cell - ym[i], ay[i], sy[i])
            by[k], dby[k], sby[k] = b, d, e * sy[i]
        acc = 0.0
        gx = 0.0
        gy = 0.0
        gs = 0.0
        wy_sum = 0.0
        dwy_sum = 0.0
        swy_sum = 0.0
        for kr in range(2 * ky + 1):
            r = r0 - ky + kr
            wy = by[kr] - by[kr + 1]  # between the row's upper and lower boundaries
            dwy = -(dby[kr] - dby[kr + 1])  # d/dy (the boundary offsets are boundary - y)
            swy = sby[kr] - sby[kr + 1]
            wy_sum += wy
            dwy_sum += dwy
            swy_sum += swy
            row = 0.0
            drow = 0.0
            srow = 0.0
            for kc in range(2 * kx + 1):
                c = j0 - kx + kc
                w = 1.0 if (r < 0 or r >= n_r or c < 0 or c >= n_c) else white[r, c]
                if w == 0.0:
                    continue
                row += (bx[kc + 1] - bx[kc]) * w
                drow += -(dbx[kc + 1] - dbx[kc]) * w
                srow += (sbx[kc + 1] - sbx[kc]) * w
            acc += wy * row
            gx += wy * drow
            gy += dwy * row
            gs += wy * srow + swy * row
        out[i] = acc + (1.0 - wy_sum)  # the far tails beyond the window: white (they are near zero)
        dx[i] = gx
        dy[i] = gy - dwy_sum
        ds[i] = gs - swy_sum
    return out


@njit(cache=True)
def _plane_coords(rays, Hinv, Hm, fx, fy, out):
    """Per ray: its marker-plane point (x, y) through Hinv, and from the pinhole projection's Jacobian
    d(u, v)/d(x, y) there (distortion ignored for the blur's shape) the pixel's box half-widths along the marker
    axes (shrunk to the footprint's area, as sim.raster does) and an isotropic image Gaussian's std factors."""
    for i in range(rays.shape[0]):
        q0 = Hinv[0, 0] * rays[i, 0] + Hinv[0, 1] * rays[i, 1] + Hinv[0, 2] * rays[i, 2]
        q1 = Hinv[1, 0] * rays[i, 0] + Hinv[1, 1] * rays[i, 1] + Hinv[1, 2] * rays[i, 2]
        q2 = Hinv[2, 0] * rays[i, 0] + Hinv[2, 1] * rays[i, 1] + Hinv[2, 2] * rays[i, 2]
        x, y = q0 / q2, q1 / q2
        p0 = Hm[0, 0] * x + Hm[0, 1] * y + Hm[0, 2]
        p1 = Hm[1, 0] * x + Hm[1, 1] * y + Hm[1, 2]
        iz = 1.0 / (Hm[2, 0] * x + Hm[2, 1] * y + Hm[2, 2])
        du_dx = fx * (Hm[0, 0] - p0 * iz * Hm[2, 0]) * iz
        du_dy = fx * (Hm[0, 1] - p0 * iz * Hm[2, 1]) * iz
        dv_dx = fy * (Hm[1, 0] - p1 * iz * Hm[2, 0]) * iz
        dv_dy = fy * (Hm[1, 1] - p1 * iz * Hm[2, 1]) * iz
        det = du_dx * dv_dy - du_dy * dv_dx
        if abs(det) < 1e-30:
            det = 1e-30
        i00, i01, i10, i11 = dv_dy / det, -du_dy / det, -dv_dx / det, du_dx / det
        ax = 0.5 * (abs(i00) + abs(i01))
        ay = 0.5 * (abs(i10) + abs(i11))
        k = math.sqrt(abs(i00 * i11 - i01 * i10) / max(4.0 * ax * ay, 1e-30))
        out[0, i], out[1, i] = x, y
        out[2, i], out[3, i] = ax * k, ay * k
        out[4, i], out[5, i] = math.hypot(i00, i01), math.hypot(i10, i11)


def _pixel_rays(pixels: np.ndarray, camera: CameraModel) -> np.ndarray:
    """N x 3 undistorted rays (x, y, 1) of integer pixel centres (without distortion: K's inverse alone)."""
    if not np.any(camera.dist):
        return np.column_stack([pixels.astype(np.float64), np.ones(len(pixels))]) @ np.linalg.inv(camera.K).T
    und = cv2.undistortPoints(pixels.reshape(-1, 1, 2).astype(np.float64), camera.K, camera.dist).reshape(
        -1, 2
    )
    return np.column_stack([und, np.ones(len(und))])


def _plane_homography(rvec, tvec) -> np.ndarray:
    """The 3 x 3 map of marker-plane points (x, y, 1) to camera rays for a pose."""
    H = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    H[:, 2] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return H


def white_grid(black_cells: np.ndarray) -> np.ndarray:
    """The marker's cells (True = black, border included) inside a one-cell white ring, as floats (1 = white)."""
    b = np.asarray(black_cells, dtype=bool)
    g = np.ones((b.shape[0] + 2, b.shape[1] + 2))
    g[1:-1, 1:-1] = ~b
    return g


class _Model:
    """The marker seen by one camera: per selected pixel, its undistorted ray; evaluates residuals for parameters."""

    def __init__(self, gray, camera: CameraModel, grid, marker_size: float, pixels: np.ndarray, rays=None):
        self.camera = camera
        self.grid = np.ascontiguousarray(grid, dtype=np.float64)
        self.cells = grid.shape[0] - 2  # the marker's own cells per side (border included)
        self.cell = marker_size / self.cells
        self.size = marker_size
        self.x_left = -marker_size / 2 - self.cell
        self.y_top = marker_size / 2 + self.cell
        self.I = gray[pixels[:, 1], pixels[:, 0]].astype(np.float64)
        self.rays = np.ascontiguousarray(_pixel_rays(pixels, camera) if rays is None else rays)
        self.fx, self.fy = float(camera.K[0, 0]), float(camera.K[1, 1])
        self._last_model = None  # (parameters, _model_at(...)) of the last evaluation

    def _model_at(self, params):
        """(W, dW/dx, dW/dy, dW/dblur, x, y, max(W, 1e-9), its gamma power, residuals, contrast, lighting design)
        at ``params``, kept for the last parameters asked (the Jacobian at an accepted step is taken where its
        residuals were just evaluated). One compiled call (:func:`_model_kernel`)."""
        key = np.ascontiguousarray(params[:8], dtype=np.float64)
        if self._last_model is not None and np.array_equal(self._last_model[0], key):
            return self._last_model[1]
        out = _model_kernel(
            key, self.rays, self.fx, self.fy, self.grid, self.x_left, self.y_top, self.cell, self.size, self.I
        )
        self._last_model = (key.copy(), out)
        return out

    def residuals(self, params):
        """Residuals (grey levels) of parameters (rvec, tvec, blur, gamma), the lighting solved linearly."""
        return self._model_at(params)[8]

    def jacobian(self, params):
        """(residuals, N x 14 Jacobian): pose through the marker coordinates (finite differences of the cheap ray
        intersection, then dW/dx, dW/dy in closed form), blur and gamma in closed form, then the 6 lighting
        coefficients (at their linear solution): solving for all together keeps the coupling of tilt and lighting
        gradient in each step (holding the lighting fixed converges slowly along it)."""
        W, gx, gy, gb, x, y, Wc, Wg, r, contrast, A = self._model_at(params)
        key = np.ascontiguousarray(params[:8], dtype=np.float64)
        return r, _jacobian_kernel(key, self.rays, x, y, gx, gy, gb, Wc, Wg, contrast, A)


@njit(cache=True)
def _rotation(rx, ry, rz):  # pragma: no cover - compiled
    """The rotation matrix of a rotation vector (Rodrigues' formula, as cv2.Rodrigues)."""
    th = math.sqrt(rx * rx + ry * ry + rz * rz)
    R = np.eye(3)
    if th > 1e-15:
        ux, uy, uz = rx / th, ry / th, rz / th
        c, sn = math.cos(th), math.sin(th)
        C = 1.0 - c
        R[0, 0], R[0, 1], R[0, 2] = c + ux * ux * C, ux * uy * C - uz * sn, ux * uz * C + uy * sn
        R[1, 0], R[1, 1], R[1, 2] = uy * ux * C + uz * sn, c + uy * uy * C, uy * uz * C - ux * sn
        R[2, 0], R[2, 1], R[2, 2] = uz * ux * C - uy * sn, uz * uy * C + ux * sn, c + uz * uz * C
    return R


@njit(cache=True)
def _homography_of(p):  # pragma: no cover - compiled
    """:func:`_plane_homography` of the pose p[:6] (rvec, tvec)."""
    H = _rotation(p[0], p[1], p[2])
    H[0, 2], H[1, 2], H[2, 2] = p[3], p[4], p[5]
    return H


@njit(cache=True)
def _model_kernel(p, rays, fx, fy, grid, x_left, y_top, cell, size, intensity):  # pragma: no cover - compiled
    """The model at parameters p (rvec, tvec, blur, gamma): W (the white fraction, clipped to [0, 1]) and its
    derivatives along x, y and the blur, the marker-plane x, y of each ray, max(W, 1e-9) and its gamma power, then
    the lighting (dark and light affine in the marker plane) solved linearly: residuals, contrast, design matrix."""
    n = rays.shape[0]
    Hm = _homography_of(p)
    c = np.empty((6, n))
    _plane_coords(rays, np.linalg.inv(Hm), Hm, fx, fy, c)
    s = max(abs(p[6]), 0.02)
    W, gx, gy, gs = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    _white_fraction(c[0], c[1], c[2], c[3], s * c[4], s * c[5], grid, x_left, y_top, cell, W, gx, gy, gs)
    gamma = max(p[7], 0.2)
    x, y = c[0].copy(), c[1].copy()
    gb, Wc, Wg = np.empty(n), np.empty(n), np.empty(n)
    A = np.empty((n, 6))
    for i in range(n):
        W[i] = min(max(W[i], 0.0), 1.0)
        gb[i] = gs[i] / s
        Wc[i] = max(W[i], 1e-9)
        Wg[i] = Wc[i] ** gamma
        xs, ys = x[i] / size, y[i] / size
        A[i, 0] = 1.0 - Wg[i]
        A[i, 1] = A[i, 0] * xs
        A[i, 2] = A[i, 0] * ys
        A[i, 3] = Wg[i]
        A[i, 4] = Wg[i] * xs
        A[i, 5] = Wg[i] * ys
    AtA = np.zeros((6, 6))
    rhs = np.zeros(6)
    for i in range(n):
        for a in range(6):
            rhs[a] += A[i, a] * intensity[i]
            for b in range(6):
                AtA[a, b] += A[i, a] * A[i, b]
    tr = 0.0
    for a in range(6):
        tr += AtA[a, a]
    for a in range(6):
        AtA[a, a] += 1e-9 * tr
    coef = np.linalg.solve(AtA, rhs)
    r, contrast = np.empty(n), np.empty(n)
    for i in range(n):
        xs, ys = x[i] / size, y[i] / size
        contrast[i] = (coef[3] - coef[0]) + (coef[4] - coef[1]) * xs + (coef[5] - coef[2]) * ys
        m = 0.0
        for a in range(6):
            m += A[i, a] * coef[a]
        r[i] = intensity[i] - m
    return W, gx, gy, gb, x, y, Wc, Wg, r, contrast, A


@njit(cache=True)
def _jacobian_kernel(p, rays, x, y, gx, gy, gb, Wc, Wg, contrast, A):  # pragma: no cover - compiled
    """N x 14 Jacobian of the residuals at p (see :meth:`_Model.jacobian`): the pose by finite differences of the
    ray-plane intersections, blur and gamma in closed form, the lighting coefficients (minus the design)."""
    n = rays.shape[0]
    gamma = max(p[7], 0.2)
    blur_on = (1.0 if p[6] >= 0 else -1.0) * (1.0 if abs(p[6]) > 0.02 else 0.0)
    J = np.empty((n, 14))
    dM = np.empty(n)
    for i in range(n):
        dM[i] = contrast[i] * gamma * Wc[i] ** (gamma - 1.0)
        J[i, 6] = -dM[i] * gb[i] * blur_on
        J[i, 7] = -contrast[i] * Wg[i] * math.log(Wc[i])
        for a in range(6):
            J[i, 8 + a] = -A[i, a]
    ht = 1e-6 * max(abs(p[5]), 1e-3)
    for k in range(6):
        q = p[:6].copy()
        h = 1e-6 if k < 3 else ht
        q[k] += h
        Hi = np.linalg.inv(_homography_of(q))
        for i in range(n):
            r0, r1, r2 = rays[i, 0], rays[i, 1], rays[i, 2]
            w = Hi[2, 0] * r0 + Hi[2, 1] * r1 + Hi[2, 2] * r2
            xk = (Hi[0, 0] * r0 + Hi[0, 1] * r1 + Hi[0, 2] * r2) / w
            yk = (Hi[1, 0] * r0 + Hi[1, 1] * r1 + Hi[1, 2] * r2) / w
            J[i, k] = -dM[i] * (gx[i] * (xk - x[i]) + gy[i] * (yk - y[i])) / h
    return J


@njit(cache=True)
def _near_boundary(r0, r1, r2, Hinv, grid, x_left, y_top, cell, m, band):  # pragma: no cover - compiled
    """Whether the ray (r0, r1, r2) meets the marker plane (through Hinv) in front of the camera, within ``m`` of
    the centre along both axes, and within ``band`` (marker units) of a boundary between cells of different colour
    of ``grid`` (1 = white; outside it: white)."""
    n_g = grid.shape[0]
    q0 = Hinv[0, 0] * r0 + Hinv[0, 1] * r1 + Hinv[0, 2] * r2
    q1 = Hinv[1, 0] * r0 + Hinv[1, 1] * r1 + Hinv[1, 2] * r2
    q2 = Hinv[2, 0] * r0 + Hinv[2, 1] * r1 + Hinv[2, 2] * r2
    x, y = q0 / q2, q1 / q2
    if not (q2 > 0 and abs(x) <= m and abs(y) <= m):
        return False
    fx, fy = (x - x_left) / cell, (y_top - y) / cell
    row, col = int(math.floor(fy)), int(math.floor(fx))
    jx, jy = int(np.rint(fx)), int(np.rint(fy))
    if abs(fx - jx) * cell < band:
        a = grid[row, jx - 1] if (0 <= row < n_g and 0 <= jx - 1 < n_g) else 1.0
        b = grid[row, jx] if (0 <= row < n_g and 0 <= jx < n_g) else 1.0
        if a != b:
            return True
    if abs(fy - jy) * cell < band:
        a = grid[jy - 1, col] if (0 <= jy - 1 < n_g and 0 <= col < n_g) else 1.0
        b = grid[jy, col] if (0 <= jy < n_g and 0 <= col < n_g) else 1.0
        return a != b
    return False


@njit(cache=True)
def _near_boundaries(rays, Hinv, grid, x_left, y_top, cell, m, band):  # pragma: no cover - compiled
    """:func:`_near_boundary` of each ray."""
    keep = np.zeros(rays.shape[0], np.bool_)
    for i in range(rays.shape[0]):
        keep[i] = _near_boundary(rays[i, 0], rays[i, 1], rays[i, 2], Hinv, grid, x_left, y_top, cell, m, band)
    return keep


@njit(cache=True)
def _near_boundaries_pinhole(
    u0, u1, v0, v1, Kinv, Hinv, grid, x_left, y_top, cell, m, band
):  # pragma: no cover
    """The pixels of the box [u0, u1] x [v0, v1] (row by row) whose pinhole ray (through K's inverse) passes
    :func:`_near_boundary`, and their rays."""
    n = (u1 - u0 + 1) * (v1 - v0 + 1)
    pix = np.empty((n, 2), np.int64)
    rays = np.empty((n, 3))
    k = 0
    for v in range(v0, v1 + 1):
        for u in range(u0, u1 + 1):
            r0 = Kinv[0, 0] * u + Kinv[0, 1] * v + Kinv[0, 2]
            r1 = Kinv[1, 0] * u + Kinv[1, 1] * v + Kinv[1, 2]
            r2 = Kinv[2, 0] * u + Kinv[2, 1] * v + Kinv[2, 2]
            if _near_boundary(r0, r1, r2, Hinv, grid, x_left, y_top, cell, m, band):
                pix[k, 0], pix[k, 1] = u, v
                rays[k, 0], rays[k, 1], rays[k, 2] = r0, r1, r2
                k += 1
    return pix[:k].copy(), rays[:k].copy()


def select_pixels(gray, camera, grid, marker_size, rvec, tvec, band_px=2.5, max_pixels=800, seed=0):
    """Pixels within half a cell of the black square and within ``band_px`` of a boundary between cells of
    different colour (at the given pose): where the image says something about the pose. At most ``max_pixels``
    (a seeded subsample)."""
    return _select(gray, camera, grid, marker_size, rvec, tvec, band_px, max_pixels, seed)[0]


def _select(gray, camera, grid, marker_size, rvec, tvec, band_px=2.5, max_pixels=800, seed=0):
    """:func:`select_pixels` and the pixels' undistorted rays."""
    n_cells = grid.shape[0] - 2
    cell = marker_size / n_cells
    m = marker_size / 2 + 0.5 * cell
    outline = np.array([[-m, m, 0.0], [m, m, 0.0], [m, -m, 0.0], [-m, -m, 0.0]])
    Hm = _plane_homography(rvec, tvec)
    uv = camera.project(np.column_stack([outline[:, :2], np.ones(4)]) @ Hm.T)
    H, W = gray.shape
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int), [W - 1, H - 1])
    if u1 <= u0 or v1 <= v0:
        return np.empty((0, 2), dtype=np.int64), np.empty((0, 3))
    side_px = float(np.mean(np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1))) * marker_size / (2 * m)
    band = band_px * marker_size / max(side_px, 1e-9)  # marker units
    x_left, y_top = -marker_size / 2 - cell, marker_size / 2 + cell
    grid = np.ascontiguousarray(grid, dtype=np.float64)
    if not np.any(camera.dist):  # pinhole: the rays from K's inverse, in the same pass
        pix, rays = _near_boundaries_pinhole(
            u0, u1, v0, v1, np.linalg.inv(camera.K), np.linalg.inv(Hm), grid, x_left, y_top, cell, m, band
        )
    else:
        uu, vv = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
        pix = np.column_stack([uu.ravel(), vv.ravel()])
        rays = _pixel_rays(pix, camera)
        keep = _near_boundaries(rays, np.linalg.inv(Hm), grid, x_left, y_top, cell, m, band)
        pix, rays = pix[keep], rays[keep]
    if len(pix) > max_pixels:
        pick = np.sort(np.random.default_rng(seed).choice(len(pix), max_pixels, replace=False))
        pix, rays = pix[pick], rays[pick]
    return pix, rays


def refine_pose_photometric(
    gray: np.ndarray,
    camera: CameraModel,
    grid: np.ndarray,
    marker_size: float,
    rvec: np.ndarray,
    tvec: np.ndarray,
    iterations: int = 3,
    max_pixels: int = 800,
    stop_deg: float = 0.02,
    stop_frac: float = 2e-4,
) -> PhotometricFit | None:
    """Levenberg-Marquardt on (rvec, tvec, blur, gamma) from the given pose; None when too few pixels are usable.
    Stops early after a step that turned the pose less than ``stop_deg`` and moved it less than ``stop_frac`` of
    its distance."""
    pix, rays = _select(gray, camera, grid, marker_size, rvec, tvec, max_pixels=max_pixels)
    if len(pix) < 40:
        return None
    model = _Model(gray, camera, grid, marker_size, pix, rays)
    x = np.concatenate([np.asarray(rvec, float).reshape(3), np.asarray(tvec, float).reshape(3), [0.5, 1.0]])
    rms_start = None
    lam = 1e-4
    for _ in range(iterations):
        r, J = model.jacobian(x)
        cost = float(r @ r)
        if rms_start is None:
            rms_start = math.sqrt(cost / len(r))
        A = J.T @ J
        gvec = J.T @ r
        improved = False
        for _ in range(5):
            try:
                step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), -gvec)
            except np.linalg.LinAlgError:
                return None
            xn = x + step[:8]  # the lighting is solved anew for every evaluation
            rn = model.residuals(xn)
            cn = float(rn @ rn)
            if cn < cost:
                x, cost, lam, improved = xn, cn, max(lam / 3, 1e-7), True
                break
            lam *= 5
        if not improved or (
            np.abs(step[:3]).max() < math.radians(stop_deg)
            and np.linalg.norm(step[3:6]) < stop_frac * np.linalg.norm(x[3:6])
        ):
            break
    if not np.all(np.isfinite(x)):
        return None
    return PhotometricFit(
        x[:3].copy(),
        x[3:6].copy(),
        float(abs(x[6])),
        float(max(x[7], 0.2)),
        math.sqrt(cost / len(model.I)),
        rms_start,
        int(len(model.I)),
    )
