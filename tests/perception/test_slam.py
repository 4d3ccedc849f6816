"""ICP scan-matching SLAM on synthetic scans with a known motion."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from perception.mapping import OccupancyGrid
from perception.slam import (
    ScanMatchingSlam,
    SlamConfig,
    SlamError,
    estimate_normals,
    icp_2d,
    se2_compose,
    se2_inverse,
    se2_matrix,
    wrap_angle,
)

# an L-shaped room with a pillar: segments (x0, y0, x1, y1)
SEGMENTS = np.array(
    [
        [-3, -2, 4, -2],
        [4, -2, 4, 1],
        [4, 1, 1, 1],
        [1, 1, 1, 3],
        [1, 3, -3, 3],
        [-3, 3, -3, -2],
        [-1, 0, -0.5, 0],
        [-0.5, 0, -0.5, 0.6],
        [-0.5, 0.6, -1, 0.6],
        [-1, 0.6, -1, 0],
        [2.5, -1, 2.8, -0.7],
    ],
    dtype=float,
)


def raycast(pose, n=360, max_range=8.0, noise=0.0, rng=None):
    x, y, yaw = pose
    a = np.linspace(-np.pi, np.pi, n, endpoint=False)
    d = np.stack([np.cos(a + yaw), np.sin(a + yaw)], axis=1)
    p, q = SEGMENTS[:, :2], SEGMENTS[:, 2:] - SEGMENTS[:, :2]
    o = np.array([x, y])
    cross = d[:, None, 0] * q[None, :, 1] - d[:, None, 1] * q[None, :, 0]
    w = p[None] - o
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * q[None, :, 1] - w[..., 1] * q[None, :, 0]) / cross
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / cross
    t = np.where((np.abs(cross) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1), t, np.inf)
    r = t.min(axis=1)
    if noise and rng is not None:
        r = r + rng.normal(0, noise, n)
    r[r > max_range] = np.inf
    return a, r


def test_icp_recovers_known_rigid_transform():
    rng = np.random.default_rng(0)
    _, r = raycast((0.0, 0.0, 0.0))
    a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    ok = np.isfinite(r)
    target = np.stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])], axis=1)
    T_true = se2_matrix((0.12, -0.08, np.radians(4.0)))
    source = (target - T_true[:2, 2]) @ T_true[:2, :2]  # source = T_true^-1 * target
    source += rng.normal(0, 0.005, source.shape)
    res = icp_2d(source, cKDTree(target), target, max_iterations=50)
    np.testing.assert_allclose(res.T[:2, 2], T_true[:2, 2], atol=0.01)
    assert abs(np.arctan2(res.T[1, 0], res.T[0, 0]) - np.radians(4.0)) < np.radians(0.5)
    assert res.rmse < 0.02


def test_point_to_line_icp_recovers_known_transform_from_sparse_samples():
    rng = np.random.default_rng(2)
    a, r = raycast((0.3, 0.2, 0.0))
    ok = np.isfinite(r)
    dense = np.stack([r[ok] * np.cos(a[ok]) + 0.3, r[ok] * np.sin(a[ok]) + 0.2], axis=1)
    target = dense[::3]  # sparse map samples
    tree = cKDTree(target)
    normals = estimate_normals(target, tree)
    T_true = se2_matrix((-0.1, 0.15, np.radians(-5.0)))
    source = (dense - T_true[:2, 2]) @ T_true[:2, :2] + rng.normal(0, 0.005, dense.shape)
    res = icp_2d(source, tree, target, max_iterations=60, target_normals=normals)
    np.testing.assert_allclose(res.T[:2, 2], T_true[:2, 2], atol=0.005)
    assert abs(np.arctan2(res.T[1, 0], res.T[0, 0]) - np.radians(-5.0)) < np.radians(0.2)


def _drive(slam, rng, n_steps=120, odom_bias=(0.03, 0.0, 0.02)):
    """Drive a loop with biased odometry; returns (gt poses, slam poses, odom poses in map frame)."""
    gt = np.array([-2.0, -1.0, 0.0])
    odom = gt.copy()
    T_base_lidar = np.eye(4)
    gts, ests, odoms = [], [], []
    for k in range(n_steps):
        v, w = (0.05, 0.0) if k < 60 else (0.04, 0.05)
        step = np.array([v, 0.0, w])  # per 0.1 s step: 0.5 m/s
        gt = se2_compose(gt, step)
        noisy = step * (1 + np.array(odom_bias)) + [0.0, 0.0, 0.003]  # scale error and yaw drift
        odom = se2_compose(odom, noisy)
        t = 0.1 * (k + 1)
        slam.add_odometry(t, odom)
        a, r = raycast(gt, noise=0.01, rng=rng)
        slam.process_scan(t, a, r, 8.0, T_base_lidar)
        gts.append(gt)
        ests.append(slam.pose)
        odoms.append(odom)
    return np.array(gts), np.array(ests), np.array(odoms)


@pytest.mark.parametrize("metric", ["point_to_point", "point_to_line"])
def test_slam_corrects_biased_odometry_and_builds_map(metric):
    rng = np.random.default_rng(1)
    grid = OccupancyGrid.around((-3, -2, 4, 3))
    slam = ScanMatchingSlam(SlamConfig(metric=metric), grid=grid, initial_pose=(-2.0, -1.0, 0.0))
    slam.add_odometry(0.0, (-2.0, -1.0, 0.0))
    gts, ests, odoms = _drive(slam, rng)
    err_slam = np.hypot(*(ests[:, :2] - gts[:, :2]).T)
    err_odom = np.hypot(*(odoms[:, :2] - gts[:, :2]).T)
    assert err_odom[-1] > 0.15  # the bias really drifts
    assert err_slam.max() < 0.05
    assert abs(wrap_angle(ests[-1, 2] - gts[-1, 2])) < np.radians(1.5)
    assert len(slam.keyframes) > 5
    assert sum(u.matched for u in slam.history) > 0.9 * len(slam.history)
    # the wall at y = -2 is in the map
    assert grid.occupied()[tuple(grid.world_to_cell([[0.0, -2.01]])[0])]


def test_pose_at_interpolates_with_correction():
    slam = ScanMatchingSlam(initial_pose=(1.0, 2.0, np.pi / 2))
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    slam.add_odometry(1.0, (1.0, 0.0, 0.0))
    p = slam.pose_at(0.5)
    np.testing.assert_allclose(p, [1.0, 2.5, np.pi / 2], atol=1e-9)
    np.testing.assert_allclose(se2_compose(p, se2_inverse(p)), [0, 0, 0], atol=1e-12)


def test_errors():
    slam = ScanMatchingSlam()
    with pytest.raises(SlamError, match="odometry"):
        slam.process_scan(0.0, np.zeros(3), np.ones(3), 8.0, np.eye(4))
    slam.add_odometry(1.0, (0, 0, 0))
    with pytest.raises(SlamError, match="backwards"):
        slam.add_odometry(0.5, (0, 0, 0))
    with pytest.raises(SlamError, match="metric"):
        ScanMatchingSlam(SlamConfig(metric="plane"))


def test_odometry_prior_holds_the_pose_along_a_featureless_corridor():
    global SEGMENTS
    corridor = np.array([[-50.0, -0.8, 50.0, -0.8], [-50.0, 0.8, 50.0, 0.8]])
    saved, SEGMENTS = SEGMENTS, corridor
    try:
        rng = np.random.default_rng(3)
        slam = ScanMatchingSlam(SlamConfig(prior_weight=50.0), initial_pose=(0.0, 0.0, 0.0))
        gt = np.zeros(3)
        slam.add_odometry(0.0, gt)
        for k in range(60):
            gt = gt + [0.05, 0.0, 0.0]
            t = 0.1 * (k + 1)
            slam.add_odometry(t, gt)  # exact odometry: only the scan matching can spoil it
            a, r = raycast(gt, noise=0.01, rng=rng)
            slam.process_scan(t, a, r, 8.0, np.eye(4))
        assert abs(slam.pose[0] - gt[0]) < 0.03 and abs(slam.pose[1]) < 0.01  # 3 m travelled
    finally:
        SEGMENTS = saved


def _slip_run(cfg: SlamConfig, slip_yaw: float = np.radians(7.0), slip_steps=range(40, 48)):
    """Drive straight in the L-shaped room; during ``slip_steps`` one wheel spins ahead (a one-wheel slip burst):
    the odometry turns by ``slip_yaw`` a scan while the robot goes straight. Returns the largest yaw error."""
    rng = np.random.default_rng(5)
    slam = ScanMatchingSlam(cfg, initial_pose=(-2.0, -1.0, 0.0))
    gt = np.array([-2.0, -1.0, 0.0])
    odom = gt.copy()
    slam.add_odometry(0.0, odom)
    worst = 0.0
    for k in range(80):
        step = np.array([0.05, 0.0, 0.0])
        gt = se2_compose(gt, step)
        odom = se2_compose(odom, step + ([0.0, 0.0, slip_yaw] if k in slip_steps else 0.0))
        t = 0.1 * (k + 1)
        slam.add_odometry(t, odom)
        a, r = raycast(gt, noise=0.01, rng=rng)
        slam.process_scan(t, a, r, 8.0, np.eye(4))
        worst = max(worst, abs(wrap_angle(slam.pose[2] - gt[2])))
    return worst, slam


@pytest.mark.parametrize("slip_deg", [5.0, 7.0, 12.0])
def test_wheel_slip_heading_is_taken_from_the_scans(slip_deg):
    """A burst of one-wheel slip turns the odometry by 5-12 degrees a scan for 0.8 s, in a 1.2 m corridor with two
    door jambs and an alcove: the scan matching keeps the heading (the weaker prior once the odometry disagrees,
    a turned restart when a match falls short); without those the heading is lost (34-96 degrees)."""
    global SEGMENTS
    corridor = np.array(
        [
            [-50, -0.6, 50, -0.6],
            [-50, 0.6, 50, 0.6],
            [3, 0.6, 3, 1.5],
            [3.5, 0.6, 3.5, 1.5],
            [-1, -0.6, -1, -1.4],
        ],
        dtype=float,
    )
    saved, SEGMENTS = SEGMENTS, corridor
    try:
        worst, slam = _slip_run(SlamConfig(), np.radians(slip_deg))
        worst_off, _ = _slip_run(
            SlamConfig(slip_prior_weight=50.0, slip_yaw_offsets=()), np.radians(slip_deg)
        )
    finally:
        SEGMENTS = saved
    assert worst < np.radians(0.5)
    assert slam.slip_matches + slam.slip_recoveries >= 8  # every scan of the burst
    assert worst_off > np.radians(20.0)


def test_the_library_matcher_corrects_the_same_drive():
    """slam.matcher small_gicp (the benchmarks' anchor) on the biased-odometry drive: it corrects the drift too."""
    rng = np.random.default_rng(1)
    slam = ScanMatchingSlam(
        SlamConfig(matcher="small_gicp", loop_closure=False), initial_pose=(-2.0, -1.0, 0.0)
    )
    slam.add_odometry(0.0, (-2.0, -1.0, 0.0))
    gts, ests, odoms = _drive(slam, rng)
    assert np.hypot(*(odoms[-1, :2] - gts[-1, :2])) > 0.15
    assert np.hypot(*(ests[:, :2] - gts[:, :2]).T).max() < 0.05
    assert sum(u.matched for u in slam.history) > 0.9 * len(slam.history)
    with pytest.raises(SlamError, match="slam.matcher"):
        ScanMatchingSlam(SlamConfig(matcher="gicp"))
