"""SUITE -> :class:`~auvftc.tools.campaign.suite.Suite`: a campaign file, a directory of scenario
configs or one config; each scenario validated as one config with its gains file and ``set``
keys merged in, every problem at its own file's line."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from auvftc import config as config_mod
from auvftc.config import ConfigError
from auvftc.schema import Config
from auvftc.tools.campaign.checks import (
    Checker,
    controllers_field,
    describe,
    gains_field,
    names_field,
    node_value,
    perturbations_field,
    sets_field,
    tune_field,
)
from auvftc.tools.campaign.suite import CAMPAIGN_KEYS, CONTROLLERS, GAINS_SECTIONS, Scenario, Suite, TuneSpec


def _dotted_overlay(items: Sequence[tuple[yaml.ScalarNode, yaml.Node]]) -> yaml.MappingNode:
    """``{a.b.c: v}`` pairs -> nested mapping nodes (marks of the dotted key: errors point there)."""
    map_tag, str_tag = "tag:yaml.org,2002:map", "tag:yaml.org,2002:str"
    root = yaml.MappingNode(map_tag, [])
    for key_node, val in items:
        parts = str(node_value(key_node)).split(".")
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
    root = config_mod.sections(config_mod.read_text(path), str(path))
    if gains is not None:
        root = config_mod.merge(root, load_gains(gains))
    if sets:
        root = config_mod.merge(root, _dotted_overlay(sets))
    return config_mod.validate(root, str(path))


def load_gains(path: Path) -> yaml.MappingNode:
    """A gains file (a config fragment as ``auvftc tune --out`` writes it) as a node tree; only
    the sections of :data:`GAINS_SECTIONS`, and not ``controller.kind`` (each run sets its own).
    Its keys and values are checked with the config it is merged into, at this file's lines."""
    root = config_mod.compose(config_mod.read_text(path, "gains file"), str(path))
    if not isinstance(root, yaml.MappingNode) or not root.value:
        got = "nothing" if root is None else describe(root)
        raise ConfigError([f"{path}:1: <top>: expected a gains file (a mapping with controller and/or "
                           f"observer sections), got {got}"])
    chk = Checker(str(path))
    for k_node, v_node in root.value:
        k = node_value(k_node)
        if k not in GAINS_SECTIONS:
            chk.add(k_node, str(k), f"not a gains section (a gains file sets {' and '.join(GAINS_SECTIONS)} "
                                    "keys only)")
        elif k == "controller" and isinstance(v_node, yaml.MappingNode):
            for kk, _ in v_node.value:
                if node_value(kk) == "kind":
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
    root = config_mod.compose(config_mod.read_text(p, "campaign file"), str(p))
    if not (isinstance(root, yaml.MappingNode) and any(node_value(k) == "scenarios" for k, _ in root.value)):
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
    chk = Checker(str(path))
    top: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for k_node, v_node in root.value:
        k = node_value(k_node)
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
        kw["controllers"] = controllers_field(top["controllers"][1], chk)
    global_sets = sets_field(top["set"][1], "set", chk) if "set" in top else []
    recipes: list[Recipe] = []
    lst = chk.sequence(top["scenarios"][1], "scenarios") or []
    if "scenarios" in top and not lst and isinstance(top["scenarios"][1], yaml.SequenceNode):
        chk.add(top["scenarios"][1], "scenarios", "expected at least one scenario")
    seen: dict[str, yaml.Node] = {}
    for i, node in enumerate(lst):
        key = f"scenarios[{i}]"
        name, ref, sets = None, None, list(global_sets)
        if isinstance(node, yaml.ScalarNode) and isinstance(node_value(node), str):
            ref = node_value(node)
        elif isinstance(node, yaml.MappingNode):
            for k_node, v_node in node.value:
                k = node_value(k_node)
                if k == "name":
                    name = node_value(v_node) if isinstance(node_value(v_node), str) else None
                    if name is None:
                        chk.add(v_node, f"{key}.name", f"expected a string, got {describe(v_node)}")
                elif k == "config":
                    ref = node_value(v_node) if isinstance(node_value(v_node), str) else None
                    if ref is None:
                        chk.add(v_node, f"{key}.config", f"expected a file or preset name, got {describe(v_node)}")
                elif k == "set":
                    sets += sets_field(v_node, f"{key}.set", chk)
                else:
                    chk.add(k_node, f"{key}.{k}", "unknown key (known: name, config, set)")
            if ref is None and not any(node_value(k) == "config" for k, _ in node.value):
                chk.add(node, f"{key}.config", "missing: the scenario's config file or preset name")
        else:
            chk.add(node, key, f"expected a config file or preset name, or {{name, config, set}}, got "
                               f"{describe(node)}")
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
    perts = perturbations_field(top["perturbations"][1], chk) if "perturbations" in top else ()
    tune = tune_field(top["tune"][1], chk, set(seen)) if "tune" in top else TuneSpec()
    gains = gains_field(top["gains"][1], chk, path.parent, use_gains) if "gains" in top else {}
    apply_to = names_field(top["gains_apply_to"][1], "gains_apply_to", chk, set(seen)) \
        if "gains_apply_to" in top else None
    gains = {**gains, **(extra_gains or {})} if use_gains else {}
    scenarios, config_problems = _scenarios(recipes, gains, None if apply_to is None else set(apply_to))
    if chk.items or config_problems:
        raise ConfigError(chk.items + config_problems)
    return Suite(str(path), tuple(scenarios), perturbations=perts, tune=tune, **kw)
