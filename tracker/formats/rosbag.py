"""ROS 2 bags (sqlite3 ``.db3`` or ``.mcap``: a bag folder, or one file with or without its ``metadata.yaml``) read
and written with ``rosbags`` (Apache-2.0).

Events come from the first topic of ``event_camera_msgs/msg/EventPacket`` (encoding ``evt3``, as the
ros-event-camera drivers publish; decoded by the ``evt3`` package with its state carried across packets) or
``dvs_msgs/msg/EventArray`` (rpg_dvs_ros). ``sensor_msgs/msg/Image`` (mono8) frames and ``sensor_msgs/msg/Imu``
samples come along. Times: EVT 3.0 sensor time for EventPacket, message stamps for the others; t = 0 is the earliest
event (EventPacket frames and IMU keep the bag's own clock and are not aligned to sensor time, so they are dropped).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tracker.formats import FormatError, Recording, from_microseconds

EVENT_PACKET = "event_camera_msgs/msg/EventPacket"
EVENT_ARRAY = "dvs_msgs/msg/EventArray"
_DEFS = {
    EVENT_PACKET: "std_msgs/Header header\nuint32 height\nuint32 width\nuint64 seq\nuint64 time_base\n"
    "string encoding\nbool is_bigendian\nuint8[] events\n",
    "dvs_msgs/msg/Event": "uint16 x\nuint16 y\nbuiltin_interfaces/Time ts\nbool polarity\n",
    EVENT_ARRAY: "std_msgs/Header header\nuint32 height\nuint32 width\ndvs_msgs/Event[] events\n",
}


def typestore():
    """The ROS 2 Jazzy message types plus the event-camera messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in _DEFS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _bag_dir(path: Path) -> Path:
    """The bag folder when the file has its metadata.yaml beside it (a split bag reads whole), else the file."""
    if path.is_file() and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _packets(reader, conns, where: str):
    """(t_us, x, y, p, size) from EventPacket (evt3) messages."""
    import evt3

    dec = None
    parts = []
    size = None
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        if msg.encoding != "evt3":
            raise FormatError(f"{where}: EventPacket encoding {msg.encoding!r}; only 'evt3' is read")
        if dec is None:
            size = (int(msg.width), int(msg.height))
            dec = evt3.Decoder(*size)
        out = dec.feed(bytes(msg.events))
        parts.append((np.asarray(out.t, np.int64), out.x.copy(), out.y.copy(), out.p.copy()))
    cols = [np.concatenate([p[i] for p in parts]) if parts else np.zeros(0) for i in range(4)]
    return (*cols, size)


def _arrays(reader, conns):
    parts, size = [], None
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        size = size or (int(msg.width), int(msg.height))
        n = len(msg.events)
        t = np.fromiter((_stamp_ns(e.ts) // 1000 for e in msg.events), np.int64, n)
        x = np.fromiter((e.x for e in msg.events), np.uint16, n)
        y = np.fromiter((e.y for e in msg.events), np.uint16, n)
        p = np.fromiter((e.polarity for e in msg.events), np.int8, n)
        parts.append((t, x, y, p))
    cols = [np.concatenate([p[i] for p in parts]) if parts else np.zeros(0) for i in range(4)]
    return (*cols, size)


def _frames_imu(reader, t0_us: int):
    frames, imu = [], []
    for conn, _, raw in reader.messages(
        connections=[c for c in reader.connections if c.msgtype.startswith("sensor_msgs")]
    ):
        msg = reader.deserialize(raw, conn.msgtype)
        t = (_stamp_ns(msg.header.stamp) / 1000 - t0_us) * 1e-6
        if conn.msgtype == "sensor_msgs/msg/Image" and msg.encoding == "mono8":
            img = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : msg.width].copy()
            frames.append((t, img))
        elif conn.msgtype == "sensor_msgs/msg/Imu":
            a, g = msg.linear_acceleration, msg.angular_velocity
            imu.append([t, a.x, a.y, a.z, g.x, g.y, g.z])
    return frames, (np.asarray(imu) if imu else None)


def read_rosbag(path: Path) -> Recording:
    from rosbags.highlevel import AnyReader

    bag = _bag_dir(path)
    try:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            packets = [c for c in reader.connections if c.msgtype == EVENT_PACKET]
            arrays = [c for c in reader.connections if c.msgtype == EVENT_ARRAY]
            if packets:
                t, x, y, p, size = _packets(reader, packets[:1], str(path))
            elif arrays:
                t, x, y, p, size = _arrays(reader, arrays[:1])
            else:
                topics = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise FormatError(f"{path}: no {EVENT_PACKET} or {EVENT_ARRAY} topic; topics: {topics}")
            if t.size == 0:
                raise FormatError(f"{path}: the event topic holds no events")
            ev, t0 = from_microseconds(t, x, y, p)
            frames, imu = _frames_imu(reader, t0) if arrays and not packets else ([], None)
    except FormatError:
        raise
    except Exception as exc:  # rosbags raises its own error classes for unreadable bags
        if type(exc).__module__.startswith("rosbags"):
            raise FormatError(f"{path}: not a readable ROS 2 bag ({exc})") from None
        raise
    return Recording(ev, size, frames, imu, t0)


def write_rosbag(
    path: Path, rec: Recording, *, events_per_packet: int = 5000, storage: str = "sqlite3"
) -> Path:
    """A ROS 2 bag folder with ``/events`` as ``event_camera_msgs/msg/EventPacket`` (evt3), as the drivers write."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tracker.formats.prophesee import encode_evt3

    store = typestore()
    Packet = store.types[EVENT_PACKET]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    ev = rec.events
    w, h = rec.sensor_size or (int(ev["x"].max()) + 1, int(ev["y"].max()) + 1)
    t_us = np.round(ev["t"] * 1e6).astype(np.int64)  # EVT 3.0 sensor time starts at the recording's t = 0
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection("/events", EVENT_PACKET, typestore=store)
        for k, i in enumerate(range(0, ev.size, events_per_packet)):
            sl = slice(i, i + events_per_packet)
            data = encode_evt3(t_us[sl], ev["x"][sl], ev["y"][sl], (ev["p"][sl] > 0).astype(np.int64))
            ns = int(t_us[sl][0]) * 1000
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            msg = Packet(
                header=Header(stamp=stamp, frame_id="camera"),
                height=h,
                width=w,
                seq=k,
                time_base=0,
                encoding="evt3",
                is_bigendian=False,
                events=np.frombuffer(data, np.uint8),
            )
            writer.write(conn, ns, store.serialize_cdr(msg, EVENT_PACKET))
    return path
