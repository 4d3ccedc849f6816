"""Each run in its own process forked from the worker's warm fork server (behaviors.batch.isolation), without Ray:
values and exceptions come back, no state carries over, a killed run is reported, and a run dies with its worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from behaviors.batch import isolation
from behaviors.batch.isolation import RunFailed, RunProcessDied, call_isolated

COUNTER = {"n": 0}


def _pid() -> int:
    return os.getpid()


def _bump() -> int:
    COUNTER["n"] += 1
    return COUNTER["n"]


def _raise(text: str) -> None:
    raise KeyError(text)


class _Unpicklable(Exception):
    def __init__(self, a, b):  # pickling rebuilds it with one argument: fails
        super().__init__(f"{a}/{b}")


def _raise_unpicklable() -> None:
    raise _Unpicklable("x", "y")


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _warmed() -> bool:
    import behaviors.batch.warm_up as w

    return w.WARMED


def _sleep_forever(pid_file: str) -> None:
    Path(pid_file).write_text(str(os.getpid()))
    time.sleep(3600)


def test_values_come_back_from_a_new_process_each_time_and_no_state_carries_over():
    pids = {call_isolated(_pid) for _ in range(3)}
    assert len(pids) == 3 and os.getpid() not in pids
    assert [call_isolated(_bump) for _ in range(3)] == [1, 1, 1]
    assert COUNTER["n"] == 0
    assert call_isolated(_warmed) is True  # the fork server ran the warm-up mission


def test_exceptions_are_raised_here_with_their_type_or_their_name():
    with pytest.raises(KeyError, match="no such key"):
        call_isolated(_raise, "no such key")
    with pytest.raises(RunFailed, match="x/y") as info:
        call_isolated(_raise_unpicklable)
    assert info.value.type_name == "_Unpicklable"


def test_a_killed_run_is_reported_and_the_next_one_runs():
    with pytest.raises(RunProcessDied, match="killed by SIGKILL"):
        call_isolated(_kill_self)
    assert call_isolated(_bump) == 1


def test_a_run_dies_with_its_worker(tmp_path):
    pid_file = tmp_path / "pid"
    code = textwrap.dedent(
        f"""
        import test_isolation as t
        from behaviors.batch.isolation import call_isolated
        call_isolated(t._sleep_forever, {str(pid_file)!r})
        """
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), *sys.path])}
    worker = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        deadline = time.monotonic() + 120
        while not pid_file.exists() or not pid_file.read_text():
            assert worker.poll() is None and time.monotonic() < deadline, "the run never started"
            time.sleep(0.1)
        run_pid = int(pid_file.read_text())
        assert _alive(run_pid)
    finally:
        worker.kill()
        worker.wait()
    deadline = time.monotonic() + 30
    while _alive(run_pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(run_pid), "the run's process outlived its worker"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != "Z"  # a zombie has ended


def test_exit_codes_are_described():
    assert isolation.describe_exit(-9) == "was killed by SIGKILL"
    assert isolation.describe_exit(3) == "exited with 3 and no result"
