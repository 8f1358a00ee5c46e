"""Issue 25's evidence tables from a campaign's runs.csv (docs/control_law.md, "The robust adaptive
law"), with the verdicts of its done-when criteria.

``python -m auvftc.tools.campaign.evidence RUNS.csv`` reads a suite whose scenarios are
``SCENARIO/LAW`` (config/campaigns/robust_scenarios.yaml): per scenario and law the median
and the spread (max / min over the seeds) of the steady position RMSE, and per scenario whether
``robust`` is within 1.05 x min(paper, learning off) on every seed (same seed index = same noise)
and spreads at most 1.3x. ``--starts`` reads a start sweep ``VEHICLE/dD/hH/LAW``
(config/campaigns/robust_starts.yaml): per start the settling time, the worst excursion against
the 2 (d + 1 m) corridor, the steady RMSE against the start at rest (d0/h0, same seed) and the
heading swing after the first 10 s (``transient.*``, tools/metrics.py), worst over the seeds.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

from auvftc.tools.campaign.stats import _num as _f

RATIO, SPREAD = 1.05, 1.3  # (a): robust <= RATIO x min(others) per seed; max / min over seeds <= SPREAD
STEADY_RATIO, SWING_DEG = 1.3, 30.0  # (b): steady RMSE vs the start at rest; heading swing after 10 s


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of runs.csv, the last of each run id (as the report reads them)."""
    with path.open(newline="", encoding="utf-8") as fh:
        return list({r["run_id"]: r for r in csv.DictReader(fh)}.values())


def scenario_table(rows: list[dict[str, str]]) -> dict[str, Any]:
    """Per scenario: per law n, median, min, max, spread of pos_rmse; the per-seed ratio of
    robust to the best other law, and the verdicts."""
    by: dict[str, dict[str, dict[int, float | None]]] = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        base, _, law = r["scenario"].rpartition("/")
        by[base][law][int(r["seed"])] = None if r.get("error") else _f(r.get("pos_rmse"))
    out = {}
    for sc in sorted(by):
        laws: dict[str, Any] = {}
        for law, seeds in by[sc].items():
            vals = [v for v in seeds.values() if v is not None]
            laws[law] = {"n": len(vals), "failed": len(seeds) - len(vals),
                         "median": _median(vals), "min": min(vals, default=None), "max": max(vals, default=None),
                         "spread": max(vals) / min(vals) if vals and min(vals) > 0 else None}
        ratios = []
        rob = by[sc].get("robust", {})
        for seed, v in sorted(rob.items()):
            others = [by[sc][law].get(seed) for law in by[sc] if law != "robust"]
            others = [o for o in others if o is not None]
            ratios.append(v / min(others) if v is not None and others else math.inf)
        worst = max(ratios, default=None)
        spread = laws.get("robust", {}).get("spread")
        out[sc] = {"laws": laws, "robust_ratio_max": worst,
                   "ratio_ok": worst is not None and worst <= RATIO,
                   "spread_ok": spread is not None and spread <= SPREAD}
    return out


