"""Configuration of the tracker: one frozen dataclass per stage, composed into :class:`TrackerConfig`.

Defaults are the paper's values where it gives them (section cited next to each); where it is silent the choice is
stated. ``PRESETS`` holds ``paper`` (the paper's choices exactly) and ``default`` (the project's tuned pipeline). A
YAML or TOML file, or ``key=value`` overrides with dotted keys (``binning.events_per_bin=2000``), change only the keys
they name; unknown keys are an error naming the key.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from eventbot import configs
from eventbot.errors import quote

# the config machinery (files, --set, coercion) is the project's one, shared with the mission's config
ConfigError = configs.ConfigError
apply_overrides = configs.apply_overrides
load_config_file = configs.load_config_file
parse_set = configs.parse_set

MIN_BIN_DURATION = 1e-6  # s: the timestamp resolution of event cameras


@dataclass(frozen=True)
class BinningConfig:
    # §3.1: events grouped per interval; "adaptive" (§5, future work): a count set from the scene, the events the
    # last registrations needed per pixel of apparent motion times adaptive_pixels (tracker.adaptive)
    mode: Literal["count", "duration", "adaptive"] = "count"
    # §4.1: "a bin of 1000 events was used" (shapes_6dof); "adaptive": the first bins' count
    events_per_bin: int = 1000
    duration: float = 0.005  # seconds, for mode="duration" (not in the paper)
    timestamp: Literal["mid", "end"] = "mid"  # time given to a bin's tracks; the paper does not say
    # px of apparent motion an adaptive bin aims at: 0.25 gives ~1000-1500 events on the synthetic presets, near the
    # paper's 1000; 1 px gives ~5000 and loses features on shapes_rotation (docs/tracker.md)
    adaptive_pixels: float = 0.25
    adaptive_min_events: int = 300  # bounds of an adaptive bin
    adaptive_max_events: int = 10000
    adaptive_smoothing: float = 0.1  # weight of the newest estimate in the running one (0..1]
    adaptive_window: int = 10  # event frames over which a feature's displacement is measured

    def __post_init__(self) -> None:
        if self.mode not in ("count", "duration", "adaptive"):
            raise ConfigError(
                f"binning.mode must be 'count', 'duration' or 'adaptive', got {quote(self.mode)}"
            )
        if self.events_per_bin < 1:
            raise ConfigError(f"binning.events_per_bin must be >= 1, got {self.events_per_bin}")
        if not self.adaptive_pixels > 0:
            raise ConfigError(f"binning.adaptive_pixels must be > 0 px, got {self.adaptive_pixels}")
        if not 1 <= self.adaptive_min_events <= self.adaptive_max_events:
            raise ConfigError(
                "binning.adaptive_min_events must be >= 1 and <= binning.adaptive_max_events, got "
                f"{self.adaptive_min_events} and {self.adaptive_max_events}"
            )
        if self.adaptive_window < 1:
            raise ConfigError(f"binning.adaptive_window must be >= 1, got {self.adaptive_window}")
        if not 0 < self.adaptive_smoothing <= 1:
            raise ConfigError(f"binning.adaptive_smoothing must be in (0, 1], got {self.adaptive_smoothing}")
        # event cameras stamp events in microseconds: a shorter bin holds at most one timestamp, and a run of them
        # costs a frame each (1e-12 s over a 0.1 s recording is 1e11 bins)
        if not self.duration >= MIN_BIN_DURATION:
            raise ConfigError(
                f"binning.duration must be >= {MIN_BIN_DURATION:g} s (the 1 us timestamp resolution of event "
                f"cameras), got {self.duration}"
            )
        if self.timestamp not in ("mid", "end"):
            raise ConfigError(f"binning.timestamp must be 'mid' or 'end', got {quote(self.timestamp)}")


@dataclass(frozen=True)
class DetectionConfig:
    patch_size: int = 19  # §3.2: "a square patch of size 19x19 centred on each corner point"
    min_model_points: int = 5  # §3.2: "corners with less than five model points" are outliers
    max_corners: int = 60  # Shi-Tomasi (§3.2); count not given in the paper
    quality_level: float = 0.05
    min_distance: float = 10.0  # px between corners
    block_size: int = 5
    canny_low: float = 50.0  # §3.2 / §4.2.2: Canny with hysteresis; thresholds not given
    canny_high: float = 150.0
    blur_sigma: float = 0.0  # Gaussian blur before Canny (0: none, as the paper)
    subpixel_edges: bool = False  # model points moved onto the sub-pixel gradient maximum (not in the paper)
    subpixel_corners: bool = False  # corners refined with cv2.cornerSubPix (not in the paper)
    # smaller / larger eigenvalue of the structure tensor a corner needs (0: no test, as the paper); a corner on a
    # straight edge (one large eigenvalue) cannot be tracked along the edge (not in the paper)
    min_eigen_ratio: float = 0.0

    def __post_init__(self) -> None:
        if self.patch_size < 3 or self.patch_size % 2 == 0:
            raise ConfigError(f"detection.patch_size must be an odd integer >= 3, got {self.patch_size}")
        if self.min_model_points < 1:
            raise ConfigError(f"detection.min_model_points must be >= 1, got {self.min_model_points}")
        if self.max_corners < 1:
            raise ConfigError(f"detection.max_corners must be >= 1, got {self.max_corners}")
        if not 0 < self.quality_level < 1:
            raise ConfigError(f"detection.quality_level must be in (0, 1), got {self.quality_level}")
        if not 0 <= self.min_eigen_ratio <= 1:
            raise ConfigError(f"detection.min_eigen_ratio must be in [0, 1], got {self.min_eigen_ratio}")
        if self.canny_low > self.canny_high:
            raise ConfigError(
                f"detection.canny_low ({self.canny_low}) must not exceed detection.canny_high ({self.canny_high})"
            )

    @property
    def half(self) -> int:
        return self.patch_size // 2


@dataclass(frozen=True)
class TrackingConfig:
    max_model_distance: float = 3.0  # §3.3.1: data points more than 3 px from every model point are dropped
    min_data_points: int = 3  # §3.4: too few data points -> ICP cannot run; count not given
    # event frames a feature may go without enough data points before it is dropped
    max_starved_frames: int = 0
    # extra px beyond half a patch at which a feature counts as too close to the border (§3.4)
    border_margin: int = 0
    # px; > 0: a feature is dropped only this close to the image edge, its patch clipped to the image
    edge_distance: float = 0.0
    # px; a feature moved further than this by one ICP is dropped (0: no limit; not in the paper)
    max_step: float = 0.0
    # §5 (future work): features whose patches overlap must move alike; one whose registered displacement in an
    # event frame is further than overlap_tolerance px from the median of its group (itself and the live features
    # whose patches overlap its own, at least overlap_min_neighbours of them) is dropped (tracker.overlap)
    # (or, overlap_action "follow", moved by the group's median instead: re-registered with its neighbours)
    overlap_check: bool = False
    overlap_tolerance: float = 1.0
    overlap_min_neighbours: int = 2
    overlap_action: Literal["drop", "follow"] = "drop"

    def __post_init__(self) -> None:
        if not self.max_model_distance > 0:
            raise ConfigError(f"tracking.max_model_distance must be > 0 px, got {self.max_model_distance}")
        if self.min_data_points < 1:
            raise ConfigError(f"tracking.min_data_points must be >= 1, got {self.min_data_points}")
        if self.max_starved_frames < 0:
            raise ConfigError(f"tracking.max_starved_frames must be >= 0, got {self.max_starved_frames}")
        if not self.overlap_tolerance > 0:
            raise ConfigError(f"tracking.overlap_tolerance must be > 0 px, got {self.overlap_tolerance}")
        if self.overlap_action not in ("drop", "follow"):
            raise ConfigError(
                f"tracking.overlap_action must be 'drop' or 'follow', got {quote(self.overlap_action)}"
            )
        if self.overlap_min_neighbours < 1:
            raise ConfigError(
                f"tracking.overlap_min_neighbours must be >= 1, got {self.overlap_min_neighbours}"
            )


@dataclass(frozen=True)
class IcpConfig:
    # §3.3.2: open3d point-to-point ICP from the identity; the convergence criteria are parameters.
    max_iterations: int = 30  # open3d's default
    relative_fitness: float = 1e-6  # open3d's default
    relative_rmse: float = 1e-6  # open3d's default
    max_correspondence_distance: float = 3.0  # px; matches the 3 px data-point filter of §3.3.1
    transform: Literal["rigid", "translation"] = "rigid"  # §3.3.2: rigid (rotation + translation)

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ConfigError(f"icp.max_iterations must be >= 1, got {self.max_iterations}")
        if not self.max_correspondence_distance > 0:
            raise ConfigError(
                f"icp.max_correspondence_distance must be > 0, got {self.max_correspondence_distance}"
            )
        if self.transform not in ("rigid", "translation"):
            raise ConfigError(f"icp.transform must be 'rigid' or 'translation', got {quote(self.transform)}")


@dataclass(frozen=True)
class ReinitConfig:
    # §3.4: reinitialise below 70 % of the features detected at the last initialisation
    min_fraction: float = 0.7
    min_features: int = 4  # §3.4: a detection with fewer features is skipped (the paper gives no number)
    # False: a reinitialisation replaces all features (§3.4); True: survivors keep going
    keep_tracks: bool = False
    # §3.4: the frame closest in time; "next": the first frame after
    frame: Literal["closest", "next"] = "closest"

    def __post_init__(self) -> None:
        if not 0 <= self.min_fraction <= 1:
            raise ConfigError(f"reinit.min_fraction must be in [0, 1], got {self.min_fraction}")
        if self.min_features < 1:
            raise ConfigError(f"reinit.min_features must be >= 1, got {self.min_features}")
        if self.frame not in ("closest", "next"):
            raise ConfigError(f"reinit.frame must be 'closest' or 'next', got {quote(self.frame)}")


@dataclass(frozen=True)
class InitConfig:
    # where (re)initialisation takes its frames: "aps", the intensity frames (§3.4), or "events", frames built from
    # the events before each candidate time, for sensors without intensity frames (not in the paper)
    source: Literal["aps", "events"] = "aps"
    # "accumulate": events per pixel over the window; "time_surface": exp(-(t - t_last) / tau) of each pixel's last event
    representation: Literal["accumulate", "time_surface"] = "accumulate"
    window: float = 0.005  # s of events before a candidate time, when window_events is 0
    # > 0: the last this many events instead of `window` seconds (adapts to the event rate; 3000 measured best
    # on shapes_6dof among 1000..5000 and 2..20 ms windows, docs/tracker.md)
    window_events: int = 3000
    period: float = 0.01  # s between candidate event frames
    tau: float = 0.01  # s, decay of the time surface
    blur_sigma: float = 0.0  # px, Gaussian blur of the built image (0: none; measured worse on shapes_6dof)
    # model points of a feature: "centre_line", the pixels that fired in the window moved onto the centre line of
    # their band of events and on to the frame time (sub-pixel; tracker.event_frames.centre_line_points), "events",
    # the pixels that fired in the window as they are, or "edges", Canny edges of the built image as for intensity
    # frames (two contours around each line of events)
    model: Literal["centre_line", "events", "edges"] = "centre_line"
    # corners: "shi_tomasi", Shi-Tomasi corners of the built image as they come (§3.2); "lines", each refined to the
    # crossing of two straight arms fitted to the events around it (position against event time), and dropped
    # without two arms (tracker.event_frames.refine_corner_lines; measured better on the synthetic sequences)
    corners: Literal["shi_tomasi", "lines"] = "lines"
    # how far corners ("lines") and model points ("centre_line") are moved on from their events' mean time along
    # the fitted normal speed: 0 not at all, 1 by the whole fitted speed, which the window's ends inflate about
    # twofold, so 0.5 brings them to the frame time (an analytic moving corner, tests/tracker/test_event_init.py)
    corner_extrapolation: float = 0.5
    # "lines": Shi-Tomasi is asked for this many times detection.max_corners, and the strongest max_corners that
    # have two arms are kept (1: only the max_corners strongest are tried)
    corner_candidates: int = 2

    def __post_init__(self) -> None:
        if self.corners not in ("shi_tomasi", "lines"):
            raise ConfigError(f"init.corners must be 'shi_tomasi' or 'lines', got {quote(self.corners)}")
        if self.corner_candidates < 1:
            raise ConfigError(f"init.corner_candidates must be >= 1, got {self.corner_candidates}")
        if not 0 <= self.corner_extrapolation <= 1:
            raise ConfigError(f"init.corner_extrapolation must be in [0, 1], got {self.corner_extrapolation}")
        if self.source not in ("aps", "events"):
            raise ConfigError(f"init.source must be 'aps' or 'events', got {quote(self.source)}")
        if self.representation not in ("accumulate", "time_surface"):
            raise ConfigError(
                f"init.representation must be 'accumulate' or 'time_surface', got {quote(self.representation)}"
            )
        for key in ("window", "period", "tau"):
            if not getattr(self, key) >= MIN_BIN_DURATION:
                raise ConfigError(f"init.{key} must be >= {MIN_BIN_DURATION:g} s, got {getattr(self, key)}")
        if self.model not in ("centre_line", "events", "edges"):
            raise ConfigError(
                f"init.model must be 'centre_line', 'events' or 'edges', got {quote(self.model)}"
            )
        if self.window_events < 0:
            raise ConfigError(f"init.window_events must be >= 0, got {self.window_events}")
        if not self.blur_sigma >= 0:
            raise ConfigError(f"init.blur_sigma must be >= 0 px, got {self.blur_sigma}")


@dataclass(frozen=True)
class FilterConfig:
    # real-sensor effects removed before binning (not in the paper, whose recordings have neither)
    hot_pixels: bool = False  # drop the events of pixels that fire far more often than the others
    hot_pixel_factor: float = (
        20.0  # a hot pixel fires more than this many times the median rate of active pixels
    )
    hot_pixel_min_events: int = 20  # and at least this many events
    flicker: bool = False  # drop the events of pixels that blink with a mains-powered lamp
    flicker_hz: float = (
        0.0  # the lamp's flicker (twice the mains frequency); 0: find 100 or 120 Hz in the data
    )
    flicker_ratio: float = 0.5  # Rayleigh R above which events are phase-locked to the flicker
    flicker_radius: int = 1  # px: phase statistics pooled over the (2r+1)^2 neighbourhood of a pixel

    def __post_init__(self) -> None:
        if not self.hot_pixel_factor > 1:
            raise ConfigError(f"filters.hot_pixel_factor must be > 1, got {self.hot_pixel_factor}")
        if self.hot_pixel_min_events < 1:
            raise ConfigError(f"filters.hot_pixel_min_events must be >= 1, got {self.hot_pixel_min_events}")
        if not (self.flicker_hz == 0 or 10 <= self.flicker_hz <= 1000):
            raise ConfigError(
                f"filters.flicker_hz must be 0 (find it) or in 10..1000 Hz, got {self.flicker_hz}"
            )
        if not 0 <= self.flicker_radius <= 10:
            raise ConfigError(f"filters.flicker_radius must be in 0..10 px, got {self.flicker_radius}")
        if not 0 < self.flicker_ratio < 1:
            raise ConfigError(f"filters.flicker_ratio must be in (0, 1), got {self.flicker_ratio}")


@dataclass(frozen=True)
class TrackerConfig:
    binning: BinningConfig = field(default_factory=BinningConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    icp: IcpConfig = field(default_factory=IcpConfig)
    reinit: ReinitConfig = field(default_factory=ReinitConfig)
    init: InitConfig = field(default_factory=InitConfig)
    filters: FilterConfig = field(default_factory=FilterConfig)
    backend: Literal["open3d", "numpy", "fast"] = "open3d"  # §3.3.2: open3d; the others register the same way

    def __post_init__(self) -> None:
        if self.backend not in ("open3d", "numpy", "fast"):
            raise ConfigError(f"backend must be 'open3d', 'numpy' or 'fast', got {quote(self.backend)}")
        if self.backend == "open3d" and self.icp.transform != "rigid":
            raise ConfigError(
                "icp.transform='translation' needs backend 'numpy' or 'fast' (open3d estimates rigid)"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _paper() -> TrackerConfig:
    return TrackerConfig()


def _default() -> TrackerConfig:
    """The project's default: the paper's pipeline with the changes that made it hold features longer on the
    benchmark sequences (see docs/tracker.md)."""
    base = TrackerConfig()
    return replace(
        base,
        detection=replace(base.detection, subpixel_edges=True, subpixel_corners=True),
        tracking=replace(base.tracking, max_starved_frames=3, max_step=4.0, edge_distance=2.0),
        icp=replace(base.icp, transform="translation"),
        backend="fast",
        reinit=replace(base.reinit, keep_tracks=True, frame="next"),
    )


PRESETS = {"paper": _paper, "default": _default}


def preset(name: str) -> TrackerConfig:
    if name not in PRESETS:
        raise ConfigError(f"unknown tracker preset {quote(name)}; expected one of {sorted(PRESETS)}")
    return PRESETS[name]()


def build_config(
    preset_name: str | None = None,
    file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> TrackerConfig:
    """A preset, then a config file, then explicit overrides (later wins). The preset is ``preset_name`` if given,
    else the file's ``preset`` key, else ``default``."""
    data = load_config_file(file) if file is not None else {}
    file_preset = data.pop("preset", None)
    if file_preset is not None and not isinstance(file_preset, str):
        raise ConfigError(f"{file}: 'preset' must be a name, one of {sorted(PRESETS)}")
    cfg = preset(preset_name or file_preset or "default")
    if data:
        try:
            cfg = apply_overrides(cfg, data)
        except ConfigError as exc:  # name the file the bad key came from
            raise ConfigError(f"{file}: {exc}") from None
    if overrides:
        cfg = apply_overrides(cfg, overrides)
    return cfg
