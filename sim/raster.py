"""A fast software rasteriser for the static world (numba), an alternative to pybullet's TinyRenderer.

It draws the triangles of the world built from a :class:`WorldSpec` (floor tiles, walls, obstacles, marker boxes and
textured marker quads) through an OpenCV pinhole ``K``: pixel (u, v) is sampled at its centre, integer coordinates,
exactly as :func:`sim.camera.project` maps points; depth is metric along the optical axis; textures are mapped
perspective-correctly and area-sampled: a pixel shows the mean of the texture over its footprint (the box in texture
space spanned by the pixel's texture-coordinate derivatives, scaled to the footprint's area, integrated exactly from a
summed-area table), as a sensor's pixel integrates the light falling on it. Point sampling the nearest texel (what
TinyRenderer does) puts a texture edge seen square-on only on whole (or 1/s with s x s supersampling) pixel steps,
a systematic error that biases sub-pixel edge measurements. Shading is flat: base colour x (ambient + diffuse x max(0, n . light)).
Moving bodies (the robot itself) are not drawn: the forward camera never sees its own robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from sim.markers import marker_texture, texture_half_width
from sim.world_spec import FLOOR_COLORS, FLOOR_TILE, WorldSpec, marker_pose

LIGHT = np.array([0.4, 0.25, 0.88]) / np.linalg.norm([0.4, 0.25, 0.88])  # walls facing different ways differ
AMBIENT, DIFFUSE = 0.55, 0.45
BACKGROUND = (255, 255, 255)  # the sky, as TinyRenderer's
_CYLINDER_SEGMENTS = 24


@dataclass(frozen=True, eq=False)
class Scene:
    tris: np.ndarray  # N x 3 x 3 world vertices, counter-clockwise seen from outside
    normals: np.ndarray  # N x 3 outward unit normals
    colors: np.ndarray  # N x 3 float, shaded, 0..255
    tex_id: np.ndarray  # N int32, -1: flat colour
    tex_rc: np.ndarray  # N x 3 x 2 float (row, col) texel coordinates of the vertices
    # T x (S + 1) x (S + 1) summed-area tables of the (padded, grey) textures: sat[t, i, j] = texture t[:i, :j].sum()
    sat: np.ndarray
    # bounding spheres of the triangles (centroid, farthest vertex), derived: the view-frustum test in render()
    centres: np.ndarray = field(init=False)
    radii: np.ndarray = field(init=False)

    def __post_init__(self):
        centres = self.tris.mean(axis=1)
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "radii", np.linalg.norm(self.tris - centres[:, None, :], axis=2).max(axis=1))


class _Builder:
    def __init__(self):
        self.tris, self.normals, self.colors, self.tex, self.rc = [], [], [], [], []
        self.textures: list[np.ndarray] = []

    def quad(self, a, b, c, d, color, tex=-1, rc=None):
        """Quad a b c d, counter-clockwise seen from the side it faces."""
        a, b, c, d = (np.asarray(p, dtype=np.float64) for p in (a, b, c, d))
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        shade = AMBIENT + DIFFUSE * max(0.0, float(n @ LIGHT))
        col = np.asarray(color, dtype=np.float64) * 255.0 * shade
        rc = rc if rc is not None else np.zeros((4, 2))
        for tri, r in (((a, b, c), rc[[0, 1, 2]]), ((a, c, d), rc[[0, 2, 3]])):
            self.tris.append(np.stack(tri))
            self.normals.append(n)
            self.colors.append(col if tex < 0 else np.full(3, 255.0 * shade))
            self.tex.append(tex)
            self.rc.append(r)

    def box(self, cx, cy, cz, hx, hy, hz, yaw, color, faces=("+x", "-x", "+y", "-y", "+z")):
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        o = np.array([cx, cy, cz])

        def p(x, y, z):
            return o + R @ np.array([x * hx, y * hy, z * hz])

        quads = {
            "+x": (p(1, -1, -1), p(1, 1, -1), p(1, 1, 1), p(1, -1, 1)),
            "-x": (p(-1, 1, -1), p(-1, -1, -1), p(-1, -1, 1), p(-1, 1, 1)),
            "+y": (p(1, 1, -1), p(-1, 1, -1), p(-1, 1, 1), p(1, 1, 1)),
            "-y": (p(-1, -1, -1), p(1, -1, -1), p(1, -1, 1), p(-1, -1, 1)),
            "+z": (p(-1, -1, 1), p(1, -1, 1), p(1, 1, 1), p(-1, 1, 1)),
        }
        for f in faces:
            self.quad(*quads[f], color)

    def cylinder(self, cx, cy, r, h, color):
        n = _CYLINDER_SEGMENTS
        angles = np.linspace(0.0, 2 * math.pi, n + 1)
        rim = [(cx + r * math.cos(a), cy + r * math.sin(a)) for a in angles]
        for (x0, y0), (x1, y1) in zip(rim[:-1], rim[1:]):
            self.quad((x0, y0, 0.0), (x1, y1, 0.0), (x1, y1, h), (x0, y0, h), color)
        top = np.array([cx, cy, h])
        shade = AMBIENT + DIFFUSE * float(LIGHT[2])
        for (x0, y0), (x1, y1) in zip(rim[:-1], rim[1:]):
            self.tris.append(np.stack([top, (x0, y0, h), (x1, y1, h)]))
            self.normals.append(np.array([0.0, 0.0, 1.0]))
            self.colors.append(np.asarray(color) * 255.0 * shade)
            self.tex.append(-1)
            self.rc.append(np.zeros((3, 2)))

    def build(self) -> Scene:
        size = max([t.shape[0] for t in self.textures] + [1])
        textures = np.full((max(len(self.textures), 1), size, size), 255, dtype=np.uint8)
        for i, t in enumerate(self.textures):
            textures[i, : t.shape[0], : t.shape[1]] = t
        sat = np.zeros((textures.shape[0], size + 1, size + 1))
        sat[:, 1:, 1:] = textures.astype(np.float64).cumsum(axis=1).cumsum(axis=2)
        return Scene(
            np.asarray(self.tris, dtype=np.float64).reshape(-1, 3, 3),
            np.asarray(self.normals, dtype=np.float64).reshape(-1, 3),
            np.asarray(self.colors, dtype=np.float64).reshape(-1, 3),
            np.asarray(self.tex, dtype=np.int32),
            np.asarray(self.rc, dtype=np.float64).reshape(-1, 3, 2),
            sat,
        )


def scene_from_spec(spec: WorldSpec, floor_tile: float = FLOOR_TILE) -> Scene:
    """The static triangles of a world, as the pybullet world draws them."""
    b = _Builder()
    xmin, ymin, xmax, ymax = spec.bounds
    x0, y0, x1, y1 = math.floor(xmin) - 1, math.floor(ymin) - 1, math.ceil(xmax) + 1, math.ceil(ymax) + 1
    for i in range(math.ceil((x1 - x0) / floor_tile)):
        for j in range(math.ceil((y1 - y0) / floor_tile)):
            xa, ya = x0 + i * floor_tile, y0 + j * floor_tile
            xb, yb = xa + floor_tile, ya + floor_tile
            b.quad((xa, ya, 0), (xb, ya, 0), (xb, yb, 0), (xa, yb, 0), FLOOR_COLORS[(i + j) % 2])
    for w in spec.walls:
        ux, uy = (w.end[0] - w.start[0]) / w.length, (w.end[1] - w.start[1]) / w.length
        for a, e in w.solid_spans():
            a -= w.thickness / 2 if a <= 1e-9 else 0.0
            e += w.thickness / 2 if e >= w.length - 1e-9 else 0.0
            m = (a + e) / 2
            b.box(
                w.start[0] + ux * m,
                w.start[1] + uy * m,
                w.height / 2,
                (e - a) / 2,
                w.thickness / 2,
                w.height / 2,
                math.atan2(uy, ux),
                w.color,
            )
    for o in spec.obstacles:
        if o.shape == "cylinder":
            b.cylinder(o.x, o.y, o.size[0] / 2, o.size[2], o.color)
        else:
            b.box(o.x, o.y, o.size[2] / 2, o.size[0] / 2, o.size[1] / 2, o.size[2] / 2, o.yaw, o.color)
    for box in spec.marker_boxes:
        b.box(
            box.x,
            box.y,
            box.size[2] / 2,
            box.size[0] / 2,
            box.size[1] / 2,
            box.size[2] / 2,
            box.yaw,
            box.color,
        )
        for m in box.markers:
            img, q = marker_texture(m.dictionary, m.id, m.side, m.quiet_zone)
            tex = len(b.textures)
            b.textures.append(img)
            T = marker_pose(box, m)
            h = texture_half_width(img, q, m.side)
            corners = [
                T[:3, :3] @ np.array([x, y, 0.0]) + T[:3, 3] for x, y in ((-h, -h), (h, -h), (h, h), (-h, h))
            ]
            S = img.shape[0]
            rc = np.array([[S, 0.0], [S, S], [0.0, S], [0.0, 0.0]])  # (row, col) of BL, BR, TR, TL
            b.quad(*corners, (1.0, 1.0, 1.0), tex, rc)
    return b.build()


@njit(cache=True)
def _clip_near(cam_tris, rc, near):
    """Clip camera-frame triangles against z = near; returns (tris, rc, source index)."""
    n = cam_tris.shape[0]
    out = np.empty((2 * n, 3, 3))
    out_rc = np.empty((2 * n, 3, 2))
    src = np.empty(2 * n, dtype=np.int64)
    k = 0
    poly = np.empty((4, 3))
    prc = np.empty((4, 2))
    for i in range(n):
        m = 0
        for j in range(3):
            a, b = cam_tris[i, j], cam_tris[i, (j + 1) % 3]
            ra, rb = rc[i, j], rc[i, (j + 1) % 3]
            ina, inb = a[2] >= near, b[2] >= near
            if ina:
                poly[m] = a
                prc[m] = ra
                m += 1
            if ina != inb:
                t = (near - a[2]) / (b[2] - a[2])
                poly[m] = a + t * (b - a)
                prc[m] = ra + t * (rb - ra)
                m += 1
        for j in range(1, m - 1):
            out[k, 0], out[k, 1], out[k, 2] = poly[0], poly[j], poly[j + 1]
            out_rc[k, 0], out_rc[k, 1], out_rc[k, 2] = prc[0], prc[j], prc[j + 1]
            src[k] = i
            k += 1
    return out[:k], out_rc[:k], src[:k]


@njit(cache=True, inline="always")
def _sat_at(sat, t, r, c):
    """The integral of texture t over [0, r] x [0, c] (texel (i, j) covers [i, i + 1) x [j, j + 1)): the
    summed-area table interpolated bilinearly, which is exact for a piecewise-constant texture."""
    S = sat.shape[1] - 1
    r = min(max(r, 0.0), float(S))
    c = min(max(c, 0.0), float(S))
    i = min(int(r), S - 1)
    j = min(int(c), S - 1)
    a, b = r - i, c - j
    return (
        sat[t, i, j] * (1.0 - a) * (1.0 - b)
        + sat[t, i + 1, j] * a * (1.0 - b)
        + sat[t, i, j + 1] * (1.0 - a) * b
        + sat[t, i + 1, j + 1] * a * b
    )


@njit(cache=True)
def _texture_mean(sat, t, r, c, drx, dry, dcx, dcy):
    """Mean of texture t (0..1) over the footprint of a pixel centred at texel coordinates (r, c) with
    texture-coordinate derivatives d(r, c)/d(x, y): the axis-aligned box spanned by the derivatives, shrunk to the
    footprint's area (|det|), so a footprint aligned with the texture axes is integrated exactly."""
    hr = 0.5 * (abs(drx) + abs(dry))
    hc = 0.5 * (abs(dcx) + abs(dcy))
    area = abs(drx * dcy - dry * dcx)
    if hr * hc > 0.0 and area > 0.0:
        k = math.sqrt(area / (4.0 * hr * hc))
        hr *= k
        hc *= k
    hr = max(hr, 1e-6)
    hc = max(hc, 1e-6)
    total = (
        _sat_at(sat, t, r + hr, c + hc)
        - _sat_at(sat, t, r - hr, c + hc)
        - _sat_at(sat, t, r + hr, c - hc)
        + _sat_at(sat, t, r - hr, c - hc)
    )
    return total / (4.0 * hr * hc * 255.0)


