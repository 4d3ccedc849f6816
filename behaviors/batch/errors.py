"""The batch's error: a bad grid, sweep file or option (``eventbot-batch`` exits 2 with its one line)."""

from __future__ import annotations

from behaviors.errors import BehaviorsError


class BatchError(BehaviorsError):
    """A grid, sweep file, option or results folder ``eventbot-batch`` cannot use."""
