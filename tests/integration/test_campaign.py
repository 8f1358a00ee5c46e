"""`auvftc campaign` and `auvftc tune` on real Dask clusters: a `dask scheduler` and two
`dask worker` processes on 127.0.0.1 (addresses from a scheduler file, so no port guessing),
and the default local cluster. Runs are short offline simulations (8 s); nothing here times
anything.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import wait_until

from auvftc import config, procs
from auvftc.missions import offline
from auvftc.tools import campaign as cp
from auvftc.tools.campaign import tune as tn
from auvftc.tools.metrics import compute_metrics

CLI_TIMEOUT_S = 600
START_TIMEOUT_S = 120

SUITE = """
seed: 7
scenarios:
  - vehicle_realistic
  - {name: broken, config: vehicle_realistic, set: {simulation.duration_s: 0.001}}
set: {simulation.duration_s: 8, simulation.steady_from_s: 3}
controllers: [paper, pid]
seeds: 2
perturbations:
  plant.mass_factor: {uniform: [0.9, 1.1]}
  sensors.gps.noise_std_m: {choice: [0.02, 0.05]}
  current: {speed: {uniform: [0.0, 0.2]}, bearing_deg: {uniform: [0, 360]}}
"""
RUNS = 2 * 2 * 2  # scenarios x controllers x seeds (one draw)


class DaskCluster:
    """`python -m dask scheduler` + N `python -m dask worker` processes on 127.0.0.1."""

    def __init__(self, tmp: Path, workers: int = 2):
        self.file = tmp / "scheduler.json"
        common = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
        self.scheduler = procs.spawn(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(self.file)], **common)
        self.address = wait_until(self._address, START_TIMEOUT_S, 0.2, "the scheduler file")
        self.workers = [procs.spawn(
            [sys.executable, "-m", "dask", "worker", self.address, "--host", "127.0.0.1", "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard"], **common) for _ in range(workers)]
        wait_until(lambda: self.n_workers() == workers, START_TIMEOUT_S, 0.2, f"{workers} workers")

    def _address(self) -> str | None:
        try:
            return json.loads(self.file.read_text()).get("address")
        except (OSError, ValueError):
            return None  # not written yet, or half written

    def n_workers(self) -> int:
        from distributed import Client

        with Client(self.address, timeout="30s") as c:
            return len(c.scheduler_info(n_workers=-1)["workers"])

    def kill_worker(self, i: int) -> None:
        os.killpg(self.workers[i].pid, signal.SIGKILL)
        self.workers[i].wait(timeout=30)

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in [*self.workers, self.scheduler]:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=30)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory) -> Iterator[DaskCluster]:
    c = DaskCluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.close()


def auvftc(*args: str, timeout: float = CLI_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvftc", *args], capture_output=True, text=True, timeout=timeout)


def rows_of(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def campaign_run(cluster: DaskCluster, tmp_path_factory) -> tuple[Path, Path, dict]:
    d = tmp_path_factory.mktemp("campaign")
    suite = d / "suite.yaml"
    suite.write_text(SUITE)
    out = d / "out"
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(out), "--json",
                  "--report", str(out / "report.md"))
    assert proc.returncode == 0, proc.stderr
    return suite, out, json.loads(proc.stdout)


def test_campaign_on_a_scheduler_writes_every_row(campaign_run) -> None:
    suite, out, summary = campaign_run
    rows = rows_of(out / cp.RESULTS_FILE)
    assert len(rows) == RUNS and len({r["run_id"] for r in rows}) == RUNS
    assert summary["runs"] == RUNS and summary["computed"] == RUNS and summary["skipped"] == 0
    keys = {(r["scenario"], r["controller"], r["seed"]) for r in rows}
    assert keys == {(s, c, str(k)) for s in ("vehicle_realistic", "broken") for c in ("paper", "pid") for k in (0, 1)}
    for r in rows:
        assert 0.9 <= float(r["p.plant.mass_factor"]) <= 1.1
        assert float(r["p.sensors.gps.noise_std_m"]) in (0.02, 0.05)
        assert 0 <= float(r["p.current.speed"]) <= 0.2
        assert r["worker"].startswith("tcp://127.0.0.1:")
        assert float(r["wall_s"]) > 0
        if r["scenario"] == "broken":  # a valid config on which simulate raises: a row with the error
            assert r["error"].startswith("ValueError: need equal, non-empty t"), r["error"]
            assert r["pos_rmse"] == ""
        else:
            assert r["error"] == ""
            assert float(r["pos_rmse"]) == pytest.approx(math.hypot(float(r["rmse_steady.x"]),
                                                                   float(r["rmse_steady.y"])))
            assert float(r["chatter_x"]) == float(r["tau_chatter.x"]) > 0
            assert 0 <= float(r["saturation"]) <= 1
    # common random numbers: both controllers fly the same draw and noise seeds
    by = {(r["scenario"], r["seed"], r["controller"]): r for r in rows}
    for s in ("0", "1"):
        a, b = by[("vehicle_realistic", s, "paper")], by[("vehicle_realistic", s, "pid")]
        for k in ("p.plant.mass_factor", "p.current.bearing_deg", "disturbance_seed", "sensors_seed"):
            assert a[k] == b[k]
    seeds = {by[("vehicle_realistic", s, "pid")]["sensors_seed"] for s in ("0", "1")}
    assert len(seeds) == 2
    # a row is the pure function of its resolved config: rerun one here and compare
    spec = next(s for s in cp.expand(cp.load_suite(suite), ["pid"], 2, 1) if s.scenario == "vehicle_realistic")
    m = offline.run(spec.cfg).metrics
    assert float(by[("vehicle_realistic", str(spec.seed), "pid")]["rmse_steady.x"]) == m["rmse_steady"]["x"]
    # the aggregate and the report
    groups = {(g["scenario"], g["controller"]): g for g in summary["groups"]}
    assert groups[("broken", "paper")]["failed"] == 2 and groups[("broken", "paper")]["figures"]["pos_rmse"]["n"] == 0
    ok = groups[("vehicle_realistic", "pid")]["figures"]["pos_rmse"]
    vals = [float(r["pos_rmse"]) for r in rows if (r["scenario"], r["controller"]) == ("vehicle_realistic", "pid")]
    assert ok["n"] == 2 and ok["median"]["value"] == pytest.approx(np.median(vals))
    assert ok["median"]["lo"] <= ok["median"]["value"] <= ok["median"]["hi"]
    assert set(summary["win_matrix"]) == {"paper", "pid"}
    assert sum(summary["win_matrix"]["paper"].values()) + sum(summary["win_matrix"]["pid"].values()) == 1
    text = (out / "report.md").read_text()
    assert "## Win matrix" in text and "ValueError" in text
    for fig, _ in cp.FIGURES:
        assert (out / f"report_{fig}.png").stat().st_size > 1000


def test_rerun_recomputes_nothing(campaign_run, cluster: DaskCluster) -> None:
    suite, out, _ = campaign_run
    before = (out / cp.RESULTS_FILE).read_bytes()
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["computed"] == 0 and s["skipped"] == RUNS
    assert (out / cp.RESULTS_FILE).read_bytes() == before
    # one more seed: only its runs are computed, appended after the old rows
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(out), "--json",
                  "--seeds", "3", "--controllers", "pid")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout)
    assert s["runs"] == 6 and s["computed"] == 2 and s["skipped"] == 4
    rows = rows_of(out / cp.RESULTS_FILE)
    assert len(rows) == RUNS + 2 and {r["seed"] for r in rows[RUNS:]} == {"2"}


def test_gains_files_through_the_command_and_a_kept_preamble(cluster: DaskCluster, tmp_path: Path) -> None:
    gains = tmp_path / "pid.yaml"
    gains.write_text("# tuned\ncontroller: {pid: {wn: [1.2, 1.2, 2.0]}}\n")
    suite = tmp_path / "suite.yaml"
    suite.write_text("scenarios: [vehicle_realistic, {name: own, config: vehicle_realistic}]\n"
                     "set: {simulation.duration_s: 6, simulation.steady_from_s: 2}\n"
                     "gains: {pid: pid.yaml}\ngains_apply_to: [vehicle_realistic]\ncontrollers: [pid]\n")
    out, report = tmp_path / "out", tmp_path / "report.md"
    report.write_text("Hand-written: why these gains.\n\n# Campaign report: old\n\nold tables\n")
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(out), "--json",
                  "--report", str(report))
    assert proc.returncode == 0, proc.stderr
    rows = {r["scenario"]: r for r in rows_of(out / cp.RESULTS_FILE)}
    assert rows["vehicle_realistic"]["gains"] == str(gains) and rows["own"]["gains"] == ""
    assert rows["vehicle_realistic"]["rmse_steady.x"] != rows["own"]["rmse_steady.x"]  # other gains, other run
    text = report.read_text()
    assert text.startswith("Hand-written: why these gains.\n\n# Campaign report: ") and "old tables" not in text
    assert f"pid on vehicle_realistic: `{gains}`" in text
    # --no-gains: the scenario's own gains, the same run as the scenario without a gains file
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(tmp_path / "plain"),
                  "--json", "--no-gains")
    assert proc.returncode == 0, proc.stderr
    plain = {r["scenario"]: r for r in rows_of(tmp_path / "plain" / cp.RESULTS_FILE)}
    assert plain["vehicle_realistic"]["gains"] == ""
    assert plain["vehicle_realistic"]["rmse_steady.x"] == rows["own"]["rmse_steady.x"]
    # a bad gains file stops the command before anything runs: file, line and key
    gains.write_text("controller:\n  pid:\n    wn: [1.2, 1.2, 0]\n")
    proc = auvftc("campaign", str(suite), "--scheduler", cluster.address, "--out", str(tmp_path / "bad"))
    assert proc.returncode == 2 and f"{gains}:3: controller.pid.wn[2]: expected a number > 0" in proc.stderr
    assert not (tmp_path / "bad").exists()


def test_a_killed_worker_does_not_lose_runs(tmp_path: Path) -> None:
    suite = tmp_path / "suite.yaml"
    suite.write_text("scenarios: [vehicle_realistic]\n"
                     "set: {simulation.duration_s: 10, simulation.steady_from_s: 4}\n"
                     "controllers: [paper, pid]\nseeds: 4\n")
    out = tmp_path / "out"
    c = DaskCluster(tmp_path)
    try:
        proc = procs.spawn([sys.executable, "-m", "auvftc", "campaign", str(suite), "--scheduler", c.address,
                                 "--out", str(out), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        try:
            wait_until(lambda: (out / cp.RESULTS_FILE).is_file() and len(rows_of(out / cp.RESULTS_FILE)) >= 1,
                       CLI_TIMEOUT_S, 0.2, "a first row")
            c.kill_worker(0)
            done_at_kill = len(rows_of(out / cp.RESULTS_FILE))
            assert proc.poll() is None and done_at_kill < 8, "the campaign was over before the kill"
            stdout, stderr = proc.communicate(timeout=CLI_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 0, stderr
        rows = rows_of(out / cp.RESULTS_FILE)
        assert len(rows) == 8 and len({r["run_id"] for r in rows}) == 8
        assert all(r["error"] == "" and float(r["pos_rmse"]) > 0 for r in rows), [r["error"] for r in rows]
        assert json.loads(stdout)["failed_total"] == 0
        survivors = {r["worker"] for r in rows[done_at_kill:]}
        assert len(survivors) == 1  # everything after the kill ran on the remaining worker
    finally:
        c.close()


def test_default_local_cluster(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two local workers; with the accelerator and an empty JIT cache, one of them compiles the
    plant and the other loads it from the disk (the warm-up); without it, both say so."""
    from auvftc import jit

    suite = tmp_path / "suite.yaml"
    suite.write_text("scenarios: [vehicle_realistic]\nset: {simulation.duration_s: 6, simulation.steady_from_s: 2}\n"
                     "controllers: [dsc]\nseeds: 3\n")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "jit-cache"))
    proc = auvftc("campaign", str(suite), "--workers", "2", "--out", str(tmp_path / "out"), "--json")
    assert proc.returncode == 0, proc.stderr
    rows = rows_of(tmp_path / "out" / cp.RESULTS_FILE)
    assert len(rows) == 3 and all(r["error"] == "" and r["controller"] == "dsc" for r in rows)
    assert all(r["worker"].startswith("tcp://127.0.0.1:") for r in rows)
    accel = json.loads(proc.stdout)["accelerator"]
    assert accel["workers"] == 2 and accel["status"] == [jit.status()]
    assert accel["compiled_on"] == (1 if jit.ENABLED else 0)


