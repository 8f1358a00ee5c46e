"""The package installs anywhere: a wheel with the presets inside, in a fresh venv, run from an
empty directory (no checkout on the path, no ``config/`` beside it); the vehicle's install
pulls no compiler, JIT or LLVM package (numba is the ``fast`` extra's)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
from helpers import example_tick

from auvftc.schema import Config
from auvftc.service.io.recorder import Recorder

ROOT = Path(__file__).resolve().parents[2]
RUNTIME_DEPS = ["pymavlink", "numpy", "pyyaml", "mcap", "zstandard"]
SOURCES = ("pyproject.toml", "README.md", "auvftc", "service", "sim_bridge", "tools", "config")
TREES = {"auvftc": "auvftc", "service": "auvftc/service", "sim_bridge": "auvftc/sim_bridge", "tools": "auvftc/tools"}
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
    build = _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)])
    (d / "build.log").write_text(build.stdout + build.stderr)
    # the run-time dependencies as wheels, from the configured index
    _run([*pip, "download", "-q", "--only-binary", ":all:", "-d", str(deps), *RUNTIME_DEPS])
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    (wheel,) = wheels.glob("auvftc-*.whl")
    _run([*pip, "--python", str(py), "install", "-q", "--no-compile", "--no-index", "--find-links", str(wheels),
          "--find-links", str(deps), str(wheel)])
    return venv


def test_the_build_gives_no_warnings(installed: Path) -> None:
    """Every preset directory is a package of its own (pyproject): setuptools has nothing to warn about."""
    log = (installed.parent / "build.log").read_text()
    assert "Warning" not in log, log[-3000:]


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


def _bare_start(installed: Path, cwd: Path, *args: str) -> subprocess.Popen[str]:
    """``auvftc ARGS`` of the bare install (no extras), from ``cwd``, started."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.Popen([str(installed / "bin" / "auvftc"), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=env)


def _finish(p: subprocess.Popen[str], timeout: float = 120) -> subprocess.CompletedProcess[str]:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def _bare(installed: Path, cwd: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return _finish(_bare_start(installed, cwd, *args), timeout)


def _one_line_hint(p: subprocess.CompletedProcess[str], extra: str) -> None:
    """Exit 2, one line on stderr naming the extra to install, the JSON error object on stdout."""
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'auvftc[{extra}]'" in lines[0], p.stderr
    assert f"'{extra}' extra" in lines[0], lines[0]
    err = json.loads(p.stdout)
    assert err["exit"] == 2 and f"auvftc[{extra}]" in err["error"], err


def test_a_missing_extra_is_a_one_line_hint(installed: Path, tmp_path: Path) -> None:
    """Without matplotlib, Dask/Optuna or the Foxglove SDK, each entry point that needs one says
    which extra to install (exit 2), before it starts anything."""
    for name in ("matplotlib", "distributed", "optuna", "foxglove"):
        probe = subprocess.run([str(installed / "bin" / "python"), "-c", f"import {name}"], capture_output=True)
        assert probe.returncode != 0, f"{name} is installed in the bare venv"
    log = tmp_path / "run.mcap"  # a short control run to plot (written here: the format is the package's)
    cfg = Config()
    with Recorder(cfg.recorder, cfg, path=log, synchronous=True) as rec:
        for i in range(100):
            rec.write_tick(example_tick(i * 0.02), i * 20_000_000, limits=(60.0, 60.0, 15.0))
    cases = {
        "plot": [["log", "plot", str(log), "--out", "plots"], ["log", "compare", str(log), str(log), "--out", "c"],
                 ["paper", "--out", "docs"]],
        "campaign": [["campaign", "campaigns/example", "--out", "camp"],
                     ["tune", "--controller", "pid", "--suite", "campaigns/example", "--trials", "1",
                      "--out", "gains.yaml"]],
        "live": [["run", "--config", "sitl_paper", "--live", "127.0.0.1:0", "--duration", "1"],
                 ["sitl", "--lockstep", "--duration", "1", "--live", "127.0.0.1:0"]],
    }
    started = [(extra, _bare_start(installed, tmp_path, *args, "--json")) for extra, commands in cases.items()
               for args in commands]  # side by side: each is an interpreter start-up, then an error
    for extra, p in started:
        _one_line_hint(_finish(p, 60), extra)
    assert not (tmp_path / "plots").exists() and not (tmp_path / "docs").exists()


def test_sitl_plots_without_matplotlib_still_prints_the_summary(installed: Path, tmp_path: Path) -> None:
    p = _bare(installed, tmp_path, "sitl", "--lockstep", "--duration", "1", "--log-dir", "logs",
              "--plots", "plots", "--json", timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Traceback" not in p.stderr
    m = json.loads(p.stdout)
    assert m["ticks"] >= 45 and Path(tmp_path, m["log"]).is_file() and "plots" not in m
    warning = [ln for ln in p.stderr.splitlines() if "plots skipped" in ln]
    assert len(warning) == 1 and "pip install 'auvftc[plot]'" in warning[0], p.stderr[-2000:]
    assert not (tmp_path / "plots").exists()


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
