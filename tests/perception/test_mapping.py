"""Occupancy grid: ray casting, thresholds, inflation, I/O."""

import numpy as np
import pytest

from perception.mapping import FREE, OCCUPIED, UNKNOWN, GridConfig, MapError, OccupancyGrid


def box_scan(x, y, half=2.0, n=360):
    """Ranges from (x, y, yaw 0) inside the square room [-half, half]^2."""
    a = np.linspace(-np.pi, np.pi, n, endpoint=False)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
        ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
    return a, np.minimum(tx, ty)


def test_scan_in_a_box_marks_walls_occupied_and_inside_free():
    g = OccupancyGrid.around((-2, -2, 2, 2), pad=0.5)
    a, r = box_scan(0.3, -0.2)
    for _ in range(3):
        g.integrate_scan((0.3, -0.2, 0.0), a, r, range_max=8.0)
    t = g.ternary()
    # the wall cell at x = 2 on the sensor row
    rc = g.world_to_cell([[2.01, -0.2], [0.0, 0.0], [1.0, 1.0], [2.3, 2.3]])
    assert t[tuple(rc[0])] == OCCUPIED
    assert t[tuple(rc[1])] == FREE
    assert t[tuple(rc[2])] == FREE
    assert t[tuple(rc[3])] == UNKNOWN  # behind the wall
    area = g.explored_area()
    assert 15.0 < area < 17.5  # 4 m x 4 m room plus the wall cells


def test_out_of_range_beams_clear_up_to_max_free_range_only():
    g = OccupancyGrid.around((-5, -5, 5, 5), GridConfig(max_free_range=2.0), pad=0.0)
    a = np.array([0.0])
    g.integrate_scan((0.0, 0.0, 0.0), a, np.array([np.inf]), range_max=8.0)
    t = g.ternary()
    assert t[tuple(g.world_to_cell([[1.5, 0.0]])[0])] == FREE
    assert t[tuple(g.world_to_cell([[2.5, 0.0]])[0])] == UNKNOWN
    assert not g.occupied().any()


def test_rotated_sensor_pose_puts_hit_where_expected():
    g = OccupancyGrid.around((-3, -3, 3, 3), pad=0.0)
    # beam at angle 0 from a sensor facing +y hits 1.5 m along +y
    for _ in range(2):
        g.integrate_scan((0.0, 0.0, np.pi / 2), np.array([0.0]), np.array([1.5]), range_max=8.0)
    occ = np.argwhere(g.occupied())
    assert len(occ) == 1
    xy = g.cell_to_world(occ)[0]
    assert abs(xy[0]) < 0.05 and abs(xy[1] - 1.5) < 0.05


def test_inflation_covers_robot_radius():
    g = OccupancyGrid.around((-2, -2, 2, 2), pad=0.0)
    g.logodds[g.world_to_cell([[0.0, 0.0]])[0][0], :] = 3.0  # a wall along y = 0
    inf = g.inflated()
    r = g.config.robot_radius + g.config.inflation_margin
    assert inf[tuple(g.world_to_cell([[0.5, r - 0.06]])[0])]
    assert not inf[tuple(g.world_to_cell([[0.5, r + 0.06]])[0])]


def test_npz_round_trip_and_png(tmp_path):
    g = OccupancyGrid.around((-1, -1, 1, 1))
    a, r = box_scan(0.0, 0.0, half=1.0)
    g.integrate_scan((0.0, 0.0, 0.0), a, r, range_max=8.0)
    g.save_npz(tmp_path / "m.npz")
    g.save_png(tmp_path / "m.png")
    h = OccupancyGrid.load_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(h.logodds, g.logodds)
    assert h.origin == g.origin and h.resolution == g.resolution
    assert (tmp_path / "m.png").stat().st_size > 0


def test_bad_input_raises():
    with pytest.raises(MapError, match="bounds"):
        OccupancyGrid.around((1, 0, 0, 1))
    g = OccupancyGrid.around((-1, -1, 1, 1))
    with pytest.raises(MapError, match="angles"):
        g.integrate_scan((0, 0, 0), np.zeros(3), np.zeros(4), 8.0)
    with pytest.raises(MapError, match="missing key"):
        np.savez(g_path := __import__("pathlib").Path(__import__("tempfile").mkdtemp()) / "x.npz", a=1)
        OccupancyGrid.load_npz(g_path)
