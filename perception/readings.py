"""Sensor readings, typed once: what every robot backend (the simulator, a ROS 2 robot, a test fake) delivers and
perception and the behaviour tree consume.

Times are seconds on the robot's clock (sim time in simulation). A :class:`SensorBatch` holds the readings delivered
over an interval, split by type at the source, each list oldest first.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class CameraImage:
    t: float  # s, delivery time
    stamp: float  # s, capture time (latency = t - stamp)
    rgb: np.ndarray  # H x W x 3 uint8
    K: np.ndarray  # 3 x 3 intrinsics, OpenCV convention
    dist: np.ndarray  # distortion coefficients (OpenCV order)
    T_base_cam: np.ndarray  # 4 x 4 camera mount on the base, OpenCV camera frame
    depth: np.ndarray | None = None  # H x W float32 m along the optical axis, where the backend has it
    T_world_cam: np.ndarray | None = None  # 4 x 4 ground truth at capture (simulation; evaluation only)


@dataclass(frozen=True, eq=False)
class LidarScan:
    """Ranges in the lidar frame (x forward, y left, z up); +inf: no return within range_max;
    -inf: an object closer than range_min (the REP 117 convention)."""

    t: float  # s, capture = delivery time
    angles: np.ndarray  # (N,) rad, counter-clockwise from the lidar's x axis
    ranges: np.ndarray  # (N,) m
    range_min: float
    range_max: float
    T_base_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))  # 4 x 4 mount on the base
    scan_time: float = 0.0  # s between scans (1 / rate); 0: unknown


@dataclass(frozen=True)
class Odometry:
    """Wheel odometry in the odometry frame (it drifts from the true pose)."""

    t: float
    x: float
    y: float
    yaw: float
    v: float = 0.0  # m/s over the last update
    w: float = 0.0  # rad/s over the last update


Reading = CameraImage | LidarScan | Odometry


@dataclass
class SensorBatch:
    """Readings delivered over an interval, split by type, each list oldest first."""

    odometry: list[Odometry] = field(default_factory=list)
    scans: list[LidarScan] = field(default_factory=list)
    images: list[CameraImage] = field(default_factory=list)

    def extend(self, other: SensorBatch) -> SensorBatch:
        """Append another batch's readings (delivered after this one's); returns self."""
        self.odometry += other.odometry
        self.scans += other.scans
        self.images += other.images
        return self

    def __iadd__(self, other: SensorBatch) -> SensorBatch:
        return self.extend(other)

    def __len__(self) -> int:
        return len(self.odometry) + len(self.scans) + len(self.images)

    def __iter__(self) -> Iterator[Reading]:
        """Every reading, by delivery time (odometry, then scans, then images at equal times)."""
        rows = [(r.t, 0, i, r) for i, r in enumerate(self.odometry)]
        rows += [(r.t, 1, i, r) for i, r in enumerate(self.scans)]
        rows += [(r.t, 2, i, r) for i, r in enumerate(self.images)]
        return (r for *_, r in sorted(rows, key=lambda row: row[:3]))
