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
