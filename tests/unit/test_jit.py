"""The optional accelerator (auvftc/jit.py, sim_bridge/kernel.py): the compiled plant is the
plain one bit for bit, whole runs agree with and without it, the on-disk cache is shared by
processes and follows edits of the functions the plant calls, and the service never loads it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers import pure_plant

from auvftc import config, jit
from auvftc.missions.offline import run
from auvftc.schema import CurrentKeyframe, HeaveKeyframe, ThrustCurve, ThrustersConfig
from auvftc.service.core.thrusters import ThrusterMap
from auvftc.sim_bridge import kernel
from auvftc.sim_bridge.vehicle import PlantThrusters, SimulatedVehicle

ROOT = Path(__file__).resolve().parents[2]
needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=f"the accelerator is {jit.status()}")

# every disturbance, thruster lag and limits, sway-yaw coupled inertia, a varying current on a schedule
# (turning, then a step)
BUSY = {"disturbance.random_std": (3.0, 2.0, 0.5), "disturbance.sine_amplitude": (2.0, 1.0, 0.3),
        "disturbance.current_variation": 0.1, "disturbance.current_ned": (0.2, -0.1),
        "disturbance.current_schedule": (CurrentKeyframe(2.0, 0.1, 0.0), CurrentKeyframe(12.0, 0.3, 120.0),
                                         CurrentKeyframe(12.0, 0.05, 120.0)),
        "disturbance.current_down_mps": 0.05,
        "plant.thruster_lag_s": 0.05, "plant.thrust_limits": (40.0, 40.0, 8.0), "plant.m23": 1.5,
        "plant.m32": 0.7, "plant.Yr": 0.4, "plant.Nv": -0.3}
# and in 4-DOF: heave with linear and quadratic drag and buoyancy, a floor within reach (the heave
# force reaches +-60 N: the vehicle hits the surface and the floor)
BUSY_4DOF = {**BUSY, "dof": 4, "plant.mz": 12.0, "plant.Zw": 2.0, "plant.Zww": 40.0, "plant.buoyancy_n": 3.0,
             "plant.floor_depth_m": 3.0, "plant.initial.z": 1.0, "model.mz": 12.0, "model.Zww": 40.0,
             "model.buoyancy_n": 3.0}
# and a vertical disturbance on a schedule: the buoyancy and the vertical current ramped, then a step
BUSY_4DOF_SCHEDULE = {**BUSY_4DOF, "disturbance.heave_schedule": (
    HeaveKeyframe(1.0, 0.0, 0.05), HeaveKeyframe(6.0, -2.0, -0.1), HeaveKeyframe(20.0, -2.0, -0.1),
    HeaveKeyframe(20.0, 1.0, 0.2))}


def _drive(cfg: config.Config) -> list[np.ndarray]:
    """Steps of mixed lengths under a changing command; the state after each."""
    v, rng, out = SimulatedVehicle(cfg), np.random.default_rng(4), []
    for k in range(300):
        v.step((0.001, 0.02, 0.007, 0.5)[k % 4], rng.uniform(-60.0, 60.0, cfg.dof))
        out.append(np.concatenate([v.x, v.tau_actual, v.dist.w, [v.t]]))
    return out


def test_every_compiled_function_comes_from_the_listed_sources() -> None:
    """jit keys the cache by the digest of SOURCES: a function from elsewhere would escape it."""
    import auvftc.sim_bridge.vehicle  # noqa: F401  (every compiled function is made on import)

    names = {f.__qualname__ for f in jit.functions}
    assert {"accel", "motor_wrench", "current_ned", "xdot", "clip", "plant_steps", "heave_accel",
            "heave_steps"} <= names
    assert {f.__module__ for f in jit.functions} <= set(jit.SOURCES)
    assert kernel.accel is not None and getattr(kernel.accel, "py_func", kernel.accel).__module__ == \
        "auvftc.service.core.model"  # the controller's own equations, not a copy


@needs_numba
@pytest.mark.parametrize("dof", [3, 4, "4 scheduled"])
def test_compiled_plant_is_the_pure_plant_bit_for_bit(dof: int | str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Same operations in the same order, and numba calls the same libm as Python's math: the
    compiled plant reproduces the plain one exactly (so do the runs' metrics); 4-DOF with heave,
    and with the buoyancy and vertical current on a schedule."""
    cfg = config.replace(config.Config(), **{3: BUSY, 4: BUSY_4DOF, "4 scheduled": BUSY_4DOF_SCHEDULE}[dof])
    compiled = _drive(cfg)
    pure_plant(monkeypatch)
    assert not hasattr(kernel.plant_steps, "py_func") and not hasattr(kernel.heave_steps, "py_func")
    pure = _drive(cfg)
    assert len(compiled) == len(pure) == 300
    for a, b in zip(compiled, pure):
        np.testing.assert_array_equal(a, b)
    n = len(SimulatedVehicle(cfg).x)
    assert np.abs(np.array(pure)[:, n:n + 6]).max() > 1.0  # the lag, limits and random force were exercised
    if dof != 3:  # the heave reached the surface and the floor (3 - 0.127 m deep)
        z = np.array(pure)[:, 6]
        assert z.min() == 0.0 and z.max() == 3.0 - 0.127


