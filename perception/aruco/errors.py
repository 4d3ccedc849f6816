"""The error of :mod:`perception.aruco`."""

from __future__ import annotations

from perception.errors import PerceptionError


class ArucoError(PerceptionError):
    """Invalid ArUco configuration or input (unknown dictionary, bad id, wrong image)."""
