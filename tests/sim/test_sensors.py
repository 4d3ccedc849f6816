"""Camera projection, rate, latency and dropout; lidar geometry; determinism of all sensor data."""

import dataclasses
import math

import numpy as np
import pybullet as pb
import pytest

from sim import camera as cam
from sim.sensors import CameraConfig, CameraImage, LidarConfig, LidarScan, Odometry, camera_profile
from sim.world import World, WorldSpec, load_world_spec
from sim.world_spec import Obstacle, Wall

SMALL = CameraConfig(width=160, height=120)


def spec_with(walls=(), start=(0.0, 0.0, 0.0)):
    return WorldSpec(
        name="test", walls=tuple(walls), robot_start=start, explicit_bounds=(-4.0, -4.0, 4.0, 4.0)
    )


def of_type(readings, kind):
    return [r for r in readings if isinstance(r, kind)]


@pytest.mark.parametrize(("renderer", "supersample"), [("tiny", 1), ("raster", 1), ("raster", 3)])
def test_known_points_render_where_the_exposed_intrinsics_project_them(renderer, supersample):
    # thin fronto-parallel squares of pure colours standing on the floor: the centroid of each one's image is the
    # image of the centre of its front face
    colors = {(1.0, 0.0, 0.0): (2.0, 0.35), (0.0, 1.0, 0.0): (1.6, -0.5), (0.0, 0.0, 1.0): (2.5, 0.1)}
    obstacles = tuple(Obstacle("box", x, y, 0.0, (0.002, 0.06, 0.06), c) for c, (x, y) in colors.items())
    spec = dataclasses.replace(spec_with(), obstacles=obstacles)
    cfg = CameraConfig(width=320, height=240, rate_hz=10.0, renderer=renderer, supersample=supersample)
    with World(spec, camera=cfg) as world:
        world.step(0.5)  # at rest
        T_world_cam = world.robot.T_world_base() @ world.camera.T_base_cam
        img = of_type(world.step(0.1), CameraImage)[-1]
    assert np.allclose(img.T_world_cam, T_world_cam, atol=1e-6)  # the robot did not move
    rgb = img.rgb.astype(int)
    errors = []
    for color, (x, y) in colors.items():
        c = int(np.argmax(color))
        # how much the colour stands out of the grey background: proportional to the square's pixel coverage
        excess = np.clip(rgb[:, :, c] - np.delete(rgb, c, axis=2).max(axis=2), 0, None)
        v, u = np.nonzero(excess > 10)
        assert len(u) > 20
        w = excess[v, u]
        uv, depth = cam.project(img.K, img.T_world_cam, np.array([[x - 0.001, y, 0.03]]))
        assert depth[0] > 0
        err = np.hypot(np.average(u, weights=w) - uv[0, 0], np.average(v, weights=w) - uv[0, 1])
        errors.append(err)
    # measured 0.05-0.32 px; a half-pixel shift of the pixel-centre convention gives >= 0.5 px
    assert max(errors) < 0.4, errors


def test_raster_and_tiny_renderers_see_the_same_geometry():
    spec = load_world_spec("default")
    out = {}
    for renderer in ("tiny", "raster"):
        cfg = CameraConfig(width=160, height=120, depth=True, renderer=renderer)
        with World(spec, camera=cfg, lidar=LidarConfig(enabled=False)) as world:
            views = (((1.0, 1.2), (2.0, 1.7)), ((5.5, 5.0), (6.2, 6.5)), ((2.0, 5.0), (1.0, 4.0)))
            out[renderer] = [world.camera.render(cam.look_at([*a, 0.3], [*b, 0.3]))[1] for a, b in views]
    for a, b in zip(out["tiny"], out["raster"]):
        assert a.shape == b.shape == (120, 160)
        assert np.mean(np.abs(a - b) < 0.01) > 0.99  # boxes and walls are exact; cylinders are tessellated


def test_intrinsics_follow_the_field_of_view():
    K = CameraConfig().K
    assert K[1, 1] == pytest.approx(0.5 * 480 / math.tan(math.radians(30)))
    assert K[0, 0] == K[1, 1]


def test_camera_mount_looks_forward_at_03_m():
    T = CameraConfig().T_base_cam
    assert T[2, 3] == pytest.approx(0.30)
    assert np.allclose(T[:3, 2], [1, 0, 0])  # optical axis = base x
    assert np.allclose(T[:3, 1], [0, 0, -1])  # image down = -z


def test_lidar_ranges_to_a_wall_agree_with_geometry_within_noise():
    wall = Wall((2.0, -3.0), (2.0, 3.0), thickness=0.1, height=1.0)
    cfg = LidarConfig(noise_std=0.01)
    with World(spec_with([wall]), lidar=cfg, camera=CameraConfig(width=16, height=12, rate_hz=0.01)) as world:
        scans = of_type(world.step(1.0), LidarScan)
        x, y, _ = world.ground_truth_pose()
    assert len(scans) == 11  # 10 Hz, first scan at the first step
    scan = scans[-1]
    assert scan.ranges.shape == scan.angles.shape == (360,)
    front = np.abs(scan.angles) < math.radians(45)
    expected = (1.95 - x) / np.cos(scan.angles[front])
    err = scan.ranges[front] - expected
    assert np.abs(err).max() < 5 * cfg.noise_std
    assert abs(err.mean()) < 0.005
    assert 0.5 * cfg.noise_std < err.std() < 2 * cfg.noise_std
    back = np.abs(scan.angles) > math.radians(120)
    assert np.all(np.isposinf(scan.ranges[back]))  # nothing within 8 m behind
    assert abs(y) < 1e-3


