"""`auvftc campaign SUITE`: Monte Carlo campaigns of offline runs on a Dask cluster.

A campaign expands scenarios x controllers x seeds x perturbation draws into runs. Each run is
one :func:`auvftc.missions.offline.run` of its resolved config (a pure function of it), executed
by a Dask worker: a local cluster (one single-threaded worker process per core) or an existing
scheduler (``--scheduler tcp://HOST:PORT``: ``dask scheduler`` / ``dask worker``, dask-jobqueue,
Kubernetes; docs/campaigns.md). Results are one CSV row per run under ``--out``, appended and
flushed as runs finish; a rerun skips the runs already there (keyed by a hash of the run's
resolved config, controller, seed and draw). A run that raises, or whose worker dies more often
than the scheduler allows, is a row with its error, never the end of the campaign.

SUITE is a directory of scenario configs (full config YAMLs), a single config YAML, or a
campaign YAML (a file with ``scenarios:``)::

    seed: 1                      # base seed of the draws and of the noise seeds
    scenarios:
      - vehicle_realistic        # a preset name, or a path relative to this file
      - {name: fig8, config: vehicle_realistic, set: {trajectory.kind: figure8}}
    set: {simulation.duration_s: 60}       # dotted config keys applied to every scenario
    controllers: [paper, dsc, pid]
    seeds: 3                     # noise seeds per run (disturbance.seed, sensors.seed)
    draws: 2                     # perturbation draws per scenario
    perturbations:
      plant.mass_factor: {uniform: [0.8, 1.2]}
      plant.damping_factor: {normal: [1.0, 0.15], clip: [0.5, 1.5]}
      sensors.gps.noise_std_m: {choice: [0.02, 0.05, 0.1]}
      plant.initial.x: {uniform: [-1, 1], op: add}
      current: {speed: {uniform: [0, 0.3]}, bearing_deg: {uniform: [0, 360]}}
    tune: {train: [vehicle_realistic], weights: {chatter: 0.001, saturation: 0.5}}
    gains: {pid: gains/pid.yaml}  # config fragments (auvftc tune --out) for that controller's runs
    gains_apply_to: [vehicle_realistic]   # the scenarios that take them (default: all)

Draws depend on (seed, scenario name, draw index) only, and noise seeds on (seed, seed index):
every controller flies the same perturbed vehicles in the same noise (common random numbers).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import difflib
import hashlib
import json
import math
import os
import queue
import socket
import sys
import time
import traceback
import types
import typing
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from auvftc import config as config_mod
from auvftc.config import ConfigError
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.autopilot import KINDS as CONTROLLERS

RESULTS_FILE = "runs.csv"
TASK_RETRIES = 1  # a run that raised inside Dask itself (execute_run catches its own errors)
BOOTSTRAP_RESAMPLES = 2000
# derived per-run figures the report and the tuner use (name, unit label)
FIGURES = (
    ("pos_rmse", "steady position RMSE sqrt(rmse_x^2 + rmse_y^2) [m]"),
    ("heading_rmse", "steady heading RMSE [rad]"),
    ("chatter_x", "surge force chatter, RMS of per-tick change [N]"),
    ("chatter_y", "sway force chatter, RMS of per-tick change [N]"),
    ("chatter_n", "yaw moment chatter, RMS of per-tick change [N m]"),
    ("saturation", "saturated ticks [fraction]"),
)
META_COLUMNS = ("run_id", "scenario", "controller", "seed", "draw", "disturbance_seed", "sensors_seed", "gains")
RESULT_COLUMNS = ("error", "wall_s", "worker", "log", *(f for f, _ in FIGURES), "chatter_force")


# ============================================================================ suite
@dataclass(frozen=True)
class Dist:
    """One distribution of a perturbation: ``kind`` with ``args``; ``clip`` bounds; ``op`` how
    the sample changes the key (set it, scale the scenario's value, add to it)."""

    kind: Literal["const", "uniform", "loguniform", "normal", "choice"]
    args: tuple[Any, ...]
    clip: tuple[float, float] | None = None
    op: Literal["set", "scale", "add"] = "set"
    integer: bool = False

    def sample(self, rng: np.random.Generator) -> Any:
        if self.kind == "const":
            v = self.args[0]
        elif self.kind == "uniform":
            v = float(rng.uniform(self.args[0], self.args[1]))
        elif self.kind == "loguniform":
            v = float(math.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        elif self.kind == "normal":
            v = float(rng.normal(self.args[0], self.args[1]))
        else:
            v = self.args[int(rng.integers(len(self.args)))]
        if self.clip is not None and isinstance(v, float):
            v = min(max(v, self.clip[0]), self.clip[1])
        if self.integer and isinstance(v, float):
            v = int(round(v))
        return v


@dataclass(frozen=True)
class Perturbation:
    """``key`` (a dotted config key, or ``current`` with ``dist`` = speed and ``bearing`` set)."""

    key: str
    dist: Dist
    bearing: Dist | None = None  # current only: bearing [deg] (speed is ``dist``)


@dataclass(frozen=True)
class Scenario:
    """``cfg``: the scenario's own config; ``gains``: controller -> (gains file, the config with
    that file merged in) for the controllers whose runs take a gains file here."""

    name: str
    cfg: Config
    gains: dict[str, tuple[str, Config]] = field(default_factory=dict)

    def config_for(self, controller: str) -> tuple[Config, str]:
        """(the config a run of ``controller`` starts from, its gains file or "")."""
        if controller in self.gains:
            path, cfg = self.gains[controller]
            return cfg, path
        return self.cfg, ""


@dataclass(frozen=True)
class TuneSpec:
    train: tuple[str, ...] = ()  # scenario names (empty = all)
    seeds: int = 1
    draws: int = 1
    weights: dict[str, float] = field(default_factory=dict)  # chatter, chatter_moment, saturation


@dataclass(frozen=True)
class Suite:
    source: str
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...] = CONTROLLERS
    seeds: int = 1
    draws: int = 1
    seed: int = 0
    perturbations: tuple[Perturbation, ...] = ()
    tune: TuneSpec = field(default_factory=TuneSpec)

    @property
    def name(self) -> str:
        return Path(self.source).stem


TUNE_WEIGHTS = ("chatter", "chatter_moment", "saturation")
CAMPAIGN_KEYS = ("scenarios", "controllers", "seeds", "draws", "seed", "set", "perturbations", "tune", "gains",
                 "gains_apply_to")
GAINS_SECTIONS = ("controller", "observer")  # what a gains file (auvftc tune --out) may set


class _Checker:
    """Problems of one campaign file, each ``file:line: key: expected ..., got ...``."""

    def __init__(self, source: str):
        self.source = source
        self.items: list[str] = []

    def add(self, node: yaml.Node | None, key: str, msg: str) -> None:
        line = f":{node.start_mark.line + 1}" if node is not None else ""
        self.items.append(f"{self.source}{line}: {key}: {msg}")

    def mapping(self, node: yaml.Node, key: str) -> list[tuple[yaml.Node, yaml.Node]] | None:
        if not isinstance(node, yaml.MappingNode):
            self.add(node, key, f"expected a mapping, got {_describe(node)}")
            return None
        return node.value

    def sequence(self, node: yaml.Node, key: str) -> list[yaml.Node] | None:
        if not isinstance(node, yaml.SequenceNode):
            self.add(node, key, f"expected a list, got {_describe(node)}")
            return None
        return node.value

    def number(self, node: yaml.Node, key: str, integer: bool = False, lo: float | None = None) -> float | None:
        v = _value(node)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and integer and not isinstance(v, int):
            ok = False
        if ok and lo is not None and v < lo:
            ok = False
        if not ok:
            what = "an integer" if integer else "a number"
            bound = f" >= {lo:g}" if lo is not None else ""
            self.add(node, key, f"expected {what}{bound}, got {_describe(node)}")
            return None
        return v


def _describe(node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return repr(_value(node)) if node.value != "" else "nothing"
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _value(node: yaml.Node) -> Any:
    return config_mod._scalar(node) if isinstance(node, yaml.ScalarNode) else None


def _plain(node: yaml.Node) -> Any:
    """A YAML node as plain data (for choice values)."""
    if isinstance(node, yaml.ScalarNode):
        return _value(node)
    if isinstance(node, yaml.SequenceNode):
        return [_plain(n) for n in node.value]
    return {_value(k): _plain(v) for k, v in node.value}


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


def _parse_dist(node: yaml.Node, key: str, chk: _Checker, numeric: bool, integer: bool) -> Dist | None:
    if isinstance(node, (yaml.ScalarNode, yaml.SequenceNode)):
        return Dist("const", (_plain(node),), integer=integer)
    items = chk.mapping(node, key)
    if items is None:
        return None
    kinds = ("uniform", "loguniform", "normal", "choice")
    kind, args, clip, op, bad = None, None, None, "set", False
    for k_node, v_node in items:
        k = _value(k_node)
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
            op = _value(v_node)
            if op not in ("set", "scale", "add"):
                chk.add(v_node, sub, f"expected one of set, scale, add, got {_describe(v_node)}")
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


def _dist_args(kind: str, node: yaml.Node, key: str, chk: _Checker) -> tuple | None:
    if kind == "choice":
        lst = chk.sequence(node, key)
        if lst is not None and not lst:
            chk.add(node, key, "expected a non-empty list of values")
            return None
        return None if lst is None else tuple(_plain(n) for n in lst)
    names = ("mean", "std") if kind == "normal" else ("lo", "hi")
    if isinstance(node, yaml.MappingNode):
        by = {_value(k): v for k, v in node.value}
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


def _dotted_overlay(items: Sequence[tuple[yaml.ScalarNode, yaml.Node]]) -> yaml.MappingNode:
    """``{a.b.c: v}`` pairs -> nested mapping nodes (marks of the dotted key: errors point there)."""
    map_tag, str_tag = "tag:yaml.org,2002:map", "tag:yaml.org,2002:str"
    root = yaml.MappingNode(map_tag, [])
    for key_node, val in items:
        parts = str(_value(key_node)).split(".")
        cur = root
        for i, part in enumerate(parts):
            k = yaml.ScalarNode(str_tag, part, key_node.start_mark, key_node.end_mark)
            if i == len(parts) - 1:
                cur.value.append((k, val))
                break
            nxt = next((v for kk, v in cur.value if kk.value == part and isinstance(v, yaml.MappingNode)), None)
            if nxt is None:
                nxt = yaml.MappingNode(map_tag, [], key_node.start_mark, key_node.end_mark)
                cur.value.append((k, nxt))
            cur = nxt
    return root


def load_scenario(path: Path, sets: Sequence[tuple[yaml.ScalarNode, yaml.Node]] = (),
                  gains: Path | None = None) -> Config:
    """A full config file with a ``gains`` file, then dotted ``sets``, merged over it, validated
    as one (each problem at its own file's line: the scenario file's, the gains file's, or the
    campaign file's for a ``set``; a ``set`` of a gain wins over the gains file)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read config file: {exc.strerror or exc}"]) from None
    source = str(path)
    root = config_mod._compose(text, source)
    if root is not None and not isinstance(root, yaml.MappingNode):
        raise ConfigError([f"{source}:1: <top>: expected a mapping of sections, got {_describe(root)}"])
    if gains is not None:
        frag = load_gains(gains)
        if root is None:
            root = frag
        else:
            config_mod._merge(root, frag)
    if sets:
        overlay = _dotted_overlay(sets)
        if root is None:
            root = overlay
        else:
            config_mod._merge(root, overlay)
    probs = config_mod._Problems(source)
    cfg = Config() if root is None else config_mod._build(Config, root, "", probs)
    if cfg is not None:
        config_mod._cross_checks(cfg, probs)
    if probs.items:
        raise ConfigError(probs.items)
    return dataclasses.replace(cfg, source=source)


def load_gains(path: Path) -> yaml.MappingNode:
    """A gains file (a config fragment as ``auvftc tune --out`` writes it) as a node tree; only
    the sections of :data:`GAINS_SECTIONS`, and not ``controller.kind`` (each run sets its own).
    Its keys and values are checked with the config it is merged into, at this file's lines."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read gains file: {exc.strerror or exc}"]) from None
    root = config_mod._compose(text, str(path))
    if not isinstance(root, yaml.MappingNode) or not root.value:
        got = "nothing" if root is None else _describe(root)
        raise ConfigError([f"{path}:1: <top>: expected a gains file (a mapping with controller and/or "
                           f"observer sections), got {got}"])
    chk = _Checker(str(path))
    for k_node, v_node in root.value:
        k = _value(k_node)
        if k not in GAINS_SECTIONS:
            chk.add(k_node, str(k), f"not a gains section (a gains file sets {' and '.join(GAINS_SECTIONS)} "
                                    "keys only)")
        elif k == "controller" and isinstance(v_node, yaml.MappingNode):
            for kk, _ in v_node.value:
                if _value(kk) == "kind":
                    chk.add(kk, "controller.kind", "not a gain: each run sets its own controller")
    if chk.items:
        raise ConfigError(chk.items)
    return root


def _scenario_path(name: str, base: Path) -> Path | None:
    rel = base / name
    if rel.is_file():
        return rel
    p = config_mod.resolve_path(name)
    return p if p.is_file() else None


def load_suite(path: str | Path, gains: dict[str, str | Path] | None = None, use_gains: bool = True) -> Suite:
    """SUITE -> :class:`Suite`; ConfigError with every problem (file:line: key: ...).

    ``gains``: controller -> gains file (paths as given), over the campaign file's ``gains:``;
    ``use_gains`` False: no gains file at all (each scenario's own gains; the files are not read)."""
    extra = {c: Path(f) for c, f in (gains or {}).items()}
    for c, f in extra.items():
        if c not in CONTROLLERS:
            raise ConfigError([f"--gains {c}={f}: expected a controller from {', '.join(CONTROLLERS)}"])
        if not f.is_file():
            raise ConfigError([f"--gains {c}={f}: no such gains file"])
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix in (".yaml", ".yml") and f.is_file())
        if not files:
            raise ConfigError([f"{p}: no scenario configs (*.yaml) in this directory"])
        scenarios, problems = _scenarios([(f.stem, f, []) for f in files], extra if use_gains else {}, None)
        if problems:
            raise ConfigError(problems)
        return Suite(str(p), tuple(scenarios))
    if not p.is_file():
        resolved = config_mod.resolve_path(str(path))
        if not resolved.is_file():
            raise ConfigError([f"{p}: no such campaign file, scenario directory or preset"])
        p = resolved
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read: {exc.strerror or exc}"]) from None
    root = config_mod._compose(text, str(p))
    if not (isinstance(root, yaml.MappingNode) and any(_value(k) == "scenarios" for k, _ in root.value)):
        scenarios, problems = _scenarios([(p.stem, p, [])], extra if use_gains else {}, None)  # one full config
        if problems:
            raise ConfigError(problems)
        return Suite(str(p), tuple(scenarios))
    return _parse_campaign(root, p, extra, use_gains)


Recipe = tuple[str, Path, list[tuple[yaml.ScalarNode, yaml.Node]]]  # scenario name, config file, sets


def _scenarios(recipes: Sequence[Recipe], gains: dict[str, Path],
               apply_to: set[str] | None) -> tuple[list[Scenario], list[str]]:
    """The scenarios, each with its config per gains file (``apply_to``: the scenarios that take
    them, None = all); every problem, each once."""
    out, problems = [], []
    for name, f, sets in recipes:
        try:
            cfg = load_scenario(f, sets)
        except ConfigError as exc:
            problems += exc.problems
            continue
        by_ctrl = {}
        if apply_to is None or name in apply_to:
            for ctrl, gf in gains.items():
                try:
                    by_ctrl[ctrl] = (str(gf), load_scenario(f, sets, gf))
                except ConfigError as exc:
                    problems += exc.problems
        out.append(Scenario(name, cfg, by_ctrl))
    return out, list(dict.fromkeys(problems))


def _parse_campaign(root: yaml.MappingNode, path: Path, extra_gains: dict[str, Path] | None = None,
                    use_gains: bool = True) -> Suite:
    chk = _Checker(str(path))
    top: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for k_node, v_node in root.value:
        k = _value(k_node)
        if k not in CAMPAIGN_KEYS:
            close = difflib.get_close_matches(str(k), CAMPAIGN_KEYS, n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            chk.add(k_node, str(k), f"unknown key ({hint}known: {', '.join(CAMPAIGN_KEYS)})")
        elif k in top:
            chk.add(k_node, k, "duplicate key")
        else:
            top[k] = (k_node, v_node)
    kw: dict[str, Any] = {}
    for name, lo in (("seeds", 1), ("draws", 1), ("seed", 0)):
        if name in top:
            v = chk.number(top[name][1], name, integer=True, lo=lo)
            if v is not None:
                kw[name] = int(v)
    if "controllers" in top:
        kw["controllers"] = _parse_controllers(top["controllers"][1], chk)
    global_sets = _parse_sets(top["set"][1], "set", chk) if "set" in top else []
    recipes: list[Recipe] = []
    lst = chk.sequence(top["scenarios"][1], "scenarios") or []
    if "scenarios" in top and not lst and isinstance(top["scenarios"][1], yaml.SequenceNode):
        chk.add(top["scenarios"][1], "scenarios", "expected at least one scenario")
    seen: dict[str, yaml.Node] = {}
    for i, node in enumerate(lst):
        key = f"scenarios[{i}]"
        name, ref, sets = None, None, list(global_sets)
        if isinstance(node, yaml.ScalarNode) and isinstance(_value(node), str):
            ref = _value(node)
        elif isinstance(node, yaml.MappingNode):
            for k_node, v_node in node.value:
                k = _value(k_node)
                if k == "name":
                    name = _value(v_node) if isinstance(_value(v_node), str) else None
                    if name is None:
                        chk.add(v_node, f"{key}.name", f"expected a string, got {_describe(v_node)}")
                elif k == "config":
                    ref = _value(v_node) if isinstance(_value(v_node), str) else None
                    if ref is None:
                        chk.add(v_node, f"{key}.config", f"expected a file or preset name, got {_describe(v_node)}")
                elif k == "set":
                    sets += _parse_sets(v_node, f"{key}.set", chk)
                else:
                    chk.add(k_node, f"{key}.{k}", "unknown key (known: name, config, set)")
            if ref is None and not any(_value(k) == "config" for k, _ in node.value):
                chk.add(node, f"{key}.config", "missing: the scenario's config file or preset name")
        else:
            chk.add(node, key, f"expected a config file or preset name, or {{name, config, set}}, got "
                               f"{_describe(node)}")
        if ref is None:
            continue
        f = _scenario_path(ref, path.parent)
        if f is None:
            chk.add(node, key, f"no such config file (relative to {path.parent}) or preset: {ref!r}")
            continue
        name = name or Path(ref).stem
        if name in seen:
            chk.add(node, key, f"duplicate scenario name {name!r} (give one a name:)")
            continue
        seen[name] = node
        recipes.append((name, f, sets))
    if "scenarios" not in top:
        chk.add(root, "scenarios", "missing: the list of scenarios")
    perts = _parse_perturbations(top["perturbations"][1], chk) if "perturbations" in top else ()
    tune = _parse_tune(top["tune"][1], chk, set(seen)) if "tune" in top else TuneSpec()
    gains = _parse_gains(top["gains"][1], chk, path.parent, use_gains) if "gains" in top else {}
    apply_to = _parse_names(top["gains_apply_to"][1], "gains_apply_to", chk, set(seen)) \
        if "gains_apply_to" in top else None
    gains = {**gains, **(extra_gains or {})} if use_gains else {}
    scenarios, config_problems = _scenarios(recipes, gains, None if apply_to is None else set(apply_to))
    if chk.items or config_problems:
        raise ConfigError(chk.items + config_problems)
    return Suite(str(path), tuple(scenarios), perturbations=perts, tune=tune, **kw)


def _parse_gains(node: yaml.Node, chk: _Checker, base: Path, check_files: bool) -> dict[str, Path]:
    """``gains: {controller: FILE}`` (paths relative to the campaign file)."""
    out = {}
    for k_node, v_node in chk.mapping(node, "gains") or []:
        ctrl = _value(k_node)
        key = f"gains.{ctrl}"
        if ctrl not in CONTROLLERS:
            chk.add(k_node, key, f"expected a controller ({', '.join(CONTROLLERS)})")
            continue
        ref = _value(v_node)
        if not isinstance(ref, str) or not ref:
            chk.add(v_node, key, f"expected a gains file (relative to {base}), got {_describe(v_node)}")
            continue
        f = base / ref
        if check_files and not f.is_file():
            chk.add(v_node, key, f"no such gains file (relative to {base}): {ref!r}")
            continue
        out[ctrl] = f
    return out


def _parse_names(node: yaml.Node, key: str, chk: _Checker, names: set[str]) -> list[str]:
    """A list of scenario names (``tune.train``, ``gains_apply_to``)."""
    out = []
    for i, n in enumerate(chk.sequence(node, key) or []):
        if _value(n) not in names:
            chk.add(n, f"{key}[{i}]", f"expected a scenario name ({', '.join(sorted(names))}), got {_describe(n)}")
        else:
            out.append(_value(n))
    return out


def _parse_controllers(node: yaml.Node, chk: _Checker) -> tuple[str, ...]:
    lst = chk.sequence(node, "controllers") or []
    out = []
    for i, n in enumerate(lst):
        v = _value(n)
        if v not in CONTROLLERS:
            chk.add(n, f"controllers[{i}]", f"expected one of {', '.join(CONTROLLERS)}, got {_describe(n)}")
        else:
            out.append(v)
    return tuple(out) or CONTROLLERS


def _parse_sets(node: yaml.Node, key: str, chk: _Checker) -> list[tuple[yaml.ScalarNode, yaml.Node]]:
    items = chk.mapping(node, key) or []
    out = []
    for k_node, v_node in items:
        k = _value(k_node)
        if not isinstance(k, str):
            chk.add(k_node, key, f"expected a dotted config key, got {_describe(k_node)}")
            continue
        out.append((k_node, v_node))  # keys and values are checked by the config loader
    return out


def _parse_perturbations(node: yaml.Node, chk: _Checker) -> tuple[Perturbation, ...]:
    out = []
    for k_node, v_node in chk.mapping(node, "perturbations") or []:
        k = _value(k_node)
        key = f"perturbations.{k}"
        if k == "current":
            items = chk.mapping(v_node, key)
            if items is None:
                continue
            by = {_value(a): (a, b) for a, b in items}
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
            chk.add(k_node, "perturbations", f"expected a dotted config key, got {_describe(k_node)}")
            continue
        tp, err = schema_leaf(k)
        if err:
            chk.add(k_node, key, err)
            continue
        d = _parse_dist(v_node, key, chk, _numeric(tp), tp is int)
        if d is not None:
            out.append(Perturbation(k, d))
    return tuple(out)


def _parse_tune(node: yaml.Node, chk: _Checker, names: set[str]) -> TuneSpec:
    kw: dict[str, Any] = {}
    for k_node, v_node in chk.mapping(node, "tune") or []:
        k = _value(k_node)
        key = f"tune.{k}"
        if k == "train":
            kw["train"] = tuple(_parse_names(v_node, key, chk, names))
        elif k in ("seeds", "draws"):
            v = chk.number(v_node, key, integer=True, lo=1)
            if v is not None:
                kw[k] = int(v)
        elif k == "weights":
            w = {}
            for wk, wv in chk.mapping(v_node, key) or []:
                name = _value(wk)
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


# ============================================================================ runs
@dataclass(frozen=True)
class RunSpec:
    """One run: its identity, what was drawn, and its resolved config (or why there is none)."""

    run_id: str
    scenario: str
    controller: str
    seed: int
    draw: int
    disturbance_seed: int
    sensors_seed: int
    params: dict[str, Any]
    cfg: Config | None
    error: str = ""
    gains: str = ""  # the gains file merged into the scenario's config ("": the scenario's own gains)

    def meta(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "scenario": self.scenario, "controller": self.controller,
                "seed": self.seed, "draw": self.draw, "disturbance_seed": self.disturbance_seed,
                "sensors_seed": self.sensors_seed, "gains": self.gains,
                **{f"p.{k}": _cell(v) for k, v in self.params.items()}}


def noise_seeds(base: int, seed: int) -> tuple[int, int]:
    """(disturbance.seed, sensors.seed) of seed index ``seed``."""
    a, b = np.random.SeedSequence([base, 0x5EED, seed]).generate_state(2)
    return int(a) & 0x7FFFFFFF, int(b) & 0x7FFFFFFF


def draw_rng(base: int, scenario: str, draw: int) -> np.random.Generator:
    return np.random.default_rng([base, zlib.crc32(scenario.encode()), draw])


def _get(cfg: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        cfg = getattr(cfg, part)
    return cfg


def apply_draw(cfg: Config, perts: Sequence[Perturbation], rng: np.random.Generator) -> tuple[dict, dict]:
    """Sample every perturbation in order -> (drawn values by name, config changes)."""
    drawn: dict[str, Any] = {}
    changes: dict[str, Any] = {}
    for p in perts:
        v = p.dist.sample(rng)
        if p.key == "current":
            b = p.bearing.sample(rng)
            drawn["current.speed"], drawn["current.bearing_deg"] = v, b
            changes["disturbance.current_ned"] = (v * math.cos(math.radians(b)), v * math.sin(math.radians(b)))
            continue
        drawn[p.key] = v
        base = _get(cfg, p.key)
        if p.dist.op != "set" and base is None:
            raise ConfigError([f"{p.key}: is null in this scenario: nothing to {p.dist.op}"])
        if isinstance(base, tuple) and isinstance(v, (int, float)):
            new: Any = tuple(_combine(b_, v, p.dist.op) for b_ in base)
        elif isinstance(base, (int, float)) and isinstance(v, (int, float)) and not isinstance(base, bool):
            new = _combine(base, v, p.dist.op)
        else:
            new = tuple(v) if isinstance(v, list) else v
        changes[p.key] = new
    return drawn, changes


def _combine(base: float, v: float, op: str) -> float:
    return v if op == "set" else base * v if op == "scale" else base + v


def run_key(cfg_hash: str, scenario: str, controller: str, seed: int, draw: int) -> str:
    """The resume key: the run's resolved config, controller, seed (and scenario, draw)."""
    text = json.dumps([cfg_hash, scenario, controller, seed, draw])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(suite: Suite, controllers: Sequence[str], seeds: int, draws: int,
           scenarios: Iterable[Scenario] | None = None) -> list[RunSpec]:
    """Scenarios x draws x controllers x seeds -> runs (a draw that gives an invalid config is a
    run with that error and no config). A controller's runs start from its gains file's config
    where the scenario has one (:meth:`Scenario.config_for`)."""
    if not suite.perturbations:
        draws = 1
    specs: dict[str, RunSpec] = {}
    for sc in scenarios if scenarios is not None else suite.scenarios:
        for d in range(draws):
            for ctrl in controllers:
                base, gains = sc.config_for(ctrl)
                drawn, changes, err = {}, {}, ""
                try:  # the same draw for every controller (same rng), applied to its own base config
                    drawn, changes = apply_draw(base, suite.perturbations, draw_rng(suite.seed, sc.name, d))
                except ConfigError as exc:
                    err = "config: " + "; ".join(exc.problems)
                for s in range(seeds):
                    ds, ss = noise_seeds(suite.seed, s)
                    run_changes = {**changes, "controller.kind": ctrl, "disturbance.seed": ds, "sensors.seed": ss}
                    cfg, error = None, err
                    if not error:
                        try:
                            cfg = config_mod.replace(base, **run_changes)
                        except ConfigError as exc:
                            error = "config: " + "; ".join(_strip_source(q) for q in exc.problems)
                    h = config_mod.config_hash(cfg) if cfg is not None else hashlib.sha256(
                        json.dumps([config_mod.config_hash(base), _jsonable(run_changes)]).encode()).hexdigest()
                    rid = run_key(h, sc.name, ctrl, s, d)
                    specs.setdefault(rid, RunSpec(rid, sc.name, ctrl, s, d, ds, ss, drawn, cfg, error, gains))
    return list(specs.values())


def _strip_source(problem: str) -> str:
    """'file (with keys): key: expected ...' -> 'key: expected ...' (the source is generated)."""
    head, sep, rest = problem.partition("): ")
    return rest if sep and " (with " in head else problem


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _cell(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, (list, tuple, dict)) else v


# ---------------------------------------------------------------------------- on the worker
def worker_name() -> str:
    """The Dask worker's address, else host:pid."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def execute_runs(runs: Sequence[tuple[Config, str | None]]) -> list[dict[str, Any]]:
    """Several runs in one task, one after the other: one result per run (:func:`execute_run`)."""
    return [execute_run(cfg, log) for cfg, log in runs]


def execute_run(cfg: Config, log_path: str | None = None) -> dict[str, Any]:
    """One offline run on a worker: ``{"metrics", "error", "wall_s", "cpu_s", "t_end", "worker", "log"}``. Never
    raises for the run's own failures: the error text is the result."""
    t0, cpu0 = time.perf_counter(), time.thread_time()
    out: dict[str, Any] = {"worker": worker_name(), "log": log_path or "", "metrics": None, "error": ""}
    try:
        from auvftc.missions import offline as simulate

        recorder = None
        if log_path:
            from auvftc.service.io.recorder import Recorder

            Path(log_path).parent.mkdir(parents=True, exist_ok=True)
            recorder = Recorder(cfg.recorder, cfg, run_name="campaign", path=Path(log_path),
                                synchronous=True)  # offline: inline, as simulate --out
        try:
            res = simulate.run(cfg, recorder)
        finally:
            if recorder is not None:
                recorder.close()
        out["metrics"] = res.metrics
        figs = figures(res.metrics)
        if figs["pos_rmse"] is None or not math.isfinite(figs["pos_rmse"]):
            out["error"] = "no finite steady position RMSE (diverged, or the steady window is empty)"
    except Exception as exc:  # the row records it; the campaign goes on
        out["error"] = _error_text(exc)
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.thread_time() - cpu0  # cpu_s, t_end: not in the row (the bench's figures)
    out["t_end"] = time.time()
    return out


def _error_text(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return (text[:400] + where).strip()


def figures(m: dict[str, Any] | None) -> dict[str, float | None]:
    """The derived per-run figures of :data:`FIGURES` (and ``chatter_force``) from the metrics."""
    m = m or {}

    def g(sec: str, axis: str) -> float | None:
        v = (m.get(sec) or {}).get(axis)
        return float(v) if v is not None else None

    rx, ry = g("rmse_steady", "x"), g("rmse_steady", "y")
    cx, cy = g("tau_chatter", "x"), g("tau_chatter", "y")
    sat = m.get("saturation_fraction")
    return {"pos_rmse": math.hypot(rx, ry) if rx is not None and ry is not None else None,
            "heading_rmse": g("rmse_steady", "psi"),
            "chatter_x": cx, "chatter_y": cy, "chatter_n": g("tau_chatter", "n"),
            "saturation": float(sat) if sat is not None else None,
            "chatter_force": math.hypot(cx, cy) if cx is not None and cy is not None else None}


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested metrics -> ``{"rmse_steady.x": ...}``; lists are skipped (event lists)."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif not isinstance(d, list):
        out[prefix[:-1]] = d
    return out


def metric_columns() -> list[str]:
    """Every flattened metric simulate reports (from compute_metrics on a tiny run)."""
    from auvftc.tools.metrics import compute_metrics

    t = np.arange(4) * 0.1
    z = np.zeros((4, 3))
    m = compute_metrics(t, z, z, z, z, 0.0, observer_from_s=0.0, saturated=np.zeros(4, bool))
    m.update(controller="", rate_hz=0.0, config="")
    skip = {"controller", "config"}
    return [k for k in flatten(m) if k.split(".")[0] not in skip]


def result_row(spec: RunSpec, result: dict[str, Any], mcols: Sequence[str]) -> dict[str, Any]:
    row = spec.meta()
    flat = flatten(result.get("metrics") or {})
    row.update({k: flat.get(k) for k in mcols})
    row.update(figures(result.get("metrics")))
    row.update(error=result.get("error", ""), wall_s=result.get("wall_s"), worker=result.get("worker", ""),
               log=result.get("log", ""))
    return row


# ============================================================================ results file
class Results:
    """The CSV of rows under DIR: read back for resume, appended and flushed per row."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path = path
        self.rows: list[dict[str, str]] = []
        cols = list(columns)
        if path.is_file():
            self._repair_tail()
            with open(path, newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                old = list(reader.fieldnames or [])
                self.rows = [r for r in reader if r.get("run_id") and None not in r.values()
                             and r.get("worker") is not None]
            if old != cols and old:
                cols = old + [c for c in cols if c not in old]
                self._rewrite(cols)
        self.columns = cols
        new = not path.is_file() or path.stat().st_size == 0
        self.f = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115 (closed in close())
        self.writer = csv.DictWriter(self.f, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        if new:
            self.writer.writeheader()
            self.f.flush()

    def _repair_tail(self) -> None:
        """Drop a half-written last line (a killed writer) so appending starts on a new line."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            self.path.write_bytes(data[: data.rfind(b"\n") + 1])

    def _rewrite(self, cols: list[str]) -> None:
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
            w.writeheader()
            w.writerows(self.rows)
        os.replace(tmp, self.path)

    def done_ids(self, retry_failed: bool = False) -> set[str]:
        return {r["run_id"] for r in self.rows if not (retry_failed and r.get("error"))}

    def append(self, row: dict[str, Any]) -> None:
        self.writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
        self.f.flush()
        self.rows.append({k: ("" if v is None else str(v)) for k, v in row.items()})

    def close(self) -> None:
        self.f.close()


# ============================================================================ engine
class Progress:
    """``runs done/total, failures, ETA`` on stderr, only when it is a terminal."""

    def __init__(self, total: int, label: str = "campaign", stream: Any = None):
        self.stream = stream or sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total, self.label = total, label
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.2 or self.done == self.total):
            self._last = now
            rate = self.done / max(now - self.t0, 1e-9)
            eta = (self.total - self.done) / rate if rate > 0 else 0.0
            width = 30
            fill = int(width * self.done / max(self.total, 1))
            self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs, "
                              f"{self.failed} failed, ETA {int(eta // 60)}:{int(eta % 60):02d} ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            self.stream.write("\n")
            self.stream.flush()


def _dask():
    try:
        import distributed
    except ImportError:
        raise CommandError("Dask is not installed: pip install 'auvftc[campaign]'") from None
    return distributed


class Completions:
    """Futures in the order they finish, also those added while iterating (as
    ``distributed.as_completed``, whose iterator polls every 100 ms and can miss a wake-up: the
    last result of a campaign could come up to 100 ms late). Each future's done callback puts it
    on a queue the iterator blocks on."""

    def __init__(self, futures: Iterable[Any] = ()):
        self.done: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.pending = 0
        for fut in futures:
            self.add(fut)

    def add(self, fut: Any) -> None:
        self.pending += 1
        fut.add_done_callback(self.done.put)

    def __iter__(self) -> Iterator[Any]:
        while self.pending:
            fut = self.done.get()
            self.pending -= 1
            yield fut


# Dask settings of the local cluster (an existing scheduler's workers keep their own): the runs are
# CPU-bound Python, so every periodic callback of a worker takes the GIL from its run.
LOCAL_DASK_CONFIG = {
    "distributed.worker.profile.enabled": False,  # the statistical profiler samples the run's stack every 10 ms
    "distributed.admin.tick.interval": "1s",  # event loop health check, default 20 ms
    "distributed.worker.memory.monitor-interval": "1s",  # memory limits check, default 100 ms
    "distributed.admin.system-monitor.interval": "5s",  # CPU / memory / network samples, default 500 ms
}


class Engine:
    """A Dask client: a LocalCluster (``workers`` single-threaded processes) or ``scheduler``."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        distributed = _dask()
        self.cluster = None
        self._threads, self._threads_at = 1, -math.inf
        if scheduler:
            try:
                self.client = distributed.Client(scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise CommandError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        else:
            import logging
            import warnings

            import dask

            dask.config.set(LOCAL_DASK_CONFIG)
            n = workers or os.cpu_count() or 1
            with warnings.catch_warnings():  # the HTTP server (no dashboard) moves off a port in use: no matter
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                self.cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                        dashboard_address=None, silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster)

    def threads(self, max_age_s: float = 0.0) -> int:
        """The cluster's worker threads (at least 1); a count at most ``max_age_s`` old is reused."""
        now = time.monotonic()
        if now - self._threads_at > max_age_s:
            with contextlib.suppress(OSError, TimeoutError):  # the scheduler is gone: outcome() says so
                self._threads = max(1, sum(self.client.nthreads().values()))
            self._threads_at = now
        return self._threads

    def submit(self, cfg: Config, log_path: str | None = None, key: str | None = None) -> Any:
        """One run as a task (``key``: its name on the scheduler; default a fresh one); its result
        is the run's result."""
        kw = {"key": key} if key else {}
        return self.client.submit(execute_run, cfg, log_path, retries=TASK_RETRIES, pure=False, **kw)

    def submit_runs(self, runs: Sequence[tuple[Config, str | None]], key: str) -> Any:
        """Several runs ``(config, log path)`` as one task; its result is the list of their results."""
        return self.client.submit(execute_runs, list(runs), retries=TASK_RETRIES, pure=False, key=key)

    def as_completed(self, futures: Iterable[Any] = ()) -> Completions:
        return Completions(futures)

    def outcome(self, fut: Any) -> Any:
        """The result of a future (a run's result; a list of them for :meth:`submit_runs`), or one
        error result (a dict) if the engine gave up on it."""
        try:
            return fut.result()
        except Exception as exc:  # KilledWorker (lost too often), CancelledError, ...
            if self.client.status not in ("running", "connecting"):
                raise CommandError(f"lost the Dask scheduler: {exc}") from None
            name = type(exc).__name__
            what = "worker lost while running it, too many times" if name == "KilledWorker" else "engine error"
            return {"metrics": None, "error": f"{what}: {name}: {exc}"[:500], "wall_s": None, "worker": ""}

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


CHUNK_S = 2.0  # a task takes consecutive runs of one scenario and controller up to about this long


class Chunker:
    """The pending runs, handed out a task at a time: several short runs per task so the
    per-task cost (scheduling, the task's messages, the gap between tasks on a worker) is paid
    once for them. A task takes the next run and the runs after it of the same scenario and
    controller, as many as :data:`CHUNK_S` holds at the mean time per simulated second of the
    pair's finished runs (for a pair with none yet, of the slowest pair), and at most
    ``remaining / (2 x threads)`` (so the last tasks are single runs and no worker idles long at
    the end). Until a run has finished, one run per task."""

    def __init__(self, specs: Iterable[RunSpec], chunk_s: float = CHUNK_S):
        self.pending = list(specs)[::-1]  # the next run at the end
        self.chunk_s = chunk_s
        self.seen: dict[tuple[str, str], tuple[float, float]] = {}  # (scenario, controller) -> wall s, sim s
        self.solo: set[str] = set()  # run ids to run alone (their task failed in the engine)

    def __len__(self) -> int:
        return len(self.pending)

    def learn(self, spec: RunSpec, result: dict[str, Any]) -> None:
        """A finished run's time, for the size of the next tasks of its pair."""
        wall = result.get("wall_s")
        if spec.cfg is None or result.get("error") or not wall:
            return
        key = (spec.scenario, spec.controller)
        w, t = self.seen.get(key, (0.0, 0.0))
        self.seen[key] = (w + wall, t + spec.cfg.simulation.duration_s)

    def requeue_alone(self, specs: Sequence[RunSpec]) -> None:
        """Runs back at the head of the queue, each to go in a task of its own."""
        self.solo.update(s.run_id for s in specs)
        self.pending.extend(reversed(specs))

    def take(self, threads: int) -> list[RunSpec]:
        head = self.pending.pop()
        chunk = [head]
        if not self.seen or head.run_id in self.solo:
            return chunk
        seen = self.seen.get((head.scenario, head.controller))
        rate = seen[0] / seen[1] if seen else max(w / t for w, t in self.seen.values())  # wall s per simulated s
        cap = math.ceil((len(self.pending) + 1) / (2 * max(threads, 1)))
        budget = self.chunk_s - rate * head.cfg.simulation.duration_s
        while self.pending and len(chunk) < cap:
            nxt = self.pending[-1]
            cost = rate * nxt.cfg.simulation.duration_s
            if (nxt.scenario, nxt.controller) != (head.scenario, head.controller) or nxt.run_id in self.solo \
                    or cost > budget:
                break
            budget -= cost
            chunk.append(self.pending.pop())
        return chunk


def run_campaign(engine: Engine, specs: Sequence[RunSpec], results: Results, *, logs_dir: Path | None,
                 retry_failed: bool = False, progress: Progress | None = None,
                 on_result: Callable[[RunSpec, dict[str, Any]], None] | None = None,
                 chunk_s: float = CHUNK_S) -> dict[str, int]:
    """Run every spec not already in ``results``; rows appended as runs finish. The runs go to
    the engine as tasks of one or more runs (:class:`Chunker`), two tasks per worker thread in
    flight (each worker has its next task at hand); a task the engine gave up on (a lost worker,
    too many times) is split into one task per run, and a single run it gives up on is a row
    with the error. ``on_result(spec, result)``: each run's result (the worker's dict) as its row
    is written."""
    done = results.done_ids(retry_failed)
    todo = [s for s in specs if s.run_id not in done]
    mcols = metric_columns()
    counts = {"runs": len(specs), "skipped": len(specs) - len(todo), "computed": 0, "failed": 0, "tasks": 0}
    prog = progress or Progress(len(todo))

    def record(spec: RunSpec, result: dict[str, Any]) -> None:
        row = result_row(spec, result, mcols)
        results.append(row)
        counts["computed"] += 1
        counts["failed"] += bool(row["error"])
        prog.update(bool(row["error"]))
        if on_result:
            on_result(spec, result)

    def log(spec: RunSpec) -> str | None:
        return str(logs_dir / f"{spec.scenario}-{spec.controller}-{spec.run_id}.mcap") if logs_dir else None

    for spec in todo:
        if spec.cfg is None:
            record(spec, {"error": spec.error, "worker": ""})
    queue = Chunker((s for s in todo if s.cfg is not None), chunk_s)
    futures: dict[Any, list[RunSpec]] = {}
    ac = engine.as_completed()

    def fill() -> None:
        threads = engine.threads(max_age_s=2.0)
        while queue and len(futures) < 2 * threads:
            chunk = queue.take(threads)
            key = f"auvftc-run-{chunk[0].run_id}" + (f"-x{len(chunk)}" if len(chunk) > 1 else "")
            fut = engine.submit_runs([(s.cfg, log(s)) for s in chunk], key)
            futures[fut] = chunk
            counts["tasks"] += 1
            ac.add(fut)

    try:
        fill()
        for fut in ac:
            chunk = futures.pop(fut)
            out = engine.outcome(fut)
            fut.release()
            if isinstance(out, list):
                for spec, result in zip(chunk, out):
                    queue.learn(spec, result)
                    record(spec, result)
            elif len(chunk) > 1:
                queue.requeue_alone(chunk)
            else:
                record(chunk[0], out)
            fill()
    finally:
        for fut in futures:
            fut.cancel()
        prog.close()
    return counts


# ============================================================================ report
def _num(v: Any) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def bootstrap(x: np.ndarray, stat: Callable[[np.ndarray], np.ndarray], rng: np.random.Generator,
              n: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float, float]:
    """(statistic, 2.5 %, 97.5 %) percentile bootstrap interval; ``stat`` works along axis 1."""
    x = np.asarray(x, dtype=float)
    value = float(stat(x[None, :])[0])
    if len(x) < 2:
        return value, value, value
    samples = stat(x[rng.integers(0, len(x), (n, len(x)))])
    lo, hi = np.percentile(samples, [2.5, 97.5])
    return value, float(lo), float(hi)


STATS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "median": lambda a: np.median(a, axis=1),
    "mean": lambda a: np.mean(a, axis=1),
    "p95": lambda a: np.percentile(a, 95, axis=1),
}


def aggregate(rows: Sequence[dict[str, Any]], seed: int = 0) -> dict[str, Any]:
    """Per scenario x controller: n, failures and, per figure, median / mean / p95 with 95 %
    bootstrap intervals (over the runs without an error); the win matrix by median
    steady position RMSE."""
    rng = np.random.default_rng(seed)
    latest: dict[str, dict[str, Any]] = {}
    for r in rows:  # the last row of a run id wins (--retry-failed appends)
        latest[r["run_id"]] = r
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in latest.values():
        groups.setdefault((r["scenario"], r["controller"]), []).append(r)
    out_groups = []
    for (sc, ctrl), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], _ctrl_order(kv[0][1]))):
        ok = [r for r in rs if not r.get("error")]
        g: dict[str, Any] = {"scenario": sc, "controller": ctrl, "runs": len(rs), "failed": len(rs) - len(ok),
                             "errors": sorted({r["error"] for r in rs if r.get("error")})[:5],
                             "gains": sorted({r.get("gains") or "" for r in rs}), "figures": {}}
        for fig, _ in FIGURES:
            vals = np.array([v for v in (_num(r.get(fig)) for r in ok) if v is not None])
            g["figures"][fig] = ({"n": len(vals), **{k: dict(zip(("value", "lo", "hi"), bootstrap(vals, f, rng)))
                                                     for k, f in STATS.items()}} if len(vals) else {"n": 0})
        out_groups.append(g)
    scenarios = sorted({sc for sc, _ in groups})
    ctrls = sorted({c for _, c in groups}, key=_ctrl_order)
    med = {(g["scenario"], g["controller"]): g["figures"]["pos_rmse"].get("median", {}).get("value")
           for g in out_groups}
    wins = {a: {b: sum(1 for sc in scenarios if med.get((sc, a)) is not None and med.get((sc, b)) is not None
                       and med[(sc, a)] < med[(sc, b)]) for b in ctrls if b != a} for a in ctrls}
    return {"groups": out_groups, "win_matrix": wins, "scenarios": scenarios, "controllers": ctrls,
            "win_metric": "median steady position RMSE (lower wins)"}


