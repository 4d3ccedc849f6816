"""The error base of :mod:`perception`: bad input to perception (cameras, markers, maps, ROS messages)."""

from __future__ import annotations

from eventbot.errors import EventbotError


class PerceptionError(EventbotError):
    """Bad input to perception (cameras, markers, maps, ROS messages), named in the message."""