def test_lidar_reports_too_close_objects_as_minus_inf():
    with World(spec_with(), camera=CameraConfig(width=16, height=12, rate_hz=0.01)) as world:
        col = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.01, 0.01, 0.05], physicsClientId=world.client
        )
        pb.createMultiBody(0, col, -1, [0.08, 0.0, 0.18], physicsClientId=world.client)
        scan = of_type(world.step(0.01), LidarScan)[0]
    assert np.isneginf(scan.ranges[np.argmin(np.abs(scan.angles))])
    assert not np.isnan(scan.ranges).any()


def test_sim_profile_delivers_30_hz_without_latency():
    cfg = dataclasses.replace(camera_profile("sim"), width=32, height=24)
    with World(spec_with(), camera=cfg) as world:
        frames = of_type(world.step(1.0), CameraImage)
    stamps = np.array([f.stamp for f in frames])
    assert len(frames) == 31  # k / 30 s for k = 0..30
    assert np.allclose(np.diff(stamps), 1 / 30, atol=1 / 240 + 1e-9)
    assert all(f.t == f.stamp for f in frames)
    assert frames[0].rgb.shape == (24, 32, 3) and frames[0].rgb.dtype == np.uint8


def test_real_robot_profile_is_slow_late_and_lossy():
    cfg = dataclasses.replace(camera_profile("real-robot"), width=32, height=24, dropout=0.2)
    with World(spec_with(), camera=cfg, seed=3) as world:
        frames, t_end = [], 0.0
        for _ in range(200):
            frames += of_type(world.step(0.1), CameraImage)
        t_end = world.time
        rendered, dropped = world.camera.frames_rendered, world.camera.frames_dropped
    latency = np.array([f.t - f.stamp for f in frames])
    assert latency.min() >= 0.3 - 1e-9 and latency.max() <= 0.6 + 1e-9
    assert latency.std() > 0.03  # jitter
    assert rendered + dropped == math.floor(t_end * 1.7) + 1
    assert 0.05 < dropped / (rendered + dropped) < 0.4
    # frames are delivered within the step in which their delivery time falls
    assert len(frames) in (rendered, rendered - 1)


def test_depth_image_is_metric():
    cfg = dataclasses.replace(SMALL, depth=True, rate_hz=10.0)
    wall = Wall((2.0, -3.0), (2.0, 3.0), thickness=0.1, height=2.0)
    with World(spec_with([wall]), camera=cfg) as world:
        img = of_type(world.step(0.1), CameraImage)[0]
    cam_x = img.T_world_cam[0, 3]
    assert img.depth is not None
    assert img.depth[cfg.height // 2, cfg.width // 2] == pytest.approx(1.95 - cam_x, abs=0.01)


def test_same_seed_same_sensor_data_and_different_seed_different_noise():
    def run(seed):
        wall = Wall((1.5, -2.0), (1.5, 2.0), thickness=0.1, height=1.0)
        with World(spec_with([wall]), seed=seed, camera=dataclasses.replace(SMALL, rate_hz=5.0)) as world:
            world.robot.cmd_vel(0.2, 0.5)
            out = world.step(1.0)
        return (
            np.concatenate([s.ranges for s in of_type(out, LidarScan)]),
            np.array([[o.x, o.y, o.yaw] for o in of_type(out, Odometry)]),
            np.stack([f.rgb for f in of_type(out, CameraImage)]),
        )

    a, b, c = run(7), run(7), run(8)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[1], c[1])


def test_camera_config_rejects_bad_values():
    with pytest.raises(ValueError, match="rate_hz"):
        CameraConfig(rate_hz=0)
    with pytest.raises(ValueError, match="dropout"):
        CameraConfig(dropout=1.0)
    with pytest.raises(ValueError, match="latency"):
        CameraConfig(latency_s=0.1, latency_jitter_s=0.2)
    with pytest.raises(ValueError, match="unknown camera profile"):
        camera_profile("fast")
    with pytest.raises(ValueError, match="renderer"):
        CameraConfig(renderer="egl")
    with pytest.raises(ValueError, match="supersample"):
        CameraConfig(supersample=0)
    with pytest.raises(ValueError, match="range_min"):
        LidarConfig(range_min=9.0)


def test_parse_size_and_its_errors():
    import argparse

    from sim.sensors import SizeError, parse_size

    assert parse_size("640x480") == (640, 480) and parse_size("32X24") == (32, 24)
    for bad, said in (("0x3", "positive"), ("big", "WIDTHxHEIGHT"), ("1x2x3", "WIDTHxHEIGHT")):
        with pytest.raises(SizeError, match=said):
            parse_size(bad)
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=parse_size)
    with pytest.raises(SystemExit):
        p.parse_args(["--size", "big"])
    assert isinstance(SizeError("x"), ValueError)


def test_camera_config_overrides_only_what_is_given():
    from sim.sensors import CAMERA_PROFILES, camera_config

    assert camera_config("real-robot") == CAMERA_PROFILES["real-robot"]
    c = camera_config("real-robot", (160, 120), 5.0)
    assert (c.width, c.height, c.rate_hz) == (160, 120, 5.0)
    assert c.latency_s == CAMERA_PROFILES["real-robot"].latency_s  # the rest of the profile stays
    with pytest.raises(ValueError, match="unknown camera profile"):
        camera_config("nope")
    with pytest.raises(ValueError, match="positive"):
        camera_config("sim", (0, 10))
