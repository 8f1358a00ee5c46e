"""Campaign statistics: per scenario x controller median / mean / p95 of each figure with 95 %
percentile-bootstrap intervals, and the win matrix."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from auvftc.tools.campaign.results import FIGURES
from auvftc.tools.campaign.suite import controller_order

BOOTSTRAP_RESAMPLES = 2000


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
    for (sc, ctrl), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], controller_order(kv[0][1]))):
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
    ctrls = sorted({c for _, c in groups}, key=controller_order)
    med = {(g["scenario"], g["controller"]): g["figures"]["pos_rmse"].get("median", {}).get("value")
           for g in out_groups}
    wins = {a: {b: sum(1 for sc in scenarios if med.get((sc, a)) is not None and med.get((sc, b)) is not None
                       and med[(sc, a)] < med[(sc, b)]) for b in ctrls if b != a} for a in ctrls}
    return {"groups": out_groups, "win_matrix": wins, "scenarios": scenarios, "controllers": ctrls,
            "win_metric": "median steady position RMSE (lower wins)"}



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
