"""``auvftc identify`` as a real subprocess on a recorded identification flight."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from auvftc import config

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))
from identify_sim import TRUTH, schedule, write_log  # noqa: E402


def identify(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvftc", "identify", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_identify_cli_json_model_file_and_warnings(tmp_path: Path) -> None:
    log = write_log(tmp_path / "surge.mcap", schedule(axes=("surge",)))
    out = tmp_path / "model.yaml"
    p = identify(log, "--out", out, "--mass", "10.5", "--json", "--config", "vehicle_realistic")
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["out"] == str(out) and result["logs"] == [str(log)]
    assert set(result) >= {"parameters", "uncertainty", "r2", "residual_rms", "warnings", "out"}
    assert abs(result["parameters"]["Xuu"] / TRUTH["Xuu"] - 1) < 0.1
    assert "auvftc identify: warning: yaw_not_excited:" in p.stderr
    assert {w["name"] for w in result["warnings"]} >= {"yaw_not_excited", "sway_not_excited"}
    cfg = config.load(config.preset_dir() / "vehicle_realistic.yaml", overlays=[out])
    assert cfg.model.Xuu == result["parameters"]["Xuu"]
    assert cfg.model.m33 == config.load(config.preset_dir() / "vehicle_realistic.yaml").model.m33  # kept


def test_identify_cli_bad_file_exits_2_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    p = identify(bad, "--out", tmp_path / "m.yaml", "--config", "vehicle_realistic")
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "not an MCAP file" in p.stderr
    assert not (tmp_path / "m.yaml").exists()