@needs_numba
@pytest.mark.parametrize("curve", [
    ThrustCurve(), ThrustCurve(kind="linear", deadband=0.1),
    ThrustCurve(kind="table", table=((-1.0, -40.0), (-0.1, 0.0), (0.1, 0.0), (1.0, 50.0)))], ids=lambda c: c.kind)
def test_compiled_thrusters_are_the_thruster_map_bit_for_bit(curve: ThrustCurve) -> None:
    m = ThrusterMap(ThrustersConfig(curve=curve))
    fast = PlantThrusters(m)
    sticks = np.random.default_rng(2).integers(-1300, 1301, (3000, 3)).astype(float)
    sticks[:10] = [[0, 0, 0], [1000, 0, 0], [0, -1000, 0], [0, 0, 1000], [1000, 1000, 1000],
                   [62, 0, 0], [63, 0, 0], [-1000, 1000, -1000], [1500, -1500, 0], [1, 1, 1]]
    for s in sticks:
        np.testing.assert_array_equal(fast.wrench(s), m.wrench(s))
    # 4-DOF: the vertical motors through the same compiled function (z 0..1000, a roll input)
    m4 = ThrusterMap(ThrustersConfig(curve=curve, throttle_gain=2.5), dof=4)
    fast4 = PlantThrusters(m4)
    rng = np.random.default_rng(3)
    sticks4 = np.column_stack([sticks, rng.integers(-200, 1201, len(sticks)), rng.integers(-1000, 1001, len(sticks))])
    for s in sticks4[:1500]:
        np.testing.assert_array_equal(fast4.wrench(s), m4.wrench(s))
        np.testing.assert_array_equal(fast4.wrench(s[:4]), m4.wrench(s[:4]))
    assert {float(fast4.wrench(s)[3]) for s in sticks4[:100]} != {0.0}


