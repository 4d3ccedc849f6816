"""The simulated world: a pybullet scene built from a :class:`WorldSpec`, the robot, its sensors and the sim clock.

``World.step(dt)`` advances physics at a fixed rate (240 Hz) and returns the sensor readings delivered during the
step, in delivery-time order. Headless (pybullet DIRECT) unless ``gui=True``.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np

from perception.readings import CameraImage, LidarScan, Odometry, SensorBatch
from sim.faults import FaultConfig, Faults
from sim.markers import MarkerInfo, add_marker_body, write_marker_assets
from sim.robot import Robot, RobotConfig
from sim.sensors import (
    Camera,
    CameraConfig,
    Lidar,
    LidarConfig,
    OdometryConfig,
    WheelOdometry,
    camera_profile,
)
from sim.world_spec import (
    FLOOR_COLORS,
    FLOOR_TILE,
    MarkerBox,
    MarkerSpec,
    WorldFileError,
    WorldSpec,
    load_world_spec,
    marker_pose,
    spec_from_dict,
    spec_to_dict,
)
from sim.worlds_random import FAMILIES, family_of, random_world_spec

__all__ = [
    "World",
    "WorldSpec",
    "WorldFileError",
    "load_world_spec",
    "random_world_spec",
    "world_spec_from_source",
    "FAMILIES",
    "spec_from_dict",
    "spec_to_dict",
    "MarkerInfo",
    "CameraImage",
    "LidarScan",
    "Odometry",
    "SensorBatch",
]

PHYSICS_HZ = 240  # pybullet's default time step


def world_spec_from_source(source: str, seed: int = 0) -> WorldSpec:
    """The world a source names: ``random`` / ``random:FAMILY`` (generated from ``seed``; families:
    :data:`FAMILIES`), a shipped world's name or a world YAML file."""
    family = family_of(source)
    return random_world_spec(seed, family) if family is not None else load_world_spec(source)


def _connect(pb, gui: bool, bounds) -> int:
    """A new pybullet physics client (GUI or DIRECT), reset, with gravity and the physics step set."""
    client = pb.connect(pb.GUI if gui else pb.DIRECT)
    pb.resetSimulation(physicsClientId=client)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / PHYSICS_HZ, physicsClientId=client)
    if gui:
        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=client)
        xmin, ymin, xmax, ymax = bounds
        pb.resetDebugVisualizerCamera(
            max(xmax - xmin, ymax - ymin),
            0,
            -70,
            [(xmin + xmax) / 2, (ymin + ymax) / 2, 0],
            physicsClientId=client,
        )
    return client