def _ctrl_order(c: str) -> tuple[int, str]:
    return (CONTROLLERS.index(c) if c in CONTROLLERS else len(CONTROLLERS), c)


def _fmt_ci(d: dict[str, float] | None) -> str:
    if not d:
        return "–"
    return f"{d['value']:.4g} [{d['lo']:.4g}, {d['hi']:.4g}]"


REPORT_HEADING = "# Campaign report: "


def report_preamble(path: Path) -> str:
    """The hand-written text of an existing report above its generated part (the first line that
    starts with :data:`REPORT_HEADING`); "" if there is no file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ""
    if text.startswith(REPORT_HEADING):
        return ""
    return text.partition("\n" + REPORT_HEADING)[0].strip()  # no generated part: all of it is kept


def write_report(agg: dict[str, Any], path: Path, title: str, counts: dict[str, int],
                 preamble: str = "") -> list[Path]:
    """Markdown report at ``path`` (``preamble`` above it) and one box-plot PNG per figure next to it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    pngs, plot_note = _box_plots(agg, path)
    lines = [preamble.strip(), ""] if preamble.strip() else []
    lines += [f"{REPORT_HEADING}{title}", "",
              f"{counts.get('runs', 0)} runs ({counts.get('failed_total', 0)} with an error). Statistics are over "
              "the runs without an error; brackets are 95 % percentile-bootstrap intervals "
              f"({BOOTSTRAP_RESAMPLES} resamples).", ""]
    lines += _gains_lines(agg["groups"])
    for fig, label in FIGURES:
        lines += [f"## {label}", "", "| scenario | controller | n | failed | median | mean | p95 |",
                  "|---|---|---|---|---|---|---|"]
        for g in agg["groups"]:
            f = g["figures"][fig]
            lines.append(f"| {g['scenario']} | {g['controller']} | {f['n']} | {g['failed']} | "
                         f"{_fmt_ci(f.get('median'))} | {_fmt_ci(f.get('mean'))} | {_fmt_ci(f.get('p95'))} |")
        png = pngs.get(fig)
        lines += ["", f"![{fig}]({png.name})" if png else "", ""]
    ctrls = agg["controllers"]
    lines += ["## Win matrix", "",
              f"Row beats column on this many of the {len(agg['scenarios'])} scenarios, by {agg['win_metric']} "
              "(a scenario where either has no run without an error counts for neither).", "",
              "| | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for a in ctrls:
        lines.append(f"| {a} | " + " | ".join("–" if a == b else str(agg["win_matrix"][a][b]) for b in ctrls) + " |")
    errors = [(g["scenario"], g["controller"], e) for g in agg["groups"] for e in g["errors"]]
    if errors:
        lines += ["", "## Errors", "", *[f"- {sc} / {c}: `{e}`" for sc, c, e in errors]]
    if plot_note:
        lines += ["", plot_note]
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return list(pngs.values())


def _gains_lines(groups: Sequence[dict[str, Any]]) -> list[str]:
    """Which runs took which gains file (nothing when none did)."""
    by: dict[tuple[str, str], list[str]] = {}
    for g in groups:
        for f in g.get("gains", []):
            by.setdefault((g["controller"], f), []).append(g["scenario"])
    if not any(f for _, f in by):
        return []
    lines = ["Gains: " + "; ".join(f"{c} on {', '.join(scs)}: " + (f"`{f}`" if f else "the scenario's own")
                                   for (c, f), scs in sorted(by.items(), key=lambda kv: (_ctrl_order(kv[0][0]),
                                                                                          kv[0][1] == "")))
             + ".", ""]
    return lines


def _box_plots(agg: dict[str, Any], report: Path) -> tuple[dict[str, Path], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Patch
    except ImportError:
        return {}, "(box plots need matplotlib: pip install 'auvftc[plot]')"
    values: dict[tuple[str, str, str], list[float]] = agg.get("_values", {})
    scen, ctrls = agg["scenarios"], agg["controllers"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    out = {}
    for fig, label in FIGURES:
        f, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(scen) * len(ctrls) + 1), 4))
        data, pos, cols = [], [], []
        for i, sc in enumerate(scen):
            for j, c in enumerate(ctrls):
                v = values.get((fig, sc, c), [])
                if v:
                    data.append(v)
                    pos.append(i * (len(ctrls) + 1) + j)
                    cols.append(colours[j % len(colours)])
        if data:
            bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True)
            for patch, col in zip(bp["boxes"], cols):
                patch.set_facecolor(col)
                patch.set_alpha(0.6)
        ax.set_xticks([i * (len(ctrls) + 1) + (len(ctrls) - 1) / 2 for i in range(len(scen))])
        ax.set_xticklabels(scen, rotation=15)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(handles=[Patch(color=colours[j % len(colours)], alpha=0.6, label=c) for j, c in enumerate(ctrls)],
                  fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        f.tight_layout()
        png = report.with_name(f"{report.stem}_{fig}.png")
        f.savefig(png, dpi=100)
        plt.close(f)
        out[fig] = png
    return out, ""


def report_values(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], list[float]]:
    latest = {r["run_id"]: r for r in rows}
    vals: dict[tuple[str, str, str], list[float]] = {}
    for r in latest.values():
        if r.get("error"):
            continue
        for fig, _ in FIGURES:
            v = _num(r.get(fig))
            if v is not None:
                vals.setdefault((fig, r["scenario"], r["controller"]), []).append(v)
    return vals


