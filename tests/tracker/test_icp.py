import numpy as np
import pytest

from tracker.config import IcpConfig
from tracker.registration import apply, icp_numpy, icp_open3d


def _edges(rng):
    """Scattered points in a 19 x 19 patch, at least 4 px apart (so nearest neighbours are unambiguous)."""
    pts = []
    while len(pts) < 14:
        p = rng.uniform(-9, 9, 2)
        if all(np.hypot(*(p - q)) >= 4 for q in pts):
            pts.append(p)
    return np.array(pts)


def _rigid(theta, t):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, t[0]], [s, c, t[1]], [0, 0, 1.0]])


@pytest.mark.parametrize("solver", [icp_open3d, icp_numpy])
@pytest.mark.parametrize("theta,t", [(0.05, (0.7, -0.4)), (-0.03, (-1.2, 0.5)), (0.0, (0.3, 0.3))])
def test_icp_recovers_known_rigid_transform(solver, theta, t):
    rng = np.random.default_rng(1)
    target = _edges(rng)
    T_true = _rigid(theta, t)
    source = apply(np.linalg.inv(T_true), target)  # so that T_true moves source onto target
    T, fitness, rmse, mirrored = solver(
        source, target, IcpConfig(max_iterations=100, max_correspondence_distance=3.0)
    )
    assert not mirrored
    assert fitness > 0.95
    moved = apply(T, source)
    assert np.abs(moved - target).max() < 0.05


def test_translation_only_icp_recovers_shift():
    rng = np.random.default_rng(2)
    target = _edges(rng)
    source = target - [0.8, -0.6]
    T, *_ = icp_numpy(source, target, IcpConfig(transform="translation", max_iterations=100))
    np.testing.assert_allclose(T[:2, 2], [0.8, -0.6], atol=0.05)
    np.testing.assert_allclose(T[:2, :2], np.eye(2))
