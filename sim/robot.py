"""A Kobuki-like differential-drive robot in pybullet.

The body is generated as a URDF at run time from :class:`RobotConfig` (figures from the Kobuki user guide and the
TurtleBot 2 description, ``kobuki_description/urdf/kobuki.urdf.xacro``): a cylinder base, two wheels on revolute
joints driven in velocity control, and two casters without friction. Velocity commands ``(v, w)`` are clipped to the
speed limits and rate-limited to the acceleration limits at every physics step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class RobotConfig:
    base_radius: float = 0.178  # m, Kobuki user guide (diameter 351.5 mm)
    base_height: float = 0.11  # m, Kobuki user guide (124 mm with bumper top, body ~110 mm)
    base_clearance: float = 0.015  # m, floor to underside of the body (kobuki.urdf.xacro)
    wheel_radius: float = 0.035  # m, kobuki.urdf.xacro
    wheel_width: float = 0.0206  # m, kobuki.urdf.xacro
    wheel_separation: float = 0.23  # m, kobuki.urdf.xacro
    mass: float = 2.4  # kg, Kobuki user guide (without payload)
    wheel_mass: float = 0.1  # kg, part of ``mass``
    caster_radius: float = 0.0175  # m, the front and rear caster balls
    caster_offset: float = 0.115  # m, distance of each caster from the wheel axis along x
    caster_gap: float = 0.002  # m, casters clear the floor at rest so that the wheels carry the weight
    com_below_axle: float = 0.012  # m, low battery pack: the body rights itself on its wheels
    max_v: float = 0.7  # m/s, Kobuki user guide
    max_w: float = 3.0  # rad/s, ~180 deg/s, Kobuki user guide (110 deg/s nominal, 180 deg/s max)
    max_acc: float = 0.5  # m/s^2, kobuki_node velocity smoother defaults
    max_alpha: float = 3.5  # rad/s^2, kobuki_node velocity smoother defaults
    wheel_torque: float = 4.0  # N m, generous stall torque so that the limits above bind, not the motors
    wheel_friction: float = 1.0  # rubber on floor
    # the wheels' true radius is (1 + bias) x wheel_radius, the nominal one the motor commands and the odometry
    # assume (a worn or mis-measured tyre: sim.faults)
    wheel_radius_bias: float = 0.0

    @property
    def true_wheel_radius(self) -> float:
        return self.wheel_radius * (1.0 + self.wheel_radius_bias)


def _cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    ixx = m * (3 * r * r + h * h) / 12.0
    return ixx, ixx, m * r * r / 2.0


def robot_urdf(cfg: RobotConfig) -> str:
    """URDF text of the robot. The root link's origin lies on the wheel axis, midway between the wheels."""
    r, sep = cfg.true_wheel_radius, cfg.wheel_separation
    body_mass = cfg.mass - 2 * cfg.wheel_mass
    body_z = cfg.base_clearance + cfg.base_height / 2 - r  # body centre above the wheel axis
    bi = _cylinder_inertia(body_mass, cfg.base_radius, cfg.base_height)
    wi = _cylinder_inertia(cfg.wheel_mass, r, cfg.wheel_width)
    caster_z = cfg.caster_radius + cfg.caster_gap - r  # caster ball centre, just clear of the floor

    def wheel(name: str, y: float) -> str:
        return f"""
  <link name="{name}_wheel">
    <inertial><mass value="{cfg.wheel_mass}"/>
      <inertia ixx="{wi[0]}" iyy="{wi[2]}" izz="{wi[1]}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="{r}" length="{cfg.wheel_width}"/></geometry>
      <material name="black"><color rgba="0.1 0.1 0.1 1"/></material></visual>
    <collision><geometry><sphere radius="{r}"/></geometry></collision>
  </link>
  <joint name="{name}_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="{name}_wheel"/><origin xyz="0 {y} 0"/><axis xyz="0 1 0"/>
  </joint>"""

    def caster(name: str, x: float) -> str:
        return f"""
  <link name="{name}_caster">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="{cfg.caster_radius}"/></geometry></collision>
  </link>
  <joint name="{name}_caster_joint" type="fixed">
    <parent link="base_link"/><child link="{name}_caster"/><origin xyz="{x} 0 {caster_z}"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<robot name="kobuki_like">
  <link name="base_link">
    <inertial><origin xyz="0 0 {-cfg.com_below_axle}"/><mass value="{body_mass}"/>
      <inertia ixx="{bi[0]}" iyy="{bi[1]}" izz="{bi[2]}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {body_z}"/>
      <geometry><cylinder radius="{cfg.base_radius}" length="{cfg.base_height}"/></geometry>
      <material name="dark"><color rgba="0.2 0.2 0.25 1"/></material></visual>
    <collision><origin xyz="0 0 {body_z}"/>
      <geometry><cylinder radius="{cfg.base_radius}" length="{cfg.base_height}"/></geometry></collision>
  </link>{wheel("left", sep / 2)}{wheel("right", -sep / 2)}{caster("front", cfg.caster_offset)}{
        caster("rear", -cfg.caster_offset)
    }
</robot>
"""


