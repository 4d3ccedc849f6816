"""py_trees behaviours of the mission: blackboard, sensing, detection, task conditions, sim-clock timeout.

The navigation behaviours are in :mod:`behaviors.navigation`.

Lifecycle (py_trees): ``__init__`` holds configuration only, ``setup(**kwargs)`` receives the handles
(``robot``: :class:`behaviors.interface.RobotInterface`, ``slam``: a :class:`perception.slam.ScanMatchingSlam`,
``detector``: anything with ``detect(gray, t) -> list`` of detections with ``id`` and ``T_cam_marker``, or
``detector_factory(image) -> detector``), ``update`` never blocks. Sensors write the blackboard, task
behaviours read it. Time is the robot clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.frontiers import CameraCoverage, CoverageConfig
from behaviors.planning import wrap
from perception.readings import LidarScan
from perception.scan_filter import ScanFilterConfig, speckles
from perception.slam import se3_from_se2

# Blackboard keys and their initial values.
BB_DEFAULTS = {
    "t": 0.0,  # robot clock at the last sensor poll
    "pose": None,  # (x, y, yaw) SLAM pose of the base in the map frame
    "scan_points": None,  # N x 2 latest lidar points in the base frame
    "grid": None,  # perception.mapping.OccupancyGrid
    "new_images": [],  # images delivered at this tick
    "marker": None,  # MarkerEstimate of the target, once detected
    # the target's latest detection too oblique to use (its facing unknown): world (x, y) of the marker and of the
    # camera that saw it
    "marker_glimpse": None,
    "goal": None,  # (x, y, yaw) standoff goal
    "stuck": False,  # set by a navigator that cannot move, cleared by Recover
    "explored": False,  # no reachable frontier left
    "arrived": False,  # the standoff was confirmed
    "failure_reason": None,
    "path": None,  # N x 2 current path, for plotting
    "recoveries": 0,
    "coverage": None,  # behaviors.frontiers.CameraCoverage: surfaces the camera has seen
    "goal_view": None,  # (x, y, yaw) current inspection viewpoint
    "last_image_stamp": -1.0,  # capture time of the latest image processed
    "sensor_age": None,  # {"lidar", "odometry", "camera"}: s of robot clock since each sensor's latest reading
    # what the tree noticed of faulty sensors, for a reason that names them (faults_noticed): per sensor
    # (times it went stale, s it was stale in all), from Sensors_Fresh?; input counts from Sensors_To_BB
    "stale_episodes": {},
    "input_faults": {},
}


def init_blackboard() -> None:
    """Reset the global blackboard to the mission's initial values."""
    py_trees.blackboard.Blackboard.clear()
    for k, v in BB_DEFAULTS.items():
        py_trees.blackboard.Blackboard.set("/" + k, type(v)(v) if isinstance(v, list | dict) else v)


class _Node(py_trees.behaviour.Behaviour):
    """A behaviour with blackboard access to the given keys and the robot handle."""

    READ: tuple[str, ...] = ()
    WRITE: tuple[str, ...] = ()

    def __init__(self, name: str):
        super().__init__(name)
        self.bb = self.attach_blackboard_client(name=name)
        for k in self.READ:
            self.bb.register_key(key=k, access=Access.READ)
        for k in self.WRITE:
            self.bb.register_key(key=k, access=Access.WRITE)
        self.robot = None

    def setup(self, **kwargs) -> None:
        self.robot = kwargs.get("robot", self.robot)

    def now(self) -> float:
        return float(self.robot.now())


