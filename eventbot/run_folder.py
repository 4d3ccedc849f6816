"""One contract for every command that writes a folder of results (``--out``).

A run writes into a temporary sibling of ``--out`` (``.<name>.partial-<pid>-<token>``) and, when it is complete,
swaps it into place in one step: ``--out`` is either the earlier complete result or the new complete one, never a
mix, whether the run fails, is interrupted (Ctrl-C, SIGTERM) or is killed. A failed run leaves no trace: not even an
empty ``--out``. The earlier folder is deleted only after the new one is in place.

What may be replaced: a missing or empty folder, or one that an eventbot command wrote (it holds
``.eventbot-run.json``, written last). Any other existing folder is refused unless ``overwrite`` (``--overwrite``),
so a mistyped ``--out ~/data`` cannot swap away a folder of the user's. ``--out ""``, the current folder or one of
its parents, and a folder that holds one of the run's inputs are refused outright.

Use::

    with RunFolder(out, command="eventbot-track", inputs=[dataset]) as run:
        write_results(run.path)  # the staging folder
    # leaving the block normally commits; an exception discards the staging folder (--out untouched)

A command that must keep a result even when it stops (a mission writing its summary with reason ``terminated``)
writes it into ``run.path`` and calls ``run.commit(status)`` before re-raising.

Folders left by a killed run (SIGKILL gives no chance to clean up) are removed by the next run into the same
``--out`` once their process is gone.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import secrets
import shutil
import time
from collections.abc import Iterable
from pathlib import Path

from eventbot.errors import EventbotError, quote
from eventbot.signals import signals_deferred

MARKER = ".eventbot-run.json"  # written last into every committed run folder


class RunFolderError(EventbotError):
    """The output folder cannot be used: empty path, a file, a folder of the user's, or one holding the inputs."""


def _is_within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_out(
    out: str | os.PathLike,
    *,
    overwrite: bool = False,
    inputs: Iterable[str | os.PathLike] = (),
    option: str = "--out",
) -> Path:
    """``out`` as a :class:`Path` if a run may write it, else :class:`RunFolderError` saying why (module doc)."""
    if not str(out).strip():
        raise RunFolderError(f"{option} is empty: expected the path of a folder to write")
    out = Path(out)
    here = Path.cwd().resolve()
    target = out.resolve()
    if _is_within(here, target):
        raise RunFolderError(
            f"{option} {quote(str(out))} is the current folder or one of its parents: expected a folder of its own"
        )
    for inp in inputs:
        if _is_within(Path(inp).resolve(), target):
            raise RunFolderError(
                f"{option} {quote(str(out))} holds the input {quote(str(inp))}: writing there would replace it"
            )
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{out}: the output path exists and is not a folder")
    if out.is_dir() and not overwrite and not (out / MARKER).is_file() and any(out.iterdir()):
        raise RunFolderError(
            f"{out}: the folder exists and was not written by an eventbot command (no {MARKER}); "
            "pass --overwrite to replace it, or choose another output folder"
        )
    return out


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _dead_run(p: Path, kind: str) -> bool:
    """Whether ``p`` (``.<name>.<kind>-<pid>-<token>``) was left by a process that has ended."""
    try:
        pid = int(p.name.rsplit(f".{kind}-", 1)[1].split("-")[0])
    except (IndexError, ValueError):
        return False
    return pid != os.getpid() and not pid_alive(pid)


def _remove_stale(parent: Path, name: str) -> None:
    """Clean up after killed runs: delete their staging folders; put back an earlier result that a run killed
    in the middle of a two-rename swap (systems without an atomic exchange) had moved aside."""
    for p in parent.glob(f".{name}.old-*"):
        if _dead_run(p, "old"):
            if not (parent / name).exists():
                os.rename(p, parent / name)
            else:
                shutil.rmtree(p, ignore_errors=True)
    for p in parent.glob(f".{name}.partial-*"):
        if _dead_run(p, "partial"):
            shutil.rmtree(p, ignore_errors=True)


_RENAME_EXCHANGE, _AT_FDCWD = 2, -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(b))


class RunFolder:
    """A run's output folder, staged beside ``out`` and committed in one step (see the module doc).

    ``path`` is where the run writes; ``out`` the folder the user named. Entering the context checks ``out``
    (:func:`check_out`) and creates the staging folder; leaving it commits on success and discards on an
    exception, unless :meth:`commit` was called already."""

    def __init__(
        self,
        out: str | os.PathLike,
        *,
        command: str = "",
        overwrite: bool = False,
        inputs: Iterable[str | os.PathLike] = (),
        option: str = "--out",
    ):
        self.out = check_out(out, overwrite=overwrite, inputs=inputs, option=option)
        self.command, self.overwrite, self.option = command, overwrite, option
        self.path: Path | None = None
        self.committed = False
        self._made_parents: list[Path] = []

    def __enter__(self) -> RunFolder:
        parent = self.out.absolute().parent
        missing = [p for p in [parent, *parent.parents] if not p.exists()]
        parent.mkdir(parents=True, exist_ok=True)
        self._made_parents = missing  # removed again if the run fails (deepest first)
        _remove_stale(parent, self.out.name)
        self.path = parent / f".{self.out.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"
        self.path.mkdir()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.committed:
            return
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.discard()
                raise
        else:
            self.discard()

    def commit(self, status: str = "complete") -> Path:
        """Mark the staged folder finished (``.eventbot-run.json`` with ``status``) and swap it into ``out``."""
        if self.path is None or self.committed:
            raise RuntimeError("RunFolder.commit: not entered, or committed already")
        check_out(
            self.out, overwrite=self.overwrite, option=self.option
        )  # nothing else took the place meanwhile
        doc = {
            "command": self.command,
            "status": status,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        (self.path / MARKER).write_text(json.dumps(doc) + "\n")
        old = None
        with signals_deferred():  # the swap is two system calls at most: never cut between them
            if self.out.is_dir() and any(self.out.iterdir()):
                if _exchange(self.path, self.out):
                    old = self.path
                else:
                    old = self.path.with_name(self.path.name.replace(".partial-", ".old-", 1))
                    os.rename(self.out, old)
                    os.rename(self.path, self.out)
            else:
                if self.out.is_dir():
                    self.out.rmdir()
                os.rename(self.path, self.out)
            self.committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.out

    def discard(self) -> None:
        """Delete the staged folder (``out`` is left as it was), and the parent folders this run created."""
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
        for p in self._made_parents:
            try:
                p.rmdir()
            except OSError:
                break


__all__ = ["MARKER", "RunFolder", "RunFolderError", "check_out"]
