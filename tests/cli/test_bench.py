"""`auvftc bench --quick --json`: the keys are there and the numbers are positive and finite.

No timing thresholds (the machine is shared): docs/performance.md holds the figures.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

NUMBER_KEYS = ("simulate_speedup", "recorder_us_per_tick", "log_bytes_per_sim_hour")
SITL_KEYS = ("loop_lateness_ms", "missed_deadlines", "latency_ms", "lockstep_speedup", "peak_rss_mb")


def _positive(v: object) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v > 0


@pytest.fixture(scope="module")
def bench() -> dict:
    proc = subprocess.run([sys.executable, "-m", "auvftc", "bench", "--quick", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, "--json prints one object"
    return json.loads(lines[0])


def test_control_and_tick_figures(bench: dict) -> None:
    cs = bench["control_step_us"]
    for d in (cs, cs["baselines"]["dsc"], cs["baselines"]["pid"], bench["tick_us"]):
        assert _positive(d["p50"]) and _positive(d["p99"])
        assert d["p99"] >= d["p50"]
    assert bench["rbf_size"] > 0
    by_size = bench["control_step_by_rbf"]
    assert set(by_size) == {"27", "125", "343", "729"}
    assert all(_positive(d["p50"]) and d["p99"] >= d["p50"] for d in by_size.values())
    assert len(bench["load_start"]) == len(bench["load_end"]) == 3
    dof = bench["control_step_dof"]  # the 4-DOF step against the 3-DOF one (bluerov2)
    assert _positive(dof["3"]["p50"]) and _positive(dof["4"]["p50"])
    assert dof["ratio"] == dof["4"]["p50"] / dof["3"]["p50"] and dof["target_ratio"] == 1.5


def test_throughput_and_recorder_figures(bench: dict) -> None:
    for k in NUMBER_KEYS:
        assert _positive(bench[k]), k


def test_sitl_figures(bench: dict) -> None:
    """The SITL processes run here: every SITL figure is measured (a null one is a failure, and
    its reason is the failure message)."""
    missing = [k for k in SITL_KEYS if bench.get(k) is None]
    assert not missing, f"SITL figures {missing} missing: {bench.get('reason')}"
    for k in ("p50", "p99", "max"):
        assert math.isfinite(bench["loop_lateness_ms"][k])
    for k in ("p50", "p99"):
        assert _positive(bench["latency_ms"][k])
    assert isinstance(bench["missed_deadlines"], int) and bench["missed_deadlines"] >= 0
    assert _positive(bench["lockstep_speedup"])
    assert _positive(bench["peak_rss_mb"])


def test_campaign_figures(bench: dict) -> None:
    """1 and 2 local Dask workers, one repetition with --quick; each run went in some task."""
    reps = bench["campaign_repetitions"]
    assert len(reps) == 1
    for k in ("1", "2"):
        assert _positive(bench["campaign_runs_per_s"][k])
        assert math.isfinite(bench["campaign_overhead"][k]) and math.isfinite(bench["campaign_engine_cpu"][k])
        assert bench["campaign_runs_per_s"][k] == reps[0][k]["runs_per_s"]
        assert 1 <= reps[0][k]["tasks"] <= reps[0][k]["runs"]
    assert _positive(bench["campaign_scaling_2w"])
    suite = bench["campaign_suite"]
    assert suite["source"].endswith("comparison.yaml") and reps[0]["1"]["runs"] == suite["runs"] >= 7


def test_simulate_figures_per_tick_and_per_cpu_second(bench: dict) -> None:
    """Each simulate figure also per CPU second of its thread and per control tick: one thread's
    CPU time is within its wall time, and the per-tick figures are the totals over the ticks."""
    for fig in (bench["simulate"]["config"], bench["simulate"]["paper_table3"]):
        ticks = fig["sim_s"] * fig["rate_hz"]
        assert _positive(fig["cpu_s"]) and fig["cpu_s"] <= fig["wall_s"] * 1.01 + 1e-3
        assert fig["speedup_cpu"] == pytest.approx(fig["sim_s"] / fig["cpu_s"])
        assert fig["speedup_cpu"] >= fig["speedup"] * 0.99
        assert fig["us_per_tick"] == pytest.approx(fig["wall_s"] / ticks * 1e6)
        assert fig["cpu_us_per_tick"] == pytest.approx(fig["cpu_s"] / ticks * 1e6)


def test_with_and_without_the_accelerator(bench: dict) -> None:
    """The offline figures both ways when the accelerator is on (else the plain ones alone), and
    its start-up costs: the compile with a cold cache, the load from the cache."""
    from auvftc import jit

    accel = bench["accelerator"]
    assert accel["accelerator"] == jit.status()
    assert bench["simulate"]["accelerator"] == jit.status()
    if not jit.ENABLED:
        assert bench["simulate_plain"] is None and "campaign_plain" not in bench
        return
    assert accel["compile_s"] > accel["cached_s"] > 0 and accel["import_s"] > 0
    plain = bench["simulate_plain"]
    assert plain["accelerator"] == "off (AUVFTC_NO_JIT)"
    for k in ("config", "paper_table3"):
        assert _positive(plain[k]["speedup"]) and plain[k]["sim_s"] == bench["simulate"][k]["sim_s"]
    cp = bench["campaign_plain"]
    assert cp["accelerator"]["status"] == ["off (AUVFTC_NO_JIT)"] and bench["campaign_accelerator"]["status"] == [
        jit.status()]
    assert all(_positive(cp["runs_per_s"][k]) for k in ("1", "2"))


def test_report_table_has_every_figure_and_judges_it_against_its_target(bench: dict, tmp_path) -> None:
    from auvftc.tools.reports.bench_report import REPORT_BEGIN, REPORT_END, report_markdown, write_report

    table = report_markdown(bench)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines() if line.startswith("| ")}
    for figure in ("control step paper p50 / p99", "offline simulate, paper_table3 at 1 kHz",
                   "lockstep SITL over UDP (control loop)", "realtime 50 Hz SITL", "realtime 200 Hz SITL",
                   "pose arrival → setpoint sent, 50 Hz p50 / p99", "recorder on the loop's thread"):
        assert figure in rows, figure
    # a quick run's realtime legs last 5 s: a "0 missed in 60 s" target cannot be met by them
    assert rows["realtime 200 Hz SITL"].endswith("| no |")
    lock = "yes" if bench["lockstep_speedup"] >= 15 else "no"  # the 40x target is retired
    assert rows["lockstep SITL over UDP (control loop)"].endswith(f"| 15× | {lock} |")
    met = "yes" if bench["simulate_speedup_paper"] >= 30 else "no"
    assert rows["offline simulate, paper_table3 at 1 kHz"].endswith(f"| {met} |")
    paper = bench["simulate"]["paper_table3"]
    assert f"CPU: {paper['speedup_cpu']:.1f}×, {paper['cpu_us_per_tick']:.1f} µs" in rows[
        "offline simulate, paper_table3 at 1 kHz"]
    assert f"{bench['load_start'][0]:.2f} at the start" in table
    if bench["simulate_plain"]:  # side by side, the ratio computed from the two
        side = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in table.splitlines()
                if line.count(" | ") == 3 and line.endswith("× |")}
        sim, plain = bench["simulate"]["config"]["speedup"], bench["simulate_plain"]["config"]["speedup"]
        row = side[f"simulate {bench['config'].rsplit('/', 1)[-1]}, × real time"]
        assert row[1:] == [f"{sim:.2f}×", f"{plain:.2f}×", f"{sim / plain:.2f}× |"]
    # into an existing document: only the part between the markers is replaced
    doc = tmp_path / "performance.md"
    doc.write_text(f"# Performance\n\nintro\n{REPORT_BEGIN}\nold table\n{REPORT_END}\n\nafter\n")
    write_report(doc, bench)
    text = doc.read_text()
    assert text.startswith("# Performance\n\nintro\n") and text.endswith(f"{REPORT_END}\n\nafter\n")
    assert "old table" not in text and table in text