class World:
    """A running simulation. Use :meth:`step` to advance it and :meth:`close` (or ``with``) to end it.

    ``seed`` seeds the one generator of all sensor noise; ``camera`` (a :class:`CameraConfig`) overrides the named
    ``camera_profile`` (``sim``: 30 Hz, no latency; ``real-robot``: 1.7 Hz, 0.3-0.6 s latency, 5 % dropout);
    ``lidar``, ``odometry`` and ``robot`` override their defaults; ``faults`` (a :class:`sim.faults.FaultConfig`)
    adds sensor and drive faults. ``gui=True`` opens pybullet's window.
    Attributes: ``time``, ``robot`` (``cmd_vel``), ``camera`` (``K``, ``T_base_cam``, ``render``), ``lidar``,
    ``markers`` (ground truth), ``target`` (the marker the spec names as its target), ``bounds``, ``start_pose``, ``spec``, ``client`` (the pybullet client id).
    """

    def __init__(
        self,
        spec: WorldSpec,
        seed: int = 0,
        camera_profile: str = "sim",
        gui: bool = False,
        camera: CameraConfig | None = None,
        lidar: LidarConfig | None = None,
        odometry: OdometryConfig | None = None,
        robot: RobotConfig | None = None,
        faults: FaultConfig | None = None,
    ):
        import pybullet as pb

        self.spec = spec
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.camera_config = camera if camera is not None else _profile(camera_profile)
        self.lidar_config = lidar or LidarConfig()
        self.odometry_config = odometry or OdometryConfig()
        self.physics_hz = PHYSICS_HZ
        self._pb = pb
        self._tmp = tempfile.TemporaryDirectory(prefix="eventbot-sim-")
        self.client = _connect(pb, gui, spec.bounds)
        self._closed = False
        self.bounds = spec.bounds
        self._build_floor()
        self._floor_tiles = False
        if gui or self.camera_config.renderer == "tiny":
            self.add_floor_tiles()
        for w in spec.walls:
            self._build_wall(w)
        for o in spec.obstacles:
            self._static(o.shape, o.x, o.y, o.yaw, o.size, o.color)
        self.markers: list[MarkerInfo] = []
        for b in spec.marker_boxes:
            self._static("box", b.x, b.y, b.yaw, b.size, b.color)
            for m in b.markers:
                self.markers.append(self._build_marker(b, m))
        t = spec.target_marker
        #: the marker the spec names as its target (its first one when it names none); the others distract
        self.target = next(
            (i for i in self.markers if t is not None and (i.dictionary, i.id) == (t.dictionary, t.id)), None
        )
        self.start_pose = spec.robot_start
        self.fault_config = faults or FaultConfig()
        #: the running faults (sim.faults.Faults; None without any), drawn from the world's generator
        self.faults = Faults(self.fault_config, self.rng) if self.fault_config.any else None
        if self.fault_config.wheel_radius_bias:
            robot = dataclasses.replace(
                robot or RobotConfig(), wheel_radius_bias=self.fault_config.wheel_radius_bias
            )
        self.robot = Robot(self.client, Path(self._tmp.name), spec.robot_start, robot)
        scene = None
        if self.camera_config.renderer == "raster":
            from sim.raster import scene_from_spec

            scene = scene_from_spec(spec, FLOOR_TILE)
        self.camera = Camera(self.camera_config, self.client, self.rng, scene, self.faults)
        self.lidar = Lidar(self.lidar_config, self.client, self.rng, self.faults)
        self.odometry = WheelOdometry(
            self.odometry_config,
            self.robot.cfg.wheel_radius,
            self.robot.cfg.wheel_separation,
            spec.robot_start,
            self.robot.wheel_angles(),
            self.rng,
            self.faults,
        )
        self._n = 0  # physics steps taken
        self._t_target = 0.0

    # ------------------------------------------------------------------------------------------------ clock
    @property
    def time(self) -> float:
        """Sim time in seconds."""
        return self._n / PHYSICS_HZ

    def step(self, dt: float) -> SensorBatch:
        """Advance by ``dt`` seconds (rounded to whole physics steps, without drift); returns the readings
        delivered meanwhile, split by type."""
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"World.step: dt must be a finite non-negative number of seconds, got {dt}")
        if self._closed:
            raise RuntimeError("World.step: the world is closed")
        pb, client, h = self._pb, self.client, 1.0 / PHYSICS_HZ
        self._t_target += dt
        n_target = round(self._t_target * PHYSICS_HZ)
        out = SensorBatch()
        while self._n < n_target:
            self.robot.update(h)
            pb.stepSimulation(physicsClientId=client)
            self._n += 1
            t = self._n / PHYSICS_HZ
            if self.odometry.is_due(t):
                out.odometry += self.odometry.poll(t, self.robot.wheel_angles())
            T = None
            if self.lidar.is_due(t) or self.lidar.has_pending:
                T = self.robot.T_world_base() if self.lidar.is_due(t) else None
                out.scans += self.lidar.poll(t, T)
            if self.camera.is_due(t) or self.camera.has_pending:
                T = self.robot.T_world_base() if T is None else T
                out.images += self.camera.poll(t, T)
        out.images.sort(key=lambda r: r.t)  # delivery order (latency jitter can swap two frames)
        out.scans.sort(key=lambda r: r.t)  # capture order (the faults' latency jitter can swap two scans)
        return out

    # ------------------------------------------------------------------------------------------------ truth
    def ground_truth_pose(self) -> tuple[float, float, float]:
        """True (x, y, yaw) of the robot base, for evaluation only."""
        return self.robot.pose()

    def close(self) -> None:
        if not self._closed:
            self._pb.disconnect(physicsClientId=self.client)
            self._tmp.cleanup()
            self._closed = True

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    # ------------------------------------------------------------------------------------------------ building
    def _body(self, col: int, vis: int, pos, yaw: float = 0.0) -> int:
        pb = self._pb
        body = pb.createMultiBody(
            0, col, vis, list(pos), pb.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.client
        )
        if vis == -1:  # pybullet would draw the collision shape: make it invisible (and free to render)
            pb.changeVisualShape(body, -1, rgbaColor=[1, 1, 1, 0], physicsClientId=self.client)
        return body

    def _box_visual(self, half, color) -> int:
        return self._pb.createVisualShape(
            self._pb.GEOM_BOX, halfExtents=list(half), rgbaColor=[*color, 1.0], physicsClientId=self.client
        )

    def _build_floor(self) -> None:
        pb, c = self._pb, self.client
        xmin, ymin, xmax, ymax = self.bounds
        x0, y0, x1, y1 = math.floor(xmin) - 1, math.floor(ymin) - 1, math.ceil(xmax) + 1, math.ceil(ymax) + 1
        col = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2, 0.05], physicsClientId=c
        )
        floor = self._body(col, -1, [(x0 + x1) / 2, (y0 + y1) / 2, -0.05])
        pb.changeDynamics(floor, -1, lateralFriction=1.0, physicsClientId=c)
        self.floor = floor
        self._floor_extent = (x0, y0, x1, y1)

    def add_floor_tiles(self) -> None:
        """The floor's chequered tiles as pybullet bodies without collision shapes, for pybullet's own pictures (the
        GUI, TinyRenderer); the project's rasteriser draws them from the spec. Built only when such a picture is
        asked for: every body costs ``stepSimulation`` time, collision shape or not (a random office: 0.24 ms a
        step with its 249 tiles, 0.06 ms without). Idempotent."""
        if self._floor_tiles:
            return
        self._floor_tiles = True
        x0, y0, x1, y1 = self._floor_extent
        s = FLOOR_TILE
        vis = [self._box_visual([s / 2, s / 2, 0.001], color) for color in FLOOR_COLORS]
        for i in range(math.ceil((x1 - x0) / s)):
            for j in range(math.ceil((y1 - y0) / s)):
                self._body(-1, vis[(i + j) % 2], [x0 + (i + 0.5) * s, y0 + (j + 0.5) * s, -0.001])

    def _build_wall(self, w) -> None:
        pb, c = self._pb, self.client
        (ax, ay), (bx, by) = w.start, w.end
        ux, uy = (bx - ax) / w.length, (by - ay) / w.length
        yaw = math.atan2(uy, ux)
        for a, b in w.solid_spans():
            # solid ends of the wall reach half a thickness further, so that walls meeting at a corner close it
            a -= w.thickness / 2 if a <= 1e-9 else 0.0
            b += w.thickness / 2 if b >= w.length - 1e-9 else 0.0
            mid = (a + b) / 2
            half = [(b - a) / 2, w.thickness / 2, w.height / 2]
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
            self._body(
                col, self._box_visual(half, w.color), [ax + ux * mid, ay + uy * mid, w.height / 2], yaw
            )

    def _static(self, shape: str, x: float, y: float, yaw: float, size, color) -> int:
        pb, c = self._pb, self.client
        if shape == "box":
            half = [s / 2 for s in size]
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
            vis = self._box_visual(half, color)
        else:
            r, h = size[0] / 2, size[2]
            col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h, physicsClientId=c)
            vis = pb.createVisualShape(
                pb.GEOM_CYLINDER, radius=r, length=h, rgbaColor=[*color, 1.0], physicsClientId=c
            )
        return self._body(col, vis, [x, y, size[2] / 2], yaw)

    def _build_marker(self, box: MarkerBox, m: MarkerSpec) -> MarkerInfo:
        T = marker_pose(box, m)
        obj, png, half = write_marker_assets(Path(self._tmp.name), m.dictionary, m.id, m.side, m.quiet_zone)
        add_marker_body(self.client, T, obj, png, half)
        return MarkerInfo(m.dictionary, m.id, m.side, T)


def _profile(name: str) -> CameraConfig:
    return camera_profile(name)
