"""A DAVIS (events + APS intensity frames) on the simulated robot.

The sensor renders grey frames on the sim clock as densely as the event model needs: after every physics step it
predicts the apparent motion since its last rendered sample (3-D points back-projected from that sample's depth on a
pixel grid, moved to the current pose and projected), and when the next step would move the image by more than
``max_px`` it renders a sample at a pose interpolated between the two physics steps (robot motion is smooth over
1/240 s; the rendered world is static). The samples feed :class:`sim.event_camera.EventCamera` (ESIM model); every
``1 / aps_rate_hz`` s one sample is an APS frame, delivered with its depth and true pose for ground truth.

Readings (:class:`DavisReading`) come in packets every ``1 / packet_rate_hz`` s. :class:`DavisRig` puts the sensor on a
``sim.World`` without changing it: it steps the world one physics step at a time, polls the DAVIS after each, passes
the world's own readings through and keeps the packets for :meth:`DavisRig.poll_packets`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.readings import SensorBatch
from sim.errors import SimError
from sim.event_camera import EventCamera, EventCameraConfig
from sim.sensors import Camera, CameraConfig
from tracker.events import EVENT_DTYPE


class DavisError(SimError):
    """Bad DAVIS parameters."""


@dataclass(frozen=True)
class DavisConfig:
    width: int = 240  # px, DAVIS240C (Brandli et al., JSSC 2014)
    height: int = 180
    fx: float = 199.1  # px, the RPG DAVIS240C sequences' calib.txt (square pixels, centred principal point)
    mount_xyz: tuple[float, float, float] = (
        0.12,
        0.0,
        0.22,
    )  # m on the base: front plate, below the RGB camera
    pitch_deg: float = 12.0  # tilted down so that the floor fills the lower part of the view
    aps_rate_hz: float = 20.0  # APS frames: about 20 Hz (the RPG DAVIS240C recordings: ~22 Hz)
    packet_rate_hz: float = 100.0  # event packets delivered per second
    max_px: float = 1.0  # apparent motion between rendered samples (ESIM adaptive sampling; v2e: 1 px)
    renderer: str = "raster"  # "raster" (sim.raster, ~10x faster) or "tiny" (pybullet TinyRenderer)
    supersample: int = 1  # s x s samples per pixel (anti-aliasing)
    near: float = 0.02  # m
    far: float = 20.0  # m; what lies further (or nothing) gets this depth
    grid: tuple[int, int] = (16, 12)  # pixels (columns x rows) sampled to predict the apparent motion
    # The DVS: v2e defaults except the thresholds: 0.1 log units, the DAVIS240's ~11 % contrast sensitivity
    # (Brandli et al. 2014), so that the flat-shaded walls and floor (log contrasts 0.15-0.2) give events.
    camera: EventCameraConfig = field(default_factory=lambda: EventCameraConfig(c_pos=0.1, c_neg=0.1))
    enabled: bool = True

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise DavisError(
                f"DavisConfig: width and height must be positive, got {self.width}x{self.height}"
            )
        for name in ("fx", "aps_rate_hz", "packet_rate_hz", "max_px", "near"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DavisError(f"DavisConfig.{name} must be a positive number, got {v!r}")
        if self.far <= self.near:
            raise DavisError(f"DavisConfig: far ({self.far}) must exceed near ({self.near})")
        if self.renderer not in ("raster", "tiny"):
            raise DavisError(f"DavisConfig.renderer must be 'raster' or 'tiny', got {self.renderer!r}")
        if min(self.grid) < 2:
            raise DavisError(f"DavisConfig.grid must be at least 2 x 2 pixels, got {self.grid}")

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fx))

    def camera_config(self) -> CameraConfig:
        """The pinhole, mount and renderer as a :class:`sim.sensors.CameraConfig` (depth on)."""
        return CameraConfig(
            width=self.width,
            height=self.height,
            vfov_deg=self.vfov_deg,
            mount_xyz=self.mount_xyz,
            pitch_deg=self.pitch_deg,
            near=self.near,
            far=self.far,
            depth=True,
            renderer=self.renderer,
            supersample=self.supersample,
        )


@dataclass(frozen=True, eq=False)
class DavisReading:
    """One packet, delivered at t: the events of (t_start, t_events], the APS frame captured at t (if one was due)
    with its depth and pose. Events between two rendered samples are known at the later sample: ``t_events`` is the
    latest sample (events are complete up to it), ``t_start`` the previous packet's ``t_events``.

    ``pose_times`` / ``poses`` are the true camera poses at the samples rendered in the packet (evaluation only)."""

    t: float
    t_start: float
    t_events: float
    events: np.ndarray  # EVENT_DTYPE, sorted by t
    aps_frame: np.ndarray | None  # H x W uint8 grey, at t
    T_world_cam: np.ndarray  # 4 x 4 true pose at t, OpenCV camera frame
    depth: np.ndarray | None  # H x W float32 m along the optical axis, with aps_frame
    K: np.ndarray
    pose_times: np.ndarray  # (M,)
    poses: np.ndarray  # M x 4 x 4


def _interpolate(Ta: np.ndarray, Tb: np.ndarray, f: float) -> np.ndarray:
    """Pose a fraction f of the way from Ta to Tb (linear translation, rotation along the geodesic: Rodrigues)."""
    R = Ta[:3, :3].T @ Tb[:3, :3]
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin(angle) * axis
    s, c = float(np.linalg.norm(w)), 0.5 * (float(np.trace(R)) - 1.0)
    angle = math.atan2(s, c)
    T = np.eye(4)
    if s > 1e-12:
        k = w / s
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        a = f * angle
        T[:3, :3] = Ta[:3, :3] @ (np.eye(3) + math.sin(a) * K + (1.0 - math.cos(a)) * (K @ K))
    else:
        T[:3, :3] = Ta[:3, :3]
    T[:3, 3] = (1.0 - f) * Ta[:3, 3] + f * Tb[:3, 3]
    return T


class Davis:
    """The sensor; call :meth:`poll` after every physics step with the true base pose."""

    def __init__(
        self, cfg: DavisConfig, client: int, rng: np.random.Generator, scene=None, physics_hz: float = 240.0
    ) -> None:
        self.cfg = cfg
        self._cam = Camera(cfg.camera_config(), client, rng, scene)
        self.K = self._cam.K
        self.T_base_cam = self._cam.T_base_cam
        self.sensor_size = (cfg.width, cfg.height)
        self.events = EventCamera(cfg.width, cfg.height, cfg.camera, rng)
        gx = np.linspace(0, cfg.width - 1, cfg.grid[0])
        gy = np.linspace(0, cfg.height - 1, cfg.grid[1])
        u, v = np.meshgrid(gx, gy)
        self._grid_uv = np.column_stack([u.ravel(), v.ravel()])
        self._grid_px = np.round(self._grid_uv).astype(int)
        self._f = self.K[[0, 1], [0, 1]]
        self._c = self.K[[0, 1], [2, 2]]
        self._sample_ok = np.ones(len(self._grid_uv), bool)
        self._rays = np.column_stack(
            [(self._grid_uv - self.K[[0, 1], [2, 2]]) / self.K[[0, 1], [0, 1]], np.ones(len(self._grid_uv))]
        )
        self._aps_k = 0
        self._packet_k = 1
        self._prev: tuple[float, np.ndarray] | None = None  # last physics step (t, T_world_cam)
        self._sample_T: np.ndarray | None = None
        self._sample_pts: np.ndarray | None = None  # world points seen at the last sample (motion prediction)
        self._chunks: list[np.ndarray] = []
        self._pose_t: list[float] = []
        self._poses: list[np.ndarray] = []
        self._t_packet = 0.0
        self._aps: tuple[np.ndarray, np.ndarray] | None = None
        self.samples_rendered = 0
        self.aps_frames = 0
        self.events_total = 0
        self.max_motion_px = 0.0  # largest predicted apparent motion between two consecutive samples
        self.dt_physics = 1.0 / physics_hz

    # --------------------------------------------------------------------------------------------- sampling
    def _motion(self, T: np.ndarray) -> float:
        """Predicted largest image motion (px) from the last sample's pose to T."""
        pc = (self._sample_pts - T[:3, 3]) @ T[:3, :3]
        z = pc[:, 2]
        ok = (z > self.cfg.near) & self._sample_ok
        if not ok.any():
            return 0.0
        uv = pc[ok, :2] / z[ok, None] * self._f + self._c
        return float(np.sqrt(np.max(np.sum((uv - self._grid_uv[ok]) ** 2, axis=1))))

    def _sample(self, t: float, T: np.ndarray, aps: bool) -> None:
        rgb, depth = self._cam.render(T)
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        self.samples_rendered += 1
        if self._sample_T is not None:
            self.max_motion_px = max(self.max_motion_px, self._motion(T))
        ev = self.events.feed(t, gray) if self.events.time < t else np.empty(0, EVENT_DTYPE)
        if ev.size:
            self._chunks.append(ev)
        d = np.minimum(depth[self._grid_px[:, 1], self._grid_px[:, 0]].astype(np.float64), self.cfg.far)
        self._sample_ok = d > self.cfg.near
        self._sample_pts = (self._rays * d[:, None]) @ T[:3, :3].T + T[:3, 3]
        self._sample_T = T
        self._pose_t.append(t)
        self._poses.append(T)
        if aps:
            self._aps = (gray, depth)
            self.aps_frames += 1

    def poll(self, t: float, T_world_base: np.ndarray) -> list[DavisReading]:
        """Render what is needed up to time t (one physics step after the previous poll); returns packets due.

        Within the physics step the image motion from the last sample is taken as growing linearly from its value
        at the previous step to its value now; a sample is rendered where it reaches ``max_px``, then again from
        there, until the motion left up to t is within ``max_px``."""
        if not self.cfg.enabled:
            return []
        cfg = self.cfg
        T = T_world_base @ self.T_base_cam
        aps_due = t + 1e-9 >= self._aps_k / cfg.aps_rate_hz
        if aps_due:
            self._aps_k = math.floor(t * cfg.aps_rate_hz + 1e-9) + 1
        if self._prev is None:
            self._t_packet = t
            self._sample(t, T, aps_due)
        else:
            t_prev, T_prev = self._prev
            ta, Ta, d0 = t_prev, T_prev, self._motion(T_prev)
            for _ in range(1000):  # d0 <= max_px < d1, so 0 < f < 1 (f >= 0.05 guards a non-monotonic motion)
                d1 = self._motion(T)
                if d1 <= cfg.max_px:
                    break
                f = min(max((cfg.max_px - d0) / max(d1 - d0, 1e-12), 0.05), 0.999)
                Ta = _interpolate(Ta, T, f)
                ta = ta + f * (t - ta)
                self._sample(ta, Ta, False)
                d0 = 0.0
            if aps_due:
                self._sample(t, T, True)
        self._prev = (t, T)
        if t + 1e-9 < self._packet_k / cfg.packet_rate_hz and not aps_due:
            return []
        self._packet_k = math.floor(t * cfg.packet_rate_hz + 1e-9) + 1
        return [self._packet(t, T)]

    def _packet(self, t: float, T: np.ndarray) -> DavisReading:
        ev = np.concatenate(self._chunks) if self._chunks else np.empty(0, EVENT_DTYPE)
        self._chunks = []
        self.events_total += ev.size
        aps, depth = self._aps if self._aps is not None else (None, None)
        self._aps = None
        t_events = max(self.events.time, self._t_packet)
        r = DavisReading(
            t=t,
            t_start=self._t_packet,
            t_events=t_events,
            events=ev,
            aps_frame=aps,
            T_world_cam=T.copy(),
            depth=depth,
            K=self.K.copy(),
            pose_times=np.asarray(self._pose_t, dtype=np.float64),
            poses=np.asarray(self._poses, dtype=np.float64).reshape(-1, 4, 4),
        )
        self._t_packet = t_events
        self._pose_t, self._poses = [], []
        return r

    def stats(self) -> dict:
        return {
            "samples_rendered": self.samples_rendered,
            "aps_frames": self.aps_frames,
            "events": self.events_total,
            "max_motion_px": round(self.max_motion_px, 4),
        }


