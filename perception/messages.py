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

__all__ = ["McapRecorder", "MessageSink", "Fanout", "TOPICS", "Frames", "schema_text", "message_types"]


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


def scan_msg(scan, frame_id: str, scan_time: float = 0.0) -> dict:
    """sensor_msgs/LaserScan of a reading with ``t, angles, ranges, range_min, range_max`` (evenly spaced)."""
    a = np.asarray(scan.angles, dtype=np.float64)
    inc = float(a[1] - a[0]) if a.size > 1 else 0.0
    return {
        "header": header(scan.t, frame_id),
        "angle_min": float(a[0]) if a.size else 0.0,
        "angle_max": float(a[-1]) if a.size else 0.0,
        "angle_increment": inc,
        "time_increment": 0.0,
        "scan_time": float(scan_time),
        "range_min": float(scan.range_min),
        "range_max": float(scan.range_max),
        "ranges": _typed_array("f", np.asarray(scan.ranges, dtype=np.float32)),
        "intensities": [],
    }


def odom_msg(odom, frames: Frames = Frames()) -> dict:
    """nav_msgs/Odometry of a reading with ``t, x, y, yaw, v, w`` (pose in the odom frame, twist in the base)."""
    return {
        "header": header(odom.t, frames.odom),
        "child_frame_id": frames.base,
        "pose": {
            "pose": {
                "position": {"x": float(odom.x), "y": float(odom.y), "z": 0.0},
                "orientation": yaw_quaternion(float(odom.yaw)),
            },
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {
                "linear": {"x": float(odom.v), "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": float(odom.w)},
            },
            "covariance": [0.0] * 36,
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

    def __init__(self, frames: Frames = Frames()):
        self.frames = frames
        self.marker_size = 0.1
        self.counts: Counter[str] = Counter()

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
        self._out("/odom", odom_msg(reading, f), reading.t)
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

    def write_tree(self, text: str, t: float) -> None:
        self._out("/mission/tree", string_msg(text), t)

    def write_events(self, events: np.ndarray, width: int, height: int, t: float) -> None:
        """An event frame (ON/OFF events coloured) of the event camera, in its frame."""
        self._out("/camera/events", image_msg(event_frame(events, width, height), t, self.frames.events), t)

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
