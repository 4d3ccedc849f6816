"""The rasteriser's area-sampled textures: a pixel shows the mean of the texture over its footprint."""

import numpy as np
import pytest

from sim import raster
from sim.camera import intrinsics_from_fov, look_at, project
from sim.world_spec import MarkerBox, MarkerSpec, WorldSpec, marker_pose

W, H = 320, 240
K = intrinsics_from_fov(W, H, 60.0)
SIDE = 0.15


def marker_scene():
    m = MarkerSpec("DICT_ARUCO_ORIGINAL", 7, SIDE, face="-x", height=0.3, quiet_zone=0.03)
    box = MarkerBox(0.0, 0.0, markers=(m,))
    spec = WorldSpec(name="raster-test", marker_boxes=(box,), robot_start=(6.0, 6.0, 0.0))
    return raster.scene_from_spec(spec), marker_pose(box, m)


@pytest.mark.parametrize("phase", [0.0, 0.2, 0.45, 0.7])
def test_a_texture_edge_lands_at_its_sub_pixel_position(phase):
    """Square-on at 1 m, the camera shifted sideways by a fraction of a pixel: the left edge of the black square,
    measured from the row's grey levels (white to its left: the edge is where the summed white fraction ends),
    lies where the camera projects it, to 0.02 px. Point-sampling the nearest texel would put it on whole pixels."""
    scene, T_wm = marker_scene()
    centre, x_axis, y_axis, normal = T_wm[:3, 3], T_wm[:3, 0], T_wm[:3, 1], T_wm[:3, 2]
    dist = 1.0
    shift = phase * dist / K[0, 0]  # metres that move the image by ``phase`` px
    eye = centre + dist * normal + shift * x_axis
    T_wc = look_at(eye, eye - normal)
    rgb, _ = raster.render(scene, T_wc, K, W, H)
    cell = SIDE / 7
    # a row through the top border cells (all black across the marker), and the black square's left edge on it
    p_row = centre + (SIDE / 2 - cell / 2) * y_axis
    uv, _ = project(K, T_wc, np.stack([p_row, p_row - SIDE / 2 * x_axis]))
    v_row, u_edge = uv[0, 1], uv[1, 0]
    row = rgb[int(round(v_row)), :, 1].astype(np.float64)
    a = int(np.floor(u_edge)) - 2  # in the white quiet zone (3 cm, 6 px wide at 1 m)
    b = int(np.floor(u_edge)) + 4  # in the black border
    white, black = row[a - 1], 0.0
    assert white > 100 and row[b + 1] == pytest.approx(black, abs=1.0)
    u = (row[a : b + 1] - black) / (white - black)
    edge = a - 0.5 + u.sum()  # pixel x covers [x - 0.5, x + 0.5]
    assert edge == pytest.approx(u_edge, abs=0.02)


def _coverage_reference(uv, W, H):
    """The pixels whose centre a triangle (3 x 2 image points) covers, from its barycentric weights over its whole
    bounding box, in numpy: what the rasteriser's per-pixel test decides, without its per-row spans."""
    (u0, v0), (u1, v1), (u2, v2) = uv
    area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
    inv = 1.0 / area  # the rasteriser's arithmetic, for the same rounding at the edges
    py, px = np.mgrid[0:H, 0:W].astype(np.float64)
    w0 = ((u1 - px) * (v2 - py) - (v1 - py) * (u2 - px)) * inv
    w1 = ((u2 - px) * (v0 - py) - (v2 - py) * (u0 - px)) * inv
    box = (px >= np.ceil(uv[:, 0].min())) & (px <= np.floor(uv[:, 0].max()))
    box &= (py >= np.ceil(uv[:, 1].min())) & (py <= np.floor(uv[:, 1].max()))
    return box & (w0 >= 0) & (w1 >= 0) & (1.0 - w0 - w1 >= 0)


def test_the_rows_spans_miss_no_pixel_of_a_triangle():
    """Random triangles, among them slivers, edges nearly along the rows or columns and vertices on pixel centres:
    the rasteriser draws exactly the pixels whose centre the triangle covers (its span per row is only a bound)."""
    rng = np.random.default_rng(11)
    fx = fy = 100.0
    cx, cy = 0.0, 0.0
    W_, H_ = 64, 48
    sat = np.zeros((1, 2, 2))
    for k in range(400):
        uv = rng.uniform(-10, 74, (3, 2))
        if k % 4 == 1:  # an edge nearly along a row
            uv[1, 1] = uv[0, 1] + rng.uniform(-1e-7, 1e-7)
        elif k % 4 == 2:  # vertices on pixel centres
            uv = np.round(uv)
        elif k % 4 == 3:  # a sliver
            uv[2] = uv[0] + rng.uniform(0, 1) * (uv[1] - uv[0]) + rng.normal(0, 0.05, 2)
        z = 1.0
        tris = np.zeros((1, 3, 3))
        tris[0, :, 0], tris[0, :, 1], tris[0, :, 2] = (uv[:, 0] - cx) * z / fx, (uv[:, 1] - cy) * z / fy, z
        rgb = np.zeros((H_, W_, 3), np.uint8)
        depth = np.full((H_, W_), np.inf)
        raster._raster(
            tris, np.zeros((1, 3, 2)), np.full((1, 3), 200.0), np.full(1, -1, np.int32), sat, fx, fy, cx, cy, rgb,
            depth,
        )  # fmt: skip
        # the projected vertices, as _raster computes them
        uv_r = np.column_stack([fx * tris[0, :, 0] / z + cx, fy * tris[0, :, 1] / z + cy])
        area = (uv_r[1, 0] - uv_r[0, 0]) * (uv_r[2, 1] - uv_r[0, 1]) - (uv_r[1, 1] - uv_r[0, 1]) * (
            uv_r[2, 0] - uv_r[0, 0]
        )
        expected = _coverage_reference(uv_r, W_, H_) if abs(area) >= 1e-12 else np.zeros((H_, W_), bool)
        np.testing.assert_array_equal(np.isfinite(depth), expected, err_msg=f"triangle {k}: {uv_r.tolist()}")
