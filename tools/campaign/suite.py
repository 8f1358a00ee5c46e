"""A campaign suite as data: its scenarios (each a full config, with its gains files per
controller), the perturbations and their distributions, the tuning spec (loaded by
:mod:`auvftc.tools.campaign.load`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from auvftc.schema import Config
from auvftc.service.core.tracking import KINDS as CONTROLLERS

TUNE_WEIGHTS = ("chatter", "chatter_moment", "saturation")
CAMPAIGN_KEYS = ("scenarios", "controllers", "seeds", "draws", "seed", "set", "perturbations", "tune", "gains",
                 "gains_apply_to")
GAINS_SECTIONS = ("controller", "observer")  # what a gains file (auvftc tune --out) may set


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


def controller_order(c: str) -> tuple[int, str]:
    """Sort key: the controllers in :data:`CONTROLLERS` order, any other after them."""
    return (CONTROLLERS.index(c) if c in CONTROLLERS else len(CONTROLLERS), c)
