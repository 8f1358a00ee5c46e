"""The bluerov2 preset: its plant is ArduSub's submarine, and a short lockstep SITL mission over
MAVLink arms, tracks the circle, and drives ArduSub's thruster map (not a linear stick scale)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from auvftc import config
from auvftc.schema import VESSEL_KEYS
from auvftc.service.core.thrusters import LinearMap, ThrusterMap
from auvftc.tools.logs import yaw_oscillation
from auvftc.tools.logs.logread import scan, series
from auvftc.tools.logs.runseries import nearest

ROOT = Path(__file__).resolve().parents[2]
PRESET = ROOT / "config" / "bluerov2.yaml"
NAIVE = ROOT / "config" / "bluerov2_naive.yaml"
DURATION_S = 30.0
STEADY_FROM_S = 10.0


def test_plant_is_ardusubs_vectored_bluerov2() -> None:
    cfg = config.load(PRESET)
    p = cfg.plant
    V = 4.0 / 3.0 * math.pi * 0.2**3
    A = math.pi / 4.0 * (3.0 * V / 4.0) ** (2.0 / 3.0)
    assert (p.m11, p.m22) == (10.5, 10.5)
    assert math.isclose(p.m33, 2 * 16.75 * 0.2**2 / 5, rel_tol=1e-6)
    assert math.isclose(p.Xuu, 0.5 * 1023.6 * A * 1.4, rel_tol=1e-4)
    assert math.isclose(p.Yvv, 0.5 * 1023.6 * A * 1.8, rel_tol=1e-4)
    assert math.isclose(p.Nrr, 0.5 * 1.05 * A * 1000 * 0.2, rel_tol=1e-4)
    assert (p.Xu, p.Yv, p.Nr, p.coriolis) == (0, 0, 0, False)
    thr = ThrusterMap(p.thrusters)
    assert np.allclose(thr.full, [51.48, 51.48, 12.87])
    assert np.allclose(thr.wrench([500, 0, 0]), [51.48 / 4, 0, 0])  # half stick: a quarter of the force
    assert np.allclose(thr.wrench([120, 0, 0]), 0.0)  # inside the ESC dead band
    assert 1.0 / cfg.controller.rate_hz == cfg.sim.lockstep_step_s
    # heave (ArduSub's SITL): the same 10.5 kg, Cd_z 2.0, SIM_BUOYANCY 1 = 1 / 16.75 m/s^2 on it,
    # the 0.254 m height, the floor at 50 m; full z stick at gain 0.5 = 25.74 N
    assert cfg.dof == 4 and p.mz == 10.5 and p.Zw == 0
    assert math.isclose(p.Zww, 0.5 * 1023.6 * A * 2.0, rel_tol=1e-4) and math.isclose(p.Zww, 69.0, rel_tol=1e-3)
    assert math.isclose(p.buoyancy_n, 10.5 / 16.75, rel_tol=1e-4)
    assert (p.height_m, p.floor_depth_m, p.initial.z) == (0.254, 50, 0)
    heave = ThrusterMap(p.thrusters, dof=4)
    assert np.allclose(heave.wrench([0, 0, 0, 1000]), [0, 0, 0, -2 * 0.25 * 51.48])
    assert (cfg.model.mz, cfg.model.Zww, cfg.model.buoyancy_n) == (p.mz, p.Zww, p.buoyancy_n)


def test_naive_config_differs_only_in_model_and_map() -> None:
    tuned, naive = (config.to_dict(config.load(p)) for p in (PRESET, NAIVE))

    def flat(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    a, b = flat(tuned), flat(naive)
    changed = {k for k in a if a[k] != b[k]} - {"source"}
    allowed = {f"model.{k}" for k in VESSEL_KEYS} | {
        "actuation.map", "actuation.full_scale", "actuation.full_scale_z", "controller.nominal_model"}
    assert changed <= allowed and "actuation.map" in changed, changed
    assert np.allclose(b["actuation.full_scale"], ThrusterMap(config.load(PRESET).plant.thrusters).full)


def test_the_demo_flies_this_preset() -> None:
    """``./run demo`` (the README's first command) flies the BlueROV2, a vehicle with limits."""
    demo = (ROOT / "run").read_text().split("\n  demo)", 1)[1].split(";;", 1)[0]
    configs = re.findall(r"auvftc\" sitl --config (\S+)", demo)
    assert configs == ["config/bluerov2.yaml"], configs
    cfg = config.load(ROOT / configs[0])
    assert cfg.actuation.map == "thrusters" and cfg.actuation.saturation


def _fast_preset(tmp_path: Path) -> Path:
    """The preset with the boot delays at 0 (they are wall time) and a short mission."""
    cfg = config.replace(config.load(PRESET), **{
        "sim.boot.arm_refused_s": 0.0, "sim.boot.ekf_origin_s": 0.0, "sim.boot.ekf_gps_s": 0.0,
        "sim.boot.ekf_offset_m": (0.0, 0.0), "simulation.steady_from_s": STEADY_FROM_S,
        "recorder.directory": str(tmp_path / "logs")})
    d = config.to_dict(cfg)
    d.pop("source")
    path = tmp_path / "bluerov2_fast.yaml"
    path.write_text(yaml.safe_dump(d), encoding="utf-8")
    return path


def test_lockstep_mission_arms_tracks_and_drives_the_thrusters(tmp_path: Path) -> None:
    cfg_path = _fast_preset(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "auvftc", "sitl", "--config", str(cfg_path), "--lockstep",
         "--duration", f"{DURATION_S:g}", "--log-dir", str(tmp_path / "logs"), "--json"],
        capture_output=True, text=True, timeout=DURATION_S * 4 + 120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    # armed and in MANUAL: the service only leaves "waiting" for "tracking" then (require_armed_manual)
    events = m["failsafe_events"]["events"]
    assert [(e["from"], e["to"]) for e in events] == [("waiting", "tracking")], events
    assert m["ticks"] >= DURATION_S * 50 - 5
    # no force beyond the vehicle's: the summary shows the thrusters' limits beside the peaks
    assert m["tau_limits"] == pytest.approx({"x": 51.48, "y": 51.48, "n": 12.87, "z": 25.74})  # dof 4: heave too
    assert all(abs(m["tau_peak"][k]) <= m["tau_limits"][k] + 1e-9 for k in ("x", "y", "n", "z")), m["tau_peak"]
    assert m["rmse_steady"]["z"] < 0.02  # it dived to the mission's 2 m and holds it (the plant's truth)

    res = yaw_oscillation.analyse(m["log"], STEADY_FROM_S)
    assert res["position_rmse_m"] < 0.06, res  # the true pose, from the plant's ground truth
    assert res["heading_rmse_deg"] < 0.6, res
    assert res["yaw_rate"]["peak_to_peak"] < 0.1, res  # no yaw limit cycle (r_d = 0.1 rad/s)
    assert res["saturation_fraction"] <= 0.05, res
    assert res["max_position_error_m"] < 0.2, res  # bounded, not only small on average

    # the sticks sent are ArduSub's thruster inverse of the wrench: the map reproduces the logged
    # applied wrench exactly, a linear stick scale with the same full-stick wrench does not
    sc = scan(m["log"], {"/setpoint", "/tau"})
    sp, tau = series(sc, "/setpoint"), series(sc, "/tau")
    live = sp["tracking"].astype(bool)
    sticks = np.column_stack([sp[k] for k in ("x", "y", "r")])[live]
    idx = nearest(tau["log_time_ns"], sp["log_time_ns"][live])
    applied = np.column_stack([tau[f"applied.{k}"] for k in ("x", "y", "n")])[idx]
    thr = ThrusterMap(config.load(PRESET).actuation.thrusters)
    lin = LinearMap(thr.full)
    via_map = np.array([thr.wrench(s) for s in sticks])
    via_linear = np.array([lin.wrench(s) for s in sticks])
    assert np.max(np.abs(via_map - applied)) < 1e-6
    surge = applied[:, 0] > 5.0  # the circle needs ~12 N of surge against the drag
    assert surge.mean() > 0.5
    # quadratic thrust: stick ~ sqrt(force), so the linear scale would give ~2x the force here
    assert np.median(via_linear[surge, 0] / applied[surge, 0]) > 1.5
