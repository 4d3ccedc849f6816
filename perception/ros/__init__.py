"""The ROS 2 Jazzy bridge (the ``[ros]`` extra): the simulation as a node, an ArUco detector node, conversions.

Only the modules of this package import rclpy, and only when used: importing the package itself needs nothing.
"""

from __future__ import annotations

import importlib.util

INSTALL_HINT = 'the ROS 2 bridge needs the [ros] extra: pip install -e ".[ros]"'


def available() -> bool:
    """True when rclpy (the ``[ros]`` extra) is installed."""
    return importlib.util.find_spec("rclpy") is not None
