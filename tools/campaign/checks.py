"""The campaign file's node checks: each problem ``file:line: key: expected ..., got ...``, and
the parsers of its fields (distributions, perturbations, controllers, sets, gains, tune)."""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from auvftc import config_build
from auvftc.schema import Config
from auvftc.tools.campaign.suite import CONTROLLERS, TUNE_WEIGHTS, Dist, Perturbation, TuneSpec


class Checker:
    """Problems of one campaign file, each ``file:line: key: expected ..., got ...``."""

    def __init__(self, source: str):
        self.source = source
        self.items: list[str] = []

    def add(self, node: yaml.Node | None, key: str, msg: str) -> None:
        line = f":{node.start_mark.line + 1}" if node is not None else ""
        self.items.append(f"{self.source}{line}: {key}: {msg}")

    def mapping(self, node: yaml.Node, key: str) -> list[tuple[yaml.Node, yaml.Node]] | None:
        if not isinstance(node, yaml.MappingNode):
            self.add(node, key, f"expected a mapping, got {describe(node)}")
            return None
        return node.value

    def sequence(self, node: yaml.Node, key: str) -> list[yaml.Node] | None:
        if not isinstance(node, yaml.SequenceNode):
            self.add(node, key, f"expected a list, got {describe(node)}")
            return None
        return node.value

    def number(self, node: yaml.Node, key: str, integer: bool = False, lo: float | None = None) -> float | None:
        v = node_value(node)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and integer and not isinstance(v, int):
            ok = False
        if ok and lo is not None and v < lo:
            ok = False
        if not ok:
            what = "an integer" if integer else "a number"
            bound = f" >= {lo:g}" if lo is not None else ""
            self.add(node, key, f"expected {what}{bound}, got {describe(node)}")
            return None
        return v


