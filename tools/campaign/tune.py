"""`auvftc tune --controller K --suite SUITE --trials N --out gains.yaml`: gain tuning with Optuna.

Trials are asked from an Optuna study (TPE sampler) and evaluated in parallel on the same Dask
engine as ``auvftc campaign`` (a local cluster or ``--scheduler``): each trial runs the suite's
training scenarios (``tune.train``, default all) x ``tune.seeds`` x ``tune.draws`` with the
trial's gains. Objective (lower is better), the mean over those runs of::

    steady position RMSE [m] + w_chatter * force chatter [N] + w_chatter_moment * moment chatter [N m]
                             + w_saturation * saturated fraction

with the weights from the suite's ``tune.weights`` (default 0). The search space of each
controller is :data:`SPACES`: a vector gain is searched as one log-scale factor on the base
values (the first training scenario's; the ratios between axes are kept), a scalar directly.
The study is stored in SQLite (``--study FILE``, default next to ``--out``), so a second call
adds its trials to the stored ones. The best gains are written as a config fragment, with the
study's summary (trials, best value, the preset gains' value) in a comment.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from auvftc import config as config_mod
from auvftc.config import ConfigError
from auvftc.errors import CommandError
from auvftc.service.core.tracking import KINDS
from auvftc.tools import campaign as cp


@dataclass(frozen=True)
class Gain:
    """One searched gain: config ``key``, range ``lo``..``hi`` (log scale if ``log``). ``vector``:
    the value searched is a factor on the base vector; ``fallback``: the key whose value is the
    base when ``key`` is null (dsc.k1 defaults to controller.k1)."""

    key: str
    lo: float
    hi: float
    log: bool = True
    vector: bool = True
    fallback: str | None = None

    @property
    def name(self) -> str:
        return f"{self.key}:factor" if self.vector else self.key


# The search space of each controller (every one of the registry's KINDS: tests/unit/test_campaign_gains.py).
SPACES: dict[str, tuple[Gain, ...]] = {
    "paper": (
        Gain("controller.k1", 0.2, 5.0), Gain("controller.k2", 0.2, 5.0),
        Gain("controller.C1", 0.2, 5.0), Gain("controller.C2", 0.2, 5.0),
        Gain("controller.s1", 0.1, 3.0), Gain("controller.s2", 0.1, 3.0),
        Gain("controller.filter_r1", 0.3, 3.0), Gain("controller.filter_r2", 0.3, 3.0),
        Gain("controller.gamma", 0.1, 100.0, vector=False), Gain("controller.sigma", 1e-3, 10.0, vector=False),
        Gain("observer.K1", 0.3, 3.0), Gain("observer.K2", 0.3, 3.0),
    ),
    "dsc": (
        Gain("controller.dsc.k1", 0.2, 5.0, fallback="controller.k1"),
        Gain("controller.dsc.k2", 0.2, 5.0, fallback="controller.k2"),
        Gain("controller.filter_r1", 0.3, 3.0), Gain("controller.filter_r2", 0.3, 3.0),
    ),
    "pid": (
        Gain("controller.pid.wn", 0.25, 4.0), Gain("controller.pid.zeta", 0.4, 2.5),
        Gain("controller.pid.integral_ratio", 0.0, 1.0, log=False, vector=False),
    ),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", required=True, choices=KINDS, help="the controller to tune")
    p.add_argument("--suite", required=True, metavar="SUITE",
                   help="a campaign YAML (its tune: section), a directory of scenario configs, or one config")
    p.add_argument("--trials", required=True, type=int, metavar="N", help="trials to add to the study")
    cp.add_engine_arguments(p)
    p.add_argument("--out", required=True, metavar="gains.yaml", help="write the best gains here (a config fragment)")
    p.add_argument("--study", metavar="FILE", help="the study's SQLite file (default: OUT with .study.db); "
                   "an existing study is resumed")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (offset by the stored trials on resume)")
    p.epilog = "--config is not used: the suite's scenarios are full configs."


def base_values(cfg: Any, space: Sequence[Gain]) -> dict[str, Any]:
    """The gains of ``cfg`` for ``space`` (vectors as lists; a null key takes its fallback)."""
    out = {}
    for g in space:
        v = cp.dotted_get(cfg, g.key)
        if v is None and g.fallback:
            v = cp.dotted_get(cfg, g.fallback)
        out[g.key] = list(v) if isinstance(v, tuple) else v
    return out


def gains_of(params: dict[str, float], space: Sequence[Gain], base: dict[str, Any]) -> dict[str, Any]:
    """Trial parameters -> absolute config values by key."""
    out: dict[str, Any] = {}
    for g in space:
        v = params[g.name]
        out[g.key] = tuple(float(b) * v for b in base[g.key]) if g.vector else float(v)
    return out


def preset_params(space: Sequence[Gain], base: dict[str, Any]) -> dict[str, float]:
    """The preset as a trial: factor 1, scalars clipped into their range."""
    return {g.name: 1.0 if g.vector else min(max(float(base[g.key]), g.lo), g.hi) for g in space}


def run_objective(row: dict[str, Any], weights: dict[str, float]) -> float | None:
    """One run's objective term (None: the run has no finite position RMSE)."""
    f = cp.figures(row.get("metrics"))
    if row.get("error") or f["pos_rmse"] is None or not math.isfinite(f["pos_rmse"]):
        return None
    return (f["pos_rmse"] + weights.get("chatter", 0.0) * (f["chatter_force"] or 0.0)
            + weights.get("chatter_moment", 0.0) * (f["chatter_n"] or 0.0)
            + weights.get("saturation", 0.0) * (f["saturation"] or 0.0))