# --- sensors -> blackboard --------------------------------------------------------------------------------------
class SensorsToBlackboard(_Node):
    """Polls the robot, feeds odometry and scans to SLAM (which updates the map), writes pose, scan, images, and
    how old each sensor's latest reading is (``sensor_age``: since its capture; since the first poll before any),
    so that a sensor gone quiet is seen as stale instead of its last reading being taken for the present.

    Scans and images are placed by the odometry at their time, so one taken after the latest odometry waits for
    the next (it would be placed at a stale pose), and one taken inside a gap of the odometry longer than
    ``max_odometry_gap`` (an odometry outage) is dropped: no pose can be interpolated for it (counted in
    ``dropped``). Every scan passes the speckle filter first (:mod:`perception.scan_filter`: short returns that no
    neighbouring beam confirms are dropped, counted in ``speckles``), so that neither the SLAM, the grid nor the
    obstacle stop sees them."""

    WRITE = ("t", "pose", "scan_points", "grid", "new_images", "sensor_age", "input_faults")

    def __init__(
        self, name: str, max_odometry_gap: float = 0.25, scan_filter: ScanFilterConfig | None = None
    ):
        super().__init__(name)
        self.max_odometry_gap = float(max_odometry_gap)
        self.scan_filter = scan_filter or ScanFilterConfig()
        self.dropped = 0  # scans and images inside odometry gaps
        self.speckles = 0  # lidar returns dropped by the speckle filter

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", getattr(self, "slam", None))
        self.last: dict[str, float | None] = {"lidar": None, "odometry": None, "camera": None}
        self._t0: float | None = None
        self._held: list = []  # (time, reading) taken after the latest odometry
        self._gaps: list[tuple[float, float]] = []  # odometry gaps longer than max_odometry_gap

    def _ages(self, batch, now: float) -> dict[str, float]:
        self._t0 = now if self._t0 is None else self._t0
        prev = self.last["odometry"]
        for o in batch.odometry:
            if prev is not None and o.t - prev > self.max_odometry_gap:
                self._gaps = [*self._gaps[-7:], (prev, o.t)]
            prev = o.t
        for name, times in (
            ("lidar", [r.t for r in batch.scans]),
            ("odometry", [r.t for r in batch.odometry]),
            ("camera", [r.stamp for r in batch.images if hasattr(r, "stamp")]),
        ):
            if times:
                self.last[name] = max(max(times), self.last[name] or -np.inf)
        return {k: now - (v if v is not None else self._t0) for k, v in self.last.items()}

    def _placeable(self, batch) -> tuple[list, list]:
        """The scans and images that odometry covers (the later ones held, those in a gap dropped)."""
        horizon = self.last["odometry"]
        if horizon is None:  # no odometry yet: scans cannot be placed; images wait in Detect_ArUco
            return [], list(batch.images)
        new = [(r.t, r) for r in batch.scans] + [(getattr(r, "stamp", horizon), r) for r in batch.images]
        ready, pending, self._held = [], self._held, []
        for t, r in pending + new:
            if t > horizon + 1e-9:
                self._held.append((t, r))
            elif any(a < t < b for a, b in self._gaps):
                self.dropped += 1
            else:
                ready.append(r)
        del self._held[:-64]
        scans = [r for r in ready if isinstance(r, LidarScan)]
        return scans, [r for r in ready if not isinstance(r, LidarScan)]

    def update(self) -> Status:
        batch = self.robot.poll()
        self.bb.sensor_age = self._ages(batch, self.now())
        scans, images = self._placeable(batch)
        # merge odometry and scans in time order so every scan has odometry up to its time
        events = [(o.t, 0, o) for o in batch.odometry] + [(s.t, 1, s) for s in scans]
        for _, kind, r in sorted(events, key=lambda e: (e[0], e[1])):
            if kind == 0:
                self.slam.add_odometry(r.t, (r.x, r.y, r.yaw))
            elif self.slam.T_map_odom is not None:
                ranges = np.array(r.ranges, dtype=np.float64)
                drop = speckles(r.angles, ranges, self.scan_filter)
                if drop.any():
                    ranges[drop] = np.nan
                    self.speckles += int(drop.sum())
                self.slam.process_scan(r.t, r.angles, ranges, r.range_max, r.T_base_lidar, r.range_min)
                self.bb.scan_points = self.slam.scan_points_base(
                    r.angles, ranges, r.range_max, r.T_base_lidar
                )
        self.bb.t = self.now()
        if self.slam.T_map_odom is not None:
            self.bb.pose = self.slam.pose
        self.bb.grid = self.slam.grid
        self.bb.new_images = images
        self.bb.input_faults = {
            "speckles": self.speckles,
            "odometry_gaps": self.dropped,
            "slip": int(getattr(self.slam, "slip_matches", 0) + getattr(self.slam, "slip_recoveries", 0)),
        }
        self.feedback_message = f"{len(scans)} scans, {len(images)} images"
        return Status.RUNNING


