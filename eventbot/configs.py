"""Frozen-dataclass configs from files and ``key=value`` overrides, shared by the tracker and the mission.

A config is a tree of frozen dataclasses. A YAML, TOML or JSON file, and ``--set key=value`` strings with dotted
keys (``binning.events_per_bin=2000``, ``tree.standoff=0.4``), change only the keys they name; an unknown key is an
error naming the key and the keys expected there. Values are coerced to the field's type (its annotation, or the
current value's type): booleans, integers, numbers, strings, ``None`` for optional fields, and tuples of numbers
(``640x480`` or ``[640, 480]``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from dataclasses import fields, replace
from functools import cache
from pathlib import Path
from typing import Any

from eventbot.errors import EventbotError, quote


class ConfigError(EventbotError):
    """A configuration key or value is not what the config expects."""


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _to_bool(value: Any, key: str) -> bool:
    if isinstance(value, str):
        low = value.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ConfigError(f"{key}: expected a boolean, got {quote(value)}")
    if isinstance(value, bool | int):
        return bool(value)
    raise ConfigError(f"{key}: expected a boolean, got {quote(value)}")


def _to_int(value: Any, key: str) -> int:
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{key}: expected an integer, got {quote(value)}") from None
    if not math.isfinite(f) or f != int(f):
        raise ConfigError(f"{key}: expected an integer, got {quote(value)}")
    return int(f)


def _to_float(value: Any, key: str) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{key}: expected a number, got {quote(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{key}: expected a number, got {quote(value)}") from None


def _to_tuple(value: Any, args: tuple, key: str) -> tuple:
    if isinstance(value, str):
        value = [v for v in value.replace("x", ",").replace("X", ",").split(",") if v.strip()]
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{key}: expected a list of values, got {quote(value)}")
    if args and args[-1] is not Ellipsis and len(args) != len(value):
        raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
    kinds = [args[0]] * len(value) if (args and args[-1] is Ellipsis) else list(args or [Any] * len(value))
    return tuple(_coerce_to(v, t, f"{key}[{i}]") for i, (v, t) in enumerate(zip(value, kinds)))


def _coerce_to(value: Any, hint: Any, key: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and (
            value is None or (isinstance(value, str) and value.lower() in ("none", "null"))
        ):
            return None
        rest = [a for a in args if a is not type(None)]
        return _coerce_to(value, rest[0], key) if len(rest) == 1 else value
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{key}: expected one of {list(args)}, got {quote(value)}")
        return value
    if hint is bool:
        return _to_bool(value, key)
    if hint is int:
        return _to_int(value, key)
    if hint is float:
        return _to_float(value, key)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {quote(value)}")
        return value
    if origin is tuple or hint is tuple:
        return _to_tuple(value, args, key)
    return value


@cache
def _hints(cls: type) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # an annotation that does not resolve: fall back to the current value's type
        return {}


def _coerce(value: Any, current: Any, key: str, hint: Any = None) -> Any:
    if hint is not None:
        return _coerce_to(value, hint, key)
    if isinstance(current, bool):
        return _to_bool(value, key)
    if isinstance(current, int):
        return _to_int(value, key)
    if isinstance(current, float):
        return _to_float(value, key)
    return value


def apply_overrides(cfg: Any, overrides: dict[str, Any], prefix: str = "") -> Any:
    """Return ``cfg`` with the (possibly nested) keys of ``overrides`` replaced; unknown keys raise ConfigError."""
    names = {f.name for f in fields(cfg)}
    hints = _hints(type(cfg))
    changes = {}
    for key, value in overrides.items():
        head, _, rest = str(key).partition(".")
        full = f"{prefix}{head}"
        if head not in names:
            raise ConfigError(f"unknown config key {quote(full)}; expected one of {sorted(names)}")
        current = getattr(cfg, head)
        if dataclasses.is_dataclass(current):
            sub = {rest: value} if rest else value
            if not isinstance(sub, dict):
                raise ConfigError(f"{full}: expected a table of keys, got {quote(value)}")
            changes[head] = apply_overrides(changes.get(head, current), sub, prefix=f"{full}.")
        else:
            if rest:
                raise ConfigError(f"{full} is a value, not a table (got key {quote(key)})")
            changes[head] = _coerce(value, current, full, hints.get(head))
    try:
        return replace(cfg, **changes)
    except EventbotError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix or 'config'}: {exc}") from None


def load_config_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML (.yaml/.yml), TOML (.toml) or JSON config file into a nested dict."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    from eventbot.yaml_loading import parse_yaml, read_text_limited

    text = read_text_limited(path, error=ConfigError, what="config file")  # size-checked, UTF-8
    try:
        if path.suffix in (".yaml", ".yml"):
            data = parse_yaml(text, str(path), error=ConfigError) or {}  # bounded aliases, no duplicate keys
        elif path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(
                f"{path}: unknown config format {path.suffix!r} (expected .yaml, .yml, .toml or .json)"
            )
    except ConfigError:
        raise
    except Exception as exc:  # parse errors of any of the three formats
        raise ConfigError(f"{path}: cannot parse the config: {quote(str(exc), 300)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table of keys at the top level")
    return data


def parse_set(items: list[str]) -> dict[str, str]:
    """Parse ``key=value`` strings (from ``--set``)."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--set {quote(item)}: expected key=value, e.g. tree.standoff=0.4")
        out[key.strip()] = value.strip()
    return out


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as nested plain values (tuples as lists), as written to ``config.json``."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))
