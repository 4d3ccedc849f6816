"""SIGTERM ends a command the way Ctrl-C does.

``timeout``, CI runners and container runtimes stop a process with SIGTERM, whose default action kills Python on
the spot: no ``finally`` runs, no summary is written. :func:`handle_sigterm` makes SIGTERM raise
:class:`Terminated` instead, a :class:`KeyboardInterrupt`, so every ``except KeyboardInterrupt`` and ``finally`` that
handles Ctrl-C handles it too. :func:`exit_status` gives the conventional status (128 + signal number): 130 for
SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

EXIT_SIGINT = 128 + signal.SIGINT  # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM; handled like Ctrl-C, the command ends with status 143."""

    signum = signal.SIGTERM
    reason = "terminated"


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(f"received signal {signal.Signals(signum).name}")


def install_sigterm_handler() -> object:
    """Make SIGTERM raise :class:`Terminated` in the main thread; returns the previous handler (``None`` when called
    from another thread, where Python cannot install handlers)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_terminated)


@contextmanager
def handle_sigterm() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` inside the block; the previous handler is restored after it."""
    previous = install_sigterm_handler()
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)  # type: ignore[arg-type]


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM held back inside the block (a few renames that must not be cut in half); a signal that
    arrives meanwhile is delivered, and raises, when the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def interrupt_reason(exc: BaseException) -> str:
    """``"terminated"`` for SIGTERM, ``"interrupted"`` for Ctrl-C (the reason a run folder's summary records)."""
    return "terminated" if isinstance(exc, Terminated) else "interrupted"


def exit_status(exc: BaseException) -> int:
    """130 for Ctrl-C (SIGINT), 143 for :class:`Terminated` (SIGTERM)."""
    return EXIT_SIGTERM if isinstance(exc, Terminated) else EXIT_SIGINT


__all__ = [
    "EXIT_SIGINT",
    "EXIT_SIGTERM",
    "Terminated",
    "exit_status",
    "handle_sigterm",
    "install_sigterm_handler",
    "interrupt_reason",
    "signals_deferred",
]