class Batch:
    """The runs of one evaluation (a trial or the baseline) in flight."""

    def __init__(self, trial: Any, n: int):
        self.trial = trial
        self.n = n
        self.values: list[float] = []
        self.errors: list[str] = []

    def add(self, result: dict[str, Any], weights: dict[str, float]) -> None:
        v = run_objective(result, weights)
        if v is None:
            self.errors.append(result.get("error") or "no finite steady position RMSE")
        else:
            self.values.append(v)

    @property
    def complete(self) -> bool:
        return len(self.values) + len(self.errors) >= self.n

    def value(self) -> float | None:
        return sum(self.values) / len(self.values) if self.values and not self.errors else None


def evaluate(engine: cp.Engine, cfgs: Sequence[Any], weights: dict[str, float]) -> tuple[float | None, list[str]]:
    """The objective of one set of configs, run on the engine."""
    batch = Batch(None, len(cfgs))
    futures = [engine.submit(c) for c in cfgs]
    for fut in engine.as_completed(futures):
        batch.add(engine.outcome(fut), weights)
    return batch.value(), batch.errors


def main(args: argparse.Namespace) -> int:
    from auvftc import extras

    extras.require("campaign", "auvftc tune")
    import optuna
    if args.trials < 0:
        raise CommandError(f"--trials must be >= 0, got {args.trials}")
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be >= 1, got {args.workers}")
    suite = cp.load_suite(args.suite, use_gains=False)  # tuned from the scenarios' own gains
    ctrl, space, spec = args.controller, SPACES[args.controller], suite.tune
    train = [sc for sc in suite.scenarios if not spec.train or sc.name in spec.train]
    runs = cp.expand(suite, [ctrl], spec.seeds, spec.draws, train)
    bad = [r.error for r in runs if r.cfg is None]
    if bad:
        raise CommandError(f"a training run has an invalid config: {bad[0]}")
    out = Path(args.out)
    study_path = Path(args.study) if args.study else out.with_suffix(".study.db")
    storage = optuna.storages.RDBStorage(f"sqlite:///{study_path.resolve()}")
    name = f"{ctrl}:{suite.name}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    stored = 0
    if name in optuna.get_all_study_names(storage):
        stored = len(optuna.load_study(study_name=name, storage=storage).trials)
    sampler = optuna.samplers.TPESampler(seed=args.seed + stored, constant_liar=True)
    study = optuna.create_study(study_name=name, storage=storage, direction="minimize", sampler=sampler,
                                load_if_exists=True)
    names = [g.name for g in space]
    attrs = study.user_attrs
    if "space" in attrs and attrs["space"] != names:
        raise CommandError(f"{study_path}: study {name!r} was made with another search space "
                           f"({', '.join(attrs['space'])}); use another --study")
    if "base" not in attrs:
        base = base_values(train[0].cfg, space)
        study.set_user_attr("space", names)
        study.set_user_attr("base", base)
        study.set_user_attr("suite", suite.source)
        study.enqueue_trial(preset_params(space, base))
    base = study.user_attrs["base"]
    dists = {g.name: optuna.distributions.FloatDistribution(g.lo, g.hi, log=g.log) for g in space}
    weights = spec.weights
    engine = cp.Engine(args.workers, args.scheduler)
    progress = cp.Progress(args.trials, label="tune")
    try:
        if "baseline_value" not in study.user_attrs:
            value, errors = evaluate(engine, [r.cfg for r in runs], weights)
            if value is None:
                raise CommandError(f"the preset gains fail on the training scenarios: {errors[0]}")
            study.set_user_attr("baseline_value", value)
        _optimize(study, engine, runs, space, base, dists, weights, args.trials, progress)
    finally:
        progress.close()
        engine.close()
    summary = _summary(study, optuna, ctrl, suite, study_path, weights, len(runs))
    if summary["best_value"] is not None:
        _write_gains(out, summary, space, base, args)
        summary["out"] = str(out)
    print(json.dumps(summary) if args.json else _fmt(summary))
    return 0 if summary["best_value"] is not None else 1


