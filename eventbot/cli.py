"""What every console script shares: ``--version`` and one way of ending on an error.

:func:`run` calls a CLI body and turns the project's errors (:class:`~eventbot.errors.EventbotError`) and
``OSError`` into a one-line message on stderr and exit status 2; Ctrl-C ends with 130 and SIGTERM (handled like
Ctrl-C: ``finally`` blocks run, run folders stay whole) with 143. Anything else is a bug: its traceback is shown and
the status is 1. A command whose work ran but failed (a mission that did not reach its target) returns 1 itself.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from eventbot import __version__
from eventbot.errors import EventbotError
from eventbot.signals import exit_status, handle_sigterm, interrupt_reason

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


def add_version(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version", version=f"{parser.prog} {__version__}")


def os_error_message(exc: OSError) -> str:
    if exc.filename and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


def run(prog: str, body: Callable[[], int]) -> int:
    """``body()``'s status, or 2 with ``prog: error: ...`` for bad input, 130 for Ctrl-C, 143 for SIGTERM."""
    try:
        with handle_sigterm():
            return body()
    except EventbotError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{prog}: error: {os_error_message(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM raised as Terminated
        print(f"{prog}: {interrupt_reason(exc)}", file=sys.stderr)
        return exit_status(exc)
    except SystemError as exc:  # a C extension that called back into Python while the signal handler raised
        stop = exc.__cause__ or exc.__context__
        if not isinstance(stop, KeyboardInterrupt):
            raise
        print(f"{prog}: {interrupt_reason(stop)}", file=sys.stderr)
        return exit_status(stop)