def describe(node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return repr(node_value(node)) if node.value != "" else "nothing"
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def node_value(node: yaml.Node) -> Any:
    return config_build.scalar(node) if isinstance(node, yaml.ScalarNode) else None


def _plain(node: yaml.Node) -> Any:
    """A YAML node as plain data (for choice values)."""
    if isinstance(node, yaml.ScalarNode):
        return node_value(node)
    if isinstance(node, yaml.SequenceNode):
        return [_plain(n) for n in node.value]
    return {node_value(k): _plain(v) for k, v in node.value}


def schema_leaf(dotted: str) -> tuple[Any, str | None]:
    """The type of config key ``dotted`` (Optional unwrapped), or an error message."""
    tp: Any = Config
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(tp):
            return None, f"unknown key ({'.'.join(parts[:i])} is not a section)"
        names = [f.name for f in dataclasses.fields(tp) if f.name != "source"]
        if part not in names:
            close = difflib.get_close_matches(part, names, n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            where = ".".join(parts[:i]) or "the top level"
            return None, f"unknown key ({hint}known in {where}: {', '.join(sorted(names))})"
        tp = typing.get_type_hints(tp)[part]
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            tp = next(a for a in typing.get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return None, "is a section, not a key (perturb its keys)"
    return tp, None


def _numeric(tp: Any) -> bool:
    if tp in (int, float):
        return True
    return typing.get_origin(tp) is tuple and all(a in (int, float, Ellipsis) for a in typing.get_args(tp))


def _parse_dist(node: yaml.Node, key: str, chk: Checker, numeric: bool, integer: bool) -> Dist | None:
    if isinstance(node, (yaml.ScalarNode, yaml.SequenceNode)):
        return Dist("const", (_plain(node),), integer=integer)
    items = chk.mapping(node, key)
    if items is None:
        return None
    kinds = ("uniform", "loguniform", "normal", "choice")
    kind, args, clip, op, bad = None, None, None, "set", False
    for k_node, v_node in items:
        k = node_value(k_node)
        sub = f"{key}.{k}"
        if k in kinds:
            if kind is not None:
                chk.add(k_node, sub, f"expected one distribution, got {kind} and {k}")
                bad = True
                continue
            kind = k
            args = _dist_args(k, v_node, sub, chk)
            bad = bad or args is None
        elif k == "clip":
            lst = chk.sequence(v_node, sub)
            vals = [chk.number(n, sub) for n in lst] if lst is not None else None
            if vals is None or len(vals) != 2 or None in vals or not vals[0] <= vals[1]:
                if vals is not None and None not in vals:
                    chk.add(v_node, sub, f"expected [lo, hi] with lo <= hi, got {vals}")
                bad = True
            else:
                clip = (float(vals[0]), float(vals[1]))
        elif k == "op":
            op = node_value(v_node)
            if op not in ("set", "scale", "add"):
                chk.add(v_node, sub, f"expected one of set, scale, add, got {describe(v_node)}")
                bad = True
        else:
            close = difflib.get_close_matches(str(k), [*kinds, "clip", "op"], n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            chk.add(k_node, sub, f"unknown key ({hint}known: {', '.join((*kinds, 'clip', 'op'))})")
            bad = True
    if kind is None and not bad:
        chk.add(node, key, f"expected a distribution: one of {', '.join(kinds)} (or a constant)")
        return None
    if bad:
        return None
    if not numeric and (kind != "choice" or op != "set"):
        chk.add(node, key, "this key is not numeric: only choice (with op: set) or a constant applies")
        return None
    return Dist(kind, tuple(args), clip, op, integer)


def _dist_args(kind: str, node: yaml.Node, key: str, chk: Checker) -> tuple | None:
    if kind == "choice":
        lst = chk.sequence(node, key)
        if lst is not None and not lst:
            chk.add(node, key, "expected a non-empty list of values")
            return None
        return None if lst is None else tuple(_plain(n) for n in lst)
    names = ("mean", "std") if kind == "normal" else ("lo", "hi")
    if isinstance(node, yaml.MappingNode):
        by = {node_value(k): v for k, v in node.value}
        unknown = [k for k in by if k not in names]
        if unknown or len(by) != 2:
            chk.add(node, key, f"expected {{{names[0]}: ..., {names[1]}: ...}}, got keys {sorted(map(str, by))}")
            return None
        nodes = [by[n] for n in names]
    else:
        lst = chk.sequence(node, key)
        if lst is None:
            return None
        if len(lst) != 2:
            chk.add(node, key, f"expected [{names[0]}, {names[1]}], got {len(lst)} items")
            return None
        nodes = lst
    a, b = (chk.number(n, key) for n in nodes)
    if a is None or b is None:
        return None
    if kind == "normal" and b < 0:
        chk.add(node, key, f"expected std >= 0, got {b:g}")
        return None
    if kind in ("uniform", "loguniform") and not a < b:
        chk.add(node, key, f"expected lo < hi, got [{a:g}, {b:g}]")
        return None
    if kind == "loguniform" and not a > 0:
        chk.add(node, key, f"expected 0 < lo for loguniform, got {a:g}")
        return None
    return float(a), float(b)


def gains_field(node: yaml.Node, chk: Checker, base: Path, check_files: bool) -> dict[str, Path]:
    """``gains: {controller: FILE}`` (paths relative to the campaign file)."""
    out = {}
    for k_node, v_node in chk.mapping(node, "gains") or []:
        ctrl = node_value(k_node)
        key = f"gains.{ctrl}"
        if ctrl not in CONTROLLERS:
            chk.add(k_node, key, f"expected a controller ({', '.join(CONTROLLERS)})")
            continue
        ref = node_value(v_node)
        if not isinstance(ref, str) or not ref:
            chk.add(v_node, key, f"expected a gains file (relative to {base}), got {describe(v_node)}")
            continue
        f = base / ref
        if check_files and not f.is_file():
            chk.add(v_node, key, f"no such gains file (relative to {base}): {ref!r}")
            continue
        out[ctrl] = f
    return out


def names_field(node: yaml.Node, key: str, chk: Checker, names: set[str]) -> list[str]:
    """A list of scenario names (``tune.train``, ``gains_apply_to``)."""
    out = []
    for i, n in enumerate(chk.sequence(node, key) or []):
        if node_value(n) not in names:
            chk.add(n, f"{key}[{i}]", f"expected a scenario name ({', '.join(sorted(names))}), got {describe(n)}")
        else:
            out.append(node_value(n))
    return out


def controllers_field(node: yaml.Node, chk: Checker) -> tuple[str, ...]:
    lst = chk.sequence(node, "controllers") or []
    out = []
    for i, n in enumerate(lst):
        v = node_value(n)
        if v not in CONTROLLERS:
            chk.add(n, f"controllers[{i}]", f"expected one of {', '.join(CONTROLLERS)}, got {describe(n)}")
        else:
            out.append(v)
    return tuple(out) or CONTROLLERS


def sets_field(node: yaml.Node, key: str, chk: Checker) -> list[tuple[yaml.ScalarNode, yaml.Node]]:
    items = chk.mapping(node, key) or []
    out = []
    for k_node, v_node in items:
        k = node_value(k_node)
        if not isinstance(k, str):
            chk.add(k_node, key, f"expected a dotted config key, got {describe(k_node)}")
            continue
        out.append((k_node, v_node))  # keys and values are checked by the config loader
    return out


def variants_field(node: yaml.Node, chk: Checker) -> list[tuple[str, list[tuple[yaml.ScalarNode, yaml.Node]]]]:
    """``variants:``: one mapping ``{name: {dotted key: value}}`` or a list of them (axes); every
    scenario is flown in every combination, one of each axis, as ``scenario/name/...`` with the
    combination's keys set last (over the campaign's and the scenario's ``set``).
    Returns (name suffix, sets) per combination."""
    axes = node.value if isinstance(node, yaml.SequenceNode) else [node]
    combos: list[tuple[str, list[tuple[yaml.ScalarNode, yaml.Node]]]] = [("", [])]
    for i, ax in enumerate(axes):
        key = f"variants[{i}]" if isinstance(node, yaml.SequenceNode) else "variants"
        items = chk.mapping(ax, key) or []
        if not items and isinstance(ax, yaml.MappingNode):
            chk.add(ax, key, "expected at least one variant {name: {dotted key: value}}")
        names = [node_value(k) for k, _ in items]
        level = []
        for k_node, v_node in items:
            name = node_value(k_node)
            if not isinstance(name, str) or not name or "/" in name:
                chk.add(k_node, key, f"expected a variant name (a string without '/'), got {describe(k_node)}")
                continue
            if names.count(name) > 1:
                chk.add(k_node, f"{key}.{name}", "duplicate variant name")
                continue
            level.append((name, sets_field(v_node, f"{key}.{name}", chk) if not _empty(v_node) else []))
        combos = [(suffix + "/" + name, sets + vsets) for suffix, sets in combos for name, vsets in level]
    return combos


def _empty(node: yaml.Node) -> bool:
    """``name:`` or ``name: {}``: a variant that sets nothing (the scenario as it is)."""
    return (isinstance(node, yaml.ScalarNode) and node.value in ("", "~", "null")) or \
        (isinstance(node, yaml.MappingNode) and not node.value)


def perturbations_field(node: yaml.Node, chk: Checker) -> tuple[Perturbation, ...]:
    out = []
    for k_node, v_node in chk.mapping(node, "perturbations") or []:
        k = node_value(k_node)
        key = f"perturbations.{k}"
        if k == "current":
            items = chk.mapping(v_node, key)
            if items is None:
                continue
            by = {node_value(a): (a, b) for a, b in items}
            for extra in set(by) - {"speed", "bearing_deg"}:
                chk.add(by[extra][0], f"{key}.{extra}", "unknown key (known: speed, bearing_deg)")
            if "speed" not in by or "bearing_deg" not in by:
                chk.add(v_node, key, "expected speed and bearing_deg distributions")
                continue
            speed = _parse_dist(by["speed"][1], f"{key}.speed", chk, True, False)
            bearing = _parse_dist(by["bearing_deg"][1], f"{key}.bearing_deg", chk, True, False)
            if speed is not None and bearing is not None:
                if speed.op != "set" or bearing.op != "set":
                    chk.add(v_node, key, "current speed and bearing are set, not scaled or added (op: set)")
                    continue
                out.append(Perturbation("current", speed, bearing))
            continue
        if not isinstance(k, str):
            chk.add(k_node, "perturbations", f"expected a dotted config key, got {describe(k_node)}")
            continue
        tp, err = schema_leaf(k)
        if err:
            chk.add(k_node, key, err)
            continue
        d = _parse_dist(v_node, key, chk, _numeric(tp), tp is int)
        if d is not None:
            out.append(Perturbation(k, d))
    return tuple(out)


def tune_field(node: yaml.Node, chk: Checker, names: set[str]) -> TuneSpec:
    kw: dict[str, Any] = {}
    for k_node, v_node in chk.mapping(node, "tune") or []:
        k = node_value(k_node)
        key = f"tune.{k}"
        if k == "train":
            kw["train"] = tuple(names_field(v_node, key, chk, names))
        elif k in ("seeds", "draws"):
            v = chk.number(v_node, key, integer=True, lo=1)
            if v is not None:
                kw[k] = int(v)
        elif k == "weights":
            w = {}
            for wk, wv in chk.mapping(v_node, key) or []:
                name = node_value(wk)
                if name not in TUNE_WEIGHTS:
                    chk.add(wk, f"{key}.{name}", f"unknown weight (known: {', '.join(TUNE_WEIGHTS)})")
                    continue
                v = chk.number(wv, f"{key}.{name}", lo=0)
                if v is not None:
                    w[name] = float(v)
            kw["weights"] = w
        else:
            chk.add(k_node, key, "unknown key (known: train, seeds, draws, weights)")
    return TuneSpec(**kw)