def test_tune_improves_on_the_preset_and_resumes(cluster: DaskCluster, tmp_path: Path) -> None:
    suite = tmp_path / "suite.yaml"
    suite.write_text("scenarios: [vehicle_realistic]\nset: {simulation.duration_s: 10, simulation.steady_from_s: 4}\n"
                     "tune: {train: [vehicle_realistic], weights: {chatter: 0.0005, saturation: 0.5}}\n")
    gains = tmp_path / "gains.yaml"
    proc = auvftc("tune", "--controller", "pid", "--suite", str(suite), "--trials", "6", "--scheduler",
                  cluster.address, "--out", str(gains), "--json")
    assert proc.returncode == 0, proc.stderr
    first = json.loads(proc.stdout)
    assert first["trials"] == 6 and first["complete"] == 6
    assert first["best_value"] < first["baseline_value"]
    text = gains.read_text()
    assert "# best objective" in text and f"{first['baseline_value']:.6g}" in text
    frag = yaml.safe_load(text)
    # the written gains reproduce the best objective on the training scenario
    cfg = cp.load_suite(suite).scenarios[0].cfg
    pid = frag["controller"]["pid"]
    tuned = config.replace(cfg, **{"controller.kind": "pid", "controller.pid.wn": tuple(pid["wn"]),
                                   "controller.pid.zeta": tuple(pid["zeta"]),
                                   "controller.pid.integral_ratio": pid["integral_ratio"]})
    spec = cp.expand(cp.load_suite(suite), ["pid"], 1, 1)[0]
    tuned = config.replace(tuned, **{"disturbance.seed": spec.disturbance_seed, "sensors.seed": spec.sensors_seed})
    value = tn.run_objective({"metrics": offline.run(tuned).metrics, "error": ""},
                             {"chatter": 0.0005, "saturation": 0.5})
    assert value == pytest.approx(first["best_value"], rel=1e-3)
    # a second call resumes the stored study
    proc = auvftc("tune", "--controller", "pid", "--suite", str(suite), "--trials", "3", "--scheduler",
                  cluster.address, "--out", str(gains), "--json")
    assert proc.returncode == 0, proc.stderr
    second = json.loads(proc.stdout)
    assert second["trials"] == 9 and second["baseline_value"] == first["baseline_value"]
    assert second["best_value"] <= first["best_value"]


