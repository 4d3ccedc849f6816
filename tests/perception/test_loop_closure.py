"""Loop closure and degeneracy-aware scan matching on synthetic scans of known maps (seeded, no wall clock).

The ring: a rectangular corridor loop, 1.6 m wide, whose south corridor is featureless (the lidar's 8 m do not
reach its ends from its middle: lengthwise unconstrained) and whose north corridor has a bump every 3 m. Odometry
over-reads distance by 1.5 %, so the south corridor is mapped too long; back at the start the loop edge shows it.
"""

import numpy as np
import pytest
from scan_fakes import raycast
from scipy.spatial import cKDTree

from perception.mapping import OccupancyGrid
from perception.pose_graph import PoseGraph, PoseGraphError
from perception.slam import (
    ScanMatchingSlam,
    SlamConfig,
    _voxel_down,
    degeneracy,
    estimate_normals,
    icp_2d,
    point_to_line_system,
    se2_compose,
    se2_inverse,
    se2_matrix,
)

RING_LENGTH = 30.0


def scan_points(segments, pose, rng):
    a, r = raycast(segments, pose, rng)
    ok = np.isfinite(r)
    return _voxel_down(np.stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])], axis=1), 0.05)


CORRIDOR = np.array([[-50.0, -0.8, 50.0, -0.8], [-50.0, 0.8, 50.0, 0.8]])
ROOM = np.array(
    [[-3, -2, 4, -2], [4, -2, 4, 1], [4, 1, 1, 1], [1, 1, 1, 3], [1, 3, -3, 3], [-3, 3, -3, -2]], float
)


def ring(length=RING_LENGTH):
    L = length
    segs = [[0, 0, L, 0], [L, 0, L, 8], [L, 8, 0, 8], [0, 8, 0, 0]]
    segs += [
        [1.6, 1.6, L - 1.6, 1.6],
        [L - 1.6, 1.6, L - 1.6, 6.4],
        [L - 1.6, 6.4, 1.6, 6.4],
        [1.6, 6.4, 1.6, 1.6],
    ]
    for x in np.arange(3.0, L - 2, 3.0):  # bumps on the north corridor's outer wall
        segs += [[x, 8, x, 7.8], [x, 7.8, x + 0.3, 7.8], [x + 0.3, 7.8, x + 0.3, 8]]
    return np.array(segs, float)


def ring_path(length=RING_LENGTH, step=0.05):
    """Around the ring once, anticlockwise from the south-west corner, and 5 m on along the south corridor."""
    L = length
    wp = np.array([[0.8, 0.8], [L - 0.8, 0.8], [L - 0.8, 7.2], [0.8, 7.2], [0.8, 0.8], [6.0, 0.8]])
    pts = []
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        pts += [a + (b - a) * s for s in np.linspace(0, 1, n, endpoint=False)]
    pts = np.array(pts)
    yaw = np.arctan2(*np.diff(pts, axis=0)[:, ::-1].T)
    return np.column_stack([pts[:-1], yaw])


def drive_ring(cfg, scale_error=0.015, seed=0):
    """SLAM on the ring with odometry reading ``scale_error`` too much; (slam, grid, end error, keyframe errors)."""
    rng = np.random.default_rng(seed)
    segs, P = ring(), ring_path()
    grid = OccupancyGrid.around((0, 0, RING_LENGTH, 8))
    slam = ScanMatchingSlam(cfg, grid=grid, initial_pose=tuple(P[0]))
    odom = P[0].copy()
    slam.add_odometry(0.0, odom)
    truth = {}
    for k in range(1, len(P)):
        step = se2_compose(se2_inverse(P[k - 1]), P[k])
        odom = se2_compose(odom, step * [1 + scale_error, 1.0, 1.0])
        t = round(0.1 * k, 6)
        truth[t] = P[k]
        slam.add_odometry(t, odom)
        a, r = raycast(segs, P[k], rng)
        slam.process_scan(t, a, r, 8.0, np.eye(4))
    end = float(np.hypot(*(slam.pose[:2] - P[-1][:2])))
    kf = np.array([np.hypot(*(k.pose[:2] - truth[round(k.t, 6)][:2])) for k in slam.keyframes[1:]])
    return slam, grid, end, kf


