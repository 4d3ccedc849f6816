"""The DAVIS on the simulated robot: sampling density, APS rate, packets, and the world left unchanged."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.davis import DavisConfig, DavisError, DavisRig
from sim.sensors import CameraConfig
from sim.world import World, load_world_spec

NO_CAMERA = CameraConfig(enabled=False)


def _drive(world, step, plan):
    out = []
    for t_end, v, w in plan:
        world.robot.cmd_vel(v, w)
        while world.time < t_end - 1e-9:
            out += step(0.1)
    return out


PLAN = [(0.5, 0.0, 0.0), (1.5, 0.0, 1.5), (2.0, 0.3, 0.0)]  # still, turn at 1.5 rad/s, drive


@pytest.fixture(scope="module")
def run():
    world = World(load_world_spec("default"), seed=3, camera=NO_CAMERA)
    rig = DavisRig(world)
    readings, packets = [], []

    def step(dt):
        r = rig.step(dt)
        packets.extend(rig.poll_packets())
        return r

    readings = _drive(world, step, PLAN)
    yield rig, readings, packets
    world.close()


def test_samples_are_dense_enough_for_the_event_model(run):
    rig, _, packets = run
    times = np.concatenate([p.pose_times for p in packets])
    poses = np.concatenate([p.poses for p in packets])
    assert np.all(np.diff(times) > 0)
    # while turning in place the image moves by at least fx x the rotation angle between two samples
    turning = (times[1:] > 0.6) & (times[:-1] < 1.4)
    rel = [Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).magnitude() for a, b in zip(poses[:-1], poses[1:])]
    px = np.array(rel) * rig.K[0, 0]
    assert px[turning].max() <= 1.15
    assert px[turning].mean() >= 0.5  # and not much denser than needed
    assert rig.davis.max_motion_px <= 1.15


def test_aps_frames_and_packets_on_the_sim_clock(run):
    rig, _, packets = run
    aps = [p for p in packets if p.aps_frame is not None]
    assert len(aps) == pytest.approx(2.0 * 20, abs=1)
    assert all(p.aps_frame.shape == (180, 240) and p.aps_frame.dtype == np.uint8 for p in aps)
    assert all(p.depth is not None and np.isfinite(p.depth).all() and p.depth.min() > 0 for p in aps)
    assert len(packets) == pytest.approx(2.0 * 100, rel=0.05)
    for a, b in zip(packets[:-1], packets[1:]):
        assert b.t_start == a.t_events and a.t_start <= a.t_events <= a.t
    for p in packets:
        ev = p.events
        assert np.all(np.diff(ev["t"]) >= 0)
        assert ev.size == 0 or (ev["t"][0] > p.t_start and ev["t"][-1] <= p.t_events)
    n = lambda a, b: sum(p.events.size for p in packets if a <= p.t_start and p.t_events <= b)  # noqa: E731
    assert n(0.6, 1.4) > 20 * n(0.1, 0.45)  # turning makes events, standing still (noise only) almost none


def test_standing_still_renders_only_the_aps_frames():
    with World(load_world_spec("default"), seed=1, camera=NO_CAMERA) as world:
        rig = DavisRig(world, DavisConfig(aps_rate_hz=10.0))
        rig.step(0.5)
        d = rig.davis
        assert d.samples_rendered == d.aps_frames == 5 + 1  # t = 0 (first physics step) .. 0.5 s


def test_the_world_delivers_the_same_readings_with_the_davis():
    plan = [(0.6, 0.2, 0.8)]
    with World(load_world_spec("default"), seed=5, camera=NO_CAMERA) as plain:
        a = _drive(plain, plain.step, plan)
        pose_a = plain.ground_truth_pose()
    with World(load_world_spec("default"), seed=5, camera=NO_CAMERA) as w:
        rig = DavisRig(w)
        b = _drive(w, rig.step, plan)
        pose_b = w.ground_truth_pose()
    assert [type(r).__name__ for r in a] == [type(r).__name__ for r in b]
    for ra, rb in zip(a, b):
        assert ra.t == rb.t
        if hasattr(ra, "ranges"):
            np.testing.assert_array_equal(ra.ranges, rb.ranges)
        else:
            assert (ra.x, ra.y, ra.yaw) == (rb.x, rb.y, rb.yaw)
    np.testing.assert_allclose(pose_a, pose_b, atol=1e-12)


def test_bad_davis_config_is_a_clear_error():
    with pytest.raises(DavisError, match="renderer"):
        DavisConfig(renderer="opengl")
    with pytest.raises(DavisError, match="width and height"):
        DavisConfig(width=0)
    with pytest.raises(DavisError, match="aps_rate_hz"):
        DavisConfig(aps_rate_hz=-1.0)


def test_pose_interpolation_follows_the_rotation_geodesic():
    from scipy.spatial.transform import Slerp

    from sim.davis import _interpolate

    rng = np.random.default_rng(0)
    for _ in range(20):
        Ra = Rotation.random(random_state=rng)
        Rb = Ra * Rotation.from_rotvec(rng.normal(0.0, 0.5, 3))
        Ta, Tb = np.eye(4), np.eye(4)
        Ta[:3, :3], Tb[:3, :3] = Ra.as_matrix(), Rb.as_matrix()
        Ta[:3, 3], Tb[:3, 3] = rng.normal(size=3), rng.normal(size=3)
        f = rng.uniform()
        T = _interpolate(Ta, Tb, f)
        ref = Slerp([0.0, 1.0], Rotation.concatenate([Ra, Rb]))(f).as_matrix()
        np.testing.assert_allclose(T[:3, :3], ref, atol=1e-12)
        np.testing.assert_allclose(T[:3, 3], (1 - f) * Ta[:3, 3] + f * Tb[:3, 3], atol=1e-12)
    np.testing.assert_allclose(_interpolate(Ta, Ta, 0.5), Ta, atol=1e-12)