# ---------------------------------------------------------------------- no cluster
def test_bad_campaign_files_are_reported_with_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenarios:\n  - vehicle_realistic\n  - no_such_preset\n"
                   "set: {simulation.duration_s: -1}\n"
                   "perturbations:\n  plant.mas_factor: {uniform: [0.9, 1.1]}\n"
                   "  plant.damping_factor: {uniform: [1.2, 0.8]}\n"
                   "  trajectory.kind: {uniform: [0, 1]}\n"
                   "seeds: 0\n")
    proc = auvftc("campaign", str(bad), "--out", str(tmp_path / "out"), timeout=120)
    assert proc.returncode == 2
    err = proc.stderr
    assert f"{bad}:3: scenarios[1]: no such config file" in err
    assert f"{bad}:6: perturbations.plant.mas_factor: unknown key (did you mean mass_factor?" in err
    assert f"{bad}:7: perturbations.plant.damping_factor.uniform: expected lo < hi" in err
    assert f"{bad}:8: perturbations.trajectory.kind: this key is not numeric" in err
    assert f"{bad}:9: seeds: expected an integer >= 1" in err
    assert f"{bad}:4: simulation.duration_s: expected a number > 0, got -1" in err  # the set, at its own line
    assert not (tmp_path / "out").exists()