@njit(cache=True)
def _raster(tris, rc, colors, tex_id, sat, fx, fy, cx, cy, rgb, depth):
    H, W = depth.shape
    for i in range(tris.shape[0]):
        iz0, iz1, iz2 = 1.0 / tris[i, 0, 2], 1.0 / tris[i, 1, 2], 1.0 / tris[i, 2, 2]
        u0, v0 = fx * tris[i, 0, 0] * iz0 + cx, fy * tris[i, 0, 1] * iz0 + cy
        u1, v1 = fx * tris[i, 1, 0] * iz1 + cx, fy * tris[i, 1, 1] * iz1 + cy
        u2, v2 = fx * tris[i, 2, 0] * iz2 + cx, fy * tris[i, 2, 1] * iz2 + cy
        area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
        if abs(area) < 1e-12:
            continue
        xa = max(0, int(math.ceil(min(u0, u1, u2))))
        xb = min(W - 1, int(math.floor(max(u0, u1, u2))))
        ya = max(0, int(math.ceil(min(v0, v1, v2))))
        yb = min(H - 1, int(math.floor(max(v0, v1, v2))))
        if xa > xb or ya > yb:
            continue
        inv = 1.0 / area
        t = tex_id[i]
        # barycentric weights are affine in the pixel position: w0 = a0 + b0 x + c0 y (likewise w1)
        b0, c0 = -(v2 - v1) * inv, (u2 - u1) * inv
        b1, c1 = -(v0 - v2) * inv, (u0 - u2) * inv
        # perspective-correct texture coordinates: r = (w . r_k/z_k) / (w . 1/z_k), numerator and denominator affine
        r0, r1, r2 = rc[i, 0, 0] * iz0, rc[i, 1, 0] * iz1, rc[i, 2, 0] * iz2
        q0, q1, q2 = rc[i, 0, 1] * iz0, rc[i, 1, 1] * iz1, rc[i, 2, 1] * iz2
        # w0 and w1 along a row are affine in px: the row's span where all three weights can be >= 0, widened by a
        # pixel against rounding; the exact test below decides each pixel, so the image is the same as a scan of
        # the whole bounding box (an edge nearly parallel to the rows, |slope| < 1e-9, does not narrow the span)
        s0, s1 = (v1 - v2) * inv, (v2 - v0) * inv
        s2 = -(s0 + s1)
        for py in range(ya, yb + 1):
            e0 = (u1 * (v2 - py) - (v1 - py) * u2) * inv
            e1 = (u2 * (v0 - py) - (v2 - py) * u0) * inv
            lo, hi = float(xa), float(xb)
            for e, sl in ((e0, s0), (e1, s1), (1.0 - e0 - e1, s2)):
                if sl > 1e-9:
                    lo = max(lo, -e / sl - 1.0)
                elif sl < -1e-9:
                    hi = min(hi, -e / sl + 1.0)
            if lo > hi:
                continue
            for px in range(max(xa, int(math.floor(lo))), min(xb, int(math.ceil(hi))) + 1):
                w0 = ((u1 - px) * (v2 - py) - (v1 - py) * (u2 - px)) * inv
                w1 = ((u2 - px) * (v0 - py) - (v2 - py) * (u0 - px)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                iz = w0 * iz0 + w1 * iz1 + w2 * iz2
                z = 1.0 / iz
                if z >= depth[py, px]:
                    continue
                depth[py, px] = z
                if t < 0:
                    rgb[py, px, 0] = colors[i, 0]
                    rgb[py, px, 1] = colors[i, 1]
                    rgb[py, px, 2] = colors[i, 2]
                else:
                    nr = w0 * r0 + w1 * r1 + w2 * r2
                    nc = w0 * q0 + w1 * q1 + w2 * q2
                    r, c = nr * z, nc * z
                    # derivatives of w . (r_k/z_k) and w . (1/z_k) along x and y (w2 = 1 - w0 - w1)
                    dizx = b0 * (iz0 - iz2) + b1 * (iz1 - iz2)
                    dizy = c0 * (iz0 - iz2) + c1 * (iz1 - iz2)
                    drx = (b0 * (r0 - r2) + b1 * (r1 - r2) - r * dizx) * z
                    dry = (c0 * (r0 - r2) + c1 * (r1 - r2) - r * dizy) * z
                    dcx = (b0 * (q0 - q2) + b1 * (q1 - q2) - c * dizx) * z
                    dcy = (c0 * (q0 - q2) + c1 * (q1 - q2) - c * dizy) * z
                    g = _texture_mean(sat, t, r, c, drx, dry, dcx, dcy)
                    rgb[py, px, 0] = colors[i, 0] * g
                    rgb[py, px, 1] = colors[i, 1] * g
                    rgb[py, px, 2] = colors[i, 2] * g


def render(
    scene: Scene,
    T_world_cam: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    near: float = 0.02,
    far: float = 20.0,
):
    """(rgb H x W x 3 uint8, depth H x W float32 metres, inf where nothing) of the scene seen through ``K``."""
    T_cam_world = np.linalg.inv(T_world_cam)
    eye = T_world_cam[:3, 3]
    # triangles whose bounding sphere lies wholly outside the view frustum (a pixel centre is drawn when its
    # u in [0, W - 1], v in [0, H - 1]; one pixel of margin) draw no pixel: dropped first, a cheap test per
    # triangle that leaves the image as it was (an office world seen from random poses: 27 % of its triangles kept)
    c = scene.centres @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    planes = np.array(  # inward-facing normals of the four side planes through the optical centre
        [[fx, 0.0, cx + 1.0], [-fx, 0.0, width - cx], [0.0, fy, cy + 1.0], [0.0, -fy, height - cy]]
    )
    planes /= np.linalg.norm(planes, axis=1, keepdims=True)
    r = scene.radii
    inside = (c[:, 2] + r > near) & (c[:, 2] - r < far) & np.all(c @ planes.T > -r[:, None], axis=1)
    idx = np.nonzero(inside)[0]
    # back faces and what lies beyond the far plane are dropped before clipping
    facing = np.einsum("ij,ij->i", scene.normals[idx], scene.tris[idx, 0, :] - eye) < 0.0
    idx = idx[facing]
    cam = scene.tris[idx] @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    keep = (cam[:, :, 2].max(axis=1) > near) & (cam[:, :, 2].min(axis=1) < far)
    idx, cam = idx[keep], cam[keep]
    tris, rc, src = _clip_near(np.ascontiguousarray(cam), np.ascontiguousarray(scene.tex_rc[idx]), near)
    src = idx[src]
    if (
        len(set(BACKGROUND)) == 1
    ):  # a grey: a scalar fill (broadcasting the 3-tuple costs 2 ms a 640 x 480 frame)
        rgb = np.full((height, width, 3), BACKGROUND[0], dtype=np.uint8)
    else:
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        rgb[:] = BACKGROUND
    depth = np.full((height, width), np.inf, dtype=np.float64)
    _raster(
        tris,
        rc,
        scene.colors[src],
        scene.tex_id[src],
        scene.sat,
        float(K[0, 0]),
        float(K[1, 1]),
        float(K[0, 2]),
        float(K[1, 2]),
        rgb,
        depth,
    )
    return rgb, depth.astype(np.float32)
