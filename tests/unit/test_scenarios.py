"""The public scenario suite config/scenarios: every file is a full config that loads and flies
(tracks in its steady window)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvftc import config

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
FILES = sorted(SCENARIOS.glob("*.yaml"))


def test_the_suite_has_its_scenarios_and_a_readme():
    names = {f.stem for f in FILES}
    assert {"lawnmower", "model_mismatch", "acoustic_hold", "far_start", "bluerov2_heavy", "vehicle_realistic",
            "bluerov2"} <= names
    readme = (SCENARIOS / "README.md").read_text()
    assert all(f"{n}.yaml" in readme for n in names)


STEADY_S = 10.0  # of the steady window flown
TRACK_M, TRACK_RAD = 1.5, 0.5  # steady RMSE a scenario that flies stays within (a diverging run: metres more)


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_each_scenario_flies_into_its_steady_window(path):
    """``auvftc simulate`` of each scenario up to ``STEADY_S`` into its steady window: it tracks
    there (a few cm for most; ~0.8 m on acoustic_hold's 1 Hz, 0.3 m fixes), and nothing trips the
    failsafe before its faults begin (pose_faults': from 40 s)."""
    cfg = config.load(path)
    assert cfg.simulation.duration_s >= 60
    duration = cfg.simulation.steady_from_s + STEADY_S
    out = subprocess.run([sys.executable, "-m", "auvftc", "simulate", "--config", str(path), "--duration",
                          f"{duration:g}", "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    steady = metrics["rmse_steady"]
    assert steady["x"] <= TRACK_M and steady["y"] <= TRACK_M and steady["psi"] <= TRACK_RAD, metrics
    assert metrics["failsafe_events"]["count"] == 0, metrics["failsafe_events"]


def test_the_scenarios_say_what_they_claim():
    s = {f.stem: config.load(f) for f in FILES}
    lm = s["lawnmower"].trajectory
    assert lm.kind == "waypoints" and lm.speed == 0.4
    ys = sorted({w.y for w in lm.waypoints})
    assert len(ys) >= 3 and set(np.diff(ys)) == {5.0}
    assert s["lawnmower"].disturbance.current_ned[1] != 0  # across the north-south lines
    mm = s["model_mismatch"]
    assert mm.plant.m11 == pytest.approx(0.8 * mm.model.m11) and mm.plant.m22 == pytest.approx(0.8 * mm.model.m22)
    assert mm.plant.m33 == pytest.approx(1.4 * mm.model.m33)
    for k in ("Xu", "Yv", "Nr", "Xuu", "Yvv", "Nrr"):
        assert getattr(mm.plant, k) == pytest.approx(1.5 * getattr(mm.model, k))
    ah = s["acoustic_hold"]
    assert ah.trajectory.kind == "hold"
    assert (ah.sensors.gps.rate_hz, ah.sensors.gps.noise_std_m, ah.sensors.gps.latency_s) == (1, 0.3, 0.5)
    assert any(ah.disturbance.random_std) and ah.disturbance.current_variation > 0
    fs = s["far_start"].plant.initial
    assert np.hypot(fs.x, fs.y - 5.0) - 5.0 == pytest.approx(10.0) and fs.yaw_deg == 170.0
    assert s["bluerov2_heavy"].plant.m23 != 0 and s["bluerov2_heavy"].model.m32 != 0
