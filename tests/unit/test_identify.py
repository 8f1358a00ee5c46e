"""``auvftc identify`` on real MCAP logs of a bluerov2-like plant flown in process (identify_sim.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from identify_sim import TRUTH, schedule, write_log

from auvftc import config
from auvftc.errors import CommandError
from auvftc.schema import Config, ThrustCurve, ThrustersConfig
from auvftc.service.core.thrusters import ThrusterMap
from auvftc.tools.identify import identify_logs, unit_wrench, write_model
from auvftc.tools.logs import logread

FITTED = ("m22", "m33", "Xuu", "Yvv", "Nrr", "deadband", "max_thrust_n")


@pytest.fixture(scope="module")
def full_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(tmp_path_factory.mktemp("identify") / "steps.mcap", schedule())


@pytest.fixture(scope="module")
def surge_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(tmp_path_factory.mktemp("identify") / "surge.mcap", schedule(axes=("surge",)))


@pytest.fixture(scope="module")
def with_mass(full_log: Path) -> dict:
    return identify_logs([full_log], Config(), mass_kg=10.5)


def test_the_log_is_a_real_recording(full_log: Path) -> None:
    sc = logread.scan(full_log)
    assert sc.finished and sc.config() is not None
    assert sc.count("/setpoint") > 5000 and sc.count("/mavlink/in") > 5000 and sc.count("/truth") > 0


def test_unit_wrench_is_the_thruster_map_at_unit_thrust() -> None:
    rng = np.random.default_rng(4)
    sticks = rng.integers(-1000, 1001, size=(300, 3)).astype(float)
    sticks[:100, 1:] = 0  # one-axis sticks too, around the dead band
    sticks[:100, 0] = rng.integers(-250, 251, size=100)
    for kind in ("deadband_quadratic", "linear"):
        form = ThrustersConfig(gain=0.7, curve=ThrustCurve(kind=kind, deadband=0.08, max_thrust_n=1.0))
        ref = ThrusterMap(form)
        np.testing.assert_allclose(unit_wrench(sticks, form, 0.08), [ref.wrench(s) for s in sticks], atol=1e-12)


def test_identifies_the_plant_within_10_percent(with_mass: dict) -> None:
    p, u, src = with_mass["parameters"], with_mass["uncertainty"], with_mass["source"]
    assert with_mass["anchor"]["kind"] == "mass" and src["m11"] == "anchor" and p["m11"] == 10.5
    for key in FITTED:
        assert p[key] == pytest.approx(TRUTH[key], rel=0.10), key
        assert src[key].startswith("fitted"), key
        assert u[key] is not None and 0 < u[key] < 0.1 * p[key], key
    for key in ("Xu", "Yv", "Nr"):  # no linear damping in the plant
        assert p[key] < 1.0 and u[key] > 0, key
    assert not with_mass["warnings"]
    for axis in ("surge", "sway", "yaw"):
        assert with_mass["r2"][axis] > 0.9, axis
        assert 0 < with_mass["residual_rms"][axis] < 0.1, axis
    assert -0.1 <= p["delay_s"] <= 0.1


def test_thrust_anchor_when_no_mass_is_known(full_log: Path) -> None:
    r = identify_logs([full_log], Config())
    assert r["anchor"]["kind"] == "thrust" and "max_thrust_n = 51.48 N" in r["anchor"]["text"]
    assert r["parameters"]["max_thrust_n"] == 51.48 and r["source"]["max_thrust_n"] == "anchor"
    for key in ("m11", "m22", "m33", "Xuu", "Yvv", "Nrr"):
        assert r["parameters"][key] == pytest.approx(TRUTH[key], rel=0.10), key


def test_the_model_file_loads_as_an_overlay(with_mass: dict, tmp_path: Path) -> None:
    out = tmp_path / "model.yaml"
    write_model(with_mass, out)
    assert with_mass["out"] == str(out)
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert any("anchor: m11 = 10.5 kg" in line for line in header)
    assert any(line.startswith("#   m33") and "+-" in line for line in header)
    assert any("surge  R2" in line for line in header)
    assert "\n  m33: " in text  # block style, one key a line
    cfg = config.load(config.preset_dir() / "vehicle_realistic.yaml", overlays=[out])
    p = with_mass["parameters"]
    assert cfg.model.m33 == pytest.approx(p["m33"], rel=1e-4) and cfg.model.coriolis is False
    assert cfg.actuation.map == "thrusters"
    assert cfg.actuation.thrusters.curve.deadband == pytest.approx(p["deadband"], rel=1e-4)
    assert cfg.actuation.thrusters.curve.max_thrust_n == pytest.approx(p["max_thrust_n"], rel=1e-4)


def test_an_axis_without_excitation_is_named_and_keeps_the_config(surge_log: Path) -> None:
    cfg = Config()
    r = identify_logs([surge_log], cfg, mass_kg=10.5)
    names = {w["name"] for w in r["warnings"]}
    assert {"yaw_not_excited", "sway_not_excited"} <= names
    assert "keeping the config's m33, Nr, Nrr" in next(w["message"] for w in r["warnings"]
                                                       if w["name"] == "yaw_not_excited")
    for key in ("m33", "Nr", "Nrr", "m22", "Yv", "Yvv"):
        assert r["parameters"][key] == getattr(cfg.model, key) and r["source"][key] == "config", key
        assert r["uncertainty"][key] is None
    assert r["parameters"]["Xuu"] == pytest.approx(TRUTH["Xuu"], rel=0.10)


def test_no_levels_near_the_dead_band_keeps_the_configured_one(tmp_path: Path) -> None:
    log = write_log(tmp_path / "big.mcap", schedule(axes=("surge",), levels=(400, 700, 1000)))
    cfg = config.replace(Config(), **{"actuation.thrusters.curve.deadband": 0.05})
    r = identify_logs([log], cfg, mass_kg=10.5)
    assert "deadband_not_excited" in {w["name"] for w in r["warnings"]}
    assert r["parameters"]["deadband"] == 0.0625  # the log's recorded thruster map wins over --config
    assert r["source"]["deadband"] == "config"


def test_bad_inputs_are_one_line_errors(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    with pytest.raises(CommandError, match="not an MCAP file") as e:
        identify_logs([text], Config())
    assert e.value.exit_code == 2
    with pytest.raises(CommandError, match="cannot open"):
        identify_logs([tmp_path / "missing.mcap"], Config())
    empty = write_log(tmp_path / "empty.mcap", [])
    with pytest.raises(CommandError, match="no /setpoint"):
        identify_logs([empty], Config())
    assert "\n" not in str(e.value)


def test_coriolis_option_fits_and_is_written(surge_log: Path) -> None:
    r = identify_logs([surge_log], Config(), mass_kg=10.5, coriolis=True)
    assert r["coriolis"] is True and r["model"]["coriolis"] is True
    assert r["parameters"]["Xuu"] == pytest.approx(TRUTH["Xuu"], rel=0.10)


# ---------------------------------------------------------------------- 4-DOF: heave
HEAVE_PLAN = {"axes": ["surge", "heave"], "levels": [0.2, 0.3, 0.45, 0.7, 1.0], "step_s": 4.0, "rest_s": 2.0,
              "zigzag_cycles": 1, "drift_s": 15.0, "mass_kg": 10.5}


@pytest.fixture(scope="module")
def heave_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    from identify_sim import fly_plan, heave_config

    return fly_plan(tmp_path_factory.mktemp("identify") / "heave.mcap", heave_config(**HEAVE_PLAN))


def test_calibrate_and_identify_recover_heave_within_10_percent(heave_flight: tuple[Path, object],
                                                              tmp_path: Path) -> None:
    """Issue 27's done-when: calibrate's plan (heave steps up and down at several stick levels,
    zig-zags, a neutral drift; surge for the force scale under the known mass) flown on the 4-DOF
    plant and identified: m_z, Z_|w|w and the buoyancy within 10 % of the plant's."""
    from identify_sim import HEAVE_TRUTH, heave_config

    log, pilot = heave_flight
    assert pilot.state.stop_reason == "completed"
    lo, hi = pilot.depth_range
    assert abs(lo) < 0.05 and 4.0 < hi <= 5.0  # from the surface (the sensor noise), never below max_depth_m 5 m
    heave = [r for r in pilot.state.results if r.heave and r.depth_m is not None][1:]  # after the first dive
    assert min(r.depth_m[0] for r in heave) > 0.8  # and never near the surface again (min_depth_m 1 m)
    cfg = heave_config(**HEAVE_PLAN)
    result = identify_logs([log], cfg)  # mass from calibrate.mass_kg
    p, u, src = result["parameters"], result["uncertainty"], result["source"]
    for key in ("mz", "Zww", "buoyancy_n"):
        assert p[key] == pytest.approx(HEAVE_TRUTH[key], rel=0.10), key
        assert src[key] == "fitted" and 0 < u[key] < 0.1 * abs(p[key]), key
    assert p["Zw"] < 1.0  # no linear heave damping in the plant
    assert result["r2"]["heave"] > 0.9 and result["windows"]["heave"] > 50
    assert not [w for w in result["warnings"] if w["name"].startswith("heave")], result["warnings"]
    # the model file has the heave and the vertical motors, and loads over a 4-DOF config
    out = tmp_path / "model.yaml"
    write_model(result, out)
    base = tmp_path / "base.yaml"
    base.write_text("dof: 4\nplant: {mz: 10.5, Zww: 69, buoyancy_n: 0.6}\nmodel: {mz: 1, Zww: 1, buoyancy_n: 0}\n")
    loaded = config.load(base, [out])
    assert (loaded.model.mz, loaded.model.Zww, loaded.model.buoyancy_n) == (p["mz"], p["Zww"], p["buoyancy_n"])
    assert loaded.actuation.thrusters.vertical == ((-1.0, 1.0), (-1.0, -1.0))
