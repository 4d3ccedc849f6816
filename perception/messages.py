"""The robot's sensors and perception as ROS 2 messages, and the sinks that deliver them.

Messages are plain dicts with the fields of the ROS 2 Jazzy types (definitions as ``ros2msg`` text in
:mod:`perception.message_definitions`; no ROS installation needed). A :class:`MessageSink` turns readings,
detections, maps and the tree into topic messages (:data:`TOPICS`); :class:`McapRecorder` writes them into an MCAP
file with CDR encoding (opens in Foxglove), the ROS 2 bridge publishes the same dicts (:mod:`perception.ros.msgs`
converts them), so a recording and the live graph agree in topics, types and contents.

Times are sim time: ``header.stamp`` is the capture time of a reading, an MCAP message's log time its delivery
time (both seconds from the start of the run, as nanoseconds).
"""

from __future__ import annotations

import array
import math
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.errors import PerceptionError
from perception.message_definitions import message_types, schema_text
from perception.readings import SensorBatch

__all__ = [
    "McapRecorder",
    "MessageSink",
    "Fanout",
    "TOPICS",
    "Frames",
    "OdometryNoise",
    "schema_text",
    "message_types",
]


class RecordingError(PerceptionError):
    """A recording cannot be written (bad path, unknown topic, closed recorder)."""


# ------------------------------------------------------------------------------------------------ topics
#: Topics of the bridge and of recordings, with their message types.
TOPICS: dict[str, str] = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/aruco/poses": "geometry_msgs/msg/PoseArray",
    "/aruco/markers": "visualization_msgs/msg/MarkerArray",
    "/mission/tree": "std_msgs/msg/String",
    "/camera/events": "sensor_msgs/msg/Image",
    "/event_camera/events": "event_camera_msgs/msg/EventPacket",  # the events themselves (bags only)
    "/tracker/features": "visualization_msgs/msg/ImageMarker",
    "/cmd_vel": "geometry_msgs/msg/Twist",
}


@dataclass(frozen=True)
class Frames:
    """TF frame ids (REP 105 names; the camera frame is the optical one, x right, y down, z forward)."""

    map: str = "map"
    odom: str = "odom"
    base: str = "base_link"
    camera: str = "camera_optical_frame"
    lidar: str = "laser"
    events: str = "davis_optical_frame"  # the event camera (a DAVIS240 in the simulator), its own mount


# ------------------------------------------------------------------------------------------------ contents
def _typed_array(typecode: str, values: np.ndarray) -> array.array:
    """A numeric array as ``array.array`` (both the CDR encoder and rclpy take it without a per-element check)."""
    out = array.array(typecode)
    out.frombytes(np.ascontiguousarray(values).reshape(-1).tobytes())
    return out