# --- Detect_ArUco -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DetectionConfig:
    # m, farther detections are not used (pose error grows with d^2; the 1/d^2 weights favour the close ones)
    max_distance: float = 4.0
    max_reprojection_error: float = 2.0  # px
    # detections before the marker counts as known: one, so that a glimpse (a 1.7 Hz camera passing by) starts
    # the approach, whose closer views then refine the estimate
    min_detections: int = 1
    outlier_distance: float = 0.15  # m from the median: rejected
    # deg between the marker's normal and its line of sight beyond which a detection is not used: seen that
    # obliquely (a 17 cm marker 6 px wide at 3.5 m) the planar pose ambiguity is unresolved, and the mirrored pose
    # (its normal reflected about the line of sight, by as much as twice the angle) fits as well; in an office
    # world 14 of 16 views at 75-79 deg put the normal 150 deg off and the standoff goal behind the marker's box
    max_view_angle: float = 60.0

    def __post_init__(self):
        if not (np.isfinite(self.max_view_angle) and 0 < self.max_view_angle <= 90):
            raise ValueError(
                f"tree.detection.max_view_angle must be in (0, 90] degrees, got {self.max_view_angle!r}"
            )


class MarkerObservation(NamedTuple):
    t: float
    position: np.ndarray  # world (x, y, z) of the marker centre
    normal: np.ndarray  # world unit (x, y) of the marker's outward normal
    distance: float  # camera to marker (m)


class MarkerEstimate(NamedTuple):
    position: np.ndarray  # world (x, y, z)
    normal: np.ndarray  # unit (x, y)
    n: int  # observations used
    first_seen: float
    last_seen: float


@dataclass
class MarkerEstimator:
    """Weighted average of world-frame observations (weight 1/d^2), median-based outlier rejection."""

    config: DetectionConfig = field(default_factory=DetectionConfig)
    observations: list = field(default_factory=list)

    def add(self, obs: MarkerObservation) -> None:
        self.observations.append(obs)

    def estimate(self) -> MarkerEstimate | None:
        if len(self.observations) < self.config.min_detections:
            return None
        P = np.array([o.position for o in self.observations])
        N = np.array([o.normal for o in self.observations])
        d = np.array([o.distance for o in self.observations])
        ok = np.ones(len(P), dtype=bool)
        if len(P) >= 3:  # a median needs three to reject anything
            med = np.median(P, axis=0)
            ok = np.linalg.norm(P - med, axis=1) <= self.config.outlier_distance
        if ok.sum() < self.config.min_detections:
            return None
        w = 1.0 / np.maximum(d[ok], 0.3) ** 2
        pos = (P[ok] * w[:, None]).sum(0) / w.sum()
        nrm = (N[ok] * w[:, None]).sum(0)
        nrm = nrm / max(np.linalg.norm(nrm), 1e-9)
        ts = [o.t for o in self.observations]
        return MarkerEstimate(pos, nrm, int(ok.sum()), min(ts), max(ts))


def _gray(rgb: np.ndarray) -> np.ndarray:
    """The gray image of an RGB camera image (the detectors take gray; their 3-channel input is BGR)."""
    img = np.asarray(rgb)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return img


