"""YAML nodes -> the typed frozen dataclasses of :mod:`auvftc.schema`, every problem collected
(``file:line: key: expected ..., got ...``, the line of the node that set the key; see
:mod:`auvftc.config`, which loads and cross-checks)."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from typing import Any, Literal

import yaml


class Problems:
    def __init__(self, source: str, lines: bool = True):
        self.source = source
        self.lines = lines  # False: the text was generated (replace), its lines mean nothing
        self.items: list[str] = []
        self.nodes: dict[str, yaml.Node] = {}  # key path -> the YAML key node that set it
        self.bad: set[str] = set()  # key paths that already have a problem

    def add(self, node: yaml.Node | None, path: str, msg: str) -> None:
        """A problem at ``node`` (its file and line: overlays keep their own) or, without a
        node, at the main file."""
        where = (self.source if node is None or not self.lines
                 else f"{_mark_name(node, self.source)}:{node.start_mark.line + 1}")
        self.bad.add(path)
        self.items.append(f"{where}: {path or '<top>'}: {msg}")

    def add_cross(self, paths: tuple[str, ...], msg: str) -> None:
        """A problem involving several keys: reported at the first of them present in the file
        (that line), and not at all when one of them already has its own problem (its value
        was replaced by the default, so the comparison would be spurious)."""
        if any(p == b or b.startswith(p + "[") for p in paths for b in self.bad):
            return
        node = next((self.nodes[p] for p in paths if p in self.nodes), None)
        self.add(node, paths[0], msg)


def _mark_name(node: yaml.Node, default: str) -> str:
    name = node.start_mark.name
    return default if not name or name.startswith("<") else name


def describe(node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return repr(node.value) if node.value != "" else "nothing"
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def scalar(node: yaml.Node) -> Any:
    value = yaml.constructor.SafeConstructor().construct_object(node, deep=True)
    # YAML 1.1 reads an unquoted 1e3 as a string: take it as the number it looks like
    plain = isinstance(node, yaml.ScalarNode) and node.style is None
    if plain and isinstance(value, str) and _FLOAT_RE.fullmatch(value):
        return float(value)
    return value


_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def is_vec3(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple and typing.get_args(tp) == (float, float, float)


def _convert(tp: Any, node: yaml.Node, path: str, meta: dict, probs: Problems) -> Any:
    """Convert one YAML node to ``tp``; record problems and return None on failure."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if isinstance(node, yaml.ScalarNode) and scalar(node) is None:
            return None
        inner = [a for a in args if a is not type(None)][0]
        return _convert(inner, node, path, meta, probs)
    if dataclasses.is_dataclass(tp):
        if not isinstance(node, yaml.MappingNode):
            probs.add(node, path, f"expected a mapping (section {tp.__name__}), got {describe(node)}")
            return None
        return build(tp, node, path, probs)
    if origin is tuple:
        if is_vec3(tp) and isinstance(node, yaml.ScalarNode):
            val = _convert(float, node, path, meta, probs)
            return None if val is None else (val, val, val)
        if not isinstance(node, yaml.SequenceNode):
            probs.add(node, path, f"expected a list, got {describe(node)}")
            return None
        if len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(args[0], n, f"{path}[{i}]", meta, probs) for i, n in enumerate(node.value)]
        else:
            if len(node.value) != len(args):
                probs.add(node, path, f"expected a list of {len(args)} numbers, got {len(node.value)} items")
                return None
            items = [_convert(a, n, f"{path}[{i}]", meta, probs) for i, (a, n) in enumerate(zip(args, node.value))]
        return None if any(i is None for i in items) else tuple(items)
    if not isinstance(node, yaml.ScalarNode):
        probs.add(node, path, f"expected {_type_name(tp)}, got {describe(node)}")
        return None
    value = scalar(node)
    if origin is Literal:
        if value not in args:
            probs.add(node, path, f"expected one of {', '.join(map(str, args))}, got {value!r}")
            return None
        return value
    if tp is bool:
        if not isinstance(value, bool):
            probs.add(node, path, f"expected true or false, got {value!r}")
            return None
        return value
    if tp is str:
        if not isinstance(value, str):
            probs.add(node, path, f"expected a string, got {value!r}")
            return None
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            tp is int and not isinstance(value, int)
        ):
            probs.add(node, path, f"expected {_type_name(tp)}{_bounds(meta)}, got {value!r}")
            return None
        if not math.isfinite(value) or not _in_bounds(value, meta):
            probs.add(node, path, f"expected {_type_name(tp)}{_bounds(meta)}, got {value!r}")
            return None
        return tp(value)
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # programming error


def _type_name(tp: Any) -> str:
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(tp, str(tp))


def _bounds(meta: dict) -> str:
    parts = [f"{op} {meta[k]:g}" for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")) if k in meta]
    return f" {' and '.join(parts)}" if parts else ""


def _in_bounds(v: float, meta: dict) -> bool:
    return not (
        ("gt" in meta and not v > meta["gt"])
        or ("ge" in meta and not v >= meta["ge"])
        or ("lt" in meta and not v < meta["lt"])
        or ("le" in meta and not v <= meta["le"])
    )


def build(cls: type, node: yaml.MappingNode, path: str, probs: Problems) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name != "source"}
    kwargs: dict[str, Any] = {}
    seen: set[str] = set()
    for key_node, val_node in node.value:
        key = scalar(key_node) if isinstance(key_node, yaml.ScalarNode) else None
        if not isinstance(key, str):
            probs.add(key_node, path, f"expected a key name, got {describe(key_node)}")
            continue
        sub = f"{path}.{key}" if path else key
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            probs.add(key_node, sub, f"unknown key ({hint}known here: {', '.join(sorted(fields))})")
            continue
        if key in seen:
            probs.add(key_node, sub, "duplicate key")
        seen.add(key)
        probs.nodes[sub] = key_node
        value = _convert(hints[key], val_node, sub, dict(fields[key].metadata), probs)
        if value is not None or (_scalar_is_null(val_node) and _is_optional(hints[key])):
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # only when a required field is missing: a programming error
        probs.add(node, path, str(exc))
        return None


def _is_optional(tp: Any) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in typing.get_args(tp)


def _scalar_is_null(node: yaml.Node) -> bool:
    return isinstance(node, yaml.ScalarNode) and scalar(node) is None
