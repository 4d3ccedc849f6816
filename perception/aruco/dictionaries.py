"""The dictionary registry: every marker dictionary the project knows, by name, with its size and bits.

The only list of dictionaries in the project (the simulator's world files validate against it too); numpy and
OpenCV only, so that importing it stays light.
"""

from __future__ import annotations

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


def dictionary_id(name: str) -> int:
    """OpenCV's constant for a predefined dictionary name such as ``DICT_4X4_50`` (case-insensitive)."""
    key = _ALIASES.get(str(name).upper())
    if key is None:
        raise ArucoError(f"unknown ArUco dictionary '{name}'; valid names: {', '.join(DICTIONARIES)}")
    return DICTIONARIES[key]


def is_dictionary(name: str) -> bool:
    """Whether ``name`` names a dictionary of the registry (case-insensitive)."""
    return str(name).upper() in _ALIASES


def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The ``cv2.aruco.Dictionary`` named ``name``; ArucoError (listing the valid names) for an unknown one."""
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