# ============================================================================ CLI
def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers N`` | ``--scheduler URL``: where the runs go (also ``auvftc tune``)."""
    eng = p.add_mutually_exclusive_group()
    eng.add_argument("--workers", type=int, metavar="N",
                     help="local Dask cluster of N single-threaded worker processes (default: one per core)")
    eng.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use an existing Dask scheduler")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", metavar="SUITE",
                   help="a campaign YAML (with scenarios:), a directory of scenario configs, or one config")
    p.add_argument("--controllers", metavar="LIST", help="comma-separated, from paper,dsc,pid "
                   "(default: the campaign's controllers, else all three)")
    p.add_argument("--seeds", type=int, metavar="N", help="noise seeds per run (default: the campaign's, else 1)")
    p.add_argument("--draws", type=int, metavar="N", help="perturbation draws per scenario (default: the campaign's)")
    add_engine_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help=f"results directory ({RESULTS_FILE}, logs/)")
    p.add_argument("--report", metavar="FILE.md", help="write a Markdown report and box plots (PNG) next to it "
                   "(text of an existing FILE.md above its '# Campaign report:' heading is kept)")
    p.add_argument("--preamble", metavar="FILE", help="put this file's text above the report (instead of the "
                   "text kept from an existing report)")
    gains = p.add_mutually_exclusive_group()
    gains.add_argument("--gains", action="append", default=[], metavar="CONTROLLER=FILE",
                       help="merge this gains file (as `auvftc tune --out` writes) into the scenarios' configs "
                            "for CONTROLLER's runs, over the campaign's gains: (repeatable)")
    gains.add_argument("--no-gains", action="store_true",
                       help="ignore the campaign's gains: (every run takes its scenario's own gains)")
    p.add_argument("--keep-logs", action="store_true", help="record every run to DIR/logs/*.mcap")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs whose rows have an error")
    p.epilog = "--config is not used: every scenario is a full config of its own."


def parse_controllers(text: str | None, default: Sequence[str]) -> tuple[str, ...]:
    if not text:
        return tuple(default)
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    bad = [c for c in names if c not in CONTROLLERS]
    if bad or not names:
        raise CommandError(f"--controllers: expected a comma-separated list from {','.join(CONTROLLERS)}, "
                           f"got {text!r}")
    return names


def parse_gains(items: Sequence[str]) -> dict[str, str]:
    """``--gains CONTROLLER=FILE`` items -> {controller: file}."""
    out = {}
    for item in items:
        ctrl, sep, f = item.partition("=")
        if not sep or ctrl not in CONTROLLERS or not f:
            raise CommandError(f"--gains: expected CONTROLLER=FILE with CONTROLLER from {','.join(CONTROLLERS)}, "
                               f"got {item!r}")
        if ctrl in out:
            raise CommandError(f"--gains: {ctrl} given twice")
        out[ctrl] = f
    return out


def _positive(name: str, v: int | None) -> None:
    if v is not None and v < 1:
        raise CommandError(f"{name} must be >= 1, got {v}")


def main(args: argparse.Namespace) -> int:
    for name in ("seeds", "draws", "workers"):
        _positive(f"--{name}", getattr(args, name))
    preamble = None
    if args.preamble:
        if not args.report:
            raise CommandError("--preamble needs --report FILE.md")
        try:
            preamble = Path(args.preamble).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise CommandError(f"--preamble {args.preamble}: cannot read: {getattr(exc, 'strerror', None) or exc}") \
                from None
    suite = load_suite(args.suite, parse_gains(args.gains), use_gains=not args.no_gains)
    controllers = parse_controllers(args.controllers, suite.controllers)
    specs = expand(suite, controllers, args.seeds or suite.seeds, args.draws or suite.draws)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"--out {out}: {exc.strerror or exc}") from None
    columns = row_columns(specs)
    results = Results(out / RESULTS_FILE, columns)
    engine = None
    try:
        todo = len(specs) - len(results.done_ids(args.retry_failed) & {s.run_id for s in specs})
        if todo:
            engine = Engine(args.workers, args.scheduler)
        counts = run_campaign(engine, specs, results, logs_dir=out.resolve() / "logs" if args.keep_logs else None,
                              retry_failed=args.retry_failed,
                              progress=Progress(todo)) if todo else {
            "runs": len(specs), "skipped": len(specs), "computed": 0, "failed": 0, "tasks": 0}
    finally:
        results.close()
        if engine is not None:
            engine.close()
    ids = {s.run_id for s in specs}
    rows = [r for r in results.rows if r["run_id"] in ids]
    agg = aggregate(rows)
    counts["failed_total"] = sum(1 for r in {r["run_id"]: r for r in rows}.values() if r.get("error"))
    if args.report:
        agg["_values"] = report_values(rows)
        report = Path(args.report)
        write_report(agg, report, suite.source, counts, report_preamble(report) if preamble is None else preamble)
        agg.pop("_values")
    summary = {"suite": suite.source, "results": str(results.path), **counts, "report": args.report, **agg}
    if args.json:
        print(json.dumps(summary))
    else:
        print(_fmt(summary))
    return 0


def row_columns(specs: Sequence[RunSpec]) -> list[str]:
    """The CSV columns of these runs: meta, every drawn parameter, results, every metric."""
    params = []
    for s in specs:
        for k in s.params:
            if f"p.{k}" not in params:
                params.append(f"p.{k}")
    return [*META_COLUMNS, *params, *RESULT_COLUMNS, *metric_columns()]


def _fmt(s: dict[str, Any]) -> str:
    lines = [f"campaign {s['suite']}: {s['runs']} runs ({s['computed']} computed, {s['skipped']} already done, "
             f"{s['failed_total']} with an error) -> {s['results']}"]
    lines.append(f"  {'scenario':<24} {'controller':<10} {'runs':>5} {'failed':>6}  median steady pos RMSE [m]")
    for g in s["groups"]:
        f = g["figures"]["pos_rmse"]
        lines.append(f"  {g['scenario']:<24} {g['controller']:<10} {g['runs']:>5} {g['failed']:>6}  "
                     f"{_fmt_ci(f.get('median'))}")
    if s.get("report"):
        lines.append(f"  report: {s['report']}")
    return "\n".join(lines)
