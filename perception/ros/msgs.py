"""ROS 2 message objects from the project's readings, detections and maps (needs the ``[ros]`` extra).

The contents are built once, as plain dicts, by :mod:`perception.messages` (shared with MCAP recordings); here
they become typed rclpy messages (:func:`to_ros`), and back (:func:`image_to_array`, :func:`camera_model`).
"""

from __future__ import annotations

import array
import importlib
import os
from functools import cache

import numpy as np

from perception import messages
from perception.camera import CameraModel
from perception.errors import PerceptionError


class RosMessageError(PerceptionError):
    """A ROS message cannot be converted (unknown type, unsupported encoding, bad field)."""


def ros_environment(domain_id: int | None = None, localhost: bool = True) -> dict[str, str]:
    """The environment variables the bridge needs, set in ``os.environ`` when missing (returns those set).

    The ROS wheels find their shared libraries themselves (their ``.pth`` bootstrap sets ``LD_LIBRARY_PATH`` and
    re-executes the interpreter once); Fast DDS is the one RMW installed. ``localhost`` keeps discovery on
    loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, Jazzy's successor of ``ROS_LOCALHOST_ONLY``)."""
    want = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    if localhost:
        want["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if domain_id is not None:
        if not 0 <= int(domain_id) <= 101:
            raise RosMessageError(f"ROS domain id must be in 0..101, got {domain_id}")
        os.environ["ROS_DOMAIN_ID"] = str(int(domain_id))
    done = {}
    for k, v in want.items():
        if k not in os.environ:
            os.environ[k] = v
            done[k] = v
    return done


@cache
def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Name`` (or ``pkg/Name``)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise RosMessageError(f"bad message type name {type_name!r}; expected pkg/msg/Name")
    try:
        module = importlib.import_module(f"{parts[0]}.{parts[1]}")
        return getattr(module, parts[2])
    except (ImportError, AttributeError) as exc:
        raise RosMessageError(f"message type {type_name} is not installed ({exc})") from exc


def _element_type(spec: str) -> str | None:
    """'sequence<geometry_msgs/Pose>' / 'geometry_msgs/Pose[4]' -> 'geometry_msgs/Pose'; primitives -> None."""
    s = spec
    if s.startswith("sequence<"):
        s = s[len("sequence<") : -1].split(",")[0]
    s = s.split("[")[0]
    return s if "/" in s else None


def fill(msg, content: dict):
    """Set the fields of ``msg`` from a dict (nested dicts for message fields, lists for sequences)."""
    types = msg.get_fields_and_field_types()
    for key, value in content.items():
        if key not in types:
            raise RosMessageError(f"{type(msg).__name__} has no field {key!r}")
        current = getattr(msg, key)
        if isinstance(value, dict):
            fill(current, value)
            continue
        sub = _element_type(types[key])
        if sub is not None and isinstance(value, list):
            cls = message_class(sub)
            value = [fill(cls(), v) if isinstance(v, dict) else v for v in value]
        elif isinstance(current, array.array) and isinstance(value, bytes | bytearray | list):
            value = array.array(current.typecode, value)
        setattr(msg, key, value)
    return msg


def to_ros(type_name: str, content: dict):
    """A typed message of ``type_name`` (e.g. ``sensor_msgs/msg/Image``) from its dict content."""
    return fill(message_class(type_name)(), content)


def topic_message(topic: str, content: dict):
    """The message of one of the bridge's topics (:data:`perception.messages.TOPICS`)."""
    if topic not in messages.TOPICS:
        raise RosMessageError(f"unknown topic {topic!r}")
    return to_ros(messages.TOPICS[topic], content)


# ------------------------------------------------------------------------------------------------ from ROS
def stamp_seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


_ENCODINGS = {
    "rgb8": (3, "rgb"),
    "bgr8": (3, "bgr"),
    "mono8": (1, "mono"),
    "8UC1": (1, "mono"),
    "8UC3": (3, "bgr"),
}


def image_to_array(msg) -> tuple[np.ndarray, str]:
    """(H x W [x 3] uint8 array, 'rgb' | 'bgr' | 'mono') of a sensor_msgs/Image with an 8-bit encoding."""
    enc = _ENCODINGS.get(msg.encoding)
    if enc is None:
        raise RosMessageError(
            f"unsupported image encoding {msg.encoding!r}; expected one of {', '.join(_ENCODINGS)}"
        )
    ch, order = enc
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if step < w * ch or buf.size < step * h:
        raise RosMessageError(f"image data of {buf.size} bytes is too short for {w}x{h}x{ch} (step {step})")
    img = buf[: step * h].reshape(h, step)[:, : w * ch]
    return (img.reshape(h, w) if ch == 1 else img.reshape(h, w, ch)), order


def image_to_bgr(msg) -> np.ndarray:
    """BGR (or gray) uint8 image of a sensor_msgs/Image, as OpenCV expects."""
    img, order = image_to_array(msg)
    return np.ascontiguousarray(img[:, :, ::-1]) if order == "rgb" else img


def camera_model(info) -> CameraModel:
    """:class:`CameraModel` of a sensor_msgs/CameraInfo (plumb_bob / rational_polynomial, or none)."""
    from perception.camera import OPENCV_DISTORTION_MODELS

    model = info.distortion_model or "plumb_bob"
    d = np.asarray(info.d, dtype=np.float64)
    if d.size and model not in OPENCV_DISTORTION_MODELS:
        raise RosMessageError(
            f"camera_info distortion model {model!r} is not supported; expected one of {OPENCV_DISTORTION_MODELS}"
        )
    K = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
    return CameraModel(K, d if d.size else np.zeros(5), int(info.width) or None, int(info.height) or None)


def twist_to_cmd(msg) -> tuple[float, float]:
    """(v m/s, w rad/s) of a geometry_msgs/Twist: forward speed and yaw rate of a planar base."""
    return float(msg.linear.x), float(msg.angular.z)
