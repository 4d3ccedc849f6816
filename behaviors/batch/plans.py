"""The runs of ``eventbot-batch missions`` and ``eventbot-batch track``, resolved from the command's axes.

Missions: every run is a :class:`~behaviors.config.MissionConfig` (defaults, ``--config``, the sweep's base, the
run's values). Tracking: every run is a dataset (a folder given, or a synthetic sequence generated into
``OUT/sequences`` from its preset, duration and seed) and a tracker config (``--preset``, ``--config``, values).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from behaviors.batch.errors import BatchError
from behaviors.batch.grid import (
    FAMILIES,
    Run,
    check_unique,
    expand,
    group_of,
    load_sweep,
    parse_seeds,
    parse_set_axes,
    run_id,
    split_values,
    varying_keys,
)
from eventbot import configs
from eventbot.errors import EventbotError, quote

#: keys of a tracking run that are not tracker config keys
TRACK_KEYS = ("dataset", "sequence", "duration", "seed", "preset")


def _cli_axes(named: dict[str, list], sets: list[str]) -> dict[str, list]:
    """The axes of the named options (``--seeds``, ...; those given) and of ``--set``; a key in both is an error."""
    axes = {k: v for k, v in named.items() if v}
    for key, values in parse_set_axes(list(sets)).items():
        if key in axes:
            raise BatchError(f"--set {key}=... and the option for {key} are both given: give one")
        axes[key] = values
    return axes


def _axes(sweep_grid: dict, cli: dict[str, list]) -> dict[str, list]:
    """The sweep's axes with the command line's replacing those of the same key; the seed axis last."""
    axes = {**sweep_grid, **cli}
    if "seed" in axes:
        axes["seed"] = axes.pop("seed")
    return axes


def world_sources(families: str | None, worlds: str | None) -> list[str]:
    """``--families apartment`` and ``--worlds default,random,FILE.yaml`` -> ``world.source`` values."""
    out = []
    for fam in split_values(families) if families else []:
        if fam not in FAMILIES:
            raise BatchError(
                f"--families {quote(fam)}: unknown world family; expected one of {sorted(FAMILIES)}"
            )
        out.append(FAMILIES[fam])
    out += split_values(worlds) if worlds else []
    if len(set(out)) != len(out):
        raise BatchError(f"--families/--worlds name the same world twice: {quote(out)}")
    return out


def mission_runs(
    *,
    config: str | Path | None = None,
    families: str | None = None,
    worlds: str | None = None,
    seeds: str | None = None,
    profiles: str | None = None,
    sets: list[str] = (),
    sweep: str | Path | None = None,
) -> list[Run]:
    """Every mission of the grid, its config resolved (a bad key or value names the run)."""
    from behaviors.config import MissionError, load_mission_config

    sw = load_sweep(sweep)
    named = {
        "world.source": world_sources(families, worlds),
        "camera.profile": split_values(profiles) if profiles else [],
        "seed": parse_seeds(seeds) if seeds else [],
    }
    cli = _cli_axes(named, sets)
    combos = expand(_axes(sw.grid, cli), sw.runs)
    varying = varying_keys(combos)
    runs = []
    for values in combos:
        try:
            cfg = load_mission_config(config, {**sw.base, **values})
        except (MissionError, EventbotError) as exc:
            raise BatchError(f"run {quote(values)}: {exc}") from None
        if Path(cfg.world.source).suffix in (".yaml", ".yml"):  # the workers' folder is not this one
            cfg = cfg.with_overrides({"world.source": str(Path(cfg.world.source).resolve())})
        plain = configs.to_dict(cfg)
        runs.append(
            Run(
                kind="mission",
                run_id=run_id(plain, cfg.seed),
                group=group_of(values, varying),
                values=values,
                config=plain,
                seed=cfg.seed,
            )
        )
    return check_unique(runs)


def track_runs(
    out: str | Path,
    *,
    config: str | Path | None = None,
    presets: str | None = None,
    datasets: str | None = None,
    synthetic: str | None = None,
    duration: float | None = None,
    seeds: str | None = None,
    sets: list[str] = (),
    sweep: str | Path | None = None,
) -> list[Run]:
    """Every tracking run of the grid: datasets x presets x values; synthetic sequences x seeds."""
    sw = load_sweep(sweep)
    named = {
        "dataset": split_values(datasets) if datasets else [],
        "sequence": split_values(synthetic) if synthetic else [],
        "preset": split_values(presets) if presets else [],
        "seed": parse_seeds(seeds) if seeds else [],
    }
    cli = _cli_axes(named, sets)
    if duration is not None:
        sw.base["duration"] = duration
    combos = expand(_axes(sw.grid, cli), sw.runs)
    varying = varying_keys(combos)
    runs = [
        _track_run(Path(out).resolve(), {**sw.base, **values}, values, config, varying) for values in combos
    ]
    if not runs or any(r.dataset is None for r in runs):
        raise BatchError("eventbot-batch track: give --datasets DIR,... or --synthetic PRESET (with --seeds)")
    return check_unique(runs)


def _track_run(out: Path, merged: dict, values: dict, config, varying: list[str]) -> Run:
    """One tracking run: its dataset (given, or the synthetic sequence's folder) and its tracker config."""
    from tracker.config import ConfigError, build_config

    keys = {k: merged.get(k) for k in TRACK_KEYS}
    seed = None if keys["seed"] is None else _int(keys["seed"], "seed")
    sequence = None
    if keys["sequence"] is not None:
        if keys["dataset"] is not None:
            raise BatchError(f"run {quote(values)}: give a dataset or a synthetic sequence, not both")
        dur = _positive(keys["duration"] if keys["duration"] is not None else 2.0, "duration")
        sequence = {"preset": str(keys["sequence"]), "duration": dur, "seed": seed or 0}
        seed = sequence["seed"]
        dataset = str(out / "sequences" / f"{sequence['preset']}-{dur:g}s-seed{seed:04d}")
    else:
        dataset = None if keys["dataset"] is None else str(Path(str(keys["dataset"])).resolve())
    overrides = {k: v for k, v in merged.items() if k not in TRACK_KEYS}
    preset = None if keys["preset"] is None else str(keys["preset"])
    try:
        cfg = build_config(preset, config, overrides)
    except ConfigError as exc:
        raise BatchError(f"run {quote(values)}: {exc}") from None
    plain = {"preset": preset or "", **configs.to_dict(cfg)}
    return Run(
        kind="track",
        run_id=run_id(plain, seed, extra=json_key(dataset, sequence)),
        group=group_of(values, [k for k in varying if k != "dataset"]),
        values=values,
        config=plain,
        seed=seed,
        dataset=dataset,
        sequence=sequence,
    )


def json_key(dataset: str | None, sequence: dict | None) -> str:
    """What names a run's input in its id: the synthetic sequence's parameters, or the dataset's path."""
    import json

    return json.dumps(sequence, sort_keys=True) if sequence else str(dataset or "")


def _int(v: Any, key: str) -> int:
    try:
        f = float(v)
    except (TypeError, ValueError):
        f = -1.0
    if isinstance(v, bool) or not (math.isfinite(f) and f >= 0 and f == int(f)):
        raise BatchError(f"{key}: expected an integer >= 0, got {quote(v)}")
    return int(f)


def _positive(v: Any, key: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        f = float("nan")
    if not f > 0 or f == float("inf"):
        raise BatchError(f"{key}: expected a positive number of seconds, got {quote(v)}")
    return f