def test_a_draw_outside_the_schema_is_a_failed_run(tmp_path: Path) -> None:
    suite = tmp_path / "s.yaml"
    suite.write_text("scenarios: [vehicle_realistic]\ndraws: 10\n"
                     "perturbations: {plant.mass_factor: {normal: [0.0, 1.0]}}\n")
    specs = cp.expand(cp.load_suite(suite), ["pid"], 1, 10)
    bad = [s for s in specs if s.cfg is None]
    assert bad and len(bad) < len(specs)
    assert all(s.params["plant.mass_factor"] <= 0 for s in bad)
    assert all("plant.mass_factor: expected a number > 0" in s.error for s in bad)


def test_tau_chatter_is_the_rms_of_per_tick_changes_in_the_steady_window() -> None:
    t = np.arange(100) * 0.02
    tau = np.column_stack([np.where(np.arange(100) % 2, 1.0, -1.0), np.arange(100) * 0.5, np.zeros(100)])
    m = compute_metrics(t, np.zeros((100, 3)), tau, steady_from_s=1.0)
    assert m["tau_chatter"] == pytest.approx({"x": 2.0, "y": 0.5, "n": 0.0})
    assert compute_metrics(t, np.zeros((100, 3)), tau, steady_from_s=5.0)["tau_chatter"] == {
        "x": None, "y": None, "n": None}
