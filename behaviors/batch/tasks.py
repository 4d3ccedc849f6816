"""What one task of a batch does, in its own worker process: one mission, one tracking run, or one synthetic sequence.

Each function takes and returns plain values (Ray sends them between processes): the run's resolved config and its
folder in, the row's fields out. The run folder is written by the project's own commands' code
(:func:`behaviors.mission.run_mission`, :func:`tracker.run.run_tracking`), so ``RUN/config.json`` replays the run
with ``eventbot-mission --config`` (or ``eventbot-track DATASET --config``). Unless ``keep_outputs``, the folder is
then pruned to its summary and config (missions: ``summary.json``, ``config.json``, ``tree_final.txt``; tracking
also ``metrics.json``): maps, tick logs, overlays and tracks are what makes thousands of runs large.

Missions and tracking runs run in a child process forked from the worker's warm fork server
(:func:`behaviors.batch.isolation.call_isolated`): their own process state, without a worker's start-up each.

``hook`` is for the tests of the batch alone: ``"raise"`` raises, ``"hang"`` sleeps far past any time limit,
``"kill"`` kills the run's process (SIGKILL), ``"kill-worker"`` the Ray worker itself, each before the run starts.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from behaviors.batch.errors import BatchError
from behaviors.batch.isolation import call_isolated

KEEP = {".eventbot-run.json", "summary.json", "config.json", "tree_final.txt", "metrics.json"}


class InjectedFailure(RuntimeError):
    """The failure a test asks a task for (``hook="raise"``)."""


def _apply_hook(hook: str | None) -> None:
    if hook is None:
        return
    if hook == "raise":
        raise InjectedFailure("injected failure (test hook)")
    if hook == "hang":
        time.sleep(3600.0)
    elif hook in ("kill", "kill-worker"):  # "kill-worker" is applied in the worker, before the run's process
        os.kill(os.getpid(), signal.SIGKILL)
    else:
        raise BatchError(f"unknown test hook {hook!r}")


def _prune(folder: Path) -> None:
    """Keep the summary and the config of a run folder (module doc)."""
    for p in folder.iterdir():
        if p.name in KEEP:
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def mission_task(
    config: dict[str, Any], out: str, keep_outputs: bool = False, hook: str | None = None
) -> dict:
    """Run the mission of ``config`` (a resolved :class:`MissionConfig` as plain values) into ``out``, in a process
    of its own; returns ``{"summary", "config", "worker"}`` (the config as the run folder holds it)."""
    if hook == "kill-worker":
        _apply_hook(hook)
    return call_isolated(_mission, config, out, keep_outputs, hook)


def _mission(config: dict[str, Any], out: str, keep_outputs: bool, hook: str | None) -> dict:
    _apply_hook(hook)
    from behaviors.config import load_mission_config
    from behaviors.mission import run_mission

    folder = Path(out)
    run_mission(load_mission_config(None, config), folder, figures=keep_outputs)  # no figures to prune
    # the files eventbot-mission writes (strict JSON: no NaN or infinities)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    resolved = json.loads((folder / "config.json").read_text(encoding="utf-8"))
    if not keep_outputs:
        _prune(folder)
    return {"summary": summary, "config": resolved, "worker": _worker()}


def sequence_task(preset: str, duration: float, seed: int, out: str) -> dict:
    """Generate a synthetic sequence with exact ground truth into ``out`` (``eventbot-events sequence``).

    It runs the command in a child process: the simulator is built by its own front ends, and the batch (in
    :mod:`behaviors`, whose only simulator user is the mission session) does not import it."""
    cmd = [
        sys.executable,
        "-m",
        "sim.events_cli",
        "sequence",
        "--preset",
        preset,
        "--duration",
        repr(duration),
    ]
    cmd += ["--seed", str(seed), "--out", out, "--no-progress"]
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
        raise BatchError(f"eventbot-events sequence --preset {preset} --seed {seed}: {tail[:300]}")
    return {"out": out, "worker": _worker()}


def track_task(
    dataset: str, config: dict[str, Any], out: str, keep_outputs: bool = False, hook: str | None = None
) -> dict:
    """Track ``dataset`` with ``config`` (``{"preset": name, **TrackerConfig}``) into ``out``, in a process of its
    own, and score the tracks against the dataset's ``gt_tracks.txt`` when it has one; returns
    ``{"summary", "metrics", "config", "worker"}``."""
    return call_isolated(_track, dataset, config, out, keep_outputs, hook)


def _track(dataset: str, config: dict[str, Any], out: str, keep_outputs: bool, hook: str | None) -> dict:
    _apply_hook(hook)
    from tracker.config import build_config
    from tracker.run import run_tracking

    conf = dict(config)
    preset = conf.pop("preset", "") or None
    cfg = build_config(preset, None, _dotted(conf))
    folder = Path(out)
    summary = run_tracking(Path(dataset), folder, cfg, progress=False, cache=False, preset_name=preset or "")
    metrics = _score(Path(dataset), folder)
    if metrics is not None:
        (folder / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float), encoding="utf-8")
    resolved = json.loads((folder / "config.json").read_text(encoding="utf-8"))
    if not keep_outputs:
        _prune(folder)
    small = _finite({k: v for k, v in summary.items() if k not in ("config", "stats")})
    return {"summary": small, "metrics": metrics, "config": resolved, "worker": _worker()}


def _dotted(table: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_dotted(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _score(dataset: Path, folder: Path) -> dict | None:
    """te_5, age_5 and the rest of ``eventbot-track eval``'s summary, against ``gt_tracks.txt`` (None without)."""
    gt = dataset / "gt_tracks.txt"
    if not gt.is_file():
        return None
    from tracker.metrics import evaluate_tracks
    from tracker.tracks import read_tracks

    result = evaluate_tracks(read_tracks(folder / "tracks.txt", allow_empty=True), read_tracks(gt))
    return _finite(result.summary())


def _finite(o: Any) -> Any:
    """Plain JSON values: NaN and infinities (no track alive at 5 px) become None."""
    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_finite(v) for v in o]
    if hasattr(o, "item") and not isinstance(o, str | bytes):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o
