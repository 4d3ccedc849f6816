"""The project's error base.

Every error the project raises for bad input (a file, a config key, a value) derives from :class:`EventbotError`
through its package's base (``tracker.errors.TrackerError``, ``sim.errors.SimError``, ...). It is a
:class:`ValueError`, so callers that catch ``ValueError`` keep working, but a CLI catches only this class: anything
else is a bug and shows its traceback.
"""

from __future__ import annotations


class EventbotError(ValueError):
    """Bad input to the project: a file, a line, a config key or a value, named in the message."""


def quote(value: object, limit: int = 200) -> str:
    """``repr(value)`` cut to ``limit`` characters, with its type and size when cut (bounded error messages)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    size = ""
    try:
        size = f", {len(value)} items"  # type: ignore[arg-type]
    except TypeError:
        pass
    return f"{text[:limit]}... ({type(value).__name__}{size}, {len(text)} characters)"