class DetectAruco(_Node):
    """Runs the detector on every new image; target detections become world-frame observations."""

    READ = ("new_images",)
    WRITE = ("marker", "marker_glimpse")

    def __init__(self, name: str, target_id: int, config: DetectionConfig | None = None):
        super().__init__(name)
        self.target_id = int(target_id)
        self.config = config or DetectionConfig()
        self.estimator = MarkerEstimator(self.config)
        self.frames: list = []  # (image, detections) of frames with the target, for overlays
        self.max_frames = 24  # the first half kept, the second half a rolling window of the latest
        self.n_target_frames = 0
        self.n_images = 0
        self.others: dict[int, int] = {}  # detections of other ids (distractors), never observations
        self.oblique = 0  # target detections seen too obliquely to use (DetectionConfig.max_view_angle)
        self.detector = None
        self.detector_factory = None
        self.slam = None
        self._pending: list = []  # (image, detection) of the target awaiting a SLAM pose
        self.max_pending = 16

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", self.slam)
        self.detector = kwargs.get("detector", self.detector)
        self.detector_factory = kwargs.get("detector_factory", self.detector_factory)

    def update(self) -> Status:
        for img in self.bb.new_images:
            self.n_images += 1
            if self.detector is None:
                self.detector = self.detector_factory(img)
            dets = self.detector.detect(_gray(img.rgb), t=img.stamp)
            mine = [d for d in dets if int(d.id) == self.target_id]
            for d in dets:
                if int(d.id) != self.target_id:
                    self.others[int(d.id)] = self.others.get(int(d.id), 0) + 1
            if mine:
                self._keep_frame(img, dets)
            self._pending.extend((img, det) for det in mine)
        if self.slam.T_map_odom is not None:  # world-frame observations need the SLAM pose at the stamp
            for img, det in self._pending:
                obs = self._observe(img, det)
                if obs is not None:
                    self.estimator.add(obs)
            self._pending.clear()
        else:  # no odometry yet: keep the latest detections until it arrives
            del self._pending[: -self.max_pending]
        est = self.estimator.estimate()
        if est is not None:
            self.bb.marker = est
            self.feedback_message = f"marker {self.target_id} at {np.round(est.position, 3)} ({est.n} obs)"
        return Status.RUNNING

    def _keep_frame(self, img, dets) -> None:
        self.n_target_frames += 1
        half = self.max_frames // 2
        if len(self.frames) < self.max_frames:
            self.frames.append((img, dets))
        else:
            self.frames[half:] = self.frames[half + 1 :] + [(img, dets)]

    def _observe(self, img, det) -> MarkerObservation | None:
        if det.T_cam_marker is None:
            return None
        T_cam_marker = np.asarray(det.T_cam_marker, dtype=np.float64)
        dist = float(np.linalg.norm(T_cam_marker[:3, 3]))
        err = float(getattr(det, "reprojection_error", 0.0) or 0.0)
        if dist > self.config.max_distance or err > self.config.max_reprojection_error:
            return None
        # the angle between the marker's normal and the line of sight (from the marker to the camera)
        cos_view = -float(T_cam_marker[:3, 2] @ T_cam_marker[:3, 3]) / max(dist, 1e-9)
        T_world_cam = se3_from_se2(self.slam.pose_at(img.stamp)) @ np.asarray(img.T_base_cam)
        T_world_marker = T_world_cam @ T_cam_marker
        if cos_view < np.cos(np.radians(self.config.max_view_angle)):
            # its position holds (the ambiguity is in the tilt): Inspect_Glimpse goes to look at it squarely
            self.oblique += 1
            self.bb.marker_glimpse = np.array([*T_world_marker[:2, 3], *T_world_cam[:2, 3]])
            return None
        n = T_world_marker[:2, 2]
        if np.linalg.norm(n) < 0.5:  # marker lying flat: no usable facing direction
            return None
        return MarkerObservation(float(img.stamp), T_world_marker[:3, 3].copy(), n / np.linalg.norm(n), dist)


