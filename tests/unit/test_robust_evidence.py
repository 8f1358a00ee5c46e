"""Issue 25's evidence machinery: a campaign's ``variants:`` (every scenario in every combination),
the start metrics every campaign row carries (``transient.*``), and the evidence tables with
their verdicts (tools/campaign/evidence.py)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from auvftc import config as config_mod
from auvftc.config import ConfigError
from auvftc.tools.campaign import evidence
from auvftc.tools.campaign.execute import execute_run
from auvftc.tools.campaign.load import load_suite
from auvftc.tools.campaign.results import metric_columns
from auvftc.tools.metrics import transient_metrics

SWEEP = """scenarios:
  - {name: vr, config: vehicle_realistic, set: {plant.initial.yaw_deg: 10, controller.gamma: 2}}
set: {simulation.duration_s: 5}
variants:
  - {d0: {plant.initial.y: 0.0}, d5: {plant.initial.y: -5.0}}
  - {robust: {}, paper: {controller.adaptation: paper, controller.gamma: 3}}
"""


def test_variants_fly_every_scenario_in_every_combination_with_their_keys_last(tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text(SWEEP)
    suite = load_suite(tmp_path / "s.yaml")
    by = {s.name: s.cfg for s in suite.scenarios}
    assert list(by) == ["vr/d0/robust", "vr/d0/paper", "vr/d5/robust", "vr/d5/paper"]
    assert by["vr/d5/paper"].plant.initial.y == -5.0 and by["vr/d0/paper"].plant.initial.y == 0.0
    assert by["vr/d5/paper"].controller.adaptation == "paper" and by["vr/d5/robust"].controller.adaptation == "robust"
    assert by["vr/d5/paper"].controller.gamma == 3.0  # the variant's key over the scenario's set
    assert by["vr/d5/robust"].controller.gamma == 2.0  # an empty variant: the scenario as it is
    assert all(c.plant.initial.yaw_deg == 10.0 and c.simulation.duration_s == 5.0 for c in by.values())


@pytest.mark.parametrize("variants, where, what", [
    ("variants: {a: {plant.initial.y: 0}, a: {plant.initial.y: 1}}", 3, "duplicate variant name"),
    ("variants: {a/b: {plant.initial.y: 0}}", 3, "without '/'"),
    ("variants: [{a: {plant.initial.why: 0}}]", 3, "unknown key"),
    ("variants: [[1, 2]]", 3, "expected a mapping"),
])
def test_bad_variants_are_reported_at_their_line(tmp_path: Path, variants: str, where: int, what: str) -> None:
    (tmp_path / "s.yaml").write_text("scenarios: [vehicle_realistic]\nseeds: 1\n" + variants + "\n")
    with pytest.raises(ConfigError) as exc:
        load_suite(tmp_path / "s.yaml")
    assert any(p.startswith(f"{tmp_path / 's.yaml'}:{where}:") and what in p for p in exc.value.problems), \
        exc.value.problems


def test_transient_metrics_of_a_known_approach() -> None:
    """5 m off, decaying as 5 exp(-t / 4) plus a 2 cm ripple, the heading 90 deg off decaying in 2 s
    then a 40 deg swing at 30 s: settles into 0.25 m at 4 ln(5 / 0.23) s, corridor 2 (5 + 1)."""
    t = np.arange(0.0, 60.0, 0.02)
    r = 5.0 * np.exp(-t / 4.0) + 0.02 * np.sin(t)
    psi = np.radians(90.0) * np.exp(-t / 2.0) + np.where((t > 30) & (t < 31), np.radians(40.0), 0.0)
    e = np.stack([r * 0.6, -r * 0.8, psi], axis=1)
    m = transient_metrics(t, e)
    assert m["initial_offset_m"] == pytest.approx(5.0)
    band_exit = t[np.flatnonzero(np.hypot(e[:, 0], e[:, 1]) > 0.25)[-1] + 1]
    assert m["settling_s"] == pytest.approx(band_exit) and 11.5 < m["settling_s"] < 12.5
    assert m["corridor_m"] == pytest.approx(12.0) and m["corridor_ratio"] == pytest.approx(5.0 / 12.0, rel=1e-3)
    assert m["heading_swing_deg"] == pytest.approx(40.0, abs=0.1)
    e2 = e.copy()
    e2[-1, 1] = 1.0  # off the band at the end: never settled
    assert transient_metrics(t, e2)["settling_s"] is None
    e2[100, 0] = math.nan  # a non-finite error: outside every corridor
    assert transient_metrics(t, e2)["corridor_ratio"] is None
    four = np.column_stack([e, 3.0 + 0 * t])  # 4-DOF (x, y, psi, z): the same horizontal figures
    assert transient_metrics(t, four) == m


def test_every_campaign_row_has_the_start_metrics() -> None:
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml")),
                             **{"simulation.duration_s": 12.0, "simulation.steady_from_s": 6.0})
    out = execute_run(cfg)
    assert not out["error"], out["error"]
    tr = out["metrics"]["transient"]
    assert tr["initial_offset_m"] == pytest.approx(math.hypot(1.0, 2.0), abs=1e-6)  # the preset starts (1, 2) off
    assert tr["max_pos_err_m"] >= tr["initial_offset_m"] and tr["heading_swing_deg"] < 30.0
    cols = metric_columns()
    assert {"transient.settling_s", "transient.corridor_ratio", "transient.heading_swing_deg"} <= set(cols)


def _rows(path: Path, rows: list[dict]) -> Path:
    cols = sorted({k for r in rows for k in r})
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        w.writerows(rows)
    return path


def test_scenario_table_judges_robust_per_seed_against_the_best_other_law(tmp_path: Path) -> None:
    rows = []
    for seed in range(4):
        for sc, law, v in (("a", "robust", 0.10 + 0.01 * seed), ("a", "paper", 0.2), ("a", "learning_off", 0.3),
                           ("b", "robust", 0.10), ("b", "paper", 0.2 if seed else 0.09), ("b", "learning_off", 0.3),
                           ("c", "robust", 0.10 * (1 + seed)), ("c", "paper", 1.0), ("c", "learning_off", 1.0)):
            rows.append({"run_id": f"{sc}{law}{seed}", "scenario": f"{sc}/{law}", "seed": seed, "pos_rmse": v,
                         "error": ""})
    tab = evidence.scenario_table(evidence.read_rows(_rows(tmp_path / "runs.csv", rows)))
    assert tab["a"]["ratio_ok"] and tab["a"]["spread_ok"]
    assert tab["a"]["laws"]["robust"]["median"] == pytest.approx(0.115)
    assert not tab["b"]["ratio_ok"] and tab["b"]["robust_ratio_max"] == pytest.approx(0.10 / 0.09)  # one seed
    assert tab["c"]["ratio_ok"] and not tab["c"]["spread_ok"]
    assert tab["c"]["laws"]["robust"]["spread"] == pytest.approx(4)
    assert evidence.main([str(tmp_path / "runs.csv")]) == 0


def test_start_table_compares_each_start_with_the_start_at_rest(tmp_path: Path) -> None:
    def row(name: str, seed: int, rmse: float, settle: float | str, corr: float, swing: float) -> dict:
        return {"run_id": f"{name}{seed}", "scenario": name, "seed": seed, "pos_rmse": rmse, "error": "",
                "transient.settling_s": settle, "transient.corridor_ratio": corr, "transient.max_pos_err_m": 1.0,
                "transient.heading_swing_deg": swing}
    rows = [row("v/d0/h0/robust", s, 0.05, 0.0, 0.1, 2.0) for s in (0, 1)]
    rows += [row("v/d5/h90/robust", s, 0.06, 20.0, 0.5, 5.0) for s in (0, 1)]  # 1.2x at rest: ok
    rows += [row("v/d10/h0/robust", 0, 0.05, 30.0, 1.2, 5.0), row("v/d10/h0/robust", 1, 0.05, 30.0, 0.5, 5.0)]
    rows += [row("v/d2/h180/robust", 0, 0.05, "", 0.5, 5.0), row("v/d2/h180/robust", 1, 0.05, 9.0, 0.5, 45.0)]
    tab = evidence.start_table(evidence.read_rows(_rows(tmp_path / "runs.csv", rows)))
    assert list(tab) == ["v/d0/h0/robust", "v/d2/h180/robust", "v/d5/h90/robust", "v/d10/h0/robust"]
    assert tab["v/d5/h90/robust"]["ok"] and tab["v/d5/h90/robust"]["steady_vs_rest"] == pytest.approx(1.2)
    assert not tab["v/d10/h0/robust"]["ok"] and tab["v/d10/h0/robust"]["corridor_ratio"] == pytest.approx(1.2)
    bad = tab["v/d2/h180/robust"]
    assert not bad["ok"] and bad["settling_s"] is None and bad["heading_swing_deg"] == pytest.approx(45.0)
    summary = evidence.markdown_start_summary(tab).splitlines()[2]  # the worst start of each criterion
    assert summary.startswith("| v | robust | 4 | 2 | never (2 m, 180°) | 1.20 (10 m, 0°) | 1.20 (5 m, 90°) | "
                              "45.0 (2 m, 180°) |")
    assert evidence.main([str(tmp_path / "runs.csv"), "--starts"]) == 0
    assert evidence.main([str(tmp_path / "nothing.csv")]) == 2


def test_the_evidence_suites_expand_as_the_issue_asks() -> None:
    root = Path(__file__).resolve().parents[2] / "config" / "campaigns"
    a = load_suite(root / "robust_scenarios.yaml")
    scen = sorted(p.stem for p in (root.parent / "scenarios").glob("*.yaml"))
    assert sorted({s.name.split("/")[0] for s in a.scenarios}) == scen and a.seeds == 8  # every public scenario
    assert {s.name.split("/")[1] for s in a.scenarios} == {"robust", "paper", "learning_off"}
    b = load_suite(root / "robust_starts.yaml")
    starts = {(s.cfg.plant.initial.y, s.cfg.plant.initial.yaw_deg) for s in b.scenarios}
    assert starts == {(-d, h) for d in (0.0, 2.0, 5.0, 10.0) for h in (0.0, 45.0, 90.0, 180.0)}
    assert {s.name.split("/")[0] for s in b.scenarios} == {"vehicle_realistic", "bluerov2", "cybership2"}
    assert not any(s.cfg.trajectory.relative for s in b.scenarios)  # the offset is from the mission
