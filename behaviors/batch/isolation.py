"""Each run in a process of its own, forked from a warm one: the isolation of a fresh worker without its start-up.

A Ray worker started for every run (``max_calls=1``) pays, every run, Ray's worker start-up, the imports of the
mission's code and its first-call costs (numba loading its kernels, matplotlib): about 3 s of CPU a run here, on
missions of 7-10 s, which kept the batch at 1.5x on 2 cores. Instead each Ray worker lives on and keeps a fork
server (the standard library's ``multiprocessing`` "forkserver": a single-threaded process started once per worker
that imports :mod:`behaviors.batch.warm_up`, i.e. the mission's and the tracker's modules and one short warm-up
mission), and every run is a new child forked from it (:func:`call_isolated`). So a run still has its own process
state -- py_trees' blackboard, pybullet's connection, module caches never carry over from one run to the next, and
every run starts from the same state whatever ran before it on that worker -- for the cost of a fork.

The run's process watches the Ray worker that asked for it (a thread waiting on the worker's pidfd) and kills itself
when the worker ends, so a run cancelled at its time limit (``ray.cancel(force=True)`` kills the worker) takes its
process with it; the fork server ends when the worker and all the runs forked for it have.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import select
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from eventbot.run_folder import pid_alive

PRELOAD = ("behaviors.batch.warm_up",)


class RunProcessDied(RuntimeError):
    """The run's process ended without a result: a signal (killed, out of memory, a crash in native code)."""


class RunFailed(Exception):
    """An exception of the run's process that could not be sent back as it is (not picklable): its type's name
    and its message."""

    def __init__(self, type_name: str, message: str) -> None:
        super().__init__(message)
        self.type_name = type_name

    def __reduce__(self):
        return (RunFailed, (self.type_name, str(self)))


def _context():
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(PRELOAD))
    return ctx


def call_isolated(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a child forked from this process's fork server (module doc); its return value, or the
    exception it raised, raised here. ``fn``, ``args`` and the value must pickle (``fn`` a module-level function).
    Raises :class:`RunProcessDied` when the child ends without either."""
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    name = getattr(fn, "__name__", "run")
    child = ctx.Process(target=_child, args=(send, os.getpid(), fn, args), name=name)
    child.start()
    send.close()
    try:
        # received before the join: a large value would otherwise fill the pipe and block the child
        kind, value = recv.recv()
    except EOFError:
        child.join()
        raise RunProcessDied(f"the run's process {describe_exit(child.exitcode)}") from None
    finally:
        recv.close()
    child.join()
    if kind == "ok":
        return value
    raise value


def describe_exit(code: int | None) -> str:
    """``exited with 3``, ``was killed by SIGKILL`` (a :class:`multiprocessing.Process` exit code)."""
    if code is None:
        return "did not end"
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with {code} and no result"


def _child(conn, worker: int, fn: Callable[..., Any], args: tuple) -> None:
    _die_with(worker)
    try:
        message = ("ok", fn(*args))
    except BaseException as exc:  # noqa: BLE001 -- every exception goes back to the caller, raised there
        message = ("error", _sendable(exc))
    try:
        conn.send(message)
    except Exception as exc:  # a value that does not pickle
        conn.send(("error", RunFailed(type(exc).__name__, f"the run's result could not be sent back: {exc}")))
    conn.close()


def _sendable(exc: BaseException) -> BaseException:
    """``exc`` itself when it survives pickling (so the caller sees its type), else a :class:`RunFailed`."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc.with_traceback(None)
    except Exception:
        return RunFailed(type(exc).__name__, str(exc))


def _die_with(worker: int) -> None:
    """End this process (SIGKILL) when the process ``worker`` ends: a thread waits on its pidfd (Linux), or polls."""
    try:
        fd = os.pidfd_open(worker)
    except ProcessLookupError:  # the worker is already gone
        os._exit(1)
    except (AttributeError, OSError):
        fd = None
    threading.Thread(target=_watch, args=(worker, fd), name="watch-worker", daemon=True).start()


def _watch(worker: int, fd: int | None) -> None:
    if fd is not None:
        select.select([fd], [], [])  # readable when the process has ended
    else:
        while pid_alive(worker):
            time.sleep(0.5)
    os.kill(os.getpid(), signal.SIGKILL)