def stamp(t: float) -> dict:
    """builtin_interfaces/Time of ``t`` seconds."""
    ns = int(round(float(t) * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header(t: float, frame_id: str) -> dict:
    return {"stamp": stamp(t), "frame_id": frame_id}


def quaternion(R: np.ndarray) -> dict:
    """geometry_msgs/Quaternion of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=np.float64)[:3, :3]).as_quat()
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}


def yaw_quaternion(yaw: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def pose(T: np.ndarray) -> dict:
    """geometry_msgs/Pose of a 4 x 4 transform."""
    T = np.asarray(T, dtype=np.float64)
    p = T[:3, 3]
    return {"position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}, "orientation": quaternion(T)}


def transform(T: np.ndarray, t: float, parent: str, child: str) -> dict:
    """geometry_msgs/TransformStamped: ``T`` maps child coordinates to the parent frame."""
    p = pose(T)
    return {
        "header": header(t, parent),
        "child_frame_id": child,
        "transform": {"translation": p["position"], "rotation": p["orientation"]},
    }


def se2_transform(x: float, y: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T


def clock_msg(t: float) -> dict:
    return {"clock": stamp(t)}


def image_msg(image: np.ndarray, t: float, frame_id: str) -> dict:
    """sensor_msgs/Image of an H x W x 3 RGB (``rgb8``) or H x W gray (``mono8``) uint8 image."""
    img = np.ascontiguousarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise RecordingError(f"image_msg: expected H x W or H x W x 3 uint8, got {img.dtype} {img.shape}")
    h, w = img.shape[:2]
    ch = 1 if img.ndim == 2 else 3
    return {
        "header": header(t, frame_id),
        "height": h,
        "width": w,
        "encoding": "mono8" if ch == 1 else "rgb8",
        "is_bigendian": 0,
        "step": w * ch,
        "data": img.tobytes(),
    }


def distortion_model(dist: np.ndarray) -> tuple[str, np.ndarray]:
    """The ROS distortion model name (sensor_msgs/distortion_models.hpp) of OpenCV coefficients, and the
    coefficients to write with it (see :func:`camera_info_msg`)."""
    d = np.asarray(dist, dtype=np.float64).reshape(-1)
    if d.size in (0, 4):
        return "plumb_bob", np.concatenate([d, np.zeros(5 - d.size)])
    if d.size == 5:
        return "plumb_bob", d
    if d.size == 8:
        return "rational_polynomial", d
    if d.size in (12, 14):
        if np.any(d[8:] != 0):
            raise RecordingError(
                f"camera_info: {d.size} distortion coefficients with non-zero thin-prism/tilt terms "
                f"{d[8:].tolist()} have no ROS distortion model (plumb_bob: 5, rational_polynomial: 8)"
            )
        return "rational_polynomial", d[:8]
    raise RecordingError(
        f"camera_info: expected 0, 4, 5, 8, 12 or 14 distortion coefficients (OpenCV), got {d.size}"
    )


def camera_info_msg(
    K: np.ndarray, dist: np.ndarray, width: int, height: int, t: float, frame_id: str
) -> dict:
    """sensor_msgs/CameraInfo of OpenCV intrinsics: ``plumb_bob`` for 4 or 5 coefficients (k1 k2 p1 p2 [k3]),
    ``rational_polynomial`` for 8 (+ k4 k5 k6). OpenCV's 12 and 14 (thin prism, tilt) have no ROS model: they are
    written as the 8 of ``rational_polynomial`` when the extra ones are zero and refused otherwise."""
    K = np.asarray(K, dtype=np.float64)
    d = np.asarray(dist, dtype=np.float64).reshape(-1)
    model, d = distortion_model(d)
    P = np.zeros((3, 4))
    P[:, :3] = K
    return {
        "header": header(t, frame_id),
        "height": int(height),
        "width": int(width),
        "distortion_model": model,
        "d": d.tolist(),
        "k": K.reshape(-1).tolist(),
        "r": np.eye(3).reshape(-1).tolist(),
        "p": P.reshape(-1).tolist(),
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def scan_msg(scan, frame_id: str, scan_time: float | None = None) -> dict:
    """sensor_msgs/LaserScan of a reading with ``t, angles, ranges, range_min, range_max`` (evenly spaced).

    ``scan_time``: s between scans (default: the reading's ``scan_time``, 0 when it has none, i.e. unknown);
    ``time_increment``: s between beams of a lidar that turns once per scan, ``scan_time * angle_increment /
    2 pi`` (the simulator casts all beams at the stamp; see docs/ros.md)."""
    a = np.asarray(scan.angles, dtype=np.float64)
    inc = float(a[1] - a[0]) if a.size > 1 else 0.0
    period = float(getattr(scan, "scan_time", 0.0) if scan_time is None else scan_time)
    return {
        "header": header(scan.t, frame_id),
        "angle_min": float(a[0]) if a.size else 0.0,
        "angle_max": float(a[-1]) if a.size else 0.0,
        "angle_increment": inc,
        "time_increment": period * abs(inc) / (2 * math.pi),
        "scan_time": period,
        "range_min": float(scan.range_min),
        "range_max": float(scan.range_max),
        "ranges": _typed_array("f", np.asarray(scan.ranges, dtype=np.float32)),
        "intensities": [],
    }


#: Variance of what wheel odometry does not measure (z, roll, pitch and their rates): large, not zero, as
#: robot_localization asks; filters in 2-D mode ignore it.
UNOBSERVED = 1e6


@dataclass(frozen=True)
class OdometryNoise:
    """The wheel-odometry noise model behind the covariances of ``/odom``: at every update (``1 / rate_hz``) each
    wheel's travel has Gaussian slip (``slip_std`` x the travel) and the encoder's quantisation (one tick,
    ``2 pi r / ticks_per_rev``, rounded at both ends of the update: variance ``q**2 / 6``). Defaults: the
    simulator's Kobuki (``sim.sensors.OdometryConfig``, ``sim.robot.RobotConfig``; a test keeps them equal)."""

    rate_hz: float = 50.0
    ticks_per_rev: float = 2578.33
    slip_std: float = 0.01
    wheel_radius: float = 0.035  # m
    wheel_separation: float = 0.23  # m

    def increment_covariance(self, v: float, w: float, quantisation: bool = True) -> np.ndarray:
        """2 x 2 covariance of one update's travel (m) and turn (rad) at speeds ``v``, ``w``: the two wheels'
        independent errors through ``travel = (r + l) / 2``, ``turn = (r - l) / separation``."""
        dt, half = 1.0 / self.rate_hz, self.wheel_separation / 2
        q = 2 * math.pi * self.wheel_radius / self.ticks_per_rev
        var = [
            (self.slip_std * (v + s * w * half) * dt) ** 2 + (q * q / 6 if quantisation else 0.0)
            for s in (1, -1)
        ]
        J = np.array([[0.5, 0.5], [1 / self.wheel_separation, -1 / self.wheel_separation]])  # (right, left)
        return J @ np.diag(var) @ J.T

    def twist_covariance(self, v: float, w: float) -> list[float]:
        """6 x 6 row-major twist covariance: ``v`` and ``w`` from one update's wheel travel; no sideways motion
        (lateral slip is not in the model: ``vy`` gets ``v``'s variance, so the matrix stays positive definite);
        the rest unobserved."""
        C = self.increment_covariance(v, w) * self.rate_hz**2
        out = np.diag([C[0, 0], C[0, 0], UNOBSERVED, UNOBSERVED, UNOBSERVED, C[1, 1]])
        out[0, 5] = out[5, 0] = C[0, 1]
        return out.reshape(-1).tolist()


class OdometryCovariance:
    """The pose covariance of dead reckoning (x, y, yaw), propagated to first order over the odometry readings
    (one update each): slip accumulates; the encoder quantisation does not (tick counts are absolute), it adds
    one update's quantisation variance at every reading (so even the start has a non-zero covariance)."""

    def __init__(self, noise: OdometryNoise = OdometryNoise()):
        self.noise = noise
        self.P = np.zeros((3, 3))
        self._started = False

    def update(self, odom) -> list[float]:
        """The 6 x 6 row-major pose covariance after reading ``odom`` (``v``, ``w``, ``yaw``)."""
        if self._started:
            dt = 1.0 / self.noise.rate_hz
            v, w = float(odom.v), float(odom.w)
            ds, yaw = v * dt, float(odom.yaw) - float(odom.w) * dt / 2
            c, s = math.cos(yaw), math.sin(yaw)
            F = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
            G = np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])
            Q = self.noise.increment_covariance(v, w, quantisation=False)
            self.P = F @ self.P @ F.T + G @ Q @ G.T
        self._started = True
        ds, dth = np.diag(self.noise.increment_covariance(0.0, 0.0))
        return pose_covariance(self.P + np.diag([ds, ds, dth]))


def pose_covariance(P: np.ndarray) -> list[float]:
    """6 x 6 row-major pose covariance of a planar (x, y, yaw) covariance; z, roll and pitch unobserved."""
    out = np.diag([0.0, 0.0, UNOBSERVED, UNOBSERVED, UNOBSERVED, 0.0])
    idx = np.array([0, 1, 5])
    out[np.ix_(idx, idx)] = P
    return out.reshape(-1).tolist()


def odom_msg(
    odom,
    frames: Frames = Frames(),
    noise: OdometryNoise = OdometryNoise(),
    covariance: list[float] | None = None,
) -> dict:
    """nav_msgs/Odometry of a reading with ``t, x, y, yaw, v, w`` (pose in the odom frame, twist in the base).

    Covariances from ``noise``: the twist's of one update; the pose's ``covariance`` (6 x 6 row-major, as
    :class:`OdometryCovariance` propagates it; default: one update's, for a reading on its own)."""
    if covariance is None:
        C = noise.increment_covariance(float(odom.v), float(odom.w))
        P = np.array([[C[0, 0], 0.0, 0.0], [0.0, C[0, 0], 0.0], [0.0, 0.0, C[1, 1]]])
        covariance = pose_covariance(P)
    return {
        "header": header(odom.t, frames.odom),
        "child_frame_id": frames.base,
        "pose": {
            "pose": {
                "position": {"x": float(odom.x), "y": float(odom.y), "z": 0.0},
                "orientation": yaw_quaternion(float(odom.yaw)),
            },
            "covariance": list(covariance),
        },
        "twist": {
            "twist": {
                "linear": {"x": float(odom.v), "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": float(odom.w)},
            },
            "covariance": noise.twist_covariance(float(odom.v), float(odom.w)),
        },
    }


def tf_msg(transforms: Iterable[dict]) -> dict:
    return {"transforms": list(transforms)}


def map_msg(grid, t: float, frame_id: str) -> dict:
    """nav_msgs/OccupancyGrid of a :class:`perception.mapping.OccupancyGrid` (-1 unknown, 0 free, 100 occupied;
    row-major from the cell at the origin, rows along y)."""
    data = np.asarray(grid.ternary(), dtype=np.int8)
    rows, cols = data.shape
    x0, y0 = grid.origin
    return {
        "header": header(t, frame_id),
        "info": {
            "map_load_time": stamp(t),
            "resolution": float(grid.resolution),
            "width": int(cols),
            "height": int(rows),
            "origin": pose(se2_transform(float(x0), float(y0), 0.0)),
        },
        "data": _typed_array("b", data),
    }


def _posed(detections) -> list:
    """Detections with a finite pose."""
    return [d for d in detections if d.T_cam_marker is not None and np.all(np.isfinite(d.T_cam_marker))]


def pose_array_msg(detections, t: float, frame_id: str) -> dict:
    """geometry_msgs/PoseArray of the detections with a pose (``T_cam_marker``), in the camera frame."""
    return {
        "header": header(t, frame_id),
        "poses": [pose(d.T_cam_marker) for d in _posed(detections)],
    }


def marker_array_msg(detections, t: float, frame_id: str, marker_size: float, lifetime: float = 1.0) -> dict:
    """visualization_msgs/MarkerArray: a thin cube per detected marker (namespace ``aruco``, id = marker id)."""
    markers = []
    for d in _posed(detections):
        markers.append(
            {
                "header": header(t, frame_id),
                "ns": "aruco",
                "id": int(d.id),
                "type": 1,  # CUBE
                "action": 0,  # ADD
                "pose": pose(d.T_cam_marker),
                "scale": {"x": float(marker_size), "y": float(marker_size), "z": 0.005},
                "color": {"r": 0.1, "g": 0.8, "b": 0.2, "a": 0.8},
                "lifetime": stamp(lifetime),
                "frame_locked": False,
                "text": str(int(d.id)),
            }
        )
    return {"markers": markers}


def string_msg(text: str) -> dict:
    return {"data": str(text)}


def event_frame(events: np.ndarray, width: int, height: int) -> np.ndarray:
    """RGB image of events: white background, positive events blue, negative red (the usual DVS rendering)."""
    img = np.full((height, width, 3), 255, dtype=np.uint8)
    if len(events):
        pos = events["p"] > 0
        img[events["y"][pos], events["x"][pos]] = (0, 0, 255)
        img[events["y"][~pos], events["x"][~pos]] = (255, 0, 0)
    return img


def event_packet_msg(
    events: np.ndarray, width: int, height: int, t: float, frame_id: str, seq: int = 0
) -> dict:
    """event_camera_msgs/EventPacket of events (:data:`tracker.events.EVENT_DTYPE`) in EVT 3.0 (``evt3``, as
    the ros-event-camera Metavision driver publishes): sensor time in microseconds = sim time, ``time_base`` 0;
    the header stamp is the first event's time (``t`` for an empty packet). Each packet starts with the full
    time and row, so it decodes on its own (the 24-bit sensor time wraps every 16.8 s, as the sensor's)."""
    from tracker.formats.prophesee import encode_evt3

    ev = np.asarray(events)
    first, data = float(t), b""
    if ev.size:
        t_us = np.round(ev["t"] * 1e6).astype(np.int64)
        order = np.argsort(t_us, kind="stable") if np.any(np.diff(t_us) < 0) else slice(None)
        t_us, ev = t_us[order], ev[order]
        data = encode_evt3(t_us, ev["x"], ev["y"], (ev["p"] > 0).astype(np.int64))
        first = int(t_us[0]) * 1e-6
    return {
        "header": header(first, frame_id),
        "height": int(height),
        "width": int(width),
        "seq": int(seq),
        "time_base": 0,
        "encoding": "evt3",
        "is_bigendian": False,
        "events": data,
    }


def features_msg(positions: np.ndarray, t: float, frame_id: str, radius: float = 3.0) -> dict:
    """visualization_msgs/ImageMarker (POINTS) of tracked feature positions (K x 2 pixels)."""
    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    return {
        "header": header(t, frame_id),
        "ns": "tracker",
        "id": 0,
        "type": 4,  # POINTS
        "action": 0,
        "position": {"x": 0.0, "y": 0.0, "z": 0.0},
        "scale": float(radius),
        "outline_color": {"r": 0.0, "g": 0.8, "b": 0.0, "a": 1.0},
        "filled": 1,
        "fill_color": {"r": 0.0, "g": 0.8, "b": 0.0, "a": 1.0},
        "lifetime": stamp(0.0),
        "points": [{"x": float(u), "y": float(v), "z": 0.0} for u, v in pts],
        "outline_colors": [],
    }


# ------------------------------------------------------------------------------------------------ sinks
class MessageSink:
    """Turns the project's readings into topic messages; subclasses deliver them (:meth:`emit`)."""

    #: whether :meth:`write_events` also writes the events themselves (``/event_camera/events``)
    event_packets = False

    def __init__(self, frames: Frames = Frames(), odometry_noise: OdometryNoise = OdometryNoise()):
        self.frames = frames
        self.marker_size = 0.1
        self.counts: Counter[str] = Counter()
        self.odometry_noise = odometry_noise

    @property
    def odometry_noise(self) -> OdometryNoise:
        """The noise model of the odometry covariances (setting it restarts the pose covariance)."""
        return self._odom_cov.noise

    @odometry_noise.setter
    def odometry_noise(self, noise: OdometryNoise) -> None:
        self._odom_cov = OdometryCovariance(noise)

    def emit(self, topic: str, msg: dict, t: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _out(self, topic: str, msg: dict, t: float) -> None:
        self.emit(topic, msg, t)
        self.counts[topic] += 1

    def write_clock(self, t: float) -> None:
        self._out("/clock", clock_msg(t), t)

    def write_static_tf(
        self,
        T_base_cam: np.ndarray,
        T_base_lidar: np.ndarray,
        t: float = 0.0,
        T_base_events: np.ndarray | None = None,
    ) -> None:
        """The sensor mounts on the base (``T_base_events``: the event camera's, when there is one)."""
        f = self.frames
        tfs = [transform(T_base_cam, t, f.base, f.camera), transform(T_base_lidar, t, f.base, f.lidar)]
        if T_base_events is not None:
            tfs.append(transform(T_base_events, t, f.base, f.events))
        self._out("/tf_static", tf_msg(tfs), t)

    def write_camera(self, reading) -> None:
        """Image and camera info of a camera reading (stamp: capture time; delivered at ``reading.t``)."""
        rgb = np.asarray(reading.rgb)
        h, w = rgb.shape[:2]
        self._out("/camera/image_raw", image_msg(rgb, reading.stamp, self.frames.camera), reading.t)
        self._out(
            "/camera/camera_info",
            camera_info_msg(reading.K, reading.dist, w, h, reading.stamp, self.frames.camera),
            reading.t,
        )

    def write_scan(self, reading) -> None:
        self._out("/scan", scan_msg(reading, self.frames.lidar), reading.t)

    def write_odom(self, reading) -> None:
        """Odometry and the odom -> base_link transform."""
        f = self.frames
        cov = self._odom_cov.update(reading)
        self._out("/odom", odom_msg(reading, f, self._odom_cov.noise, cov), reading.t)
        T = se2_transform(reading.x, reading.y, reading.yaw)
        self._out("/tf", tf_msg([transform(T, reading.t, f.odom, f.base)]), reading.t)

    def write_map(self, grid, t: float, T_map_odom=None) -> None:
        """The occupancy grid, and the map -> odom transform when ``T_map_odom`` (x, y, yaw) is given."""
        f = self.frames
        self._out("/map", map_msg(grid, t, f.map), t)
        if T_map_odom is not None:
            x, y, yaw = (float(v) for v in T_map_odom)
            self._out("/tf", tf_msg([transform(se2_transform(x, y, yaw), t, f.map, f.odom)]), t)

    def write_aruco(self, detections, t: float, stamp_t: float | None = None) -> None:
        """Poses and markers of the detections in one image (``stamp_t``: its capture time, default ``t``)."""
        s = t if stamp_t is None else stamp_t
        dets = list(detections)
        self._out("/aruco/poses", pose_array_msg(dets, s, self.frames.camera), t)
        self._out("/aruco/markers", marker_array_msg(dets, s, self.frames.camera, self.marker_size), t)
        posed = _posed(dets)
        if posed:  # a TF frame per marker, aruco_<id> in the camera frame (as aruco_ros)
            tfs = [transform(d.T_cam_marker, s, self.frames.camera, f"aruco_{int(d.id)}") for d in posed]
            self._out("/tf", tf_msg(tfs), t)

    def write_tree(self, text: str, t: float) -> None:
        self._out("/mission/tree", string_msg(text), t)

    def write_events(self, events: np.ndarray, width: int, height: int, t: float) -> None:
        """An event frame (ON/OFF events coloured) of the event camera, in its frame; with
        :attr:`event_packets`, the events too (an EventPacket, :func:`event_packet_msg`)."""
        self._out("/camera/events", image_msg(event_frame(events, width, height), t, self.frames.events), t)
        if self.event_packets:
            topic = "/event_camera/events"
            msg = event_packet_msg(events, width, height, t, self.frames.events, self.counts[topic])
            self._out(topic, msg, t)

    def write_features(self, positions: np.ndarray, t: float) -> None:
        """Tracked feature positions (pixels of the event camera)."""
        self._out("/tracker/features", features_msg(positions, t, self.frames.events), t)

    def write_readings(self, batch: SensorBatch) -> None:
        """The readings of a batch (odometry, scans, camera images), each type in delivery order."""
        for o in batch.odometry:
            self.write_odom(o)
        for s in batch.scans:
            self.write_scan(s)
        for img in batch.images:
            self.write_camera(img)


class Fanout:
    """Calls the same ``write_*`` method on several sinks (none: a no-op)."""

    def __init__(self, sinks: list[MessageSink]):
        self.sinks = list(sinks)

    @property
    def marker_size(self) -> float:
        return self.sinks[0].marker_size if self.sinks else 0.1

    @marker_size.setter
    def marker_size(self, v: float) -> None:
        for s in self.sinks:
            s.marker_size = v

    @property
    def odometry_noise(self) -> OdometryNoise:
        return self.sinks[0].odometry_noise if self.sinks else OdometryNoise()

    @odometry_noise.setter
    def odometry_noise(self, noise: OdometryNoise) -> None:
        for s in self.sinks:
            s.odometry_noise = noise

    def __getattr__(self, name: str) -> Callable:
        if not name.startswith("write_"):
            raise AttributeError(name)

        def call(*args, **kwargs):
            for s in self.sinks:
                getattr(s, name)(*args, **kwargs)

        return call


class McapRecorder(MessageSink):
    """Writes topics of :data:`TOPICS` into an MCAP file with ROS 2 (CDR) encoding; use as a context manager or
    call :meth:`close`."""

    def __init__(self, path: str | Path, frames: Frames = Frames()):
        super().__init__(frames)
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot open for writing ({exc})") from exc
        self._writer = Writer(self._file)
        self._schemas: dict[str, object] = {}
        self._closed = False

    def emit(self, topic: str, msg: dict, t: float) -> None:
        if self._closed:
            raise RecordingError(f"{self.path}: the recorder is closed")
        name = TOPICS.get(topic)
        if name is None:
            raise RecordingError(f"unknown topic {topic!r}; known: {', '.join(TOPICS)}")
        schema = self._schemas.get(name)
        if schema is None:
            schema = self._schemas[name] = self._writer.register_msgdef(name, schema_text(name))
        ns = max(int(round(float(t) * 1e9)), 0)
        self._writer.write_message(
            topic, schema, msg, log_time=ns, publish_time=ns, sequence=self.counts[topic]
        )

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def recording_detector_factory(factory: Callable, sink: MessageSink) -> Callable:
    """Wrap a ``detector_factory(image) -> detector`` so that every ``detect(image, t)`` call also writes the
    detections to ``sink`` (``/aruco/poses`` and ``/aruco/markers``, stamped with ``t``)."""

    class _Recording:
        def __init__(self, inner):
            self._inner = inner
            size = getattr(getattr(inner, "config", None), "marker_size", None)
            if size:
                sink.marker_size = float(size)

        def __getattr__(self, name):
            return getattr(self._inner, name)

        def detect(self, image, t=None):
            dets = self._inner.detect(image, t=t)
            when = 0.0 if t is None else float(t)
            sink.write_aruco(dets, when)
            return dets

    return lambda image: _Recording(factory(image))
