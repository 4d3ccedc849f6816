"""Simulated sensors: an RGB camera with rate, latency and dropout, a 2-D lidar, and wheel odometry.

Each sensor is polled after every physics step with the sim time; it captures when a reading is due and returns the
readings whose delivery time has come. All noise comes from the world's one seeded ``numpy.random.Generator``, and
so do the faults of :mod:`sim.faults` each sensor is handed (none by default).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

import numpy as np

from perception.camera import forward_camera_mount
from perception.readings import CameraImage, LidarScan, Odometry  # typed once, for every backend
from sim import camera as cam
from sim.errors import SimError


# ---------------------------------------------------------------------------------------------------- configs
def _mount(xyz, rpy) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


@dataclass(frozen=True)
class CameraConfig:
    width: int = 640  # px, issue 5 / TurtleBot 2 Astra colour stream
    height: int = 480  # px
    vfov_deg: float = 60.0  # vertical field of view
    rate_hz: float = 30.0  # the paper's simulated camera, §4.7
    latency_s: float = 0.0  # mean delivery delay after capture
    latency_jitter_s: float = 0.0  # uniform +- jitter on the latency
    dropout: float = 0.0  # probability that a due frame is lost (it is then not rendered)
    depth: bool = False  # also return a metric depth image
    mount_xyz: tuple[float, float, float] = (0.08, 0.0, 0.30)  # m in the base frame, forward at ~0.3 m height
    pitch_deg: float = 0.0  # downward tilt of the optical axis
    near: float = 0.02  # m, clipping planes
    far: float = 20.0
    enabled: bool = True  # False: no frames at all (physics-only runs)
    # "raster": sim.raster, the static world through the exact pinhole, ~10x faster (benchmarks/sim_rtf.py);
    # "tiny": pybullet's TinyRenderer, every pybullet body (the robot included)
    renderer: str = "raster"
    supersample: int = (
        1  # render s x s samples per pixel and average them (anti-aliasing, like a real sensor)
    )

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise SimError(f"CameraConfig: width and height must be positive, got {self.width}x{self.height}")
        if not 0 < self.vfov_deg < 180:
            raise SimError(f"CameraConfig: vfov_deg must be in (0, 180), got {self.vfov_deg}")
        if self.rate_hz <= 0:
            raise SimError(f"CameraConfig: rate_hz must be positive, got {self.rate_hz}")
        if self.latency_s < 0 or self.latency_jitter_s < 0 or self.latency_jitter_s > self.latency_s:
            raise SimError(
                f"CameraConfig: need 0 <= latency_jitter_s <= latency_s, got {self.latency_jitter_s}, {self.latency_s}"
            )
        if not 0 <= self.dropout < 1:
            raise SimError(f"CameraConfig: dropout must be in [0, 1), got {self.dropout}")
        if self.renderer not in ("tiny", "raster"):
            raise SimError(f"CameraConfig: renderer must be 'tiny' or 'raster', got {self.renderer!r}")
        if not (isinstance(self.supersample, int) and self.supersample >= 1):
            raise SimError(f"CameraConfig: supersample must be an integer >= 1, got {self.supersample!r}")

    @property
    def K(self) -> np.ndarray:
        return cam.intrinsics_from_fov(self.width, self.height, self.vfov_deg)

    @property
    def T_base_cam(self) -> np.ndarray:
        return forward_camera_mount(self.mount_xyz, self.pitch_deg)


CAMERA_PROFILES = {
    # the paper §4.7: 30 Hz in simulation
    "sim": CameraConfig(),
    # the paper §4.7: about 1.7 Hz on the real robot; 0.3-0.6 s delivery delay, occasional lost frames
    "real-robot": CameraConfig(rate_hz=1.7, latency_s=0.45, latency_jitter_s=0.15, dropout=0.05),
}


def camera_profile(name: str) -> CameraConfig:
    """The camera config of a named profile: ``sim`` or ``real-robot``."""
    if name not in CAMERA_PROFILES:
        raise SimError(f"unknown camera profile {name!r}; expected one of {', '.join(CAMERA_PROFILES)}")
    return CAMERA_PROFILES[name]


def camera_config(
    profile: str, size: tuple[int, int] | None = None, rate: float | None = None
) -> CameraConfig:
    """The named profile's camera with its image size (width, height) and frame rate (Hz) replaced when given."""
    cam = camera_profile(profile)
    if size is not None:
        cam = replace(cam, width=int(size[0]), height=int(size[1]))
    if rate is not None:
        cam = replace(cam, rate_hz=float(rate))
    return cam


