"""The project's error base.

Every error the project raises for bad input (a file, a config key, a value) derives from :class:`EventbotError`
through its package's base (``tracker.errors.TrackerError``, ``sim.errors.SimError``, ...). It is a
:class:`ValueError`, so callers that catch ``ValueError`` keep working, but a CLI catches only this class: anything
else is a bug and shows its traceback.
"""

from __future__ import annotations

import reprlib


class EventbotError(ValueError):
    """Bad input to the project: a file, a line, a config key or a value, named in the message."""


def _bounded_repr(value: object, limit: int) -> str:
    """``repr(value)`` without building the whole text of a huge or deeply shared structure (an alias bomb)."""
    if isinstance(value, str | bytes | bytearray):
        return repr(value[: limit + 1])
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 4, 12, 12, 12, 12
    r.maxstring = r.maxother = r.maxlong = limit + 1
    try:
        return r.repr(value)
    except Exception:  # a broken __repr__ must not hide the error being reported
        return f"<{type(value).__name__}>"


def quote(value: object, limit: int = 200) -> str:
    """``repr(value)`` cut to ``limit`` characters, with its type and size when cut (bounded error messages).

    The text is built with :mod:`reprlib`, so quoting a value of a billion shared items costs as little as a small
    one; nested containers beyond four levels show as ``[...]``."""
    text = _bounded_repr(value, limit)
    try:
        n = len(value)  # type: ignore[arg-type]
    except TypeError:
        n = None
    if isinstance(value, str | bytes | bytearray):
        cut = n is not None and n > limit
    else:  # reprlib marks what it left out with "..."
        cut = "..." in text
    if len(text) <= limit and not cut:
        return text
    unit = (
        "characters"
        if isinstance(value, str)
        else "bytes"
        if isinstance(value, bytes | bytearray)
        else "items"
    )
    size = f", {n} {unit}" if n is not None else ""
    return f"{text[:limit]}... ({type(value).__name__}{size})"


def shorten(text: str, limit: int = 300) -> str:
    """``text`` cut to ``limit`` characters, saying how long it was (for messages that embed a library's error)."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"
