"""The message conventions of recordings (perception.messages): scan timing, odometry covariances from the noise
model, the events as EventPacket; the bag recorder's refusals (perception.rosbag_recording). Whole recorded runs:
tests/integration/test_mission_record.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.messages import (
    UNOBSERVED,
    OdometryCovariance,
    OdometryNoise,
    RecordingError,
    event_packet_msg,
    odom_msg,
    scan_msg,
)
from perception.readings import LidarScan, Odometry
from perception.rosbag_recording import RosbagRecorder, open_recorder
from sim.robot import RobotConfig
from sim.sensors import Lidar, LidarConfig, OdometryConfig, WheelOdometry
from tracker.events import EVENT_DTYPE


# ------------------------------------------------------------------------------------------------ conventions
def test_scan_time_and_time_increment_come_from_the_lidar_rate():
    a = LidarConfig().angles
    scan = LidarScan(0.3, a, np.full(a.size, 2.0), 0.12, 8.0, scan_time=0.125)
    msg = scan_msg(scan, "laser")
    assert msg["scan_time"] == pytest.approx(0.125)
    assert msg["time_increment"] == pytest.approx(0.125 / 360)  # one turn per scan, 360 beams
    assert scan_msg(scan, "laser", scan_time=0.1)["scan_time"] == pytest.approx(0.1)
    unknown = LidarScan(0.3, a, np.full(a.size, 2.0), 0.12, 8.0)
    assert scan_msg(unknown, "laser")["time_increment"] == 0.0


def test_the_simulated_lidar_states_its_scan_period():
    lidar = Lidar(LidarConfig(rate_hz=8.0, noise_std=0.0), client=-1, rng=np.random.default_rng(0))
    lidar.true_ranges = lambda T: np.full(lidar.cfg.beams, 3.0)  # no physics world: known ranges
    scan = lidar.scan(1.0, np.eye(4))
    assert scan.scan_time == pytest.approx(1 / 8.0) and np.all(scan.ranges == 3.0)
    assert scan_msg(scan, "laser")["scan_time"] == pytest.approx(1 / 8.0)


def test_the_noise_model_defaults_are_the_simulated_kobuki():
    n, o, r = OdometryNoise(), OdometryConfig(), RobotConfig()
    assert (n.rate_hz, n.ticks_per_rev, n.slip_std) == (o.rate_hz, o.ticks_per_rev, o.slip_std)
    assert (n.wheel_radius, n.wheel_separation) == (r.wheel_radius, r.wheel_separation)


def test_odometry_covariances_are_positive_and_unobserved_axes_large():
    o = Odometry(1.0, 0.5, 0.2, 0.3, v=0.25, w=0.4)
    msg = odom_msg(o)
    P = np.array(msg["pose"]["covariance"]).reshape(6, 6)
    T = np.array(msg["twist"]["covariance"]).reshape(6, 6)
    for C in (P, T):
        assert np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)
        assert np.all(np.diag(C)[2:5] == UNOBSERVED)
    n = OdometryNoise()
    # twist: wheel slip at 0.25 m/s, 0.4 rad/s over one 20 ms update, plus one encoder tick at both ends
    dt, half, q = 1 / n.rate_hz, n.wheel_separation / 2, 2 * math.pi * n.wheel_radius / n.ticks_per_rev
    wheels = sum((n.slip_std * (0.25 + s * 0.4 * half) * dt) ** 2 + q * q / 6 for s in (1, -1))
    assert T[0, 0] == pytest.approx(wheels / 4 / dt**2)
    assert T[5, 5] == pytest.approx(wheels / n.wheel_separation**2 / dt**2)


def test_the_pose_covariance_matches_dead_reckoning_with_the_simulated_slip():
    """The propagated covariance against the spread of 300 seeded runs of the simulator's wheel odometry
    (sim.sensors.WheelOdometry: slip and quantised encoders) over the same 4 s arc."""
    cfg, robot = OdometryConfig(), RobotConfig()
    r, sep = robot.wheel_radius, robot.wheel_separation
    v, w, steps = 0.25, 0.3, 200
    t = np.arange(steps + 1) / cfg.rate_hz
    wheel = np.stack([(v - w * sep / 2) * t / r, (v + w * sep / 2) * t / r], axis=1)  # left, right (rad)
    finals, readings = [], None
    for seed in range(300):
        odo = WheelOdometry(cfg, r, sep, (0.0, 0.0, 0.0), tuple(wheel[0]), np.random.default_rng(seed))
        run = [odo.poll(ti, tuple(wi))[0] for ti, wi in zip(t[1:], wheel[1:])]
        finals.append((run[-1].x, run[-1].y, run[-1].yaw))
        readings = readings or run
    empirical = np.cov(np.array(finals).T)
    prop = OdometryCovariance(OdometryNoise())
    prop.update(Odometry(0.0, 0.0, 0.0, 0.0))
    for o in readings:
        cov = prop.update(o)
    P = np.array(cov).reshape(6, 6)[np.ix_([0, 1, 5], [0, 1, 5])]
    assert empirical[2, 2] > 1e-6  # the slip spreads the heading
    for i in range(3):  # 300 samples: a sample variance is within ~25 % at 3 sigma
        assert P[i, i] == pytest.approx(empirical[i, i], rel=0.3), (i, P[i, i], empirical[i, i])
    assert np.linalg.norm(P - empirical) < 0.25 * np.linalg.norm(empirical)  # the correlations too
    standing = OdometryCovariance(OdometryNoise())
    first = standing.update(Odometry(0.0, 0.0, 0.0, 0.0))
    for k in range(1, 50):
        last = standing.update(Odometry(k * 0.02, 0.0, 0.0, 0.0))
    assert last == first and 0 < first[0] < 1e-9  # standing still: no slip, the quantisation does not grow


def test_event_packet_is_evt3_that_decodes_to_the_events():
    import evt3

    rng = np.random.default_rng(3)
    ev = np.zeros(500, EVENT_DTYPE)
    ev["t"] = np.sort(2.0 + rng.uniform(0, 0.05, ev.size))
    ev["x"], ev["y"] = rng.integers(0, 240, ev.size), rng.integers(0, 180, ev.size)
    ev["p"] = rng.choice([-1, 1], ev.size)
    msg = event_packet_msg(ev, 240, 180, 2.06, "davis_optical_frame", seq=7)
    assert (msg["encoding"], msg["width"], msg["height"], msg["seq"]) == ("evt3", 240, 180, 7)
    t0_us = round(ev["t"][0] * 1e6)
    assert msg["header"]["stamp"] == {"sec": 2, "nanosec": (t0_us - 2_000_000) * 1000}
    out = evt3.Decoder(240, 180).feed(msg["events"])
    assert np.array_equal(np.asarray(out.t), np.round(ev["t"] * 1e6).astype(np.int64))
    assert np.array_equal(out.x, ev["x"]) and np.array_equal(out.y, ev["y"])
    assert np.array_equal(np.asarray(out.p) > 0, ev["p"] > 0)
    empty = event_packet_msg(ev[:0], 240, 180, 2.5, "davis_optical_frame")
    assert empty["events"] == b"" and empty["header"]["stamp"] == {"sec": 2, "nanosec": 500_000_000}


# ------------------------------------------------------------------------------------------------ the recorder
def test_recorder_refuses_an_existing_folder_and_unknown_topics(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(RecordingError, match="taken"):
        RosbagRecorder(tmp_path / "taken")
    with pytest.raises(RecordingError, match="storage"):
        RosbagRecorder(tmp_path / "b", storage="db")
    with RosbagRecorder(tmp_path / "bag") as rec:
        with pytest.raises(RecordingError, match="unknown topic"):
            rec.emit("/nope", {}, 0.0)
        with pytest.raises(RecordingError, match="no field"):
            rec.emit("/mission/tree", {"data": "x", "extra": 1}, 0.0)
    with pytest.raises(RecordingError, match="closed"):
        rec.write_tree("x", 1.0)
    assert type(open_recorder(tmp_path / "other")).__name__ == "RosbagRecorder"
