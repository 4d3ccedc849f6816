"""The small robot interface the behaviour tree talks to.

A backend (the pybullet simulator in :mod:`behaviors.mission`, a ROS 2 bridge, a test fake) implements
:class:`RobotInterface`: a clock, a velocity command and the sensor readings delivered since the last poll.
Readings are plain objects with the fields below; the simulator's own reading types have the same fields,
so they pass through unchanged (duck typing), and the dataclasses here serve fakes and other backends.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Odometry:
    t: float
    x: float
    y: float
    yaw: float
    v: float = 0.0
    w: float = 0.0


@dataclass(frozen=True)
class LidarScan:
    t: float
    angles: np.ndarray  # rad, in the lidar frame
    ranges: np.ndarray  # m, np.inf where nothing returned
    range_min: float
    range_max: float
    T_base_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class CameraImage:
    t: float  # delivery time
    stamp: float  # capture time
    rgb: np.ndarray  # H x W x 3 uint8
    K: np.ndarray  # 3 x 3 OpenCV intrinsics
    dist: np.ndarray  # distortion coefficients
    T_base_cam: np.ndarray  # 4 x 4, OpenCV camera frame in the base frame
    depth: np.ndarray | None = None


@dataclass
class SensorBatch:
    """Readings delivered since the previous poll, oldest first."""

    odometry: list = field(default_factory=list)
    scans: list = field(default_factory=list)
    images: list = field(default_factory=list)

    def extend(self, readings) -> None:
        """Sort readings into the lists by their fields (odometry has ``yaw``, scans ``ranges``, images ``rgb``)."""
        for r in readings:
            if hasattr(r, "rgb"):
                self.images.append(r)
            elif hasattr(r, "ranges"):
                self.scans.append(r)
            elif hasattr(r, "yaw"):
                self.odometry.append(r)


class RobotInterface(ABC):
    """What the behaviours need from a robot."""

    @abstractmethod
    def now(self) -> float:
        """Robot clock in seconds (sim time in simulation)."""

    @abstractmethod
    def send_velocity(self, v: float, w: float) -> None:
        """Command forward speed ``v`` (m/s) and yaw rate ``w`` (rad/s) until the next command."""

    @abstractmethod
    def poll(self) -> SensorBatch:
        """Readings delivered since the last call."""

    def stop(self) -> None:
        self.send_velocity(0.0, 0.0)
