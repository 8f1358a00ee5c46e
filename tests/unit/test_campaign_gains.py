"""Campaign gains files (``gains:``, ``gains_apply_to:``, ``--gains``) and the report's kept
preamble: what a run starts from, which file each row names, and the errors a bad file gives."""

from __future__ import annotations

from pathlib import Path

import pytest

from auvftc.config import ConfigError
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.tracking import KINDS
from auvftc.tools import campaign as cp
from auvftc.tools.campaign.tune import SPACES

PID_GAINS = """# auvftc tune --controller pid ... (a fragment as tune writes it)
controller:
  pid:
    wn: [1.5, 1.5, 2.5]
    integral_ratio: 0.1
"""
PAPER_GAINS = "controller:\n  k1: [2, 2, 4]\nobserver:\n  K1: [4, 4, 12]\n"


def write_suite(d: Path, extra: str = "") -> Path:
    (d / "gains").mkdir(exist_ok=True)
    (d / "gains" / "pid.yaml").write_text(PID_GAINS)
    (d / "gains" / "paper.yaml").write_text(PAPER_GAINS)
    suite = d / "suite.yaml"
    suite.write_text("scenarios:\n"
                     "  - vehicle_realistic\n"
                     "  - {name: own, config: vehicle_realistic}\n"
                     "  - {name: pinned, config: vehicle_realistic, set: {controller.pid.wn: [3, 3, 3]}}\n"
                     "set: {simulation.duration_s: 5}\n"
                     "gains: {pid: gains/pid.yaml, paper: gains/paper.yaml}\n" + extra)
    return suite


def by_run(specs: list[cp.RunSpec]) -> dict[tuple[str, str], cp.RunSpec]:
    return {(s.scenario, s.controller): s for s in specs}


def test_a_gains_file_is_merged_for_its_controller_only(tmp_path: Path) -> None:
    suite = write_suite(tmp_path, "gains_apply_to: [vehicle_realistic, pinned]\n")
    runs = by_run(cp.expand(cp.load_suite(suite), ["paper", "dsc", "pid"], 1, 1))
    pid = runs[("vehicle_realistic", "pid")]
    assert pid.cfg.controller.pid.wn == (1.5, 1.5, 2.5) and pid.cfg.controller.pid.integral_ratio == 0.1
    assert pid.cfg.controller.pid.zeta == (1.0, 1.0, 1.0)  # keys the file does not set stay the scenario's
    assert pid.cfg.controller.kind == "pid" and pid.cfg.simulation.duration_s == 5
    assert pid.gains == str(tmp_path / "gains" / "pid.yaml") and pid.meta()["gains"] == pid.gains
    paper = runs[("vehicle_realistic", "paper")]
    assert paper.cfg.controller.k1 == (2, 2, 4) and paper.cfg.observer.K1 == (4, 4, 12)
    assert paper.cfg.controller.pid.wn == (2.0, 2.0, 3.0)  # the pid file is not the paper's
    dsc = runs[("vehicle_realistic", "dsc")]
    assert dsc.gains == "" and dsc.cfg.controller.k1 == (1, 1, 3)
    # a scenario not in gains_apply_to keeps its own gains for everyone
    assert runs[("own", "pid")].gains == "" and runs[("own", "pid")].cfg.controller.pid.wn == (2.0, 2.0, 3.0)
    assert runs[("own", "paper")].cfg.controller.k1 == (1, 1, 3)
    # a scenario's own set: wins over the gains file
    assert runs[("pinned", "pid")].cfg.controller.pid.wn == (3, 3, 3)
    assert runs[("pinned", "pid")].cfg.controller.pid.integral_ratio == 0.1
    # the runs differ, so their resume keys do too; the unchanged runs keep theirs
    plain = by_run(cp.expand(cp.load_suite(suite, use_gains=False), ["paper", "dsc", "pid"], 1, 1))
    assert plain[("vehicle_realistic", "pid")].run_id != pid.run_id
    assert plain[("vehicle_realistic", "dsc")].run_id == dsc.run_id
    assert all(s.gains == "" for s in plain.values())


def test_the_command_line_gains_replace_the_campaigns(tmp_path: Path) -> None:
    suite = write_suite(tmp_path)
    other = tmp_path / "other.yaml"
    other.write_text("controller: {pid: {wn: [0.5, 0.5, 0.5]}}\n")
    runs = by_run(cp.expand(cp.load_suite(suite, {"pid": other}), ["paper", "pid"], 1, 1))
    assert runs[("own", "pid")].cfg.controller.pid.wn == (0.5, 0.5, 0.5) and runs[("own", "pid")].gains == str(other)
    assert runs[("own", "paper")].cfg.controller.k1 == (2, 2, 4)  # the campaign's paper file still applies
    # a single config as the suite takes --gains too
    one = by_run(cp.expand(cp.load_suite("vehicle_realistic", {"pid": other}), ["pid"], 1, 1))
    assert one[("vehicle_realistic", "pid")].cfg.controller.pid.wn == (0.5, 0.5, 0.5)
    assert cp.parse_gains(["pid=a.yaml", "dsc=b.yaml"]) == {"pid": "a.yaml", "dsc": "b.yaml"}
    for bad in (["pid"], ["lqr=a.yaml"], ["pid="], ["pid=a", "pid=b"]):
        with pytest.raises(CommandError, match="--gains"):
            cp.parse_gains(bad)
    with pytest.raises(ConfigError, match="no such gains file"):
        cp.load_suite(suite, {"pid": tmp_path / "missing.yaml"})


