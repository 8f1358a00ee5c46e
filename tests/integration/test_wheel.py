"""The package installs anywhere: a wheel with the presets inside, in a fresh venv, run from an
empty directory (no checkout on the path, no ``config/`` beside it)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNTIME_DEPS = ["pymavlink", "numpy", "pyyaml", "mcap", "zstandard"]
SOURCES = ("pyproject.toml", "README.md", "auvftc", "service", "sim_bridge", "tools", "config")
TREES = {"auvftc": "auvftc", "service": "auvftc/service", "sim_bridge": "auvftc/sim_bridge", "tools": "auvftc/tools"}


def _run(cmd: list[str], timeout: float = 600, **kw) -> subprocess.CompletedProcess[str]:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    assert p.returncode == 0, f"{cmd}: {p.stderr[-2000:]}"
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``auvftc`` from a wheel of this tree, installed with ``--no-index`` into a new venv."""
    d = tmp_path_factory.mktemp("wheel")
    src, wheels, deps, venv = d / "src", d / "wheels", d / "deps", d / "venv"
    pip = [sys.executable, "-m", "pip"]
    # the wheel of a clean copy of the sources (a checkout's build/ would still hold what the
    # package list left out), with the build environment's setuptools (no isolated re-download)
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, src / name)
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)])
    # the run-time dependencies as wheels, from the configured index
    _run([*pip, "download", "-q", "--only-binary", ":all:", "-d", str(deps), *RUNTIME_DEPS])
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    (wheel,) = wheels.glob("auvftc-*.whl")
    _run([*pip, "--python", str(py), "install", "-q", "--no-compile", "--no-index", "--find-links", str(wheels),
          "--find-links", str(deps), str(wheel)])
    return venv


def test_wheel_contains_the_presets_and_every_module(installed: Path) -> None:
    """Every preset (scenarios, campaigns, gains) and the scenarios' README; every module of the
    four trees at its installed name (the packages are listed by hand in pyproject.toml: a new
    package left out of that list would be missing from the vehicle's install)."""
    wheel = next((installed.parent / "wheels").glob("auvftc-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"auvftc/presets/{p.relative_to(ROOT / 'config')}" for p in (ROOT / "config").rglob("*.yaml")}
    shipped |= {f"auvftc/presets/{p.relative_to(ROOT / 'config')}" for p in (ROOT / "config").rglob("*.md")}
    assert shipped and shipped <= names, sorted(shipped - names)
    modules = {f"{installed_as}/{p.relative_to(ROOT / tree)}" for tree, installed_as in TREES.items()
               for p in (ROOT / tree).rglob("*.py")}
    assert modules and modules <= names, sorted(modules - names)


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
