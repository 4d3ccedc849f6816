"""The mission's one root config: world, robot, camera, target, tree, grid, SLAM, events and outputs.

Every front end (``eventbot-mission``, the ROS 2 sim bridge, the benchmarks, the tests) builds a mission from a
:class:`MissionConfig`. It loads like the tracker's config (:mod:`eventbot.configs`): a YAML, TOML or JSON file
(``--config``; a run folder's ``config.json`` is one) and ``--set key=value`` overrides with dotted keys change only
the keys they name; an unknown key is an error naming it. The run folder holds the config resolved (target, camera
size and rate filled in), so ``eventbot-mission --config RUN/config.json`` runs the same mission again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from behaviors.errors import BehaviorsError
from behaviors.tree import TreeConfig
from eventbot import configs
from eventbot.errors import EventbotError
from perception.mapping import GridConfig
from perception.slam import SlamConfig


class MissionError(BehaviorsError):
    """Bad mission configuration (world, target marker, camera, a config key)."""


@dataclass(frozen=True)
class WorldConfig:
    # "default", a world YAML file, or "random[:FAMILY]" (generated from the run's seed; FAMILY: apartment, the
    # default, office, maze or hall: sim.worlds_random)
    source: str = "default"
    gui: bool = False  # open pybullet's window


@dataclass(frozen=True)
class RobotConfig:
    control_dt: float = 0.1  # s, tree tick period on the robot clock (the lidar period)
    cmd_timeout: float = (
        0.6  # s: without a task, an outside velocity command stops after this (kobuki_node's)
    )

    def __post_init__(self):
        for name in ("control_dt", "cmd_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise MissionError(f"robot.{name} must be a positive number of seconds, got {v!r}")


@dataclass(frozen=True)
class CameraConfig:
    profile: str = "sim"  # sim (30 Hz, no latency) | real-robot (1.7 Hz with latency), the paper §4.7
    size: tuple[int, int] | None = None  # (width, height); None: the profile's 640x480
    rate: float | None = None  # Hz; None: the profile's

    def __post_init__(self):
        if self.size is not None and not (len(self.size) == 2 and all(int(v) > 0 for v in self.size)):
            raise MissionError(
                f"camera.size must be two positive integers (width, height), got {self.size!r}"
            )
        if self.rate is not None and not (math.isfinite(self.rate) and self.rate > 0):
            raise MissionError(f"camera.rate must be a positive number of Hz, got {self.rate!r}")


@dataclass(frozen=True)
class TargetConfig:
    dictionary: str | None = None  # None: the world's first marker's
    id: int | None = None  # None: the world's first marker's
    marker_size: float | None = None  # m, printed side; None: from the world file (known to the operator)

    def __post_init__(self):
        s = self.marker_size
        if s is not None and not (math.isfinite(s) and s > 0):
            raise MissionError(f"target.marker_size must be a positive number of metres, got {s!r}")


FAULT_PROFILES = ("none", "mild", "harsh")  # sim.faults.FAULT_PROFILES: the rates of each


@dataclass(frozen=True)
class FaultsConfig:
    """Simulated sensor and drive faults (sim.faults): a profile, and any rate of it replaced (None: the
    profile's). The run folder's config holds every rate as run."""

    profile: str = "none"  # none | mild | harsh
    camera_drop_rate: float | None = None  # fraction of camera frames dropped, in bursts
    camera_drop_burst: float | None = None  # frames, mean burst length
    exposure_rate: float | None = None  # 1/s, exposure changes
    exposure_duration: float | None = None  # s
    exposure_gain: float | None = None  # gain log-uniform in [1/g, g]
    slip_rate: float | None = None  # 1/s, wheel slip bursts
    slip_duration: float | None = None  # s
    slip_magnitude: float | None = None  # extra spin of the slipping wheel, relative
    wheel_radius_bias: float | None = None  # true wheel radius against the nominal, relative
    lidar_drop_rate: float | None = None  # fraction of lidar beams dropped (NaN)
    lidar_spurious_rate: float | None = None  # fraction of lidar beams with a spurious short return
    lidar_spurious_range: float | None = None  # m
    latency_jitter: float | None = None  # s, extra delivery delay of frames and scans (uniform)
    outage_rate: float | None = None  # 1/s, a sensor (camera, lidar or odometry) stops
    outage_duration: float | None = None  # s

    def __post_init__(self):
        if self.profile not in FAULT_PROFILES:
            raise MissionError(
                f"faults.profile must be one of {', '.join(FAULT_PROFILES)}, got {self.profile!r}"
            )
        for name, v in self.rates().items():
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v)):
                raise MissionError(f"faults.{name} must be a finite number, got {v!r}")

    def rates(self) -> dict[str, float | None]:
        return {k: v for k, v in vars(self).items() if k != "profile"}


@dataclass(frozen=True)
class EventsConfig:
    enabled: bool = False  # a DAVIS on the robot (sim.davis) and the event-ICP tracker in the tree


def check_video_settings(name: str, speedup: float, fps: float) -> None:
    """An MP4 file name (no folder) and positive speed-up and frame rate."""
    if not name.lower().endswith(".mp4") or Path(name).name != name:
        raise MissionError(f"output.video: expected a file name ending in .mp4 (no folder), got {name!r}")
    for key, v in (("output.video_speedup", speedup), ("output.video_fps", fps)):
        if not (math.isfinite(v) and v > 0):
            raise MissionError(f"{key} must be a positive number, got {v!r}")
    if speedup / fps < 1e-3:
        raise MissionError(
            f"output.video_speedup / output.video_fps: {speedup / fps:g} s of sim time a frame"
        )


@dataclass(frozen=True)
class OutputConfig:
    progress_period: float = 10.0  # s of sim time between progress lines
    max_overlays: int = 12  # detection overlay frames in the run folder
    record: str | None = None  # ROS 2 bag folder name in the run folder (NAME.mcap: one MCAP file), or None
    map_period: float = 1.0  # s of sim time between map messages to the sinks
    tree_period: float = 0.5  # s of sim time between tree snapshots to the sinks
    video: str | None = None  # MP4 file name in the run folder (behaviors.video), or None
    video_speedup: float = 4.0  # s of sim time per second of video
    video_fps: float = 10.0  # video frames per second (a frame every video_speedup / video_fps s of sim time)
    view: bool = False  # serve the live view (Rerun's web viewer, behaviors.live_view) while the run goes on
    view_port: int = 9090  # the web viewer's HTTP port (0: a free one); its data server takes a free port
    view_hold: float = 0.0  # s of wall time the live view stays up after the run (inf: until Ctrl-C)
    rrd: str | None = None  # Rerun recording file in the run folder (None: mission.rrd with view, else none)

    def __post_init__(self):
        if self.video is not None:
            check_video_settings(self.video, self.video_speedup, self.video_fps)
        if not 0 <= self.view_port <= 65535:
            raise MissionError(f"output.view_port must be 0..65535, got {self.view_port!r}")
        if not self.view_hold >= 0:
            raise MissionError(f"output.view_hold must be >= 0 s, got {self.view_hold!r}")
        if self.rrd is not None and (not self.rrd.endswith(".rrd") or Path(self.rrd).name != self.rrd):
            raise MissionError(
                f"output.rrd: expected a file name ending in .rrd, no folder, got {self.rrd!r}"
            )


@dataclass(frozen=True)
class MissionConfig:
    seed: int = 0  # the run's one seed: sensor noise, the random world
    max_sim_time: float | None = 300.0  # s, the mission's one time budget (None: until stopped, no task)
    task: bool = True  # False: perception only, an outside command drives (the ROS bridge's cmd_vel mode)
    world: WorldConfig = field(default_factory=WorldConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    tree: TreeConfig = field(default_factory=TreeConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    slam: SlamConfig = field(default_factory=SlamConfig)
    events: EventsConfig = field(default_factory=EventsConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self):
        if self.seed < 0:
            raise MissionError(f"seed must be >= 0, got {self.seed!r}")
        t = self.max_sim_time
        if t is not None and not (math.isfinite(t) and t > 0):
            raise MissionError(f"max_sim_time must be a positive number of seconds or None, got {t!r}")
        if self.task and t is None:
            raise MissionError("max_sim_time: a mission with a task needs a time budget")

    def with_overrides(self, overrides: dict[str, Any]) -> MissionConfig:
        """This config with the dotted keys of ``overrides`` replaced (``{"world.source": "random"}``)."""
        return configs.apply_overrides(self, overrides)


def load_mission_config(
    file: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> MissionConfig:
    """The defaults, then a config file (YAML/TOML/JSON, e.g. a run folder's config.json), then overrides."""
    cfg = MissionConfig()
    try:
        if file is not None:
            cfg = configs.apply_overrides(cfg, configs.load_config_file(file))
        if overrides:
            cfg = configs.apply_overrides(cfg, overrides)
    except EventbotError as exc:  # a key or a value the config refuses: named with the file it came from
        text = str(exc)
        named = file is None or text.startswith(str(file))
        raise MissionError(text if named else f"{file}: {text}") from None
    return cfg
