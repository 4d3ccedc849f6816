"""What the behaviour tree needs from the outside, as Protocols (no implementations here).

A backend — the pybullet simulator (:class:`behaviors.session.SimRobot`), a ROS 2 robot, a test fake — implements
:class:`RobotInterface`: a clock, a velocity command and the sensor readings delivered since the last poll, as a
:class:`perception.readings.SensorBatch` (readings typed once, in :mod:`perception.readings`). An event camera
implements :class:`EventSource`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from perception.readings import SensorBatch


@runtime_checkable
class RobotInterface(Protocol):
    """What the behaviours need from a robot."""

    def now(self) -> float:
        """Robot clock in seconds (sim time in simulation)."""
        ...

    def send_velocity(self, v: float, w: float) -> None:
        """Command forward speed ``v`` (m/s) and yaw rate ``w`` (rad/s) until the next command."""
        ...

    def stop(self) -> None:
        """Command zero velocity."""
        ...

    def poll(self) -> SensorBatch:
        """Readings delivered since the last call."""
        ...


@runtime_checkable
class EventSource(Protocol):
    """An event camera: its intrinsics, sensor size and the packets delivered since the last poll (the fields of
    ``sim.davis.DavisReading``: ``t``, ``events``, ``aps_frame``, ...)."""

    K: np.ndarray
    sensor_size: tuple[int, int]

    def poll_packets(self) -> list: ...


@runtime_checkable
class RobotBackend(Protocol):
    """What a :class:`~behaviors.session.MissionSession` drives: the simulator (``SimBackend``) or a ROS 2 robot
    (``behaviors.ros.robot.RosBackend``). Readings come out of :meth:`advance`, split by type. A simulator may
    also name its world's target marker (``target_marker``, one of ``markers``; the others are distractors),
    which :func:`behaviors.session.resolve_target` prefers when the config names none."""

    markers: list  # ground-truth markers (simulation); empty on a robot: the target comes from the config
    bounds: tuple[float, float, float, float]  # (xmin, ymin, xmax, ymax) of the area to map, odometry frame
    T_base_cam: np.ndarray  # 4 x 4 camera mount (OpenCV optical frame) on the base
    T_base_lidar: np.ndarray
    T_base_events: np.ndarray | None  # the event camera's mount, if there is one
    event_source: EventSource | None
    description: str  # one line for the progress output

    @property
    def time(self) -> float: ...

    def resolved(self, cfg): ...

    def send_velocity(self, v: float, w: float) -> None: ...

    def advance(self, dt: float) -> SensorBatch:
        """Let ``dt`` seconds of robot clock pass; the readings delivered meanwhile."""
        ...

    def fault(self) -> str | None:
        """Why the run must end now (a sensor gone quiet), or None."""
        ...

    def ground_truth_pose(self):
        """The true (x, y, yaw) in simulation; None on a robot."""
        ...

    def close(self) -> None: ...
