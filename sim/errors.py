"""The error base of :mod:`sim`: bad input to the simulator (worlds, sensors, sequences)."""

from __future__ import annotations

from eventbot.errors import EventbotError


class SimError(EventbotError):
    """Bad input to the simulator (worlds, sensors, sequences), named in the message."""
