"""Recordings as complete ROS 2 bags: a folder with ``metadata.yaml`` and one MCAP (or sqlite3) storage file, as
``ros2 bag record`` writes it, with the QoS each topic was offered (so ``ros2 bag play`` republishes ``/map``
and ``/tf_static`` latched) and, with the event camera, the events themselves.

Written with ``rosbags`` (Apache-2.0): its rosbag2 writer (metadata format 9, the one Jazzy's rosbag2 reads and
writes) and its Jazzy type store for every standard message, plus ``event_camera_msgs/msg/EventPacket``
registered from its ``.msg`` text (:func:`tracker.formats.rosbag.typestore`, the reader of the same bags). The
messages are the plain dicts of :mod:`perception.messages`, converted field by field with the type store's
definitions (missing fields take their ROS defaults), so a bag, an MCAP file and the live graph agree.

Offered QoS (:func:`offered_qos`): ``/map`` and ``/tf_static`` reliable, transient local, keep last 1 (latched,
as map servers and static TF broadcasters offer them); every other topic reliable, volatile, keep last 10, as
the bridge's publishers offer them. A reliable offer serves best-effort (sensor-data) subscribers too, whereas
a best-effort offer would leave reliable ones (``ros2 topic echo``, RViz by default) without data.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.messages import TOPICS, Frames, McapRecorder, MessageSink, RecordingError

__all__ = ["RosbagRecorder", "offered_qos", "open_recorder", "LATCHED", "DEPTH"]

#: Topics offered latched: reliable, transient local, keep last 1.
LATCHED = ("/map", "/tf_static")
#: History depth offered on every other topic (rclpy's usual 10).
DEPTH = 10

_NUMPY = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def offered_qos(topic: str):
    """The QoS profile a topic is recorded as offered with (``rosbags.interfaces.Qos``)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    latched = topic in LATCHED
    default = QosTime(0, 0)  # unspecified: the middleware's default (infinite), valid on every RMW
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if latched else DEPTH,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=default,
        lifespan=default,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=default,
        avoid_ros_namespace_conventions=False,
    )


class _Converter:
    """Plain message dicts -> the type store's message objects (field by field, ROS defaults for what a dict
    leaves out)."""

    def __init__(self, store):
        self.store = store

    def message(self, typename: str, value: dict | None, where: str):
        consts, fields = self.store.fielddefs[typename]
        value = {} if value is None else value
        names = {name for name, _ in fields}
        extra = set(value) - names
        if extra:
            raise RecordingError(f"{where}: {typename} has no field(s) {sorted(extra)}")
        args = {name: self.field(desc, value.get(name), f"{where}.{name}") for name, desc in fields}
        return self.store.types[typename](**args)

    def field(self, desc, value, where: str):
        from rosbags.typesys.store import Nodetype

        kind, detail = desc
        if kind == Nodetype.BASE:
            return _base(detail[0], value)
        if kind == Nodetype.NAME:
            return self.message(detail, value, where)
        (sub_kind, sub_detail), length = detail
        if sub_kind == Nodetype.BASE and sub_detail[0] in _NUMPY:
            return _primitive_array(sub_detail[0], value, length if kind == Nodetype.ARRAY else None, where)
        items = [] if value is None else list(value)
        if kind == Nodetype.ARRAY and value is None:
            items = [None] * length
        if kind == Nodetype.ARRAY and len(items) != length:
            raise RecordingError(f"{where}: expected {length} elements, got {len(items)}")
        return [self.field((sub_kind, sub_detail), v, f"{where}[{i}]") for i, v in enumerate(items)]


def _base(name: str, value):
    if name in ("string", "wstring"):
        return "" if value is None else str(value)
    if name == "bool":
        return bool(value)
    if name in ("float32", "float64"):
        return 0.0 if value is None else float(value)
    return 0 if value is None else int(value)


def _primitive_array(name: str, value, length: int | None, where: str) -> np.ndarray:
    dtype = _NUMPY[name]
    if value is None:
        return np.zeros(length or 0, dtype=dtype)
    if isinstance(value, bytes | bytearray | memoryview):
        out = np.frombuffer(value, dtype=np.uint8).view(dtype)
    else:
        out = np.asarray(value, dtype=dtype).reshape(-1)
    if length is not None and out.size != length:
        raise RecordingError(f"{where}: expected {length} elements, got {out.size}")
    return out


class RosbagRecorder(MessageSink):
    """Writes the topics of :data:`perception.messages.TOPICS` into a new ROS 2 bag folder ``path`` (CDR,
    storage ``"mcap"`` or ``"sqlite3"``) with each topic's offered QoS; writes the events themselves
    (``/event_camera/events``) besides the event frames. Use as a context manager or call :meth:`close`, which
    writes ``metadata.yaml``."""

    event_packets = True

    def __init__(self, path: str | Path, frames: Frames | None = None, storage: str = "mcap"):
        super().__init__(frames or Frames())
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.errors import WriterError

        from tracker.formats.rosbag import typestore

        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise RecordingError(f"bag storage {storage!r}: expected one of {', '.join(plugins)}")
        self.path = Path(path)
        self._store = typestore()
        self._convert = _Converter(self._store)
        try:  # an existing folder is refused, as ros2 bag record does
            self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise RecordingError(f"{self.path}: cannot create the bag ({exc})") from None
        self._writer.set_custom_data("recorded_by", "eventbot")
        self._connections: dict[str, object] = {}
        self._closed = False

    def _connection(self, topic: str):
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._connections[topic] = self._writer.add_connection(
                topic, TOPICS[topic], typestore=self._store, offered_qos_profiles=[offered_qos(topic)]
            )
        return conn

    def emit(self, topic: str, msg: dict, t: float) -> None:
        if self._closed:
            raise RecordingError(f"{self.path}: the recorder is closed")
        name = TOPICS.get(topic)
        if name is None:
            raise RecordingError(f"unknown topic {topic!r}; known: {', '.join(TOPICS)}")
        data = self._store.serialize_cdr(self._convert.message(name, msg, topic), name)
        self._writer.write(self._connection(topic), max(int(round(float(t) * 1e9)), 0), data)

    def close(self) -> None:
        """Write the bag's index and ``metadata.yaml`` (once)."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> RosbagRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_recorder(path: str | Path, frames: Frames | None = None) -> MessageSink:
    """The recorder for ``path``: a name ending in ``.mcap`` is one MCAP file (:class:`McapRecorder`, the
    ``[ros]`` extra's ``mcap`` packages; no ``metadata.yaml``, no events); any other name a ROS 2 bag folder
    (:class:`RosbagRecorder`)."""
    p = Path(path)
    if p.suffix.lower() == ".mcap":
        return McapRecorder(p, frames or Frames())
    return RosbagRecorder(p, frames)