class DavisRig:
    """A ``sim.World`` with a DAVIS on its robot. ``step(dt)`` advances the world physics step by physics step,
    polling the DAVIS after each; it returns the world's readings unchanged and keeps the DAVIS packets for
    :meth:`poll_packets`. Other attributes are the world's."""

    def __init__(self, world, config: DavisConfig | None = None) -> None:
        self.world = world
        self.config = config or DavisConfig()
        scene = None
        if self.config.renderer == "raster":
            from sim.raster import scene_from_spec
            from sim.world_spec import FLOOR_TILE

            scene = scene_from_spec(world.spec, FLOOR_TILE)
        else:  # pybullet's TinyRenderer draws the pybullet bodies: the floor's tiles too
            world.add_floor_tiles()
        # its own stream, spawned from the world's: the world's other sensors draw the same noise with or without it
        rng = world.rng.spawn(1)[0]
        self.davis = Davis(self.config, world.client, rng, scene, world.physics_hz)
        self._packets: list[DavisReading] = []
        self._t_target = world.time

    @property
    def K(self) -> np.ndarray:
        return self.davis.K

    @property
    def sensor_size(self) -> tuple[int, int]:
        return self.davis.sensor_size

    @property
    def time(self) -> float:
        return self.world.time

    def __getattr__(self, name: str):
        return getattr(self.world, name)

    def step(self, dt: float) -> SensorBatch:
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"DavisRig.step: dt must be a finite non-negative number of seconds, got {dt}")
        w = self.world
        hz = w.physics_hz
        self._t_target += dt
        n = round(self._t_target * hz) - round(w.time * hz)
        out = SensorBatch()
        for _ in range(max(n, 0)):
            out.extend(w.step(1.0 / hz))
            self._packets += self.davis.poll(w.time, w.robot.T_world_base())
        return out

    def poll_packets(self) -> list[DavisReading]:
        """DAVIS packets delivered since the last call, oldest first."""
        p, self._packets = self._packets, []
        return p


__all__ = ["Davis", "DavisConfig", "DavisError", "DavisReading", "DavisRig"]
