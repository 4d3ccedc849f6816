"""Camera projection, rate, latency and dropout; lidar geometry; determinism of all sensor data."""

import dataclasses
import math

import numpy as np
import pybullet as pb
import pytest

from sim import camera as cam
from sim.sensors import CameraConfig, CameraImage, LidarConfig, LidarScan, Odometry, camera_profile
from sim.world import World, WorldSpec
from sim.world_spec import Wall

SMALL = CameraConfig(width=160, height=120)


def spec_with(walls=(), start=(0.0, 0.0, 0.0)):
    return WorldSpec(
        name="test", walls=tuple(walls), robot_start=start, explicit_bounds=(-4.0, -4.0, 4.0, 4.0)
    )


def of_type(readings, kind):
    return [r for r in readings if isinstance(r, kind)]


def test_known_points_render_where_the_exposed_intrinsics_project_them():
    cfg = CameraConfig(width=320, height=240, rate_hz=10.0)
    with World(spec_with(), camera=cfg) as world:
        world.step(0.5)  # at rest
        T_world_cam = world.robot.T_world_base() @ world.camera.T_base_cam
        # fronto-parallel thin squares (their image centroid is the image of their centre), pure colours
        points = {(1, 0, 0): (2.0, 0.35, 0.55), (0, 1, 0): (1.6, -0.5, 0.12), (0, 0, 1): (2.5, 0.1, 0.3)}
        for color, p in points.items():
            vis = pb.createVisualShape(
                pb.GEOM_BOX,
                halfExtents=[0.001, 0.03, 0.03],
                rgbaColor=[*color, 1],
                physicsClientId=world.client,
            )
            pb.createMultiBody(0, -1, vis, p, physicsClientId=world.client)
        img = of_type(world.step(0.1), CameraImage)[-1]
    assert np.allclose(img.T_world_cam, T_world_cam, atol=1e-6)  # the robot did not move
    rgb = img.rgb.astype(int)
    for color, p in points.items():
        c = np.argmax(color)
        mask = (rgb[:, :, c] > 80) & (np.delete(rgb, c, axis=2).max(axis=2) < 30)
        assert mask.sum() > 20
        v, u = np.nonzero(mask)
        uv, depth = cam.project(img.K, img.T_world_cam, np.array([p]))
        assert depth[0] > 0
        assert np.hypot(u.mean() - uv[0, 0], v.mean() - uv[0, 1]) < 1.0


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
    with pytest.raises(ValueError, match="range_min"):
        LidarConfig(range_min=9.0)