def start_table(rows: list[dict[str, str]]) -> dict[str, Any]:
    """Per VEHICLE/dD/hH/LAW, worst over the seeds: settling time, corridor ratio, heading swing,
    steady RMSE and its ratio to the same vehicle, law and seed started at rest (d0/h0)."""
    rest: dict[tuple[str, str, int], float | None] = {}
    for r in rows:
        veh, d, h, law = r["scenario"].split("/")
        if d == "d0" and h == "h0":
            rest[(veh, law, int(r["seed"]))] = _f(r.get("pos_rmse"))
    groups: dict[str, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        groups[r["scenario"]].append(r)
    out = {}
    for name in sorted(groups, key=_start_key):
        veh, d, h, law = name.split("/")
        rs = groups[name]
        settle = [_f(r.get("transient.settling_s")) for r in rs]
        steady = [_f(r.get("pos_rmse")) for r in rs]
        rel = [s / b if s is not None and (b := rest.get((veh, law, int(r["seed"])))) else None
               for s, r in zip(steady, rs)]
        corridor = [_f(r.get("transient.corridor_ratio")) for r in rs]
        swing = [_f(r.get("transient.heading_swing_deg")) for r in rs]
        failed = sum(1 for r in rs if r.get("error"))
        row = {"n": len(rs), "failed": failed,
               "settling_s": None if None in settle else max(settle),  # None: a seed never settled
               "corridor_ratio": _worst(corridor), "max_pos_err_m": _worst([_f(r.get("transient.max_pos_err_m"))
                                                                            for r in rs]),
               "steady_m": _median([s for s in steady if s is not None]), "steady_vs_rest": _worst(rel),
               "heading_swing_deg": _worst(swing)}
        row["ok"] = (not failed and row["settling_s"] is not None and row["corridor_ratio"] is not None
                     and row["corridor_ratio"] <= 1.0 and row["steady_vs_rest"] is not None
                     and row["steady_vs_rest"] <= STEADY_RATIO and row["heading_swing_deg"] is not None
                     and row["heading_swing_deg"] <= SWING_DEG)
        out[name] = row
    return out


def _start_key(name: str) -> tuple:
    veh, d, h, law = name.split("/")
    return veh, law, int(d[1:]), int(h[1:])


def _median(vals: list[float]) -> float | None:
    s = sorted(vals)
    if not s:
        return None
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


def _worst(vals: list[float | None]) -> float | None:
    """The largest value; None (inf) when a seed has none (a diverged run)."""
    return math.inf if any(v is None for v in vals) else max(vals, default=None)


def _g(v: float | None, fmt: str = ".4g") -> str:
    return "–" if v is None else ("inf" if v == math.inf else format(v, fmt))


def markdown_scenarios(tab: dict[str, Any]) -> str:
    laws = sorted({law for t in tab.values() for law in t["laws"]}, key=lambda x: (x != "robust", x))
    head = "| scenario | " + " | ".join(f"{law}: median [min, max] (spread)" for law in laws)
    lines = [head + " | robust / best, worst seed | verdict |", "|---|" + "---|" * (len(laws) + 2)]
    for sc, t in tab.items():
        cells = [f"{_g(s['median'])} [{_g(s['min'])}, {_g(s['max'])}] ({_g(s['spread'], '.3g')})"
                 + (f", {s['failed']} failed" if s["failed"] else "") for s in (t["laws"].get(law, {}) for law in laws)
                 if s] if all(law in t["laws"] for law in laws) else ["–"] * len(laws)
        verdict = ("ok" if t["ratio_ok"] and t["spread_ok"] else
                   ", ".join(x for x, ok in (("ratio", t["ratio_ok"]), ("spread", t["spread_ok"])) if not ok)
                   + " fails")
        lines.append(f"| {sc} | " + " | ".join(cells) + f" | {_g(t['robust_ratio_max'], '.3f')} | {verdict} |")
    return "\n".join(lines)


def markdown_starts(tab: dict[str, Any]) -> str:
    lines = ["| vehicle | law | offset [m] | heading [deg] | settling [s] | max error [m] (/ corridor) | steady [m] "
             "(/ at rest) | heading swing after 10 s [deg] | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for name, t in tab.items():
        veh, d, h, law = name.split("/")
        settle = "never" if t["settling_s"] is None else _g(t["settling_s"], ".1f")
        lines.append(f"| {veh} | {law} | {d[1:]} | {h[1:]} | {settle} | "
                     f"{_g(t['max_pos_err_m'], '.3g')} ({_g(t['corridor_ratio'], '.2f')}) | "
                     f"{_g(t['steady_m'])} ({_g(t['steady_vs_rest'], '.2f')}) | {_g(t['heading_swing_deg'], '.1f')} | "
                     f"{'ok' if t['ok'] else 'fails'} |")
    return "\n".join(lines)


def markdown_start_summary(tab: dict[str, Any]) -> str:
    """Per vehicle and law: how many starts pass, and the worst start of each criterion."""
    groups: dict[tuple[str, str], list[tuple[str, dict]]] = defaultdict(list)
    for name, t in tab.items():
        veh, d, h, law = name.split("/")
        groups[(veh, law)].append((f"{d[1:]} m, {h[1:]}°", t))
    lines = ["| vehicle | law | starts | pass | settling worst [s] (start) | worst max error / corridor (start) | "
             "steady / at rest worst (start) | heading swing after 10 s worst [deg] (start) |",
             "|---|---|---|---|---|---|---|---|"]

    def worst(rows: list[tuple[str, dict]], key: str, fmt: str) -> str:
        never = [where for where, t in rows if key == "settling_s" and t[key] is None]
        if never:
            return f"never ({never[0]})"
        vals = [(t[key], where) for where, t in rows if t[key] is not None]
        if not vals:
            return "–"
        v, where = max(vals)
        return f"{_g(v, fmt)} ({where})"

    for (veh, law), rows in groups.items():
        lines.append(f"| {veh} | {law} | {len(rows)} | {sum(1 for _, t in rows if t['ok'])} | "
                     f"{worst(rows, 'settling_s', '.1f')} | {worst(rows, 'corridor_ratio', '.2f')} | "
                     f"{worst(rows, 'steady_vs_rest', '.2f')} | {worst(rows, 'heading_swing_deg', '.1f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m auvftc.tools.campaign.evidence", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, help="a campaign's runs.csv")
    ap.add_argument("--starts", action="store_true", help="a start sweep (VEHICLE/dD/hH/LAW scenarios)")
    ap.add_argument("--json", action="store_true", help="the tables as one JSON object")
    a = ap.parse_args(argv)
    if not a.runs.is_file():
        print(f"{ap.prog}: no such file: {a.runs}", file=sys.stderr)
        return 2
    rows = read_rows(a.runs)
    try:
        tab = start_table(rows) if a.starts else scenario_table(rows)
    except (KeyError, ValueError) as exc:
        print(f"{ap.prog}: {a.runs}: not a {'start sweep' if a.starts else 'SCENARIO/LAW suite'} ({exc})",
              file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(tab, indent=1, default=str))
    else:
        print(markdown_start_summary(tab) + "\n\n" + markdown_starts(tab) if a.starts else markdown_scenarios(tab))
        ok = sum(1 for t in tab.values() if t.get("ok", t.get("ratio_ok") and t.get("spread_ok")))
        print(f"\n{ok} of {len(tab)} {'starts' if a.starts else 'scenarios'} meet the criteria")
    return 0


if __name__ == "__main__":
    sys.exit(main())
