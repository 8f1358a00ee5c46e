"""`--config` / `--check-config` / `--json` at the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from auvftc import cli

BAD = "controller:\n  kind: lqr\n  r: 2\nplant:\n  mass: 3\n"


@pytest.fixture
def bad_yaml(tmp_path: Path) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(BAD)
    return path


@pytest.fixture
def good_yaml(tmp_path: Path) -> Path:
    path = tmp_path / "good.yaml"
    path.write_text("controller:\n  kind: pid\nsimulation:\n  duration_s: 1\n")
    return path


def auvftc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "auvftc.cli", *args], capture_output=True, text=True, timeout=60)


def test_check_config_bad_file_exits_2_listing_every_problem_and_starts_nothing(bad_yaml: Path) -> None:
    out = bad_yaml.parent / "run.mcap"
    res = auvftc("simulate", "--check-config", "--config", str(bad_yaml), "--out", str(out))
    assert res.returncode == 2, res
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert lines[0] == "auvftc simulate: invalid configuration (3 problems):"
    assert lines[1].strip().startswith(f"{bad_yaml}:2: controller.kind: expected one of")
    assert lines[2].strip().startswith(f"{bad_yaml}:3: controller.r: expected a number > 0 and < 1")
    assert lines[3].strip().startswith(f"{bad_yaml}:5: plant.mass: unknown key")
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_bad_config_without_check_config_also_exits_2_before_running(bad_yaml: Path) -> None:
    out = bad_yaml.parent / "run.mcap"
    res = auvftc("simulate", "--config", str(bad_yaml), "--out", str(out), "--json")
    assert res.returncode == 2
    err = json.loads(res.stdout)  # --json: the error as one object too
    assert err["exit"] == 2 and err["error"].startswith("invalid configuration (3 problems): ")
    assert len(err["problems"]) == 3
    assert "invalid configuration (3 problems)" in res.stderr
    assert not out.exists()


def test_check_config_json_prints_one_object(good_yaml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = good_yaml.parent / "run.mcap"
    assert cli.main(["simulate", "--check-config", "--json", "--config", str(good_yaml), "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert stdout.count("\n") == 1
    obj = json.loads(stdout)
    assert obj["controller"]["kind"] == "pid"
    assert obj["simulation"]["duration_s"] == 1.0
    assert obj["source"] == str(good_yaml)
    assert not out.exists()


def test_check_config_ok_line(good_yaml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["simulate", "--check-config", "--config", str(good_yaml)]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"{good_yaml}: OK\n"  # the resolved config itself goes to stdout (YAML)
    assert "kind: pid" in captured.out


def test_missing_config_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.yaml"
    assert cli.main(["simulate", "--check-config", "--config", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "invalid configuration (1 problem):" in err
    assert f"{missing}: cannot read config file" in err


def test_yaml_syntax_error_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("plant: [1, 2\n")
    assert cli.main(["simulate", "--check-config", "--json", "--config", str(path)]) == 2
    captured = capsys.readouterr()
    assert json.loads(captured.out)["exit"] == 2
    assert f"{path}:2: not valid YAML" in captured.err


@pytest.mark.parametrize("command", ["simulate", "log", "bench", "sim", "run", "sitl"])
def test_every_command_has_check_config(command: str, good_yaml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the parser of every command takes the common options, even before its module exists
    args = cli.build_parser([]).parse_args([command, "--check-config", "--json", "--config", str(good_yaml)])
    assert args.check_config and args.json and args.config == str(good_yaml)


def test_a_misspelt_preset_suggests_the_close_one(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["sitl", "--check-config", "--config", "bluerov"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[1].strip() == ("bluerov: cannot read config file: no such file, nor a preset of that name "
                              "(did you mean bluerov2? `auvftc presets` lists them)")
    assert cli.main(["run", "--check-config", "--config", "zzzz_nothing"]) == 2
    assert "(`auvftc presets` lists them)" in capsys.readouterr().err  # nothing close: no guess


def _run_rejects(tmp_path: Path) -> list[tuple[str, list[str], str]]:
    """(config text, flags, the problem's start) of inputs ``auvftc run`` refuses before it connects."""
    key = tmp_path / "mav.key"
    key.write_text("ab" * 32)
    key.chmod(0o644)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    base = "link:\n  connection: udpout:127.0.0.1:9\n"
    return [
        ("link:\n  connection: bogus:xx\n", [], "{cfg}:2: link.connection: expected udpout:HOST:PORT"),
        (base, ["--connection", "udpout:127.0.0.1:99999"],
         "{cfg} (with link.connection): link.connection: expected a port 1-65535"),
        (base + f"  signing_key_file: {key}\n", [],
         f"{{cfg}}:3: link.signing_key_file: signing key {key}: permissions 0644 are too open"),
        (base + "recorder:\n  directory: " + str(blocker / "logs") + "\n", [],
         f"{{cfg}}:4: recorder.directory: cannot write logs to {blocker / 'logs'}: Not a directory"),
        (base, ["--log-dir", str(blocker / "logs")],
         "{cfg} (set on the command line): recorder.directory: cannot write logs"),
        (base + "controller:\n  rate_hz: 50\nsim:\n  lockstep_step_s: 0.01\n", ["--lockstep"],
         "{cfg}:6: sim.lockstep_step_s: --lockstep needs 1 / controller.rate_hz (0.02 s), got 0.01 s"),
    ]


def test_check_config_refuses_what_run_refuses_with_file_and_line(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Each input ``auvftc run`` would refuse before connecting: ``--check-config`` refuses it too,
    with the same lines (file:line, key, what is wrong), exit 2; ``run`` itself sends nothing."""
    for i, (text, flags, want) in enumerate(_run_rejects(tmp_path)):
        cfg = tmp_path / f"c{i}.yaml"
        cfg.write_text(text)
        args = ["run", "--config", str(cfg), *flags]
        assert cli.main([*args, "--check-config"]) == 2, (text, flags)
        checked = capsys.readouterr()
        assert checked.out == ""
        lines = checked.err.strip().splitlines()
        assert lines[0] == "auvftc run: invalid configuration (1 problem):", checked.err
        assert lines[1].strip().startswith(want.format(cfg=cfg)), (lines, want)
        assert cli.main([*args, "--duration", "1"]) == 2
        assert capsys.readouterr().err == checked.err
    assert cli.main(["run", "--check-config", "--config", "sitl_paper", "--live", "bogus"]) == 2
    assert capsys.readouterr().err.strip() == ("auvftc run: --live: expected PORT or HOST:PORT (port 0-65535), "
                                               "got 'bogus'")
    assert cli.main(["run", "--check-config", "--config", "sitl_paper", "--lockstep", "--live", "0"]) == 0
