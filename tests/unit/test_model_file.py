"""The controller's model section and model files (``--model``): merged, validated, reported."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from auvftc import config
from auvftc.config import ConfigError

MODEL = """\
model:
  m11: 10.5
  m22: 10.5
  m33: 0.268
  Xu: 0
  Yv: 0
  Nr: 0
  Xuu: 48.3
  Yvv: 62.1
  Nrr: 7.08
  coriolis: false
actuation:
  map: thrusters
  thrusters: {gain: 0.5}
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_model_file_overlays_the_config(tmp_path: Path) -> None:
    base = _write(tmp_path, "base.yaml", "model: {m11: 99}\nactuation: {full_scale: [10, 10, 2]}\n"
                                          "controller: {rate_hz: 40}\n")
    cfg = config.load(base, [_write(tmp_path, "m.yaml", MODEL)])
    assert (cfg.model.m11, cfg.model.m33, cfg.model.Nrr, cfg.model.coriolis) == (10.5, 0.268, 7.08, False)
    assert cfg.actuation.map == "thrusters" and cfg.actuation.thrusters.gain == 0.5
    assert cfg.actuation.full_scale == (10.0, 10.0, 2.0)  # keys the model file does not set stay
    assert cfg.controller.rate_hz == 40.0
    assert cfg.plant.m11 == 25.8  # the simulated vehicle is not the controller's model


def _problems(tmp_path: Path, text: str) -> list[str]:
    base = _write(tmp_path, "base.yaml", "controller: {rate_hz: 50}\n")
    with pytest.raises(ConfigError) as exc:
        config.load(base, [_write(tmp_path, "m.yaml", text)])
    return exc.value.problems


def test_model_file_errors_name_the_file_line_and_key(tmp_path: Path) -> None:
    m = str(tmp_path / "m.yaml")
    probs = _problems(tmp_path, MODEL.replace("m22: 10.5", "m22: -1").replace("Nrr: 7.08", "Nrr: .nan"))
    assert f"{m}:3: model.m22: expected a number > 0, got -1" in probs
    assert any(p.startswith(f"{m}:10: model.Nrr: expected a number") for p in probs), probs
    (missing,) = _problems(tmp_path, MODEL.replace("  Yvv: 62.1\n", ""))
    assert missing.startswith(f"{m}:1: model: missing Yvv")
    (section,) = _problems(tmp_path, MODEL + "controller: {k1: 3}\n")
    assert section.startswith(f"{m}:15: controller: unknown section in a model file")


def test_thrust_table_and_mixer_are_checked(tmp_path: Path) -> None:
    bad_table = MODEL.replace("thrusters: {gain: 0.5}", "thrusters:\n    curve:\n      kind: table\n"
                              "      table: [[-1, -40], [0.5, 10], [0.2, 12], [1, 50]]")
    (p,) = _problems(tmp_path, bad_table)
    assert "actuation.thrusters.curve.table: expected a monotonic table" in p and ":17:" in p
    no_yaw = MODEL.replace("thrusters: {gain: 0.5}",
                           "thrusters:\n    motors: [[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]]")
    (p,) = _problems(tmp_path, no_yaw)
    assert "actuation.thrusters.motors: this mixer cannot produce yaw" in p


def test_run_with_a_bad_model_file_exits_2_before_connecting(tmp_path: Path) -> None:
    bad = _write(tmp_path, "m.yaml", MODEL.replace("m33: 0.268", "m33: 0"))
    # udpin on a port nobody sends to: a start would wait for a heartbeat; a config error must not
    proc = subprocess.run([sys.executable, "-m", "auvftc", "run", "--config", "default", "--model", str(bad),
                           "--connection", "udpin:127.0.0.1:0", "--log-dir", str(tmp_path / "logs")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert f"{bad}:4: model.m33: expected a number > 0, got 0" in proc.stderr
    assert not (tmp_path / "logs").exists()


def test_simulate_uses_the_model_file(tmp_path: Path) -> None:
    model = _write(tmp_path, "m.yaml", MODEL.replace("actuation:\n  map: thrusters\n  thrusters: {gain: 0.5}\n", ""))
    args = [sys.executable, "-m", "auvftc", "simulate", "--config", "paper_example", "--duration", "3", "--json"]
    plain = json.loads(subprocess.run(args, capture_output=True, text=True, timeout=120, check=True).stdout)
    mism = json.loads(subprocess.run(args + ["--model", str(model)], capture_output=True, text=True,
                                     timeout=120, check=True).stdout)
    # the paper vessel (25.8 kg) flown with a 10.5 kg model: the controller's forces differ
    assert mism["tau_rms"]["x"] != pytest.approx(plain["tau_rms"]["x"], rel=0.05)
