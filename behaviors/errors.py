"""The error base of :mod:`behaviors`: bad input to the mission (its config, world and target)."""

from __future__ import annotations

from eventbot.errors import EventbotError


class BehaviorsError(EventbotError):
    """Bad input to the mission (its config, world and target), named in the message."""
