"""Sensor and drive faults (sim.faults): each model with a known rate reproduces it, on the sim clock, seeded."""

import dataclasses
import math

import numpy as np
import pytest

from sim.errors import SimError
from sim.faults import FAULT_PROFILES, BurstDrops, FaultConfig, Faults, Windows, fault_config
from sim.sensors import CameraConfig, LidarConfig
from sim.world import World, WorldSpec, load_world_spec
from sim.world_spec import Wall

TINY = CameraConfig(width=32, height=24, rate_hz=30.0)
NO_CAMERA = CameraConfig(width=32, height=24, enabled=False)


def _open_floor() -> WorldSpec:
    """A 12 m square room, the robot in the middle: the lidar sees walls 6 m away in every direction."""
    w = [((0, 0), (12, 0)), ((12, 0), (12, 12)), ((12, 12), (0, 12)), ((0, 12), (0, 0))]
    return WorldSpec("open", tuple(Wall(a, b, 0.1, 2.0) for a, b in w), robot_start=(6.0, 6.0, 0.0))


def test_burst_drops_reproduce_their_rate_and_burst_length():
    d = BurstDrops(0.2, 4.0, np.random.default_rng(0))
    drops = np.array([d.drop() for _ in range(40000)])
    assert drops.mean() == pytest.approx(0.2, abs=0.02)
    edges = np.flatnonzero(np.diff(np.r_[0, drops.astype(int), 0]))
    bursts = edges[1::2] - edges[::2]
    assert bursts.mean() == pytest.approx(4.0, rel=0.12)
    assert not any(BurstDrops(0.0, 3.0, np.random.default_rng(0)).drop() for _ in range(100))


def test_windows_are_open_the_expected_fraction_of_time():
    w = Windows(rate=0.5, duration=1.0, rng=np.random.default_rng(1))
    t = np.arange(0.0, 4000.0, 0.05)
    active = np.array([w.active(x) for x in t])
    assert active.mean() == pytest.approx(1.0 / (1.0 + 1 / 0.5), abs=0.03)  # duration / (duration + mean gap)
    assert w.opened == pytest.approx(4000 / 3.0, rel=0.08)


def test_camera_drops_frames_in_bursts_at_its_rate():
    f = fault_config("none", camera_drop_rate=0.25, camera_drop_burst=3.0)
    with World(load_world_spec("default"), seed=3, camera=TINY, faults=f) as world:
        images = []
        for _ in range(300):  # 30 s: 900 due frames
            images += world.step(0.1).images
        due = world.camera.frames_rendered + world.camera.frames_dropped
        assert due == pytest.approx(900, abs=2)
        assert world.camera.frames_dropped / due == pytest.approx(0.25, abs=0.06)
        assert len(images) == world.camera.frames_rendered
        gaps = np.diff([im.stamp for im in images])
        assert gaps.max() > 3.5 / 30  # bursts: runs of three and more frames missing


def test_exposure_changes_scale_the_image():
    f = fault_config("none", exposure_rate=0.5, exposure_duration=1.0, exposure_gain=2.0)
    with World(load_world_spec("default"), seed=0, camera=TINY, faults=f) as world:
        ratios = []
        for _ in range(100):
            for im in world.step(0.1).images:
                clean, _ = world.camera.render(im.T_world_cam)
                ratios.append(im.rgb.astype(float).mean() / max(clean.astype(float).mean(), 1.0))
        ratios = np.array(ratios)
        changed = np.abs(ratios - 1.0) > 0.02
        assert changed.mean() == pytest.approx(1.0 / 3.0, abs=0.15)  # open 1 s of every 3 s on average
        assert world.faults.stats["camera_frames_exposed"] == changed.sum()
        assert ratios.min() >= 0.5 - 0.02 and ratios.max() <= 2.0 + 0.02


def test_lidar_drops_beams_and_adds_spurious_short_returns_at_their_rates():
    f = fault_config("none", lidar_drop_rate=0.1, lidar_spurious_rate=0.03, lidar_spurious_range=0.5)
    with World(_open_floor(), seed=2, camera=NO_CAMERA, faults=f) as world:
        scans = []
        for _ in range(50):
            scans += world.step(0.1).scans
    r = np.concatenate([s.ranges for s in scans])
    assert len(scans) >= 50 and r.size == len(scans) * 360
    assert np.isnan(r).mean() == pytest.approx(0.1, abs=0.01)
    short = np.isfinite(r) & (r <= 0.5)  # the walls are 5.9 m away or more
    assert short.mean() == pytest.approx(0.03, abs=0.006)
    assert r[short].min() >= LidarConfig().range_min