@pytest.fixture(scope="module")
def ring_runs():
    without = drive_ring(SlamConfig(loop_closure=False))
    with_lc = drive_ring(SlamConfig())
    return without, with_lc


# --- degeneracy ------------------------------------------------------------------------------------------------
def _match(segments, offset, threshold):
    rng = np.random.default_rng(4)
    target, source = scan_points(segments, (0, 0, 0), rng), scan_points(segments, (0, 0, 0), rng)
    tree = cKDTree(target)
    normals = estimate_normals(target, tree)
    return icp_2d(
        source, tree, target, se2_matrix(offset), target_normals=normals, degeneracy_threshold=threshold
    )


def test_corridor_scan_pair_is_degenerate_along_the_corridor():
    res = _match(CORRIDOR, (0.06, 0.03, 0.01), threshold=15.0)
    deg = res.degeneracy
    assert deg.n_degenerate == 1
    v = deg.directions[:, np.flatnonzero(deg.degenerate)[0]]
    assert abs(v[0]) > 0.99  # along x, the corridor's axis
    assert deg.eigenvalues[1] > 10 * deg.eigenvalues[0]
    # the constrained directions come from the scan (back to 0), the degenerate one from the prediction
    assert abs(res.T[1, 2]) < 0.005 and abs(np.arctan2(res.T[1, 0], res.T[0, 0])) < 0.002
    assert res.T[0, 2] == pytest.approx(0.06, abs=5e-4)


def test_room_scan_pair_is_not_degenerate():
    res = _match(ROOM, (0.06, 0.03, 0.01), threshold=15.0)
    assert res.degeneracy.n_degenerate == 0
    assert res.degeneracy.eigenvalues[0] > 50
    np.testing.assert_allclose(res.T[:2, 2], [0.0, 0.0], atol=0.005)  # the scan corrects every direction


def test_degeneracy_of_a_hessian_with_rotation_as_arc_length():
    # points on a circle about the robot: translation constrained, rotation not
    a = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    p = 3.0 * np.stack([np.cos(a), np.sin(a)], axis=1)
    H, _ = point_to_line_system(p, p, p / 3.0)
    deg = degeneracy(H, 15.0, 3.0)
    assert deg.n_degenerate == 1 and abs(deg.directions[2, 0]) > 0.999


# --- the pose graph --------------------------------------------------------------------------------------------
def test_pose_graph_spreads_a_loop_closure_over_a_square():
    rng = np.random.default_rng(5)
    truth = np.array([[0, 0, 0], [2, 0, np.pi / 2], [2, 2, np.pi], [0, 2, -np.pi / 2]], float)
    g = PoseGraph()
    for _ in truth:
        g.add_node()
    est = [truth[0]]
    for i in range(3):
        rel = se2_compose(se2_inverse(truth[i]), truth[i + 1]) + [
            0.0,
            0.0,
            0.05,
        ]  # each turn 0.05 rad too far
        g.add_edge(i, i + 1, rel, np.diag([1e2, 1e2, 1e2]))
        est.append(se2_compose(est[-1], rel))
    g.add_edge(
        3,
        0,
        se2_compose(se2_inverse(truth[3]), truth[0]) + rng.normal(0, 1e-3, 3),
        np.eye(3) * 1e4,
        loop=True,
    )
    est = np.array(est)
    out = g.optimise(est)
    assert g.n_loops == 1
    assert np.hypot(*(est[3, :2] - truth[3, :2])) > 0.15
    assert np.hypot(*(out[3, :2] - truth[3, :2])) < 0.5 * np.hypot(*(est[3, :2] - truth[3, :2]))
    np.testing.assert_allclose(out[0], truth[0], atol=1e-3)  # held by the anchor
    assert g.error(out) < g.error(est)
    with pytest.raises(PoseGraphError, match="SPD"):
        g.add_edge(0, 1, (0, 0, 0), np.zeros((3, 3)))
    with pytest.raises(PoseGraphError, match="distinct"):
        g.add_edge(0, 7, (0, 0, 0), np.eye(3))


