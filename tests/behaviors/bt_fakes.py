"""Fakes for behaviour tests: a 2-D kinematic robot among wall segments and a geometric marker detector."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scan_fakes import raycast

from perception.readings import CameraImage, LidarScan, Odometry, SensorBatch


def box(x0, y0, x1, y1):
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


# camera looking along base x, 0.3 m up: OpenCV axes (x right = -y_base, y down = -z_base, z forward = x_base)
T_BASE_CAM = np.array([[0, 0, 1, 0.1], [-1, 0, 0, 0], [0, -1, 0, 0.3], [0, 0, 0, 1]], dtype=float)


BLANK = np.broadcast_to(np.zeros((1, 1, 3), np.uint8), (240, 320, 3))  # a 320 x 240 image without the memory


class KinematicRobot:
    """Unicycle among wall segments: exact motion, odometry, 10 Hz lidar, camera images at ``camera_rate``."""

    def __init__(self, segments, start=(0.0, 0.0, 0.0), dt=0.1, camera_rate=5.0, odom_scale=1.0):
        self.segments = np.asarray(segments, dtype=float)
        self.pose = np.array(start, dtype=float)
        self.odom = self.pose.copy()
        self.t = 0.0
        self.dt = dt
        self.cmd = (0.0, 0.0)
        self.camera_period = 1.0 / camera_rate
        self._next_cam = 0.0
        self.odom_scale = odom_scale
        self.commands = []
        self._batch = SensorBatch()
        self._sense()

    def now(self):
        return self.t

    def stop(self):
        self.send_velocity(0.0, 0.0)

    def send_velocity(self, v, w):
        self.cmd = (float(v), float(w))
        self.commands.append(self.cmd)

    def poll(self):
        b, self._batch = self._batch, SensorBatch()
        return b

    def collides(self, xy, radius=0.178):
        p, q = self.segments[:, :2], self.segments[:, 2:]
        d = q - p
        s = np.clip(((xy - p) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
        return bool(np.min(np.hypot(*(p + s[:, None] * d - xy).T)) < radius)

    def step(self):
        v, w = self.cmd
        x, y, th = self.pose
        nxt = np.array([x + v * self.dt * np.cos(th), y + v * self.dt * np.sin(th), th + w * self.dt])
        if not self.collides(nxt[:2]):
            self.pose = nxt
            ox, oy, oth = self.odom
            s = self.odom_scale
            self.odom = np.array(
                [ox + s * v * self.dt * np.cos(oth), oy + s * v * self.dt * np.sin(oth), oth + w * self.dt]
            )
        self.t = round(self.t + self.dt, 9)
        self._sense()

    def _sense(self):
        self._batch.odometry.append(Odometry(self.t, *self.odom, *self.cmd))
        a, r = raycast(self.segments, self.pose)
        self._batch.scans.append(LidarScan(self.t, a, r, 0.12, 8.0, np.eye(4)))
        if self.t + 1e-9 >= self._next_cam:
            self._next_cam += self.camera_period
            K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
            self._batch.images.append(CameraImage(self.t, self.t, BLANK, K, np.zeros(5), T_BASE_CAM))


@dataclass
class FakeDetection:
    id: int
    T_cam_marker: np.ndarray
    reprojection_error: float = 0.1
    corners: np.ndarray = None


class GeometricDetector:
    """Sees a marker at world (x, y, z) with outward normal yaw when it is within range and the camera FOV."""

    def __init__(
        self, robot: KinematicRobot, marker_xyz, normal_yaw, marker_id=7, max_range=4.0, hfov=1.0472
    ):
        self.robot, self.id, self.max_range, self.hfov = robot, marker_id, max_range, hfov
        c, s = np.cos(normal_yaw), np.sin(normal_yaw)
        # marker frame: z = outward normal, x = right on the face (seen from the front), y = up
        self.T_world_marker = np.eye(4)
        self.T_world_marker[:3, 0] = [s, -c, 0.0]
        self.T_world_marker[:3, 1] = [0.0, 0.0, 1.0]
        self.T_world_marker[:3, 2] = [c, s, 0.0]
        self.T_world_marker[:3, 3] = marker_xyz
        self.calls = 0

    def detect(self, rgb, t=None):
        self.calls += 1
        x, y, th = self.robot.pose
        T_wb = np.eye(4)
        T_wb[:2, :2] = [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
        T_wb[:2, 3] = [x, y]
        T_cm = np.linalg.inv(T_wb @ T_BASE_CAM) @ self.T_world_marker
        p = T_cm[:3, 3]
        facing = T_cm[:3, 2] @ (-p / np.linalg.norm(p)) > 0.3
        if (
            p[2] <= 0.1
            or np.linalg.norm(p) > self.max_range
            or abs(np.arctan2(p[0], p[2])) > self.hfov / 2
            or not facing
        ):
            return []
        return [FakeDetection(self.id, T_cm)]


class ScriptedRobot:
    """A robot whose clock is set by the test; records velocity commands; poll returns what the test queued."""

    def __init__(self):
        self.t = 0.0
        self.commands = []
        self.batch = SensorBatch()

    def now(self):
        return self.t

    def stop(self):
        self.send_velocity(0.0, 0.0)

    def send_velocity(self, v, w):
        self.commands.append((float(v), float(w)))

    def poll(self):
        b, self.batch = self.batch, SensorBatch()
        return b
