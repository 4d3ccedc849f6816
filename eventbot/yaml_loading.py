"""The one YAML loader of the project: bounded in size, alias expansion and depth; duplicate keys are errors.

Every YAML file the project reads (tracker configs, world files, ROS camera_info calibrations) goes through
:func:`load_yaml`. It uses libyaml's C parser where PyYAML was built with it (``yaml.CSafeLoader``, about 10x the
pure-Python speed) and only the safe constructors. Before any Python object is built it checks the parsed node
graph, so a small file whose aliases expand to a billion nodes (the "billion laughs" shape) is refused in
milliseconds with a short message, instead of exhausting memory in whatever walks or prints the result later.
A key given twice in one mapping is an error naming the key and both lines (PyYAML silently keeps the last one).

:func:`read_text_limited` is the size-checked read underneath, also used for JSON and TOML files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from eventbot.errors import EventbotError, quote, shorten

# 256 KiB: 100x the shipped worlds (~2 KB), ~4,000 obstacles; configs and calibrations are < 10 KB. Parsing costs
# ~1.5 s per MB on this project's machines before any other check can run: the size bounds that cost
MAX_BYTES = 262_144
MAX_NODES = 200_000  # scalars + lists + mappings after alias expansion: ~20k obstacles, far beyond any scene
MAX_DEPTH = 64  # nesting of lists/mappings; the project's files nest at most 4 deep

_Base: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_MERGE_TAG = "tag:yaml.org,2002:merge"


def read_text_limited(
    path: str | os.PathLike,
    *,
    max_bytes: int = MAX_BYTES,
    error: type[EventbotError] = EventbotError,
    what: str = "file",
) -> str:
    """The UTF-8 text of ``path``; ``error`` naming the file when it is larger than ``max_bytes`` or not UTF-8.

    The size is checked before reading (a 50 MB file costs a ``stat``) and again while reading (a pipe or a file
    that grows has no trustworthy size)."""
    p = Path(path)
    size = p.stat().st_size
    if size > max_bytes:
        raise error(f"{p}: the {what} is {size:,} bytes, more than the limit of {max_bytes:,}")
    with open(p, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise error(f"{p}: the {what} is more than the limit of {max_bytes:,} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise error(
            f"{p}: line {line}: the {what} is not UTF-8 text (byte {quote(data[e.start : e.start + 1])} "
            f"at offset {e.start})"
        ) from None


class _Refused(yaml.YAMLError):
    """A limit of :func:`load_yaml` was hit (the message is already bounded)."""


class _BoundedLoader(_Base):  # type: ignore[misc, valid-type]
    """Safe loading with duplicate keys refused; limits are checked in :func:`_check_graph` before construction."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG:  # "<<: *base" keys may be overridden: that is their purpose
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base constructor reports it
                    continue
                if first is not None:
                    raise _Refused(
                        f"line {line}: duplicate key {quote(key, 80)} (first given on line {first})"
                    )
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


def _children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_graph(root, max_nodes: int, max_depth: int) -> None:
    """Refuse a node graph whose expansion (aliases followed) exceeds ``max_nodes`` or ``max_depth``, or that
    refers to itself. Linear in the number of distinct nodes: each collection's expanded size is computed once."""
    scalar = yaml.ScalarNode
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            kids = _children(node)
            total, deepest = 1, 0
            for k in kids:
                if isinstance(k, scalar):
                    total += 1
                else:
                    total += size[id(k)]
                    deepest = max(deepest, depth[id(k)])
            size[key], depth[key] = total, deepest + 1
            on_path.discard(key)
            if total > max_nodes:
                line = node.start_mark.line + 1
                if len(size) < max_nodes // 10:
                    raise _Refused(
                        f"line {line}: aliases expand the document to more than {max_nodes:,} values "
                        "(an alias bomb?)"
                    )
                raise _Refused(f"line {line}: the document holds more than {max_nodes:,} values")
            continue
        if key in size or isinstance(node, scalar):
            continue
        if key in on_path:
            raise _Refused(f"line {node.start_mark.line + 1}: an alias refers to the value that contains it")
        on_path.add(key)
        if len(on_path) > max_depth:
            raise _Refused(f"line {node.start_mark.line + 1}: nested more than {max_depth} levels deep")
        stack.append((node, True))
        stack.extend((k, False) for k in _children(node) if not isinstance(k, scalar) and id(k) not in size)


def _yaml_error_text(e: yaml.YAMLError) -> str:
    """One bounded line: where, then what (PyYAML's own text spans lines and names "<unicode string>")."""
    if isinstance(e, yaml.MarkedYAMLError) and e.problem:
        mark = e.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        context = f" ({e.context})" if e.context else ""
        return shorten(f"not valid YAML: {where}{e.problem}{context}", 400)
    return shorten(f"not valid YAML: {' '.join(str(e).split())}", 400)


def load_yaml(
    path: str | os.PathLike,
    *,
    error: type[EventbotError] = EventbotError,
    max_bytes: int = MAX_BYTES,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
    what: str = "YAML file",
) -> Any:
    """The single YAML document in ``path`` as plain Python values (``None`` for an empty file).

    Raises ``error`` (the caller's package error, an :class:`EventbotError`) with a message that starts with the
    file's name and is at most a few hundred characters: for a file over ``max_bytes``, text that is not UTF-8 or
    not YAML, more than one document, aliases expanding past ``max_nodes`` values, nesting past ``max_depth``, a
    self-referring alias or a duplicate key (named, with its line)."""
    p = Path(path)
    text = read_text_limited(p, max_bytes=max_bytes, error=error, what=what)
    return parse_yaml(text, str(p), error=error, max_nodes=max_nodes, max_depth=max_depth)


def parse_yaml(
    text: str,
    source: str = "<string>",
    *,
    error: type[EventbotError] = EventbotError,
    max_nodes: int = MAX_NODES,
    max_depth: int = MAX_DEPTH,
) -> Any:
    """:func:`load_yaml` for text already read; ``source`` names it in messages."""
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_graph(node, max_nodes, max_depth)
        return loader.construct_document(node)
    except _Refused as e:
        raise error(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        raise error(f"{source}: {_yaml_error_text(e)}") from None
    except RecursionError:
        raise error(f"{source}: nested too deeply to read") from None
    finally:
        loader.dispose()


__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_NODES", "load_yaml", "parse_yaml", "read_text_limited"]