# --- loop closure on the ring ----------------------------------------------------------------------------------
def test_loop_closure_takes_the_injected_drift_back(ring_runs):
    (s0, _, end0, kf0), (s1, _, end1, kf1) = ring_runs
    assert end0 > 0.12  # the drift is real: the featureless corridor was mapped too long
    assert not s0.loop_closures and s0.corrections == 0
    assert len(s1.loop_closures) >= 1 and s1.corrections >= 1
    assert all(lc.rmse <= s1.config.loop_max_rmse for lc in s1.loop_closures)
    assert end1 < 0.2 * end0 and end1 < 0.03
    assert kf1.mean() < 0.6 * kf0.mean()  # the keyframes before the closure moved too
    assert any(u.loop_closed for u in s1.history)
    assert sum(u.degenerate > 0 for u in s1.history) > 0.1 * len(s1.history)  # the south corridor


def test_loop_closure_leaves_an_accurate_map_where_it_is():
    # exact odometry: the front end keeps every keyframe within a few mm, and the loop edges agree with them. The
    # graph must not move the keyframes onto the chain of local matches (each keyframe against the few before
    # it), which drifts: that chain put the keyframes 1.4 cm off here, and 9.5 cm in a simulated maze
    s0, _, end0, kf0 = drive_ring(SlamConfig(loop_closure=False), scale_error=0.0)
    s1, _, end1, kf1 = drive_ring(SlamConfig(), scale_error=0.0)
    assert len(s1.loop_closures) >= 10  # the loops were closed (and verified)
    assert kf0.max() < 0.006
    assert kf1.max() <= kf0.max() + 0.002 and kf1.mean() <= kf0.mean() + 0.001
    assert end1 <= end0 + 0.002


def test_loop_closure_needs_the_degeneracy_handling_on_the_ring():
    # without it the south corridor's matches claim to fix the length, and the graph believes them
    _, _, end, _ = drive_ring(SlamConfig(degeneracy_threshold=0.0))
    assert end > 0.1


def _wall_fit(grid: OccupancyGrid, segments, x_range) -> float:
    """Fraction of the occupied cells with x in ``x_range`` within 7.5 cm of a true wall."""
    xy = grid.cell_to_world(np.argwhere(grid.occupied()))
    xy = xy[(xy[:, 0] >= x_range[0]) & (xy[:, 0] < x_range[1])]
    p, q = segments[:, :2], segments[:, 2:]
    d = q - p
    u = np.clip(np.einsum("nsk,sk->ns", xy[:, None] - p[None], d) / np.einsum("sk,sk->s", d, d), 0, 1)
    dist = np.linalg.norm(xy[:, None] - (p[None] + u[..., None] * d[None]), axis=2).min(axis=1)
    return float(np.mean(dist <= 0.075))


def test_grid_is_rebuilt_from_the_corrected_poses(ring_runs):
    (_, grid0, _, _), (s1, grid1, _, _) = ring_runs
    assert s1.grid is grid1  # rebuilt in place: the session's handle stays valid
    # where the loop closed (the west corridor) the drifted second pass drew a second west wall; after the
    # closure the grid, rebuilt from the corrected poses, has one
    fit0, fit1 = _wall_fit(grid0, ring(), (-1, 2)), _wall_fit(grid1, ring(), (-1, 2))
    assert fit0 < 0.7 and fit1 > 0.95
    # the grid is what the stored scans give at their keyframes' corrected poses
    again = OccupancyGrid(grid1.origin, grid1.logodds.shape, grid1.config)
    for scan in s1._scans:
        sensor = se2_compose(s1.scan_pose(scan), scan.lidar)
        again.integrate_scan(sensor, scan.angles.astype(float), scan.ranges.astype(float), scan.range_max)
    np.testing.assert_array_equal(again.logodds, grid1.logodds)