def test_latency_jitter_delays_scans_and_frames_uniformly():
    f = fault_config("none", latency_jitter=0.2)
    with World(_open_floor(), seed=5, camera=TINY, faults=f) as world:
        scan_delays, frame_delays = [], []
        for _ in range(2400):  # 10 s in physics steps: the delivery time is the step's
            b = world.step(1 / 240)
            scan_delays += [world.time - s.t for s in b.scans]
            frame_delays += [im.t - im.stamp for im in b.images]
    for d in (np.array(scan_delays), np.array(frame_delays)):
        assert d.min() >= -1e-9 and d.max() <= 0.2 + 1 / 240 + 1e-9
        assert d.mean() == pytest.approx(0.1 + 1 / 480, abs=0.018)  # 4 sigma of 100 scans
    assert len(scan_delays) == pytest.approx(100, abs=2)  # every scan delivered, late


def _drive(faults: FaultConfig | None, seconds=6.0, v=0.3, seed=0):
    """Drive straight; returns (true distance, odometry distance, world)."""
    with World(_open_floor(), seed=seed, camera=NO_CAMERA, faults=faults) as world:
        world.robot.cmd_vel(v, 0.0)
        odom = []
        for _ in range(round(seconds / 0.1)):
            odom += world.step(0.1).odometry
        x, y, _ = world.ground_truth_pose()
        true = math.hypot(x - 6.0, y - 6.0)
        return true, math.hypot(odom[-1].x - odom[0].x, odom[-1].y - odom[0].y), world.faults


def test_a_biased_wheel_radius_scales_the_true_travel_against_the_odometry():
    base_true, base_odom, _ = _drive(None)
    true, odom, _ = _drive(fault_config("none", wheel_radius_bias=0.05))
    assert (true / odom) / (base_true / base_odom) == pytest.approx(1.05, abs=0.006)


def test_wheel_slip_bursts_make_the_odometry_count_travel_that_did_not_happen():
    f = fault_config("none", slip_rate=1.0, slip_duration=0.5, slip_magnitude=0.5)
    true, odom, faults = _drive(f, seconds=30.0)
    n = 30 * 50
    assert faults.stats["odometry_slipped"] / n == pytest.approx(0.5 / 1.5, abs=0.12)
    assert faults.stats["slip_bursts"] == pytest.approx(30 / 1.5, abs=8)
    # a slipping wheel counts 50 % more: straight-line odometry overshoots (one-wheel slip also turns it)
    assert odom / true > 1.04 or abs(odom - true) > 0.3


def test_an_outage_silences_one_sensor_for_its_duration():
    f = fault_config("none", outage_rate=0.1, outage_duration=2.0)
    times = {"camera": [], "lidar": [], "odometry": []}
    with World(load_world_spec("default"), seed=5, camera=TINY, faults=f) as world:
        for _ in range(600):
            b = world.step(0.1)
            times["camera"] += [im.stamp for im in b.images]
            times["lidar"] += [s.t for s in b.scans]
            times["odometry"] += [o.t for o in b.odometry]
        outages = list(world.faults.outages)
    assert 2 <= len(outages) <= 12  # one every 12 s on average over 60 s
    for sensor, t0, t1 in outages:
        if t1 > 59.9:
            continue
        ts = np.array(times[sensor])
        assert not ((ts > t0 + 0.01) & (ts < t1 - 0.01)).any(), (sensor, t0, t1)
        assert ((ts > t1) & (ts < t1 + 0.2)).any()  # and it comes back
        others = [s for s in times if s != sensor]
        for o in others:
            to = np.array(times[o])
            if not any(s == o and a < t1 and b > t0 for s, a, b in outages):
                assert ((to > t0) & (to < t1)).any()


def test_no_faults_draw_nothing_and_change_nothing():
    assert not fault_config("none").any and fault_config("mild").any
    runs = []
    for faults in (None, fault_config("none")):
        with World(load_world_spec("default"), seed=7, camera=TINY, faults=faults) as world:
            world.robot.cmd_vel(0.2, 0.2)
            b = world.step(1.0)
            runs.append((np.concatenate([s.ranges for s in b.scans]), b.odometry[-1], b.images[-1].rgb))
            assert world.faults is None
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_profiles_and_their_errors():
    assert set(FAULT_PROFILES) == {"none", "mild", "harsh"}
    harsh, mild = FAULT_PROFILES["harsh"], FAULT_PROFILES["mild"]
    for f in dataclasses.fields(FaultConfig):
        assert getattr(harsh, f.name) >= getattr(mild, f.name) >= getattr(FAULT_PROFILES["none"], f.name) or (
            f.name.endswith("duration") or f.name == "lidar_spurious_range"
        )
    assert fault_config("mild", lidar_drop_rate=0.3).lidar_drop_rate == 0.3
    with pytest.raises(SimError, match="unknown fault profile 'awful'"):
        fault_config("awful")
    with pytest.raises(SimError, match="faults.camera_drop_rate must be a fraction"):
        fault_config("none", camera_drop_rate=1.5)
    with pytest.raises(SimError, match="unknown fault 'lidar_rate'"):
        fault_config("none", lidar_rate=0.1)
    assert isinstance(Faults(fault_config("harsh"), np.random.default_rng(0)).summary()["outages"], list)
