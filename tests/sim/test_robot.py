"""The Kobuki-like robot: straight and turning accuracy (ground truth), limits, wheel odometry."""

import math

import pytest

from sim.sensors import CameraConfig, LidarConfig, Odometry, OdometryConfig
from sim.world import World, WorldSpec

# sensors slowed down: these tests are about the base
QUIET = dict(camera=CameraConfig(width=32, height=24, rate_hz=0.01), lidar=LidarConfig(beams=8, rate_hz=0.01))


def empty_world(seed=0, **kw):
    spec = WorldSpec(name="empty", robot_start=(0.0, 0.0, 0.0), explicit_bounds=(-4.0, -4.0, 4.0, 4.0))
    return World(spec, seed=seed, **{**QUIET, **kw})


def drive(world, v, w, duration, settle=2.0):
    """Command (v, w) for ``duration`` s, then zero until the robot is at rest; returns all odometry."""
    odo = []
    world.robot.cmd_vel(v, w)
    odo += world.step(duration)
    world.robot.cmd_vel(0.0, 0.0)
    odo += world.step(settle)
    return [r for r in odo if isinstance(r, Odometry)]


def test_drives_one_metre_straight_within_2cm():
    with empty_world() as world:
        world.step(0.5)  # settle on the wheels
        x0, y0, yaw0 = world.ground_truth_pose()
        # symmetric acceleration ramps: distance = v * duration
        drive(world, 0.25, 0.0, 4.0)
        x1, y1, yaw1 = world.ground_truth_pose()
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(1.0, abs=0.02)
    assert abs(y1 - y0) < 0.02
    assert abs(math.degrees(yaw1 - yaw0)) < 1.0


def test_turns_90_degrees_within_2_degrees():
    with empty_world() as world:
        world.step(0.5)
        x0, y0, yaw0 = world.ground_truth_pose()
        drive(world, 0.0, math.pi / 4, 2.0)
        x1, y1, yaw1 = world.ground_truth_pose()
    turned = math.degrees(math.atan2(math.sin(yaw1 - yaw0), math.cos(yaw1 - yaw0)))
    assert turned == pytest.approx(90.0, abs=2.0)
    assert math.hypot(x1 - x0, y1 - y0) < 0.02  # turns on the spot


def test_speed_and_acceleration_limits():
    with empty_world() as world:
        world.robot.cmd_vel(5.0, 0.0)
        world.step(0.2)
        assert world.robot.commanded[0] == pytest.approx(0.5 * 0.2, abs=1e-6)  # 0.5 m/s^2
        world.step(2.0)
        assert world.robot.commanded[0] == pytest.approx(0.7)  # 0.7 m/s
        xa = world.ground_truth_pose()[0]
        world.step(1.0)
        assert world.ground_truth_pose()[0] - xa == pytest.approx(0.7, abs=0.01)
        world.robot.cmd_vel(0.0, -9.0)
        world.step(0.1)
        assert world.robot.commanded == pytest.approx((0.7 - 0.05, -0.35), abs=1e-6)  # 3.5 rad/s^2
        world.step(3.0)
        assert world.robot.commanded == pytest.approx((0.0, -3.0))  # 3 rad/s


def test_cmd_vel_rejects_nan():
    with empty_world() as world, pytest.raises(ValueError, match="finite"):
        world.robot.cmd_vel(float("nan"), 0.0)


def test_noise_free_odometry_follows_ground_truth():
    with empty_world(odometry=OdometryConfig(slip_std=0.0)) as world:
        odo = drive(world, 0.3, 0.4, 3.0)
        x, y, yaw = world.ground_truth_pose()
    assert len(odo) == pytest.approx(5.0 * 50, abs=1)  # 50 Hz
    last = odo[-1]
    assert math.hypot(last.x - x, last.y - y) < 0.01
    assert abs(last.yaw - yaw) < math.radians(0.5)
    assert max(o.v for o in odo) == pytest.approx(0.3, abs=0.01)


def test_odometry_noise_and_calibration_error_make_it_drift():
    cfg = OdometryConfig(slip_std=0.05, wheel_radius_error=0.03)
    with empty_world(seed=1, odometry=cfg) as world:
        odo = drive(world, 0.3, 0.0, 3.0)
        x, y, _ = world.ground_truth_pose()
    # the assumed radius is 3 % too large: the odometry overestimates the distance
    assert odo[-1].x - x == pytest.approx(0.03 * x, abs=0.01)
    assert odo[-1].x - x > 0.01


def test_bumping_into_a_wall_stops_the_robot_upright():
    from sim.world_spec import Wall

    spec = WorldSpec(name="wall", walls=(Wall((1.5, -2.0), (1.5, 2.0)),), robot_start=(0.0, 0.0, 0.0))
    with World(spec, **QUIET) as world:
        world.robot.cmd_vel(0.7, 0.0)
        world.step(4.0)  # would be 2.5 m without the wall
        x, _, _ = world.ground_truth_pose()
        up = world.robot.T_world_base()[:3, 2]
        world.robot.cmd_vel(0.0, 0.0)
        world.step(2.0)  # the rate limiter winds down from 0.7 m/s while the wall holds the robot
        world.robot.cmd_vel(-0.3, 0.0)
        world.step(2.0)
        x_back = world.ground_truth_pose()[0]
    assert x == pytest.approx(1.45 - 0.178, abs=0.01)  # body against the wall face
    assert up[2] > math.cos(math.radians(3))
    assert x - x_back == pytest.approx(0.3 * 2.0 - 0.3**2 / (2 * 0.5), abs=0.02)  # backs away again