def _approach(current: float, target: float, step: float) -> float:
    return current + float(np.clip(target - current, -step, step))


class Robot:
    """The robot body in a pybullet client, with rate-limited velocity commands."""

    def __init__(
        self, client: int, urdf_dir: Path, start: tuple[float, float, float], cfg: RobotConfig | None = None
    ):
        import pybullet as pb

        self.cfg = cfg or RobotConfig()
        self._pb, self._client = pb, client
        path = Path(urdf_dir) / "kobuki_like.urdf"
        path.write_text(robot_urdf(self.cfg))
        x, y, yaw = start
        self.body = pb.loadURDF(
            str(path),
            [x, y, self.cfg.true_wheel_radius],
            pb.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=client,
        )
        names = {
            pb.getJointInfo(self.body, j, physicsClientId=client)[1].decode(): j
            for j in range(pb.getNumJoints(self.body, physicsClientId=client))
        }
        self.wheel_joints = (names["left_wheel_joint"], names["right_wheel_joint"])
        for j in self.wheel_joints:
            pb.changeDynamics(
                self.body,
                j,
                lateralFriction=self.cfg.wheel_friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                physicsClientId=client,
            )
        for name in ("front_caster_joint", "rear_caster_joint"):
            pb.changeDynamics(
                self.body,
                names[name],
                lateralFriction=0.0,
                spinningFriction=0.0,
                rollingFriction=0.0,
                physicsClientId=client,
            )
        pb.changeDynamics(self.body, -1, lateralFriction=0.0, physicsClientId=client)
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=client)):
            pb.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        self._target = (0.0, 0.0)
        self._v = 0.0
        self._w = 0.0
        self._applied: tuple[float, float] | None = None
        self._apply_wheels(0.0, 0.0)

    def cmd_vel(self, v: float, w: float) -> None:
        """Command forward speed ``v`` (m/s) and yaw rate ``w`` (rad/s); clipped to the speed limits."""
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"cmd_vel: v and w must be finite, got v={v}, w={w}")
        self._target = (
            float(np.clip(v, -self.cfg.max_v, self.cfg.max_v)),
            float(np.clip(w, -self.cfg.max_w, self.cfg.max_w)),
        )

    @property
    def commanded(self) -> tuple[float, float]:
        """The rate-limited (v, w) currently applied to the wheels."""
        return self._v, self._w

    def update(self, dt: float) -> None:
        """Advance the rate limiter by one physics step and set the wheel motor targets."""
        self._v = _approach(self._v, self._target[0], self.cfg.max_acc * dt)
        self._w = _approach(self._w, self._target[1], self.cfg.max_alpha * dt)
        self._apply_wheels(self._v, self._w)

    def _apply_wheels(self, v: float, w: float) -> None:
        if (v, w) == self._applied:
            return  # the motors keep their targets
        self._applied = (v, w)
        half = self.cfg.wheel_separation / 2
        r = self.cfg.wheel_radius  # nominal: a biased true radius drives faster or slower than commanded
        self._pb.setJointMotorControlArray(
            self.body,
            list(self.wheel_joints),
            self._pb.VELOCITY_CONTROL,
            targetVelocities=[(v - w * half) / r, (v + w * half) / r],
            forces=[self.cfg.wheel_torque] * 2,
            physicsClientId=self._client,
        )

    def wheel_angles(self) -> tuple[float, float]:
        """Left and right wheel joint angles (rad), unwrapped by pybullet."""
        states = self._pb.getJointStates(self.body, list(self.wheel_joints), physicsClientId=self._client)
        return float(states[0][0]), float(states[1][0])

    def pose(self) -> tuple[float, float, float]:
        """Ground-truth (x, y, yaw) of the base."""
        T = self.T_world_base()
        return float(T[0, 3]), float(T[1, 3]), float(math.atan2(T[1, 0], T[0, 0]))

    def T_world_base(self) -> np.ndarray:
        """Ground-truth 4x4 pose of the base frame (origin on the floor below the wheel axis centre)."""
        pos, orn = self._pb.getBasePositionAndOrientation(self.body, physicsClientId=self._client)
        T = np.eye(4)
        T[:3, :3] = np.asarray(self._pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        T[:3, 3] = pos
        # the root frame reported by pybullet is the centre of mass; the base frame is on the floor below the axle
        T[:3, 3] += T[:3, 2] * (self.cfg.com_below_axle - self.cfg.true_wheel_radius)
        return T
