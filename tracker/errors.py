"""The error base of :mod:`tracker`: bad input to the tracker (datasets, configs, metrics)."""

from __future__ import annotations

from eventbot.errors import EventbotError


class TrackerError(EventbotError):
    """Bad input to the tracker (datasets, configs, metrics), named in the message."""
