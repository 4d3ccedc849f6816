"""Frontier search on small grids with known frontiers."""

import numpy as np

from behaviors.frontiers import FrontierConfig, bfs_distance, find_frontiers, nearest_passable

RES = 0.1


def c2w(rc):
    rc = np.atleast_2d(rc)
    return np.stack([(rc[:, 1] + 0.5) * RES, (rc[:, 0] + 0.5) * RES], axis=1)


def room():
    """40 x 40 cells: a known free room rows/cols 5..34 walled, with a 10-cell gap east and a 3-cell gap north."""
    free = np.zeros((40, 40), bool)
    occ = np.zeros((40, 40), bool)
    free[5:35, 5:35] = True
    occ[4, 4:36] = occ[35, 4:36] = occ[4:36, 4] = occ[4:36, 35] = True
    occ[10:20, 35] = False  # east gap: 1 m wide
    occ[35, 20:23] = False  # north gap: 0.3 m wide (below the min frontier size)
    unknown = ~(free | occ)
    return free, occ, unknown


def test_bfs_distance_counts_8_connected_steps():
    passable = np.ones((5, 7), bool)
    passable[:, 3] = False
    passable[4, 3] = True
    d = bfs_distance(passable, 0, 0)
    assert d[0, 0] == 0 and d[2, 2] == 2 and d[4, 3] == 4
    assert d[0, 6] == 8  # around the wall through (4, 3)
    passable[4, 3] = False
    assert bfs_distance(passable, 0, 0)[0, 6] == -1


def test_known_frontiers_found_small_ones_dropped():
    free, occ, unknown = room()
    fr = find_frontiers(free, unknown, free, (20, 20), c2w, RES, FrontierConfig(min_frontier_size=0.5))
    assert len(fr) == 1
    f = fr[0]
    assert f.size >= 10
    # the east gap: cells at col 35, rows 10..19 -> world x = 3.55, y in 1.05..1.95
    assert abs(f.centroid[0] - 3.55) < 0.11 and abs(f.centroid[1] - 1.5) < 0.11
    assert free[int(f.goal[1] / RES), int(f.goal[0] / RES)]
    assert f.distance > 1.0
    fr_small = find_frontiers(free, unknown, free, (20, 20), c2w, RES, FrontierConfig(min_frontier_size=0.2))
    assert len(fr_small) == 2


def test_cost_prefers_near_and_large_and_blacklist_skips():
    free, occ, unknown = room()
    cfg = FrontierConfig(min_frontier_size=0.2)
    fr = find_frontiers(free, unknown, free, (30, 21), c2w, RES, cfg)  # robot next to the north gap
    assert np.hypot(*(fr[0].centroid - [2.15, 3.55])) < 0.15  # the small near one wins
    fr2 = find_frontiers(free, unknown, free, (30, 21), c2w, RES, cfg, blacklist=[fr[0].goal])
    assert len(fr2) == 1 and fr2[0].centroid[0] > 3.4


def test_unreachable_frontier_is_not_returned():
    free, occ, unknown = room()
    navigable = free.copy()
    navigable[5:35, 25] = False  # a wall across the room cuts the robot off the east gap
    fr = find_frontiers(free, unknown, navigable, (20, 10), c2w, RES, FrontierConfig())
    assert fr == []


def test_nearest_passable():
    p = np.zeros((10, 10), bool)
    p[7, 8] = True
    assert nearest_passable(p, (5, 5)) == (7, 8)
    assert nearest_passable(p, (5, 5), max_cells=1) is None


# --- camera coverage and inspection targets ---------------------------------------------------------------------
from behaviors.frontiers import CameraCoverage, CoverageConfig, inspection_targets, line_of_sight  # noqa: E402


def closed_room():
    """40 x 40 cells of 0.1 m: free inside rows/cols 5..34, walls around."""
    free, occ, _ = room()
    occ[10:20, 35] = True
    occ[35, 20:23] = True
    return free, occ


def test_camera_marks_the_wall_it_faces_within_range():
    free, occ = closed_room()
    cov = CameraCoverage(occ.shape, CoverageConfig(max_range=2.5))
    cov.mark(occ, free, (20, 20), 0.0, np.radians(60), RES)  # looking along +x (cols) from the centre
    seen = np.argwhere(cov.viewed)
    assert len(seen) > 10
    assert np.all(seen[:, 1] >= 34)  # only the east wall
    assert seen[:, 0].min() >= 20 - 10 and seen[:, 0].max() <= 20 + 10  # within the field of view
    cov2 = CameraCoverage(occ.shape, CoverageConfig(max_range=1.0))
    cov2.mark(occ, free, (20, 20), 0.0, np.radians(60), RES)
    assert not cov2.viewed.any()  # the wall is 1.5 m away


def test_grazing_views_do_not_count():
    free, occ = closed_room()
    cov = CameraCoverage(occ.shape, CoverageConfig(max_range=10.0, max_incidence=np.radians(45)))
    # from near the south wall, looking east along it: the south wall is only seen at grazing angles
    cov.mark(occ, free, (6, 6), 0.0, np.radians(10), RES)
    assert not cov.viewed[4, 15:33].any()
    assert cov.viewed[:, 35].any()  # the east wall ahead is seen face-on


def test_inspection_targets_face_unseen_surfaces_until_all_seen():
    free, occ = closed_room()
    cov = CameraCoverage(occ.shape)
    nav = free.copy()
    nav[:8, :] = nav[32:, :] = nav[:, :8] = nav[:, 32:] = False  # inflation
    tg = inspection_targets(occ, free, nav, cov, (20, 20), c2w, RES)
    assert len(tg) >= 4  # four walls at least
    for t in tg:
        vrc = (int(t.viewpoint[1] / RES), int(t.viewpoint[0] / RES))
        assert nav[vrc] or free[vrc]
        to_surface = t.point - t.viewpoint[:2]
        assert np.dot(to_surface, t.normal) < 0  # the viewpoint is in front of the surface
        heading = np.array([np.cos(t.viewpoint[2]), np.sin(t.viewpoint[2])])
        assert np.dot(heading, to_surface / np.linalg.norm(to_surface)) > 0.99  # looking at it
    assert [t.distance for t in tg] == sorted(t.distance for t in tg)
    cov.viewed[occ] = True
    assert inspection_targets(occ, free, nav, cov, (20, 20), c2w, RES) == []


def test_line_of_sight():
    occ = np.zeros((20, 20), bool)
    occ[10, 5:15] = True
    assert line_of_sight(occ, 2, 10, 8, 10)
    assert not line_of_sight(occ, 2, 10, 18, 10)
    assert line_of_sight(occ, 2, 10, 10, 10)  # the target cell itself may be occupied