def problems(suite: Path, **kw) -> list[str]:
    with pytest.raises(ConfigError) as exc:
        cp.load_suite(suite, **kw)
    return exc.value.problems


def test_bad_gains_are_reported_with_file_line_and_key(tmp_path: Path) -> None:
    suite = write_suite(tmp_path, "gains_apply_to: [vehicle_realistic, nosuch]\n")
    suite.write_text(suite.read_text().replace("gains: {pid: gains/pid.yaml, paper: gains/paper.yaml}",
                                               "gains: {pid: gains/pid.yaml, dsc: gains/none.yaml, lqr: x.yaml}"))
    got = problems(suite)
    assert f"{suite}:6: gains.dsc: no such gains file (relative to {tmp_path}): 'gains/none.yaml'" in got
    assert f"{suite}:6: gains.lqr: expected a controller (paper, dsc, pid)" in got
    assert any(p.startswith(f"{suite}:7: gains_apply_to[1]: expected a scenario name") for p in got)
    # the files are not read without gains (auvftc tune, --no-gains), the keys are still checked
    assert all("gains.lqr" in p or "gains_apply_to" in p for p in problems(suite, use_gains=False))
    # a bad value in a gains file: its own file and line, once (not once per scenario)
    suite = write_suite(tmp_path)
    pid = tmp_path / "gains" / "pid.yaml"
    pid.write_text("controller:\n  pid:\n    wn: [1.5, 1.5, -1]\n    zta: [1, 1, 1]\n")
    got = problems(suite)
    assert f"{pid}:3: controller.pid.wn[2]: expected a number > 0, got -1" in got
    assert sum(p.startswith(f"{pid}:4: controller.pid.zta: unknown key") for p in got) == 1
    # a gains file that is not gains: anything beyond controller/observer, or a controller kind
    pid.write_text("controller:\n  kind: dsc\nplant:\n  mass_factor: 0.5\n")
    assert problems(suite) == [f"{pid}:2: controller.kind: not a gain: each run sets its own controller",
                               f"{pid}:3: plant: not a gains section (a gains file sets controller and "
                               "observer keys only)"]
    pid.write_text("[1, 2]\n")
    assert problems(suite)[0].startswith(f"{pid}:1: <top>: expected a gains file")


def fake_rows(gains: str) -> list[dict]:
    return [{"run_id": f"{c}{i}", "scenario": "s", "controller": c, "gains": gains if c == "pid" else "",
             "error": "", "pos_rmse": str(0.1 + i / 100)} for c in ("paper", "pid") for i in range(3)]


def test_a_report_keeps_the_text_above_its_generated_part(tmp_path: Path) -> None:
    report = tmp_path / "report.md"
    assert cp.report_preamble(report) == ""
    agg = cp.aggregate(fake_rows("g/pid.yaml"))
    cp.write_report(agg, report, "suite.yaml", {"runs": 6})
    first = report.read_text()
    assert first.startswith("# Campaign report: suite.yaml")
    assert "Gains: paper on s: the scenario's own; pid on s: `g/pid.yaml`." in first
    assert cp.report_preamble(report) == ""
    hand = "# What this is\n\nWritten by hand: pid wins *here*.\n"
    report.write_text(hand + "\n" + first)
    cp.write_report(cp.aggregate(fake_rows("g/other.yaml")), report, "suite.yaml", {"runs": 6},
                    cp.report_preamble(report))
    second = report.read_text()
    assert second.startswith(hand + "\n# Campaign report: suite.yaml")
    assert second.count("# Campaign report:") == 1 and "g/other.yaml" in second and "g/pid.yaml" not in second
    # a file without a generated part is all preamble (nothing hand-written is lost)
    notes = tmp_path / "notes.md"
    notes.write_text("only notes\n")
    assert cp.report_preamble(notes) == "only notes"


def test_tune_has_a_search_space_for_every_controller_of_config_keys() -> None:
    """``auvftc tune --controller`` takes every kind of the registry: each has its search space,
    of keys the config has (a new controller without one would be untunable)."""
    assert set(SPACES) == set(KINDS)
    for kind, space in SPACES.items():
        assert space, kind
        for gain in space:
            for key in filter(None, (gain.key, gain.fallback)):
                cp.dotted_get(Config(), key)  # AttributeError: not a config key
