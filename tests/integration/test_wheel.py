"""The package installs anywhere: a wheel with the presets inside, in a fresh venv, run from an
empty directory (no checkout on the path, no ``config/`` beside it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNTIME_DEPS = ["pymavlink", "numpy", "pyyaml", "mcap", "zstandard"]


def _run(cmd: list[str], timeout: float = 600, **kw) -> subprocess.CompletedProcess[str]:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    assert p.returncode == 0, f"{cmd}: {p.stderr[-2000:]}"
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``auvftc`` from a wheel of this tree, installed with ``--no-index`` into a new venv."""
    d = tmp_path_factory.mktemp("wheel")
    wheels, deps, venv = d / "wheels", d / "deps", d / "venv"
    pip = [sys.executable, "-m", "pip"]
    # the wheel (the build environment's setuptools, no isolated re-download)
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(ROOT)])
    # the run-time dependencies as wheels, from the configured index
    _run([*pip, "download", "-q", "--only-binary", ":all:", "-d", str(deps), *RUNTIME_DEPS])
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    (wheel,) = wheels.glob("auvftc-*.whl")
    _run([*pip, "--python", str(py), "install", "-q", "--no-compile", "--no-index", "--find-links", str(wheels),
          "--find-links", str(deps), str(wheel)])
    return venv


def test_wheel_contains_the_presets(installed: Path) -> None:
    wheel = next((installed.parent / "wheels").glob("auvftc-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"auvftc/presets/{p.relative_to(ROOT / 'config')}" for p in (ROOT / "config").rglob("*.yaml")}
    assert shipped and shipped <= names, sorted(shipped - names)
    scenarios = {n for n in shipped if n.startswith("auvftc/presets/scenarios/")}
    assert scenarios <= names  # config/scenarios/*.yaml, when the tree has any


def test_installed_wheel_runs_from_an_empty_directory(installed: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    exe = str(installed / "bin" / "auvftc")
    p = _run([exe, "simulate", "--config", "paper_example", "--duration", "5", "--json"], cwd=empty, env=env)
    m = json.loads(p.stdout)
    assert m["ticks"] == 5000 and set(m["rmse"]) == {"x", "y", "psi"}
    assert all(v is not None and 0 <= v < 1 for v in m["rmse"].values())
    assert list(empty.iterdir()) == []  # wrote nothing into the working directory
    # the presets come from the installed package, not from a checkout
    p = _run([exe, "presets", "--json"], cwd=empty, env=env)
    d = json.loads(p.stdout)
    assert Path(d["directory"]).is_relative_to(installed)
    want = sorted(str(x.relative_to(ROOT / "config").with_suffix("")) for x in (ROOT / "config").rglob("*.yaml")
                  if x.relative_to(ROOT / "config").parts[0] != "campaigns")
    assert d["presets"] == want
    p = _run([exe, "run", "--check-config", "--config", "default"], cwd=empty, env=env)
    assert p.stderr.strip().endswith("default.yaml: OK") and str(installed) in p.stderr