# --- task conditions and actions ----------------------------------------------------------------------------------
class MarkerKnown(_Node):
    READ = ("marker",)

    def update(self) -> Status:
        return Status.SUCCESS if self.bb.marker is not None else Status.FAILURE


class ComputeStandoffGoal(_Node):
    """Goal = marker position + standoff along its normal, facing the marker."""

    READ = ("marker",)
    WRITE = ("goal",)

    def __init__(self, name: str, standoff: float = 0.5):
        super().__init__(name)
        self.standoff = float(standoff)  # m, default 0.5 m in front of the marker

    def update(self) -> Status:
        m = self.bb.marker
        if m is None:
            return Status.FAILURE
        p = np.asarray(m.position[:2]) + self.standoff * np.asarray(m.normal)
        self.bb.goal = np.array([p[0], p[1], np.arctan2(-m.normal[1], -m.normal[0])])
        return Status.SUCCESS


@dataclass(frozen=True)
class StaleConfig:
    """When a sensor's latest reading is too old to be taken for the present (s of robot clock since capture)."""

    lidar_after: float = 0.5  # s (5 scan periods): the robot stops until scans come again
    odometry_after: float = 0.5  # s (25 odometry periods): the robot stops until odometry comes again
    camera_after: float = 3.0  # s (the real-robot camera: 1.7 Hz, 0.6 s latency): confirming waits for it
    timeout: float = (
        10.0  # s: lidar or odometry stale this long ends the mission, its reason naming the sensor
    )
    # s: the camera stale this long ends it. Longer: the robot drives safely on lidar and odometry without it
    # (exploration goes on, detection waits), and a 1.7 Hz camera losing a burst of frames is silent for seconds
    camera_timeout: float = 30.0

    def __post_init__(self):
        for name in ("lidar_after", "odometry_after", "camera_after", "timeout", "camera_timeout"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"tree.stale.{name} must be a positive number of seconds, got {v!r}")


def stale_sensors(ages: dict | None, cfg: StaleConfig, which=("lidar", "odometry")) -> dict[str, float]:
    """The sensors among ``which`` whose latest reading is older than their limit, with its age."""
    if not ages:
        return {}
    limits = {"lidar": cfg.lidar_after, "odometry": cfg.odometry_after, "camera": cfg.camera_after}
    return {k: float(ages[k]) for k in which if k in ages and ages[k] > limits[k]}


class SensorsFresh(_Node):
    """Guards the task: SUCCESS while lidar and odometry are fresh; RUNNING with the robot stopped while one is
    stale (the task behind it is stopped and starts afresh when the data comes back); FAILURE, with the reason
    naming the sensor, once lidar or odometry has been stale for ``timeout`` or the camera for
    ``camera_timeout``."""

    READ = ("sensor_age",)
    WRITE = ("failure_reason", "stale_episodes")

    def __init__(self, name: str, config: StaleConfig | None = None):
        super().__init__(name)
        self.config = config or StaleConfig()
        self.pauses = 0  # times the task was stopped for stale data
        self._paused = False
        #: per sensor: [times it went stale (past its ``*_after`` limit), s of robot clock it was stale in all]
        self.episodes: dict[str, list] = {}
        self._stale_before: set[str] = set()
        self._t_last: float | None = None

    def _count(self, ages) -> None:
        """Each sensor's stale episodes and time, over the ticks (the camera's too: it does not pause the task)."""
        now = self.now()
        dt = 0.0 if self._t_last is None else max(now - self._t_last, 0.0)
        self._t_last = now
        stale = set(stale_sensors(ages, self.config, ("lidar", "odometry", "camera")))
        for k in stale:
            e = self.episodes.setdefault(k, [0, 0.0])
            e[0] += k not in self._stale_before
            e[1] += dt if k in self._stale_before else 0.0
        self._stale_before = stale
        self.bb.stale_episodes = {k: (n, round(s, 1)) for k, (n, s) in self.episodes.items()}

    def update(self) -> Status:
        ages = self.bb.sensor_age
        c = self.config
        self._count(ages)
        limit_key = {k: "camera_timeout" if k == "camera" else "timeout" for k in ages or {}}
        over = {k: a for k, a in (ages or {}).items() if a > getattr(c, limit_key[k])}
        if over:
            name, age = max(over.items(), key=lambda kv: kv[1])
            key, lim = limit_key[name], getattr(c, limit_key[name])
            self.robot.stop()
            self.bb.failure_reason = f"{name} stale for {age:.1f} s (tree.stale.{key} {lim:g} s)"
            self.feedback_message = self.bb.failure_reason
            return Status.FAILURE
        stale = stale_sensors(ages, c)
        if stale:
            self.robot.stop()
            self.pauses += not self._paused
            self._paused = True
            self.feedback_message = "waiting: " + ", ".join(
                f"{k} stale for {a:.1f} s" for k, a in stale.items()
            )
            return Status.RUNNING
        self._paused = False
        self.feedback_message = "sensors fresh"
        return Status.SUCCESS


