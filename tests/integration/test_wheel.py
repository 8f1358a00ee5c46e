"""The package installs anywhere: a wheel with the presets inside, in a fresh venv, run from an
empty directory (no checkout on the path, no ``config/`` beside it); the vehicle's install
pulls no compiler, JIT or LLVM package (numba is the ``fast`` extra's)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNTIME_DEPS = ["pymavlink", "numpy", "pyyaml", "mcap", "zstandard"]
# compilers, JITs and LLVM bindings: none may come with `pip install auvftc`
HEAVY = re.compile(r"numba|llvm|cython|pythran|nuitka|mypy|jax|torch|triton", re.IGNORECASE)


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


def _name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;(]", requirement, maxsplit=1)[0].lower()


def test_the_vehicle_install_pulls_no_compiler_or_jit(installed: Path) -> None:
    """The wheel requires only the run-time dependencies (numba only with the ``fast`` extra),
    the fresh venv holds no compiler, JIT or LLVM package, and the installed package runs its
    plant as plain Python."""
    wheel = next((installed.parent / "wheels").glob("auvftc-*.whl"))
    with zipfile.ZipFile(wheel) as z:
        meta = Parser().parsestr(z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode())
    requires = meta.get_all("Requires-Dist") or []
    plain = sorted(_name(r) for r in requires if "extra ==" not in r)
    assert plain == sorted(RUNTIME_DEPS)
    assert [_name(r) for r in requires if 'extra == "fast"' in r] == ["numba"]
    code = ("import importlib.metadata as m, json; "
            "print(json.dumps(sorted(d.metadata['Name'] for d in m.distributions())))")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    dists = json.loads(_run([str(installed / "bin" / "python"), "-c", code], env=env).stdout)
    assert "auvftc" in dists and set(map(str.lower, RUNTIME_DEPS)) <= {d.lower() for d in dists}
    assert [d for d in dists if HEAVY.search(d)] == []
    p = _run([str(installed / "bin" / "python"), "-c", "from auvftc import jit; print(jit.status())"], env=env)
    assert p.stdout.strip() == "off (numba not installed: pip install 'auvftc[fast]')"
