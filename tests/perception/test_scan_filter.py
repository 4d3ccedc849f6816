"""The lidar speckle filter: spurious short returns go, surfaces stay."""

import numpy as np
import pytest

from perception.errors import PerceptionError
from perception.scan_filter import ScanFilterConfig, filter_scan, speckles
from sim.faults import FaultConfig, Faults


def _room_scan(n: int = 360, half: float = 2.0):
    """Ranges of a full-turn 1-degree lidar at the centre of a square room of half-width ``half``."""
    a = -np.pi + np.arange(n) * (2 * np.pi / n)
    r = half / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))
    return a, r


def test_walls_kept_at_every_range():
    for half in (0.3, 0.5, 0.7, 2.0):  # corners at 0.42 .. 2.8 m, seen at 45 degrees
        a, r = _room_scan(half=half)
        assert not speckles(a, r, ScanFilterConfig()).any(), half


def test_a_wall_alongside_is_kept_at_grazing_incidence():
    """The robot 0.2 m from a wall (its radius is 0.18 m): the beams along it reach 1 m at 11 degrees."""
    a = -np.pi + np.arange(360) * (2 * np.pi / 360)
    with np.errstate(divide="ignore"):
        r = np.where(np.sin(a) > 0, 0.2 / np.sin(a), np.inf)
    r = np.where(r < 8.0, r, np.nan)
    assert np.isfinite(r[(r < 1.0)]).sum() > 100
    assert not speckles(a, r, ScanFilterConfig()).any()


def test_a_lone_short_return_is_dropped_and_its_neighbours_kept():
    a, r = _room_scan(half=2.0)
    r[100] = 0.4  # dust in front of the lidar
    r[200:202] = [0.5, 0.505]  # two beams on one thin object: confirmed by each other
    out = filter_scan(a, r, ScanFilterConfig())
    assert np.isnan(out[100])
    assert np.isfinite(out[200:202]).all()
    assert np.isfinite(np.delete(out, 100)).all()
    assert r[100] == 0.4  # the input is not modified


def test_far_returns_are_not_tested_and_dropped_beams_are_skipped():
    a, r = _room_scan(half=2.0)
    r[50] = 1.2  # lone, but beyond max_range (1 m): a thin pillar far from the stop zone
    r[150:152] = np.nan  # two dropped beams ...
    r[149], r[152] = 0.7, 0.705  # ... between the two returns of one object, within the window of 2
    drop = speckles(a, r, ScanFilterConfig(max_range=1.0, window=3))
    assert not drop.any()
    assert speckles(a, r, ScanFilterConfig(max_range=1.0, window=2))[[149, 152]].all()


def test_the_scan_wraps_round_a_full_turn():
    a, r = _room_scan(half=0.5)
    r[:] = 3.0
    r[-1], r[0] = 0.40, 0.401  # one object across the seam
    assert not speckles(a, r, ScanFilterConfig()).any()
    partial = speckles(a[:180], r[:180].copy(), ScanFilterConfig())  # half a turn: no wrap
    assert not partial.any() or partial[0]


def test_removes_the_simulated_spurious_returns():
    """The simulator's spurious-return fault at the harsh rate: nearly all of its returns are dropped, no wall."""
    cfg = FaultConfig(lidar_spurious_rate=0.02, lidar_spurious_range=0.6)
    faults = Faults(cfg, np.random.default_rng(3))
    caught = spurious = kept_walls = 0
    for _ in range(200):
        a, clean = _room_scan(half=0.8)
        r = faults.corrupt_scan(clean, range_min=0.12)
        hit = r != clean
        drop = speckles(a, r, ScanFilterConfig())
        spurious += int(hit.sum())
        caught += int((drop & hit).sum())
        kept_walls += int((drop & ~hit).sum())
    assert spurious > 1000
    assert caught >= 0.97 * spurious
    # a wall beam next to a spurious one keeps its other neighbour
    assert kept_walls == 0


@pytest.mark.parametrize(
    "kw", [{"max_range": -1.0}, {"max_range": float("nan")}, {"window": 0}, {"max_distance": -0.1}]
)
def test_bad_config_names_the_key(kw):
    with pytest.raises(PerceptionError, match="scan_filter." + next(iter(kw))):
        ScanFilterConfig(**kw)
