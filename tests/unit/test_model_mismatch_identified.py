"""model_mismatch's current estimate once its vehicle is identified (issue 30: within 0.03 m/s and
10 deg of the plant's current 30 s after the start, a test on the plant's truth).

The controller's model in model_mismatch is 20 % heavier, 29 % lighter in yaw and 33 % less damped
than the plant, and the current estimate reads that model error as a current (0.30 m/s off the
0.2 m/s current, docs/control_law.md). The fixture ``tests/fixtures/model_mismatch_identified.yaml``
is what ``auvftc calibrate --coriolis`` wrote, verbatim, after flying its plan against the SITL plant
of model_mismatch's vehicle (``auvftc sim --mode lockstep``; the commands in docs/control_law.md):
a model file a user gets, kept as a file so that the test costs two offline runs, not a 40 s SITL
flight. How identify gets such a file from a linear-map vehicle is tested below on a flight flown in
process."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import current_errors
from identify_sim import write_log

from auvftc import config
from auvftc.missions.offline import run
from auvftc.tools.identify import identify_logs, write_model

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config" / "scenarios" / "model_mismatch.yaml"
IDENTIFIED = ROOT / "tests" / "fixtures" / "model_mismatch_identified.yaml"
FITTED = ("m11", "m22", "m33", "Xu", "Yv", "Nr", "Xuu", "Yvv", "Nrr")
SPEED_TOL, DIR_TOL = 0.03, 10.0
SECONDS = 120.0


def _errors(cfg: config.Config) -> tuple[float, float]:
    res = run(config.replace(cfg, **{"simulation.duration_s": SECONDS}))
    return current_errors(res, 30.0, SECONDS)


def test_the_identified_model_reads_the_current_within_the_tolerance():
    """model_mismatch with the identified model file merged (``--model``): the estimate within
    0.03 m/s and 10 deg of the plant's 0.2 m/s from 30 s on (measured 0.0045 m/s, 1.3 deg over 300 s;
    0.30 m/s, 50 deg with the scenario's own model)."""
    speed, direction = _errors(config.load(SCENARIO, [IDENTIFIED]))
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)


def test_the_plants_true_model_reads_the_current_within_the_tolerance():
    """The reference: the controller given the plant's own parameters (0.0044 m/s, 1.25 deg)."""
    cfg = config.load(SCENARIO)
    truth = {f"model.{k}": getattr(cfg.plant, k) for k in FITTED}
    speed, direction = _errors(config.replace(cfg, **truth))
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)


def test_identify_fits_a_linear_map_vehicle_and_writes_its_map(tmp_path: Path):
    """model_mismatch's vehicle (``actuation.map: linear``, its thrust limits 60 N, 60 N, 15 N m)
    flown in still water at sticks within those limits, recorded as the service records it:
    identify takes the sticks through the linear map (full_scale as the force scale), not the default
    ArduSub thrusters it used to assume (which gave m11 12.4 kg for 20.64), fits every parameter
    within 3 % but the yaw damping (measured Nr 0.816 for 0.75, Nrr 0.132 for 0.15: the quadratic
    term is a sixth of the linear one at 1 rad/s, and 2 s steps are short for its 5 s time
    constant), and the model file keeps the linear map (no dead band)."""
    cfg = config.replace(config.load(SCENARIO), **{"disturbance.current_ned": (0.0, 0.0), "plant.rate_hz": 250.0})
    segments: list[tuple[float, tuple[int, int, int]]] = [(1.0, (0, 0, 0))]
    for k, levels in enumerate(((150, 300, 450, 600), (150, 300, 450, 600), (40, 80, 150, 250))):
        for level in levels:
            for sign in (1, -1):
                stick = [0, 0, 0]
                stick[k] = sign * level
                segments += [(2.0, (stick[0], stick[1], stick[2])), (1.5, (0, 0, 0))]
    log = write_log(tmp_path / "linear.mcap", segments, cfg)
    r = identify_logs([log], cfg, coriolis=True)
    assert not [w for w in r["warnings"] if w["name"] != "deadband_not_excited"], r["warnings"]
    for key in FITTED:
        rel = {"Nr": 0.1, "Nrr": 0.2}.get(key, 0.03)
        assert r["parameters"][key] == pytest.approx(getattr(cfg.plant, key), rel=rel), key
    assert r["actuation"] == {"map": "linear", "full_scale": [100.0, 100.0, 25.0]}
    write_model(r, tmp_path / "model.yaml")
    merged = config.load(SCENARIO, [tmp_path / "model.yaml"])
    assert merged.actuation.map == "linear" and merged.model.m11 == pytest.approx(20.64, rel=0.03)


def test_the_linear_forms_unit_wrench_is_the_linear_map():
    """The form identify fits a linear-map vehicle with gives the linear map's wrench at its thrust
    scale, on every axis and together, 4-DOF heave included (z 1000 = full up = -full_scale_z)."""
    import numpy as np

    from auvftc.service.core.thrusters import LinearMap
    from auvftc.tools.identify.flight import linear_form
    from auvftc.tools.identify.windows import unit_wrench

    full = (100.0, 80.0, 25.0, 120.0)
    form = linear_form(full)
    sticks = np.array([[1000, 0, 0, 500], [0, -1000, 0, 500], [0, 0, 1000, 500], [0, 0, 0, 1000], [0, 0, 0, 0],
                       [300, -500, 200, 750], [-1000, 1000, -1000, 0]], dtype=float)
    got = unit_wrench(sticks, form, 0.0) * form.curve.max_thrust_n
    want = np.array([LinearMap(full).wrench(s) for s in sticks])
    assert np.allclose(got, want, atol=1e-9), (got, want)
