"""The runs of a batch as Ray tasks: a process of its own per run, a time limit per run, every outcome recorded.

Ray runs on this machine by default (``ray.init(num_cpus=N)``, listening on 127.0.0.1 alone, no dashboard, no
usage statistics) or joins a cluster (``address="auto"`` on a cluster's node, ``"ray://HOST:10001"`` through Ray Client).
Each run is one task of a remote function with ``max_retries=0`` (a run whose worker dies is recorded, not silently
run again). Ray's workers live on from task to task, and each task runs its run in a child process forked from the
worker's warm fork server (:mod:`behaviors.batch.isolation`): py_trees' blackboard, pybullet's connection and numba's
caches never carry over from one run to the next, and no run pays a worker's start-up. At most as many runs are in
flight as the cluster has CPU slots, so a run starts when it is submitted and its time limit counts from then: a
run still going at its limit is cancelled with ``force=True`` (its worker is killed, and the run's process with it)
and recorded with reason ``timeout``. A run that raises is recorded with ``error: <type>: <message>``, a run whose
process or worker dies (killed, out of memory, a crash in native code) with ``worker died: ...``; the batch goes on.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any, NamedTuple

from behaviors.batch.errors import BatchError
from behaviors.batch.isolation import RunFailed, RunProcessDied


class Outcome(NamedTuple):
    status: str  # "ok" | "error" | "timeout" | "crashed"
    value: Any  # the task's return value ("ok"), else None
    reason: str | None  # None when "ok"
    elapsed_s: float  # from submission to the outcome (wall clock)


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[None]:
    """Ray for the block: a local instance (``address`` None or ``"local"``) with ``num_cpus`` CPUs, or the
    cluster at ``address``; shut down after (a Ray already initialised by the caller is used and left running)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no statistics sent anywhere
    local = address in (None, "", "local")
    if local or _on_loopback(address):
        _loopback_only()
    try:
        import ray
    except ImportError:
        raise BatchError(
            "eventbot-batch needs Ray: pip install -e '.[cluster]' (the [cluster] extra: ray, pyarrow)"
        ) from None
    if ray.is_initialized():
        yield
        return
    common = {"include_dashboard": False, "log_to_driver": False}
    if local:
        # "local": a new instance even when `ray start` left one running on this machine
        ray.init(address="local", num_cpus=num_cpus, **common)
    else:
        if num_cpus is not None:
            raise BatchError("--num-cpus is for a local Ray; a cluster has the CPUs its nodes give it")
        common.pop("include_dashboard")  # the cluster's, not ours
        ray.init(address=address, **common)
    try:
        yield
    finally:
        ray.shutdown()


def _loopback_only() -> None:
    """A local Ray listening on 127.0.0.1 alone. Ray binds its servers to every interface and names the node by its
    routable address unless it runs in its one-machine mode (the mode of macOS and Windows, chosen by
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), which uses the loopback address; the variable is read when Ray is
    imported, so an already imported Ray gets the constant it sets."""
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    import sys

    constants = sys.modules.get("ray._private.ray_constants")
    if constants is not None:
        constants.ENABLE_RAY_CLUSTER = False


def _on_loopback(address: str) -> bool:
    """Whether ``address`` (``HOST:PORT`` or ``ray://HOST:PORT``) names this machine's loopback: a cluster started
    in Ray's one-machine mode (docs/batch.md), which a driver reaches only in that mode too."""
    host = address.removeprefix("ray://").rsplit(":", 1)[0].strip("[]")
    return host == "localhost" or host == "::1" or host.startswith("127.")


def cpu_slots(cpus_per_run: float = 1.0) -> int:
    """How many runs the Ray cluster can run at once."""
    import ray

    cpus = float(ray.cluster_resources().get("CPU", 1.0))
    return max(1, int(cpus // cpus_per_run))


def remote(fn: Callable, cpus_per_run: float = 1.0):
    """``fn`` as a Ray remote function: no retries; its workers live on (the runs are isolated by
    :mod:`behaviors.batch.isolation`)."""
    import ray

    return ray.remote(num_cpus=cpus_per_run, max_retries=0)(fn)


def _outcome_of(ref, t0: float) -> Outcome:
    import ray
    import ray.exceptions as rx

    elapsed = time.monotonic() - t0
    try:
        return Outcome("ok", ray.get(ref), None, elapsed)
    except rx.RayTaskError as exc:  # the task raised: its own exception is the cause
        cause = getattr(exc, "cause", None) or exc
        text = " ".join(str(cause).split())[:300]
        if isinstance(cause, RunProcessDied):
            return Outcome("crashed", None, f"worker died: {text}", elapsed)
        name = cause.type_name if isinstance(cause, RunFailed) else type(cause).__name__
        return Outcome("error", None, f"error: {name}: {text}", elapsed)
    except rx.RayError as exc:  # the worker died (killed, out of memory, a native crash), or its node
        return Outcome("crashed", None, f"worker died: {type(exc).__name__}", elapsed)


def run_tasks(
    items: Iterable[Any],
    submit: Callable[[Any], Any],
    done: Callable[[Any, Outcome], None],
    *,
    timeout: float,
    slots: int,
) -> None:
    """Submit ``submit(item)`` for every item, at most ``slots`` at once, and call ``done(item, outcome)`` as each
    ends (``timeout`` seconds each, module doc). Ctrl-C cancels the runs in flight and is raised again."""
    import ray

    if not timeout > 0:
        raise BatchError(f"--timeout must be a positive number of seconds, got {timeout!r}")
    pending = list(items)[::-1]
    flying: dict[Any, tuple[Any, float]] = {}  # ref -> (item, submitted at)
    try:
        while pending or flying:
            while pending and len(flying) < slots:
                item = pending.pop()
                flying[submit(item)] = (item, time.monotonic())
            first_deadline = min(t0 for _, t0 in flying.values()) + timeout
            wait = max(0.0, min(1.0, first_deadline - time.monotonic()))
            ready, _ = ray.wait(list(flying), num_returns=1, timeout=wait)
            if ready:
                ready, _ = ray.wait(list(flying), num_returns=len(flying), timeout=0)
            for ref in ready:
                item, t0 = flying.pop(ref)
                done(item, _outcome_of(ref, t0))
            now = time.monotonic()
            for ref in [r for r, (_, t0) in flying.items() if now - t0 >= timeout]:
                item, t0 = flying.pop(ref)
                ray.cancel(ref, force=True)  # kills the worker: a hung run cannot be asked to stop
                done(item, Outcome("timeout", None, "timeout", now - t0))
    except KeyboardInterrupt:
        for ref in flying:
            ray.cancel(ref, force=True)
        raise
