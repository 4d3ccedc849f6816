"""The runs of a batch: a grid (the product of axes) or a list, each run's config resolved before anything runs.

An axis is a config key and its values: ``--seeds 0:8`` (seeds 0..7), ``--profiles sim,real-robot``
(``camera.profile``), ``--worlds default,random`` (``world.source``), ``--families apartment``, and any key with
``--set key=v1,v2,...``. A sweep file (YAML, TOML or JSON) holds the same as tables::

    base: {max_sim_time: 60, camera.size: 320x240}   # keys every run gets
    grid: {seed: "0:8", camera.profile: [sim, real-robot]}   # axes, crossed
    runs: [{world.source: default}, {world.source: random, tree.standoff: 0.4}]   # a list, crossed with the grid

An axis given on the command line replaces the sweep file's axis of the same key. Every run's config is resolved
here (defaults, ``--config``, base, its values), so a bad key or value is an error naming it before any run starts;
the run's id is a hash of its resolved config, so re-running the same command finds the runs already done.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from behaviors.batch.errors import BatchError
from eventbot import configs
from eventbot.errors import quote

#: world families -> ``world.source`` (sim.worlds_random.FAMILIES: the random generator's families)
FAMILIES = {"apartment": "random", "office": "random:office", "maze": "random:maze", "hall": "random:hall"}
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Run:
    """One run of a batch, resolved: what the task needs and what its row of the results table names."""

    kind: str  # "mission" | "track"
    run_id: str  # unique in the batch; names the run's folder runs/<run_id>
    group: str  # the run's grid values except its seed ("camera.profile=sim world.source=random"), or "all"
    values: dict[str, Any]  # the grid's values of this run, as given
    config: dict[str, Any]  # the full resolved config (plain JSON values); the run folder's config.json
    seed: int | None = None
    dataset: str | None = None  # track: the dataset folder
    sequence: dict[str, Any] | None = (
        None  # track: the synthetic sequence to generate first (preset, duration, seed)
    )
    hook: str | None = field(
        default=None, compare=False
    )  # tests only: "raise", "hang", "kill" inside the task


def parse_seeds(text: str) -> list[int]:
    """``0:8`` (0..7), ``3``, ``0,4,9`` or ``0:4,10:12``; seeds are integers >= 0."""
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?::(\d+))?", part)
        if not m:
            raise BatchError(f"--seeds {quote(text)}: expected A:B (A..B-1), N or a comma list of them")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo + 1
        if hi <= lo:
            raise BatchError(f"--seeds {quote(part)}: the range A:B needs B > A")
        if len(out) + hi - lo > MAX_RUNS:
            raise BatchError(f"--seeds {quote(text)}: more than {MAX_RUNS} seeds")
        out.extend(range(lo, hi))
    if len(set(out)) != len(out):
        raise BatchError(f"--seeds {quote(text)}: a seed is given twice")
    return out


def split_values(text: str) -> list[str]:
    """``v1,v2,...`` split at the commas outside brackets (``camera.size=[320,240],640x480`` is two values)."""
    values, depth, cur = [], 0, ""
    for ch in str(text):
        depth += (ch in "[({") - (ch in "])}")
        if ch == "," and depth == 0:
            values.append(cur.strip())
            cur = ""
        else:
            cur += ch
    values.append(cur.strip())
    if depth != 0 or any(v == "" for v in values):
        raise BatchError(f"values {quote(text)}: expected v1,v2,... (no empty value, brackets closed)")
    return values


def parse_set_axes(items: list[str]) -> dict[str, list[str]]:
    """``--set key=v1,v2`` strings -> {key: [v1, v2]} (a key given twice is an error)."""
    axes: dict[str, list[str]] = {}
    for item in items:
        key, eq, value = str(item).partition("=")
        key = key.strip()
        if not eq or not key:
            raise BatchError(f"--set {quote(item)}: expected key=v1,v2,..., e.g. tree.standoff=0.3,0.4")
        if key in axes:
            raise BatchError(f"--set {quote(key)} is given twice: give its values as one comma list")
        axes[key] = split_values(value)
    return axes


class Sweep:
    """A sweep file: ``base`` keys, ``grid`` axes, ``runs`` list (module doc)."""

    def __init__(self, base=None, grid=None, runs=None):
        self.base: dict[str, Any] = dict(base or {})
        self.grid: dict[str, list] = {k: list(v) for k, v in (grid or {}).items()}
        self.runs: list[dict[str, Any]] = [dict(r) for r in (runs or [{}])]


def load_sweep(path: str | Path | None) -> Sweep:
    """The sweep file at ``path`` (None: an empty sweep); errors name the file and the key."""
    if path is None:
        return Sweep()
    try:
        data = configs.load_config_file(path)
    except configs.ConfigError as exc:
        raise BatchError(f"sweep file: {exc}") from None
    unknown = set(data) - {"base", "grid", "runs"}
    if unknown:
        raise BatchError(f"{path}: unknown sweep key {quote(sorted(unknown)[0])}; expected base, grid, runs")
    base, grid, runs = data.get("base") or {}, data.get("grid") or {}, data.get("runs")
    if not isinstance(base, dict) or not isinstance(grid, dict):
        raise BatchError(f"{path}: 'base' and 'grid' must be tables of config keys")
    if runs is not None and not (isinstance(runs, list) and runs and all(isinstance(r, dict) for r in runs)):
        raise BatchError(f"{path}: 'runs' must be a non-empty list of tables of config keys")
    axes = {}
    for key, values in grid.items():
        if key == "seed" and isinstance(values, str | int):
            values = parse_seeds(str(values))
        elif isinstance(values, str):
            values = split_values(values)
        elif not isinstance(values, list) or not values:
            raise BatchError(f"{path}: grid.{key} must be a non-empty list of values")
        axes[str(key)] = values
    return Sweep(_flatten(base), axes, [_flatten(r) for r in runs] if runs else None)


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables -> dotted keys (``{camera: {size: ...}}`` -> ``camera.size``)."""
    out = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def expand(axes: dict[str, list], runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each entry of ``runs`` crossed with the product of ``axes`` (the last axis varies fastest)."""
    n = len(runs)
    for values in axes.values():
        n *= len(values)
    if n > MAX_RUNS:
        raise BatchError(f"the grid has {n} runs; at most {MAX_RUNS}")
    keys = list(axes)
    return [
        {**r, **dict(zip(keys, combo))} for r in runs for combo in itertools.product(*(axes[k] for k in keys))
    ]


def run_id(config: dict[str, Any], seed: int | None, extra: str = "") -> str:
    """``seed0003-<hash>``: a hash of the resolved config (and ``extra``: the dataset), so the same run of the
    same command has the same id."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":")) + "\0" + extra
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return f"seed{seed:04d}-{digest}" if seed is not None else digest


def group_of(values: dict[str, Any], varying: list[str]) -> str:
    """The run's values of the keys that vary in the batch, the seed aside ("all" when none varies)."""
    parts = [f"{k}={_text(values[k])}" for k in varying if k != "seed" and k in values]
    return " ".join(parts) or "all"


def _text(v: Any) -> str:
    if isinstance(v, list | tuple):
        return "x".join(str(x) for x in v)
    return str(v)


def varying_keys(combos: list[dict[str, Any]]) -> list[str]:
    """The keys whose value is not the same in every run (in first-seen order)."""
    keys: list[str] = []
    for c in combos:
        keys += [k for k in c if k not in keys]
    return [k for k in keys if len({json.dumps(c.get(k), sort_keys=True, default=str) for c in combos}) > 1]


def check_unique(runs: list[Run]) -> list[Run]:
    """The runs, refusing two that resolve to the same config (the same run twice)."""
    seen: dict[str, Run] = {}
    for r in runs:
        if r.run_id in seen:
            raise BatchError(
                f"two runs of the grid resolve to the same config: {quote(seen[r.run_id].values)} and "
                f"{quote(r.values)}"
            )
        seen[r.run_id] = r
    return runs
