"""systemd/auvftc.service deploys a vehicle: a preset (systemd/README.md installs it as
/etc/auvftc/vehicle.yaml) and the model identified from the vehicle (--model
/etc/auvftc/model.yaml). Its ExecStart, with those paths pointed at a preset and a model file,
passes ``--check-config`` and runs the model it names. (``.ci/run`` verifies the unit itself
with ``systemd-analyze verify``.)"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
import yaml

from auvftc import cli, config

ROOT = Path(__file__).resolve().parents[2]


def _exec_start() -> list[str]:
    (line,) = [ln for ln in (ROOT / "systemd" / "auvftc.service").read_text().splitlines()
               if ln.startswith("ExecStart=")]
    return shlex.split(line.removeprefix("ExecStart="))


def test_the_unit_runs_the_installed_preset_with_its_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = _exec_start()
    assert argv[:2] == ["/opt/auvftc/venv/bin/auvftc", "run"]
    assert argv[argv.index("--config") + 1] == "/etc/auvftc/vehicle.yaml"
    assert argv[argv.index("--model") + 1] == "/etc/auvftc/model.yaml"
    # the README installs a shipped vehicle preset there (one with a thruster map and limits)
    readme = (ROOT / "systemd" / "README.md").read_text()
    (preset,) = re.findall(r"install -m 0644 /opt/auvftc/src/config/(\S+) /etc/auvftc/vehicle.yaml", readme)
    vehicle = config.load(ROOT / "config" / preset)
    assert vehicle.actuation.map == "thrusters" and vehicle.actuation.saturation
    assert "--out /etc/auvftc/model.yaml" in readme  # calibrate writes the model the unit reads
    # a model file as identify writes it (every model key), heavier than the preset's vehicle
    model = config.to_dict(vehicle.model)
    model["m11"] = model["m22"] = 12.5
    (tmp_path / "model.yaml").write_text(yaml.safe_dump({"model": model}))
    (tmp_path / "vehicle.yaml").write_text((ROOT / "config" / preset).read_text())
    args = [a.replace("/etc/auvftc", str(tmp_path)).replace("${LOGS_DIRECTORY}", str(tmp_path / "logs"))
            for a in argv[1:]]
    assert cli.main([*args, "--check-config", "--json"]) == 0
    resolved = json.loads(capsys.readouterr().out)
    assert resolved["model"]["m11"] == 12.5 and resolved["actuation"]["map"] == "thrusters"
    assert resolved["recorder"]["directory"] == str(tmp_path / "logs")