def _optimize(study: Any, engine: cp.Engine, runs: Sequence[cp.RunSpec], space: Sequence[Gain],
              base: dict[str, Any], dists: dict[str, Any], weights: dict[str, float], n_trials: int,
              progress: cp.Progress) -> None:
    """Ask / evaluate / tell, keeping enough trials in flight to fill the cluster."""
    from optuna.trial import TrialState

    in_flight = max(1, math.ceil(engine.threads() / len(runs)))
    batches: dict[Any, Batch] = {}  # future -> its trial's batch
    ac = engine.as_completed()
    asked = 0

    def ask() -> None:
        nonlocal asked
        trial = study.ask(fixed_distributions=dists)
        asked += 1
        gains = gains_of(trial.params, space, base)
        try:
            cfgs = [config_mod.replace(r.cfg, **gains) for r in runs]
        except ConfigError as exc:
            trial.set_user_attr("error", "; ".join(exc.problems)[:500])
            study.tell(trial, state=TrialState.FAIL)
            progress.update(True)
            return
        batch = Batch(trial, len(cfgs))
        for c in cfgs:
            fut = engine.submit(c)
            batches[fut] = batch
            ac.add(fut)

    def live() -> int:
        return len({id(b) for b in batches.values()})

    while asked < n_trials and live() < in_flight:
        ask()
    for fut in ac:
        batch = batches.pop(fut)
        batch.add(engine.outcome(fut), weights)
        if batch.complete:
            value = batch.value()
            if value is None:
                batch.trial.set_user_attr("error", (batch.errors or ["no runs"])[0][:500])
                study.tell(batch.trial, state=TrialState.FAIL)
            else:
                study.tell(batch.trial, value)
            progress.update(value is None)
        while asked < n_trials and live() < in_flight:
            ask()


def _summary(study: Any, optuna: Any, ctrl: str, suite: cp.Suite, path: Path, weights: dict[str, float],
             runs_per_trial: int) -> dict[str, Any]:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    best = min(complete, key=lambda t: t.value) if complete else None
    return {"controller": ctrl, "suite": suite.source, "study": str(path), "study_name": study.study_name,
            "trials": len(trials), "complete": len(complete),
            "failed": sum(1 for t in trials if t.state == TrialState.FAIL),
            "runs_per_trial": runs_per_trial, "weights": weights,
            "baseline_value": study.user_attrs.get("baseline_value"),
            "best_value": best.value if best else None, "best_trial": best.number if best else None,
            "best_params": dict(best.params) if best else None}


def _nested(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in flat.items():
        parts = key.split(".")
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = [float(f"{x:.6g}") for x in v] if isinstance(v, tuple) else float(f"{v:.6g}")
    return out


def _write_gains(out: Path, s: dict[str, Any], space: Sequence[Gain], base: dict[str, Any],
                 args: argparse.Namespace) -> None:
    gains = gains_of(s["best_params"], space, base)
    w = ", ".join(f"{k} {v:g}" for k, v in s["weights"].items()) or "none"
    base_v = s["baseline_value"]
    header = [
        f"# auvftc tune --controller {s['controller']} --suite {s['suite']}",
        f"# study {s['study_name']} in {s['study']}: {s['trials']} trials ({s['complete']} complete, "
        f"{s['failed']} failed), {s['runs_per_trial']} runs each",
        f"# best objective {s['best_value']:.6g} (trial {s['best_trial']}); baseline (the preset gains) "
        f"{base_v:.6g}" if base_v is not None else f"# best objective {s['best_value']:.6g}",
        f"# objective: mean steady position RMSE [m] + weighted chatter / saturation (weights: {w})",
    ]
    out.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(_nested(gains), sort_keys=False, default_flow_style=None)
    out.write_text("\n".join(header) + "\n" + text, encoding="utf-8")


def _fmt(s: dict[str, Any]) -> str:
    if s["best_value"] is None:
        return f"tune {s['controller']}: no complete trial ({s['trials']} trials, {s['failed']} failed)"
    return (f"tune {s['controller']} on {s['suite']}: {s['trials']} trials ({s['failed']} failed); best "
            f"{s['best_value']:.5g} (trial {s['best_trial']}), preset gains {s['baseline_value']:.5g} -> {s['out']}")
