"""CLI edges as real subprocesses: errors as JSON, closed pipes, ``--check-config`` output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import example_tick

from auvftc import config
from auvftc.schema import Config
from auvftc.service.io.recorder import Recorder

AUVFTC = [sys.executable, "-m", "auvftc"]
BROKEN_PIPE_EXIT = 141


def auvftc(*args: object, stdout: int | None = subprocess.PIPE) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*AUVFTC, *map(str, args)], stdout=stdout, stderr=subprocess.PIPE, text=True,
                          timeout=120)


def closed_pipe_run(*args: object) -> subprocess.CompletedProcess[str]:
    """Run with stdout a pipe whose reader is already gone (every write fails with EPIPE)."""
    r, w = os.pipe()
    os.close(r)
    try:
        return auvftc(*args, stdout=w)
    finally:
        os.close(w)


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("edges") / "run.mcap"
    cfg = Config()
    with Recorder(cfg.recorder, cfg, path=path, synchronous=True) as rec:
        for i in range(2000):  # CSV of /tau: ~300 kB, more than a pipe holds
            rec.write_tick(example_tick(i * 0.02), i * 20_000_000, limits=(60.0, 60.0, 15.0))
    return path


def test_json_errors_are_one_object_on_stdout(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  kind: lqr\n")
    cases = [  # (args, exit code, text expected in the error)
        (["simulate", "--config", bad, "--json"], 2, f"{bad}:2: controller.kind: expected one of"),
        (["run", "--duration", "-1", "--json"], 2, "--duration must be > 0"),
        (["log", "summary", tmp_path / "missing.mcap", "--json"], 2, "cannot open"),
        (["log", "--json", "info", bad], 2, "not an MCAP file"),
    ]
    for args, code, text in cases:
        p = auvftc(*args)
        assert p.returncode == code, (args, p.stderr)
        lines = p.stdout.splitlines()
        assert len(lines) == 1, (args, p.stdout)
        obj = json.loads(lines[0])
        assert obj["exit"] == code and text in obj["error"], (args, obj)
        assert text in p.stderr and "Traceback" not in p.stderr  # the human text stays on stderr
    # without --json: nothing on stdout
    p = auvftc("run", "--duration", "-1")
    assert p.returncode == 2 and p.stdout == "" and "--duration must be > 0" in p.stderr


def test_closed_pipe_exits_quietly(run_log: Path) -> None:
    for args in (["run", "--check-config", "--json"], ["run", "--check-config"],
                 ["log", "export", run_log, "--topic", "/tau"], ["log", "info", run_log, "--json"],
                 ["presets"]):
        p = closed_pipe_run(*args)
        assert p.returncode == BROKEN_PIPE_EXIT, (args, p.stderr)
        assert "Traceback" not in p.stderr and "Broken pipe" not in p.stderr, (args, p.stderr)
        assert "BrokenPipeError" not in p.stderr
    # an error on a closed pipe keeps its own exit code
    p = closed_pipe_run("run", "--duration", "-1", "--json")
    assert p.returncode == 2 and "--duration must be > 0" in p.stderr and "Broken pipe" not in p.stderr


def test_head_in_a_shell_pipeline(run_log: Path) -> None:
    cmd = " ".join([*AUVFTC, "log", "export", str(run_log), "--topic", "/tau"]) + " | head -n 3"
    p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert p.stdout.splitlines()[0].startswith("log_time_ns,t,")
    assert len(p.stdout.splitlines()) == 3
    assert p.stderr == "", p.stderr
    assert p.returncode in (0, BROKEN_PIPE_EXIT)  # 0 if the export finished before head closed
    cmd = " ".join([*AUVFTC, "run", "--check-config", "--json"]) + " | head -c 300"
    p = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert len(p.stdout) == 300 and p.stdout.startswith("{") and p.stderr == ""


def test_check_config_text_prints_the_resolved_yaml(tmp_path: Path) -> None:
    src = tmp_path / "mine.yaml"
    src.write_text("controller:\n  kind: pid\n  rate_hz: 20\n")
    p = auvftc("run", "--check-config", "--config", src)
    assert p.returncode == 0 and p.stderr == f"{src}: OK\n"
    resolved = yaml.safe_load(p.stdout)
    want = config.to_dict(config.load(src))
    want.pop("source")
    assert resolved == want and resolved["controller"]["rate_hz"] == 20
    # what it prints is itself a valid config that resolves to the same thing
    again = tmp_path / "resolved.yaml"
    again.write_text(p.stdout)
    q = auvftc("run", "--check-config", "--config", again)
    assert q.returncode == 0 and yaml.safe_load(q.stdout) == resolved


def test_simulate_out_says_where_the_log_went(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    r = auvftc("simulate", "--config", "paper_example", "--duration", "2", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == f"log: {out}" and out.exists()
    j = auvftc("simulate", "--config", "paper_example", "--duration", "2", "--out", out, "--json")
    assert json.loads(j.stdout)["log"] == str(out)


def test_fault_effect_command_gives_the_library_rows_and_refuses_a_config_without_faults(tmp_path: Path) -> None:
    """``auvftc fault-effect --json``: one object whose rows are ``fault_effect.effects`` of the
    config (deterministic); a config without ``sensors.faults`` is a one-line error, exit 2."""
    from auvftc.tools.robustness.fault_effect import effects

    cfg = config.replace(config.load(config.resolve_path("vehicle_realistic")), **{
        "simulation.duration_s": 10.0, "sensors.faults": ({"kind": "jump", "stream": "position", "start_s": 4.0,
                                                           "duration_s": 2.0, "north_m": 3.0},)})
    path = config.write_resolved(cfg, tmp_path / "jump.yaml")
    p = auvftc("fault-effect", "--config", path, "--settle", 2, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["settle_s"] == 2.0 and out["config"] == str(path)
    assert out["faults"] == effects(config.load(path), settle_s=2.0)
    assert out["faults"][0]["kind"] == "jump" and out["faults"][0]["max_true_shift_m"] > 0.1
    text = auvftc("fault-effect", "--config", path, "--settle", 2).stdout
    assert text.startswith("jump (position) at 4 s for 2 s: true shift ")
    clean = config.write_resolved(config.replace(cfg, **{"sensors.faults": ()}), tmp_path / "clean.yaml")
    p = auvftc("fault-effect", "--config", clean)
    assert p.returncode == 2 and "no sensors.faults to measure" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("args,usage,error", [
    (["sitl", "--connection", "x"], "usage: auvftc sitl ",
     "auvftc sitl: error: unrecognized arguments: --connection x"),
    (["log", "summary", "f.mcap", "--bogus"], "usage: auvftc log summary ",
     "auvftc log summary: error: unrecognized arguments: --bogus"),
])
def test_an_unknown_flag_shows_the_usage_of_its_command(args: list[str], usage: str, error: str,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    from auvftc import cli

    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert err.startswith(usage), err
    assert err.strip().splitlines()[-1] == error


@pytest.mark.parametrize("args,reason", [
    (["sitl", "--speed", "2", "--duration", "1"], "--speed paces a --lockstep mission and must be > 0, got 2 "
                                                  "without --lockstep"),
    (["sitl", "--lockstep", "--speed", "0", "--duration", "1"], "--speed paces a --lockstep mission and must be > 0, "
                                                                "got 0"),
    (["sim", "--speed", "1", "--duration", "1"], "--speed paces a lockstep plant: it needs --mode lockstep (sim.mode)"),
])
def test_speed_is_for_a_lockstep_plant(args: list[str], reason: str) -> None:
    p = auvftc(*args)
    assert p.returncode == 2 and p.stderr.strip() == f"auvftc {args[0]}: {reason}", p.stderr
