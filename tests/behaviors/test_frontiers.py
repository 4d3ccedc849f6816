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
