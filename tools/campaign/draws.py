"""A suite expanded into runs: scenarios x draws x controllers x seeds, each run's drawn
perturbations and noise seeds (common random numbers: every controller flies the same draws in
the same noise), its resolved config and its resume key."""

from __future__ import annotations

import hashlib
import json
import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.config import ConfigError
from auvftc.schema import Config
from auvftc.tools.campaign.suite import Perturbation, Scenario, Suite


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


def dotted_get(cfg: Any, dotted: str) -> Any:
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
        base = dotted_get(cfg, p.key)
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