class SizeError(SimError, argparse.ArgumentTypeError):
    """A malformed WIDTHxHEIGHT; also an ``argparse.ArgumentTypeError``, so argparse prints its message."""


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)`` (positive integers; ``X`` also accepted)."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise SizeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise SizeError(f"width and height must be positive, got {text!r}")
    return w, h


@dataclass(frozen=True)
class LidarConfig:
    beams: int = 360  # RPLIDAR A1 class: 1 deg resolution
    range_min: float = 0.12  # m
    range_max: float = 8.0  # m
    rate_hz: float = 10.0  # RPLIDAR A1 scan rate (5.5-10 Hz)
    noise_std: float = 0.01  # m, Gaussian range noise (RPLIDAR A1: ~1% of range below 3 m)
    mount_xyz: tuple[float, float, float] = (0.0, 0.0, 0.18)  # m, on the top plate above the body
    enabled: bool = True  # False: no scans at all

    def __post_init__(self):
        if self.beams < 1:
            raise SimError(f"LidarConfig: beams must be >= 1, got {self.beams}")
        if not 0 <= self.range_min < self.range_max:
            raise SimError(
                f"LidarConfig: need 0 <= range_min < range_max, got {self.range_min}, {self.range_max}"
            )
        if self.rate_hz <= 0 or self.noise_std < 0:
            raise SimError(
                f"LidarConfig: rate_hz > 0 and noise_std >= 0 expected, got {self.rate_hz}, {self.noise_std}"
            )

    @property
    def T_base_lidar(self) -> np.ndarray:
        return _mount(self.mount_xyz, (0.0, 0.0, 0.0))

    @property
    def angles(self) -> np.ndarray:
        return -math.pi + np.arange(self.beams) * (2 * math.pi / self.beams)


@dataclass(frozen=True)
class OdometryConfig:
    rate_hz: float = 50.0  # kobuki_node odometry rate
    ticks_per_rev: float = 2578.33  # Kobuki encoder ticks per wheel revolution (user guide)
    slip_std: float = 0.01  # relative Gaussian noise on each wheel's travel per update (slip)
    wheel_radius_error: float = 0.0  # relative error of the radius the odometry assumes (systematic)
    separation_error: float = 0.0  # relative error of the wheel separation the odometry assumes

    def __post_init__(self):
        if self.rate_hz <= 0 or self.ticks_per_rev <= 0 or self.slip_std < 0:
            raise SimError(
                f"OdometryConfig: rate_hz, ticks_per_rev > 0 and slip_std >= 0 expected, got "
                f"{self.rate_hz}, {self.ticks_per_rev}, {self.slip_std}"
            )


# ---------------------------------------------------------------------------------------------------- sensors
class _Schedule:
    """Due times k / rate, k = 0, 1, ...; a reading is taken at the first physics step at or after its due time."""

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz
        self.k = 0

    def peek(self, t: float) -> bool:
        return t + 1e-9 >= self.k / self.rate_hz

    def due(self, t: float) -> bool:
        if self.peek(t):
            self.k = math.floor(t * self.rate_hz + 1e-9) + 1
            return True
        return False