class Confirm(_Node):
    """Stand still at the goal until fresh detections refined the estimate; SUCCESS when still at the goal.
    The settle time and the timeout count only while the camera is fresh (a stale camera confirms nothing)."""

    READ = ("goal", "pose", "marker", "sensor_age")
    WRITE = ("arrived",)

    def __init__(
        self,
        name: str,
        settle: float = 1.0,
        fresh: int = 2,
        timeout: float = 10.0,
        tolerance: float = 0.08,
        heading_tolerance: float = np.radians(8.0),
        stale: StaleConfig | None = None,
    ):
        super().__init__(name)
        self.settle, self.fresh, self.timeout = settle, fresh, timeout
        self.tolerance, self.heading_tolerance = tolerance, heading_tolerance
        self.stale = stale or StaleConfig()
        self._t0, self._n0, self._t_last = 0.0, 0, 0.0

    def initialise(self) -> None:
        self._t0 = self._t_last = self.now()
        m = self.bb.marker
        self._n0 = m.n if m is not None else 0

    def update(self) -> Status:
        self.robot.stop()
        goal, pose, m = self.bb.goal, self.bb.pose, self.bb.marker
        if goal is None or pose is None:
            return Status.FAILURE
        now, last = self.now(), self._t_last
        self._t_last = now
        camera = stale_sensors(self.bb.sensor_age, self.stale, ("camera",))
        if camera:  # the time without images does not count towards settling or the timeout
            self._t0 += now - last
            self.feedback_message = f"waiting: camera stale for {camera['camera']:.1f} s"
            return Status.RUNNING
        off = np.hypot(pose[0] - goal[0], pose[1] - goal[1])
        if off > self.tolerance or abs(wrap(goal[2] - pose[2])) > self.heading_tolerance:
            self.feedback_message = f"{off:.3f} m off the goal"
            return Status.RUNNING
        dt = self.now() - self._t0
        fresh = (m.n if m is not None else 0) - self._n0
        if dt >= self.settle and (fresh >= self.fresh or dt >= self.timeout):
            self.bb.arrived = True
            self.feedback_message = f"confirmed ({fresh} fresh detections)"
            return Status.SUCCESS
        self.feedback_message = f"confirming ({fresh} fresh detections)"
        return Status.RUNNING