def _close(a: object, b: object, where: str = "metrics") -> None:
    """Same keys and strings; numbers equal to 1e-9 relative."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300) or (math.isnan(a) and math.isnan(b)), (where, a, b)
    else:
        assert a == b, (where, a, b)


@needs_numba
@pytest.mark.parametrize("name,duration", [("vehicle_realistic.yaml", 20.0), ("scenarios/acoustic_hold.yaml", 20.0),
                                           ("bluerov2.yaml", 10.0), ("paper_table3.yaml", 1.0)])
def test_whole_runs_agree_with_and_without_the_accelerator(name: str, duration: float,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = config.replace(config.load(ROOT / "config" / name), **{"simulation.duration_s": duration})
    compiled = run(cfg).metrics
    pure_plant(monkeypatch)
    _close(compiled, run(cfg).metrics)
    assert compiled["ticks"] == round(duration * cfg.controller.rate_hz)


def test_no_jit_runs_the_plain_path_and_the_same_run() -> None:
    """AUVFTC_NO_JIT=1: no numba in the process, the kernel's functions plain, and the run's
    metrics those of this process's (compiled, when the accelerator is on) run."""
    code = textwrap.dedent("""
        import json, sys
        from auvftc import config, jit
        from auvftc.missions.offline import run
        from auvftc.sim_bridge import kernel
        cfg = config.replace(config.load(sys.argv[1]), **{"simulation.duration_s": 10.0})
        m = run(cfg).metrics
        print(json.dumps({"enabled": jit.ENABLED, "numba": "numba" in sys.modules, "status": jit.status(),
                          "plain": type(kernel.plant_steps).__name__ == "function", "metrics": m}))
    """)
    path = str(ROOT / "config" / "vehicle_realistic.yaml")
    env = {**os.environ, "AUVFTC_NO_JIT": "1"}
    p = subprocess.run([sys.executable, "-c", code, path], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert out["enabled"] is False and out["numba"] is False and out["plain"] is True
    assert out["status"] == "off (AUVFTC_NO_JIT)"
    here = run(config.replace(config.load(path), **{"simulation.duration_s": 10.0})).metrics
    _close(json.loads(json.dumps(here)), out["metrics"])


def test_the_service_never_loads_numba() -> None:
    """The vehicle's process (auvftc run: the service and its control core) imports neither
    numba nor the jit module, whether or not they are installed."""
    code = ("import sys, auvftc.cli, auvftc.commands.run, auvftc.service.app, auvftc.service.core.tracking; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'llvmlite') or m == 'auvftc.jit'))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip() == "[]"


@pytest.mark.parametrize("flag", [None, "0"])
def test_the_sitl_plant_runs_plain_unless_asked(flag: str | None) -> None:
    """``auvftc sim`` (the SITL plant, paced by its wake-ups) runs the plain plant by default:
    no numba start-up or memory in its process; ``AUVFTC_NO_JIT=0`` compiles it there too."""
    env = {k: v for k, v in os.environ.items() if k != "AUVFTC_NO_JIT"}
    if flag is not None:
        env["AUVFTC_NO_JIT"] = flag
    p = subprocess.run([sys.executable, "-m", "auvftc", "sim", "--port", "0", "--duration", "0.3", "--json"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    status = json.loads(p.stdout)["accelerator"]
    if flag is None or not jit.ENABLED:
        assert status.startswith("off (")
    else:
        assert status == jit.status()


CALLEE = "def f(x):\n    return x + {add}\n"
CALLER = """
from auvftc import jit
jit.SOURCES = ("jitprobe.callee", "jitprobe.caller")
from jitprobe import callee
f = jit.jit(callee.f)


@jit.jit
def g(x):
    return f(x) * 2.0


def warm_up():
    g(1.0)
"""
PROBE = ("import json; from auvftc import jit; from jitprobe import caller; "
         "print(json.dumps([caller.g(1.0), jit.stats()]))")


@needs_numba
def test_the_cache_is_shared_by_processes_and_follows_edits_of_callees(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """A second process loads what the first compiled (a campaign's workers compile nothing);
    an edit of a *called* function's file recompiles the caller (numba alone keys a cache entry
    by the caller's file and would load the stale code: g(1) = 4 after the edit)."""
    pkg = tmp_path / "jitprobe"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(CALLEE.format(add=1.0))
    (pkg / "caller.py").write_text(CALLER)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    monkeypatch.delenv("AUVFTC_NO_JIT", raising=False)

    # two processes, their own empty cache (start_times raises if the second compiled anything)
    times = jit.start_times("jitprobe.caller:warm_up")
    assert times["functions"] == 2 and min(times["import_s"], times["compile_s"], times["cached_s"]) > 0

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def probe() -> tuple[float, int, int]:
        p = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr[-2000:]
        value, stats = json.loads(p.stdout)
        return value, stats["g"]["hits"], stats["g"]["misses"]

    assert probe() == (4.0, 0, 1)  # compiled
    assert probe() == (4.0, 1, 0)  # loaded
    (pkg / "callee.py").write_text(CALLEE.format(add=5.0))
    assert probe() == (12.0, 0, 1)  # the edit seen: compiled again
    # no writable cache directory anywhere (only the NUMBA_CACHE_DIR locator, pointing nowhere):
    # it runs, compiled, and says why it will compile again next time
    env.update(NUMBA_CACHE_LOCATOR_CLASSES="UserProvidedCacheLocator", NUMBA_CACHE_DIR="/dev/null/cache")
    p = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout)[0] == 12.0 and "is not cached" in p.stderr and "NUMBA_CACHE_DIR" in p.stderr
