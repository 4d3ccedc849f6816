"""The §3.4 discard rule: known answers per reason, and the numpy rule, its compiled twin and a per-feature loop
agreeing bit for bit."""

import numpy as np
import pytest

from tracker import fast
from tracker.config import TrackingConfig
from tracker.discard import Discarded, border_distance, move_and_discard, move_and_discard_arrays
from tracker.registration import BatchRegistration, FeatureBank

W, H, HALF = 100, 80, 9


def _shift(dx, dy):
    T = np.eye(3)
    T[:2, 2] = dx, dy
    return T


def _bank(centers):
    bank = FeatureBank()
    bank.add(np.arange(len(centers)), np.asarray(centers, float), [np.zeros((3, 2))] * len(centers))
    return bank


def _reg(Ts, ok):
    n = len(ok)
    return BatchRegistration(np.array(Ts), np.full(n, 10), np.array(ok), np.ones(n), np.zeros(n))


def test_each_reason_drops_its_feature_and_the_others_move():
    # kept, too few data points, at the border, too large a step (also at the border: counted as a step)
    bank = _bank([[50, 40], [30, 30], [10, 40], [12, 20]])
    old_centers = bank.centers
    reg = _reg([_shift(1, 0), np.eye(3), _shift(-1.5, 0), _shift(-5, 0)], [True, False, True, True])
    gone = move_and_discard(reg, bank, TrackingConfig(max_step=4.0), HALF, (W, H))
    assert gone == Discarded(data_points=1, step=1, border=1)
    assert bank.ids.tolist() == [0]
    np.testing.assert_array_equal(bank.centers, [[51.0, 40.0]])
    np.testing.assert_array_equal(bank.A[0], _shift(1, 0))
    np.testing.assert_array_equal(old_centers[0], [50.0, 40.0])  # replaced, not changed in place


def test_a_starved_feature_waits_max_starved_frames_and_stays_in_place():
    bank = _bank([[30, 30]])
    cfg = TrackingConfig(max_starved_frames=1)
    assert move_and_discard(_reg([np.eye(3)], [False]), bank, cfg, HALF, (W, H)) == Discarded(0, 0, 0)
    assert bank.starved.tolist() == [1] and bank.centers.tolist() == [[30.0, 30.0]]
    assert move_and_discard(_reg([_shift(1, 1)], [True]), bank, cfg, HALF, (W, H)) == Discarded(0, 0, 0)
    assert bank.starved.tolist() == [0]  # a registration resets the count
    move_and_discard(_reg([np.eye(3)], [False]), bank, cfg, HALF, (W, H))
    assert move_and_discard(_reg([np.eye(3)], [False]), bank, cfg, HALF, (W, H)) == Discarded(1, 0, 0)
    assert len(bank) == 0


@pytest.mark.parametrize(
    ("cfg", "m"),
    [
        (TrackingConfig(), HALF),
        (TrackingConfig(border_margin=2), HALF + 2),
        (TrackingConfig(edge_distance=2.5), 2.5),
    ],
)
def test_border_distance(cfg, m):
    assert border_distance(cfg, HALF) == m
    bank = _bank([[m, 40.0], [W - 1 - m, 40.0], [m - 0.01, 40.0], [50.0, H - 1 - m + 0.01]])
    gone = move_and_discard(_reg([np.eye(3)] * 4, [True] * 4), bank, cfg, HALF, (W, H))
    assert gone.border == 2 and bank.ids.tolist() == [0, 1]  # at the distance is still inside


def _loop(T, ok, centers, A, starved, m, w, h, max_step, max_starved):
    """The rule feature by feature, as written before it was vectorised."""
    k_n = len(ok)
    c, a, st, keep = np.empty((k_n, 2)), np.empty((k_n, 3, 3)), np.empty(k_n, np.int64), np.ones(k_n, bool)
    counts = [0, 0, 0]
    for k in range(k_n):
        x0, y0 = centers[k]
        x = T[k, 0, 0] * x0 + T[k, 0, 1] * y0 + T[k, 0, 2]
        y = T[k, 1, 0] * x0 + T[k, 1, 1] * y0 + T[k, 1, 2]
        c[k] = x, y
        for i in range(3):
            for j in range(3):
                a[k, i, j] = T[k, i, 0] * A[k, 0, j] + T[k, i, 1] * A[k, 1, j] + T[k, i, 2] * A[k, 2, j]
        st[k] = 0 if ok[k] else starved[k] + 1
        if not ok[k]:
            if st[k] > max_starved:
                keep[k], counts[0] = False, counts[0] + 1
        elif max_step > 0 and np.hypot(x - x0, y - y0) > max_step:
            keep[k], counts[1] = False, counts[1] + 1
        elif x < m or x > w - 1 - m or y < m or y > h - 1 - m:
            keep[k], counts[2] = False, counts[2] + 1
    return c, a, st, keep, *counts


@pytest.mark.parametrize("max_step", [0.0, 1.5])
def test_numpy_compiled_and_loop_agree_bit_for_bit(max_step):
    rng = np.random.default_rng(11)
    k = 300
    theta = rng.normal(0, 0.05, k)
    T = np.zeros((k, 3, 3))
    cos, sin = np.cos(theta), np.sin(theta)
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = cos, -sin, sin, cos
    T[:, :2, 2], T[:, 2, 2] = rng.normal(0, 1.0, (k, 2)), 1.0
    ok = rng.random(k) < 0.8
    T[~ok] = np.eye(3)
    centers = rng.uniform([0, 0], [W, H], (k, 2))
    A = np.linalg.qr(rng.normal(size=(k, 3, 3)))[0]
    starved = rng.integers(0, 3, k)
    args = (T, ok, centers, A, starved, 9.0, float(W), float(H), max_step, 1)
    want = _loop(*args)
    for got in (move_and_discard_arrays(*args), fast.move_and_discard_compiled(*args)):
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
    assert want[4] > 0 and want[6] > 0 and (want[5] > 0) == (max_step > 0)  # every reason occurs