class CameraCoverageUpdate(_Node):
    """Marks the surfaces each new camera image looked at (from the SLAM pose at the capture stamp)."""

    READ = ("new_images", "grid")
    WRITE = ("coverage", "last_image_stamp")

    def __init__(self, name: str, config: CoverageConfig | None = None):
        super().__init__(name)
        self.config = config or CoverageConfig()
        self.coverage = None
        self.slam = None
        self._last_stamp = -1.0

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self.slam = kwargs.get("slam", self.slam)

    def update(self) -> Status:
        grid, images = self.bb.grid, self.bb.new_images
        if grid is None or not images or self.slam is None or self.slam.T_map_odom is None:
            return Status.RUNNING
        if self.coverage is None:
            self.coverage = CameraCoverage(grid.logodds.shape, self.config)
            self.bb.coverage = self.coverage
        occ, free = grid.occupied(), grid.free()
        for img in images:
            T_world_cam = se3_from_se2(self.slam.pose_at(img.stamp)) @ np.asarray(img.T_base_cam)
            z = T_world_cam[:3, 2]  # optical axis
            width = np.asarray(img.rgb).shape[1]
            hfov = 2.0 * np.arctan(0.5 * width / float(np.asarray(img.K)[0, 0]))
            rc = (T_world_cam[:2, 3] - np.asarray(grid.origin)) / grid.resolution - 0.5
            self.coverage.mark(
                occ, free, (rc[1], rc[0]), float(np.arctan2(z[1], z[0])), hfov, grid.resolution
            )
            self._last_stamp = max(self._last_stamp, float(img.stamp))
        self.bb.last_image_stamp = self._last_stamp
        self.feedback_message = f"{int(self.coverage.viewed.sum())} surface cells seen"
        return Status.RUNNING


# --- sim-clock timeout ------------------------------------------------------------------------------------------
def faults_noticed(stale_episodes: dict | None, input_faults: dict | None) -> str:
    """What the tree noticed of faulty sensors during the run, in words ("camera stale 3x for 21.0 s, lidar
    stale 1x for 4.2 s, wheel slip in 12 scan matches"); empty when it noticed nothing. Built only from the
    tree's own counters (``stale_episodes`` from Sensors_Fresh?, ``input_faults`` from Sensors_To_BB), never from
    the simulator's fault log."""
    parts = [
        f"{k} stale {n}x for {s:.1f} s"
        for k in ("camera", "lidar", "odometry")
        if (n := (stale_episodes or {}).get(k, (0, 0.0))[0]) > 0
        for s in [stale_episodes[k][1]]
    ]
    inputs = input_faults or {}
    if inputs.get("odometry_gaps"):
        parts.append(f"{inputs['odometry_gaps']} scans / images dropped in odometry gaps")
    if inputs.get("slip"):
        parts.append(f"wheel slip in {inputs['slip']} scan matches")
    if inputs.get("speckles"):
        parts.append(f"{inputs['speckles']} lone lidar returns dropped")
    return ", ".join(parts)


class SimTimeout(py_trees.decorators.Decorator):
    """FAILURE (and the child stopped) once the child ran longer than ``duration`` seconds of robot clock; the
    reason says what the tree noticed of faulty sensors meanwhile (:func:`faults_noticed`)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration: float):
        super().__init__(name=name, child=child)
        self.duration = float(duration)
        self.robot = None
        self.finish_time = np.inf
        self.bb = self.attach_blackboard_client(name=name)
        self.bb.register_key(key="failure_reason", access=Access.WRITE)
        for k in ("stale_episodes", "input_faults"):
            self.bb.register_key(key=k, access=Access.READ)

    def setup(self, **kwargs) -> None:
        self.robot = kwargs.get("robot", self.robot)

    def initialise(self) -> None:
        self.finish_time = self.robot.now() + self.duration

    def update(self) -> Status:
        now = self.robot.now()
        if self.decorated.status == Status.RUNNING and now > self.finish_time:
            self.decorated.stop(Status.INVALID)
            noticed = faults_noticed(
                self.bb.get("stale_episodes") if self.bb.exists("stale_episodes") else None,
                self.bb.get("input_faults") if self.bb.exists("input_faults") else None,
            )
            self.bb.failure_reason = f"time budget of {self.duration:g} s sim time exhausted" + (
                f"; noticed: {noticed}" if noticed else ""
            )
            self.feedback_message = "timed out"
            return Status.FAILURE
        self.feedback_message = f"{max(self.finish_time - now, 0.0):.1f} s left"
        return self.decorated.status
