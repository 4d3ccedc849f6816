"""The dictionary registry: every marker dictionary the project knows, by name, with its size and bits.

The only list of dictionaries in the project (the simulator's world files validate against it too); numpy and
OpenCV only, so that importing it stays light. A dictionary is named by OpenCV's constant (``DICT_4X4_50``,
``DICT_APRILTAG_36h11``; case-insensitive) or given as the path of a custom dictionary in OpenCV's dictionary file
format (``--dict path/to/dict.yml``).
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from perception.aruco.errors import ArucoError

# Every predefined dictionary by its OpenCV name (upper-case spellings; the AprilTag mixed-case aliases also resolve).
DICTIONARIES: dict[str, int] = {
    name: getattr(cv2.aruco, name)
    for name in sorted(dir(cv2.aruco))
    if name.startswith("DICT_") and name == name.upper()
}
_ALIASES = {name.upper(): name for name in DICTIONARIES}


# The AprilTag families by registry name -> the AprilTag 3 library's family name (pupil-apriltags). tag36h10 is not
# among the library's families: DICT_APRILTAG_36h10 is read by OpenCV's detector.
APRILTAG_FAMILIES = {
    "DICT_APRILTAG_16H5": "tag16h5",
    "DICT_APRILTAG_25H9": "tag25h9",
    "DICT_APRILTAG_36H11": "tag36h11",
}
DICTIONARY_FILE_SUFFIXES = (".yml", ".yaml", ".json", ".xml")
_FILE_DICTIONARIES: dict[str, cv2.aruco.Dictionary] = {}  # resolved path -> dictionary read from it


def is_dictionary_file(name: str) -> bool:
    """Whether ``name`` is a path to a dictionary file (OpenCV's dictionary YAML/JSON/XML) rather than a name."""
    return str(name).lower().endswith(DICTIONARY_FILE_SUFFIXES)


def dictionary_id(name: str) -> int:
    """OpenCV's constant for a predefined dictionary name such as ``DICT_4X4_50`` (case-insensitive)."""
    key = _ALIASES.get(str(name).upper())
    if key is None:
        raise ArucoError(
            f"unknown ArUco dictionary '{str(name)[:120]}'; valid names: {', '.join(DICTIONARIES)}, "
            f"or a dictionary file ({', '.join(DICTIONARY_FILE_SUFFIXES)}) as OpenCV writes it"
        )
    return DICTIONARIES[key]


def canonical_name(name: str) -> str:
    """The registry's spelling of a predefined dictionary name (upper case); a file path stays as given."""
    return str(name) if is_dictionary_file(name) else _ALIASES.get(str(name).upper(), str(name))


def is_dictionary(name: str) -> bool:
    """Whether ``name`` names a dictionary of the registry (case-insensitive)."""
    return str(name).upper() in _ALIASES


def apriltag_family(name: str) -> str | None:
    """The AprilTag library's family name (``tag36h11``) of an AprilTag dictionary, else None."""
    return None if is_dictionary_file(name) else APRILTAG_FAMILIES.get(str(name).upper())


def read_dictionary_file(path: str | os.PathLike) -> cv2.aruco.Dictionary:
    """A custom dictionary from OpenCV's dictionary file (``nmarkers``, ``markersize``, ``maxCorrectionBits``,
    ``marker_0`` ...: what ``cv::aruco::Dictionary::writeDictionary`` writes); ArucoError naming the file and what
    is wrong. Read once per path."""
    key = os.path.abspath(os.fspath(path))
    if key in _FILE_DICTIONARIES:
        return _FILE_DICTIONARIES[key]
    if not os.path.isfile(key):
        raise ArucoError(f"{path}: no such dictionary file")
    try:
        fs = cv2.FileStorage(key, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:  # the binding wraps parse errors in SystemError
        cause = e.__cause__ or e.__context__ or e
        raise ArucoError(f"{path}: not an OpenCV dictionary file ({str(cause).strip()[:200]})") from None
    try:
        root = fs.root()
        for k in ("nmarkers", "markersize"):
            node = root.getNode(k)
            if node.empty() or not node.isInt() or node.real() < 1:
                raise ArucoError(
                    f"{path}: {k}: expected a positive integer (OpenCV's dictionary file layout)"
                )
        n, size = int(root.getNode("nmarkers").real()), int(root.getNode("markersize").real())
        for i in range(n):
            bits = root.getNode(f"marker_{i}")
            if bits.empty() or not bits.isString() or len(bits.string()) != size * size:
                raise ArucoError(f"{path}: marker_{i}: expected a string of {size * size} bits (0/1)")
            if set(bits.string()) - {"0", "1"}:
                raise ArucoError(f"{path}: marker_{i}: expected only 0 and 1")
        d = cv2.aruco.Dictionary()
        if not d.readDictionary(root):
            raise ArucoError(f"{path}: OpenCV could not read the dictionary")
    except cv2.error as e:  # the file parsed but is not a mapping of those keys (a list, a bare value)
        msg = " ".join(str(e).split())[-160:]
        raise ArucoError(f"{path}: not an OpenCV dictionary file ({msg})") from None
    finally:
        fs.release()
    _FILE_DICTIONARIES[key] = d
    return d


def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The ``cv2.aruco.Dictionary`` named ``name`` (or read from the dictionary file ``name``); ArucoError listing
    the valid names for an unknown one."""
    if is_dictionary_file(name):
        return read_dictionary_file(name)
    return cv2.aruco.getPredefinedDictionary(dictionary_id(name))


def dictionary_size(name: str) -> int:
    """Number of markers in a dictionary (valid ids are 0 .. size - 1)."""
    return int(get_dictionary(name).bytesList.shape[0])


def marker_bits(name: str) -> int:
    """Bits per side of the marker's data grid (without the one-bit black border)."""
    return int(get_dictionary(name).markerSize)


def generate_marker(dictionary: str, marker_id: int, side_px: int, border_bits: int = 1) -> np.ndarray:
    """The marker image (uint8, black border included, no quiet zone) of ``side_px`` x ``side_px`` pixels."""
    d = get_dictionary(dictionary)
    n = int(d.bytesList.shape[0])
    if not 0 <= int(marker_id) < n:
        raise ArucoError(f"marker id {marker_id} is outside {dictionary} (valid ids: 0..{n - 1})")
    if side_px < d.markerSize + 2 * border_bits:
        raise ArucoError(
            f"side_px {side_px} is too small for {dictionary} (needs >= {d.markerSize + 2 * border_bits})"
        )
    return cv2.aruco.generateImageMarker(d, int(marker_id), int(side_px), borderBits=border_bits)