class Camera:
    def __init__(self, cfg: CameraConfig, client: int, rng: np.random.Generator, scene=None, faults=None):
        """``faults``: a :class:`sim.faults.Faults` (dropped bursts, exposure, latency jitter, outages) or None."""
        if cfg.renderer == "raster" and scene is None:
            raise ValueError("Camera: the 'raster' renderer needs the scene (sim.raster.scene_from_spec)")
        self.cfg, self._client, self._rng, self._scene = cfg, client, rng, scene
        self._faults = faults
        self.frames_silent = 0  # due frames not taken: the camera was in an outage
        self.K = cfg.K
        self.T_base_cam = cfg.T_base_cam
        self._schedule = _Schedule(cfg.rate_hz)
        self._pending: list[CameraImage] = []
        self.frames_rendered = 0
        self.frames_dropped = 0

    def is_due(self, t: float) -> bool:
        return self.cfg.enabled and self._schedule.peek(t)

    @property
    def has_pending(self) -> bool:
        return bool(self._pending)

    def poll(self, t: float, T_world_base: np.ndarray) -> list[CameraImage]:
        if self.cfg.enabled and self._schedule.due(t):
            f = self._faults
            if f is not None and f.silent("camera", t):
                self.frames_silent += 1
            elif self.cfg.dropout > 0 and self._rng.random() < self.cfg.dropout:
                self.frames_dropped += 1
            elif f is not None and f.drop_frame():
                self.frames_dropped += 1
            else:
                self._pending.append(self._capture(t, T_world_base))
        ready = [f for f in self._pending if f.t <= t + 1e-9]
        if ready:
            self._pending = [f for f in self._pending if f.t > t + 1e-9]
        return ready

    def _capture(self, t: float, T_world_base: np.ndarray) -> CameraImage:
        c = self.cfg
        T_world_cam = T_world_base @ self.T_base_cam
        rgb, depth = self.render(T_world_cam)
        self.frames_rendered += 1
        latency = c.latency_s
        if c.latency_jitter_s > 0:
            latency += self._rng.uniform(-c.latency_jitter_s, c.latency_jitter_s)
        if self._faults is not None:
            rgb = self._faults.expose(rgb, t)
            latency += self._faults.delay()
        return CameraImage(
            t=t + latency,
            stamp=t,
            rgb=rgb,
            K=self.K.copy(),
            dist=np.zeros(5),
            T_world_cam=T_world_cam,
            T_base_cam=self.T_base_cam.copy(),
            depth=depth,
        )

    def render(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(rgb, depth or None) seen from ``T_world_cam`` through this camera (no noise, no schedule)."""
        c, s = self.cfg, self.cfg.supersample
        K, w, h = self.K, c.width * s, c.height * s
        if s > 1:  # the same rays, s x s per pixel: pixel centre i maps to sub-pixel centre (i + 0.5) s - 0.5
            K = K.copy()
            K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * s
            K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * s - 0.5, (K[1, 2] + 0.5) * s - 0.5
        if c.renderer == "raster":
            from sim import raster

            rgb, depth = raster.render(self._scene, T_world_cam, K, w, h, c.near, c.far)
            depth = np.minimum(depth, np.float32(c.far)) if c.depth else None
        else:
            r = cam.render(self._client, T_world_cam, K, w, h, near=c.near, far=c.far, depth=c.depth)
            rgb, depth = r.rgb, r.depth
        if s > 1:
            rgb = rgb.reshape(c.height, s, c.width, s, 3).mean(axis=(1, 3)).round().astype(np.uint8)
            depth = (
                None if depth is None else depth[s // 2 :: s, s // 2 :: s].copy()
            )  # the centre sample (odd s)
        return np.ascontiguousarray(rgb), depth


class Lidar:
    def __init__(self, cfg: LidarConfig, client: int, rng: np.random.Generator, faults=None):
        """``faults``: a :class:`sim.faults.Faults` (dropped beams, spurious returns, latency jitter, outages)."""
        self.cfg, self._client, self._rng = cfg, client, rng
        self._faults = faults
        self.T_base_lidar = cfg.T_base_lidar
        self.angles = cfg.angles
        self._dirs = np.stack([np.cos(self.angles), np.sin(self.angles), np.zeros_like(self.angles)], axis=1)
        self._schedule = _Schedule(cfg.rate_hz)
        self._pending: list[tuple[float, LidarScan]] = []  # (delivery time, scan) delayed by latency jitter
        self.scans_silent = 0  # due scans not taken: the lidar was in an outage

    def is_due(self, t: float) -> bool:
        return self.cfg.enabled and self._schedule.peek(t)

    @property
    def has_pending(self) -> bool:
        return bool(self._pending)

    def poll(self, t: float, T_world_base: np.ndarray | None) -> list[LidarScan]:
        """The scans delivered at ``t``: the one due now (taken from ``T_world_base``) and delayed ones."""
        f = self._faults
        if self.cfg.enabled and self._schedule.due(t):
            if f is not None and f.silent("lidar", t):
                self.scans_silent += 1
            else:
                scan = self.scan(t, T_world_base)
                self._pending.append((t + (f.delay() if f is not None else 0.0), scan))
        ready = [s for d, s in self._pending if d <= t + 1e-9]
        if ready:
            self._pending = [(d, s) for d, s in self._pending if d > t + 1e-9]
        return ready

    def true_ranges(self, T_world_base: np.ndarray) -> np.ndarray:
        """Noise-free ranges (inf: no hit within range_max), from batched ray tests."""
        import pybullet as pb

        T = T_world_base @ self.T_base_lidar
        origin = T[:3, 3]
        dirs = self._dirs @ T[:3, :3].T
        ends = origin + dirs * self.cfg.range_max
        starts = np.broadcast_to(origin, ends.shape)
        hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=self._client)
        frac = np.array([h[2] if h[0] >= 0 else np.inf for h in hits])
        return frac * self.cfg.range_max

    def scan(self, t: float, T_world_base: np.ndarray) -> LidarScan:
        c = self.cfg
        r = self.true_ranges(T_world_base)
        noise = self._rng.normal(0.0, c.noise_std, r.shape) if c.noise_std > 0 else np.zeros_like(r)
        valid = np.isfinite(r) & (r >= c.range_min)
        out = np.where(valid, np.clip(r + noise, c.range_min, c.range_max), r)
        out[np.isfinite(r) & (r < c.range_min)] = -np.inf
        if self._faults is not None:
            out = self._faults.corrupt_scan(out, c.range_min)
        return LidarScan(
            t,
            self.angles.copy(),
            out,
            c.range_min,
            c.range_max,
            self.T_base_lidar.copy(),
            scan_time=1.0 / c.rate_hz,
        )


class WheelOdometry:
    """Dead reckoning from quantised wheel encoder increments, with slip noise and calibration errors."""

    def __init__(
        self,
        cfg: OdometryConfig,
        wheel_radius: float,
        wheel_separation: float,
        start: tuple[float, float, float],
        wheel_angles: tuple[float, float],
        rng: np.random.Generator,
        faults=None,
    ):
        """``faults``: a :class:`sim.faults.Faults` (slip bursts, outages) or None."""
        self.cfg, self._rng = cfg, rng
        self._faults = faults
        self._r = wheel_radius * (1.0 + cfg.wheel_radius_error)
        self._sep = wheel_separation * (1.0 + cfg.separation_error)
        self._x, self._y, self._yaw = (float(v) for v in start)
        self._ticks = self._quantise(wheel_angles)
        self._t = 0.0
        self._schedule = _Schedule(cfg.rate_hz)

    def is_due(self, t: float) -> bool:
        return self._schedule.peek(t)

    def _quantise(self, angles: tuple[float, float]) -> np.ndarray:
        return np.floor(np.asarray(angles) / (2 * math.pi) * self.cfg.ticks_per_rev)

    def poll(self, t: float, wheel_angles: tuple[float, float]) -> list[Odometry]:
        if not self._schedule.due(t):
            return []
        f = self._faults
        if f is not None and f.silent("odometry", t):
            return []  # the ticks go on counting: the next reading holds the whole increment
        ticks = self._quantise(wheel_angles)
        d = (ticks - self._ticks) * (2 * math.pi / self.cfg.ticks_per_rev) * self._r
        self._ticks = ticks
        if f is not None:
            d = d * np.asarray(f.slip_factors(t))  # a slipping wheel spins further than it rolls
        if self.cfg.slip_std > 0:
            d = d * (1.0 + self._rng.normal(0.0, self.cfg.slip_std, 2))
        ds = 0.5 * (d[0] + d[1])
        dyaw = (d[1] - d[0]) / self._sep
        mid = self._yaw + 0.5 * dyaw
        self._x += ds * math.cos(mid)
        self._y += ds * math.sin(mid)
        self._yaw = math.atan2(math.sin(self._yaw + dyaw), math.cos(self._yaw + dyaw))
        dt = t - self._t
        self._t = t
        v, w = (float(ds / dt), float(dyaw / dt)) if dt > 0 else (0.0, 0.0)
        return [Odometry(t, float(self._x), float(self._y), float(self._yaw), v, w)]
