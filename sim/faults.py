"""Sensor and drive faults of a real robot, as a profile (``none``, ``mild``, ``harsh``) whose rates can be set.

Every fault draws from the world's one seeded generator (``World.rng``) and only when its rate is above zero, so
the profile ``none`` leaves a run exactly as it was without faults. The models:

- camera frames dropped in bursts: a two-state (Gilbert) chain over the due frames, in a burst with the stationary
  probability ``camera_drop_rate``, bursts lasting ``camera_drop_burst`` frames on average;
- exposure changes: windows of ``exposure_duration`` s, one every ``1 / exposure_rate`` s on average (exponential
  gaps between windows), in which the image is scaled by a gain drawn log-uniformly in
  [1 / ``exposure_gain``, ``exposure_gain``];
- wheel slip bursts: windows of ``slip_duration`` s (gaps as above, ``slip_rate``) in which one wheel, or both,
  spins ``slip_magnitude`` more than the ground it covers (its encoder counts travel that did not happen);
- a biased wheel radius: the wheels' true radius is ``1 + wheel_radius_bias`` times the nominal one that the
  motor commands and the odometry assume (:class:`sim.robot.RobotConfig`);
- lidar beams dropped (NaN, an invalid measurement by REP 117) with probability ``lidar_drop_rate`` each, and
  spurious short returns (uniform in [range_min, ``lidar_spurious_range``]) with ``lidar_spurious_rate`` each;
- latency jitter: camera frames and lidar scans are delivered up to ``latency_jitter`` s late (uniform), on top of
  the camera's own latency;
- outages: windows of ``outage_duration`` s (gaps as above, ``outage_rate``) in which one sensor (camera, lidar or
  odometry, drawn per window) delivers nothing.

:class:`Faults` is the running state; it counts what it did (``stats``) for the run's summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from sim.errors import SimError

SENSORS = ("camera", "lidar", "odometry")


@dataclass(frozen=True)
class FaultConfig:
    camera_drop_rate: float = 0.0  # fraction of due camera frames dropped (in bursts)
    camera_drop_burst: float = 1.0  # frames, mean length of a burst of dropped frames (>= 1)
    exposure_rate: float = 0.0  # 1/s, exposure changes (mean gap between them: 1 / rate)
    exposure_duration: float = 1.0  # s, each change lasts
    exposure_gain: float = 1.0  # the gain of a change is log-uniform in [1 / gain, gain] (>= 1)
    slip_rate: float = 0.0  # 1/s, wheel slip bursts
    slip_duration: float = 0.5  # s, each burst lasts
    slip_magnitude: float = 0.0  # the slipping wheel's extra spin, relative to its travel
    wheel_radius_bias: float = 0.0  # the wheels' true radius against the nominal one, relative
    lidar_drop_rate: float = 0.0  # fraction of lidar beams dropped (NaN)
    lidar_spurious_rate: float = 0.0  # fraction of lidar beams with a spurious short return
    lidar_spurious_range: float = 0.6  # m, spurious returns lie in [range_min, this]
    latency_jitter: float = 0.0  # s, camera frames and scans delivered late by up to this (uniform)
    outage_rate: float = 0.0  # 1/s, sensor outages
    outage_duration: float = 3.0  # s, each outage lasts

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise SimError(f"faults.{f.name} must be a finite number, got {v!r}")
            if f.name != "wheel_radius_bias" and v < 0:
                raise SimError(f"faults.{f.name} must be >= 0, got {v!r}")
        for name in ("camera_drop_rate", "lidar_drop_rate", "lidar_spurious_rate"):
            if getattr(self, name) >= 1:
                raise SimError(f"faults.{name} must be a fraction in [0, 1), got {getattr(self, name)!r}")
        if self.lidar_drop_rate + self.lidar_spurious_rate >= 1:
            raise SimError("faults.lidar_drop_rate + faults.lidar_spurious_rate must be below 1")
        if self.camera_drop_burst < 1 or self.exposure_gain < 1:
            raise SimError("faults.camera_drop_burst and faults.exposure_gain must be >= 1")
        if not -0.5 < self.wheel_radius_bias < 0.5:
            raise SimError(f"faults.wheel_radius_bias must be in (-0.5, 0.5), got {self.wheel_radius_bias!r}")
        for name in ("exposure_duration", "slip_duration", "outage_duration"):
            if getattr(self, name) <= 0:
                raise SimError(
                    f"faults.{name} must be a positive number of seconds, got {getattr(self, name)!r}"
                )

    @property
    def any(self) -> bool:
        return self != FaultConfig()


FAULT_PROFILES = {
    "none": FaultConfig(),
    # a robot on a good day: a few lost frames and beams, one short outage every two minutes
    "mild": FaultConfig(
        camera_drop_rate=0.05,
        camera_drop_burst=3.0,
        exposure_rate=1 / 30,
        exposure_duration=1.0,
        exposure_gain=1.6,
        slip_rate=1 / 40,
        slip_duration=0.4,
        slip_magnitude=0.3,
        wheel_radius_bias=0.01,
        lidar_drop_rate=0.02,
        lidar_spurious_rate=0.003,
        latency_jitter=0.05,
        outage_rate=1 / 120,
        outage_duration=2.0,
    ),
    # a bad day: bursts of lost frames, exposure swings, slippery floor, dusty lidar, sensors that hang
    "harsh": FaultConfig(
        camera_drop_rate=0.2,
        camera_drop_burst=6.0,
        exposure_rate=1 / 10,
        exposure_duration=2.0,
        exposure_gain=2.5,
        slip_rate=1 / 12,
        slip_duration=0.8,
        slip_magnitude=0.6,
        wheel_radius_bias=0.03,
        lidar_drop_rate=0.1,
        lidar_spurious_rate=0.02,
        latency_jitter=0.15,
        outage_rate=1 / 45,
        outage_duration=4.0,
    ),
}


def fault_config(profile: str = "none", **overrides) -> FaultConfig:
    """The named profile's faults with the rates given in ``overrides`` (None: the profile's) replaced."""
    if profile not in FAULT_PROFILES:
        raise SimError(f"unknown fault profile {profile!r}; expected one of {', '.join(FAULT_PROFILES)}")
    given = {k: v for k, v in overrides.items() if v is not None}
    known = {f.name for f in fields(FaultConfig)}
    unknown = sorted(set(given) - known)
    if unknown:
        raise SimError(f"unknown fault {unknown[0]!r}; known: {', '.join(sorted(known))}")
    return replace(FAULT_PROFILES[profile], **given)


class Windows:
    """Windows of ``duration`` s separated by exponential gaps of mean ``1 / rate`` s, drawn lazily as the sim
    clock passes (``active(t)`` with ``t`` never going back); ``on_start(t)`` is called as each one opens."""

    def __init__(self, rate: float, duration: float, rng: np.random.Generator, on_start=None):
        self.rate, self.duration, self._rng, self._on_start = rate, duration, rng, on_start
        self.start = self._gap(0.0) if rate > 0 else math.inf
        self.opened = 0  # windows opened so far
        self._open = False

    def _gap(self, t: float) -> float:
        return t + float(self._rng.exponential(1.0 / self.rate))

    def active(self, t: float) -> bool:
        while t >= self.start + self.duration:  # a window passed between two calls
            if not self._open:
                self._opened(self.start)
            self._open = False
            self.start = self._gap(self.start + self.duration)
        if t >= self.start and not self._open:
            self._opened(self.start)
        return t >= self.start

    def _opened(self, t: float) -> None:
        self._open = True
        self.opened += 1
        if self._on_start is not None:
            self._on_start(t)


class BurstDrops:
    """The two-state chain of dropped frames: stationary drop probability ``rate``, bursts of ``burst`` frames
    on average (``burst`` 1: independent drops)."""

    def __init__(self, rate: float, burst: float, rng: np.random.Generator):
        self.q = 1.0 / burst  # leave a burst
        self.p = rate * self.q / (1.0 - rate) if rate > 0 else 0.0  # enter one
        self._rng, self._bad = rng, False

    def drop(self) -> bool:
        if self.p <= 0:
            return False
        u = self._rng.random()
        self._bad = (u >= self.q) if self._bad else (u < self.p)
        return self._bad


class Faults:
    """The faults of one run (``cfg``), drawn from the world's generator ``rng``; the sensors ask it."""

    def __init__(self, cfg: FaultConfig, rng: np.random.Generator):
        self.cfg, self._rng = cfg, rng
        self.camera_drops = BurstDrops(cfg.camera_drop_rate, cfg.camera_drop_burst, rng)
        self.gain = 1.0
        self.exposure = Windows(cfg.exposure_rate, cfg.exposure_duration, rng, self._new_gain)
        self.slip_wheels = (1.0, 1.0)
        self.slip = Windows(cfg.slip_rate, cfg.slip_duration, rng, self._new_slip)
        self.outage_sensor: str | None = None
        self.outage = Windows(cfg.outage_rate, cfg.outage_duration, rng, self._new_outage)
        self.outages: list[tuple[str, float, float]] = []  # (sensor, start, end)
        self.stats = {"camera_frames_dropped": 0, "camera_frames_exposed": 0, "lidar_beams_dropped": 0}
        self.stats.update({"lidar_spurious_returns": 0, "slip_bursts": 0, "odometry_slipped": 0})

    def _new_gain(self, t: float) -> None:
        g = math.log(self.cfg.exposure_gain)
        self.gain = math.exp(float(self._rng.uniform(-g, g)))

    def _new_slip(self, t: float) -> None:
        k = int(self._rng.integers(3))  # the left wheel, the right one, or both
        m = 1.0 + self.cfg.slip_magnitude
        self.slip_wheels = ((m, 1.0), (1.0, m), (m, m))[k]
        self.stats["slip_bursts"] += 1

    def _new_outage(self, t: float) -> None:
        self.outage_sensor = SENSORS[int(self._rng.integers(len(SENSORS)))]
        self.outages.append((self.outage_sensor, round(t, 3), round(t + self.cfg.outage_duration, 3)))

    # --- what the sensors ask -------------------------------------------------------------------------------
    def silent(self, sensor: str, t: float) -> bool:
        """Is ``sensor`` in an outage at ``t``?"""
        return self.cfg.outage_rate > 0 and self.outage.active(t) and self.outage_sensor == sensor

    def drop_frame(self) -> bool:
        dropped = self.camera_drops.drop()
        self.stats["camera_frames_dropped"] += dropped
        return dropped

    def expose(self, rgb: np.ndarray, t: float) -> np.ndarray:
        if self.cfg.exposure_rate <= 0 or not self.exposure.active(t):
            return rgb
        self.stats["camera_frames_exposed"] += 1
        return np.clip(rgb.astype(np.float32) * self.gain, 0, 255).astype(np.uint8)

    def delay(self) -> float:
        """Extra delivery delay of one reading (s)."""
        j = self.cfg.latency_jitter
        return float(self._rng.uniform(0.0, j)) if j > 0 else 0.0

    def corrupt_scan(self, ranges: np.ndarray, range_min: float) -> np.ndarray:
        c = self.cfg
        if c.lidar_drop_rate <= 0 and c.lidar_spurious_rate <= 0:
            return ranges
        u = self._rng.random(ranges.shape)
        drop = u < c.lidar_drop_rate
        spurious = (u >= c.lidar_drop_rate) & (u < c.lidar_drop_rate + c.lidar_spurious_rate)
        out = ranges.copy()
        out[drop] = np.nan
        hi = max(c.lidar_spurious_range, range_min)
        out[spurious] = self._rng.uniform(range_min, hi, int(spurious.sum()))
        self.stats["lidar_beams_dropped"] += int(drop.sum())
        self.stats["lidar_spurious_returns"] += int(spurious.sum())
        return out

    def slip_factors(self, t: float) -> tuple[float, float]:
        """Encoder travel of (left, right) against the ground's at ``t`` (1: no slip)."""
        if self.cfg.slip_rate <= 0 or not self.slip.active(t):
            return 1.0, 1.0
        self.stats["odometry_slipped"] += 1
        return self.slip_wheels

    def summary(self) -> dict:
        return {**self.stats, "outages": [list(o) for o in self.outages]}
