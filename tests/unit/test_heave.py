"""The plant dives (``dof: 4``): the heave equation against its numpy transcription
(tests/reference/plant.py), net buoyancy, the surface, the sea floor, heave drag; the horizontal
state stays the 3-DOF plant's bit for bit. Compiled and as plain Python (``plant_path``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import plant as ref_plant

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.sim_bridge.vehicle import SimulatedVehicle

pytestmark = pytest.mark.usefixtures("plant_path")

# ArduSub's SITL vehicle in heave (docs/ardusub.md): 10.5 kg, Cd_z 2.0 -> 69.0 N/(m/s)^2, net buoyancy
# SIM_BUOYANCY 1 as a specific force of 1 / 16.75 m/s^2 on the 10.5 kg: 0.627 N, height 0.254 m
HEAVE = {"dof": 4, "plant.mz": 10.5, "plant.Zww": 69.0, "plant.buoyancy_n": 0.627, "model.mz": 10.5,
         "model.Zww": 69.0, "model.buoyancy_n": 0.627, "disturbance.sine_amplitude": (0.0, 0.0, 0.0)}


CALM = replace(Config(), **HEAVE)


def vehicle(**changes: object) -> SimulatedVehicle:
    return SimulatedVehicle(replace(Config(), **{**HEAVE, **changes}))


def run(v: SimulatedVehicle, seconds: float, Z: float, dt: float = 0.05) -> list[tuple[float, float]]:
    """Hold heave force Z for ``seconds``; (z, w) after each dt."""
    out = []
    for _ in range(round(seconds / dt)):
        v.step(dt, np.array([0.0, 0.0, 0.0, Z]))
        out.append((float(v.x[6]), float(v.x[7])))
    return out


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.data())
def test_one_heave_step_is_rk4_of_the_heave_equation(data: st.DataObject) -> None:
    """SimulatedVehicle.step over one plant step in heave = generic RK4 of the reference heave
    equation with the thruster lag, the surface and the floor; inertia and damping scaled by the
    plant's factors, the buoyancy not."""
    d = data.draw
    lag = d(st.sampled_from([0.0, 0.05]))
    mz, Zw, Zww, b = d(st.floats(1, 60)), d(st.floats(0, 20)), d(st.floats(0, 100)), d(st.floats(-20, 20))
    mf, df = d(st.floats(0.5, 2.0)), d(st.floats(0.5, 2.0))
    height, floor = d(st.floats(0.05, 1.0)), d(st.floats(2.0, 60.0))
    # (built without the loader's validation, ~0.1 s a call: the values are within the schema's bounds)
    plant = dataclasses.replace(CALM.plant, mz=mz, Zw=Zw, Zww=Zww, buoyancy_n=b, mass_factor=mf, damping_factor=df,
                                height_m=height, floor_depth_m=floor, thruster_lag_s=lag,
                                rate_hz=d(st.sampled_from([100.0, 1000.0])))
    cfg = dataclasses.replace(CALM, plant=plant)
    v = SimulatedVehicle(cfg)
    # anywhere from above the surface's threshold (and at it) to the floor, moving either way
    z0 = d(st.one_of(st.floats(0.0, floor - 0.5 * height), st.sampled_from([0.0, 0.5 * height, floor - 0.5 * height])))
    w0, tau_prev, tau_cmd = d(st.floats(-2, 2)), d(st.floats(-50, 50)), d(st.floats(-50, 50))
    v.x[6], v.x[7], v.tau_actual[3] = z0, w0, tau_prev
    x_ref, ta_ref = ref_plant.heave_step(np.array([z0, w0]), v.h, tau_cmd, tau_prev, lag, mz * mf, Zw * df, Zww * df,
                                         b, height, floor)
    v.step(v.h, np.array([0.0, 0.0, 0.0, tau_cmd]))
    assert v.tau_actual[3] == pytest.approx(ta_ref, rel=1e-12, abs=1e-12)
    scale = abs(z0) + abs(w0) + v.h * (50.0 + abs(b) + 100.0 * w0 * w0) / (mz * mf) + 1.0
    assert abs(v.x[6] - x_ref[0]) <= 1e-12 * scale and abs(v.x[7] - x_ref[1]) <= 1e-12 * scale, (v.x[6:], x_ref)
    assert 0.0 <= v.x[6] <= floor - 0.5 * height


def test_buoyant_vehicle_rises_at_its_terminal_speed_then_floats_at_the_surface() -> None:
    v = vehicle(**{"plant.initial.z": 5.0})
    track = run(v, 30.0, 0.0)
    z, w = track[-1]
    assert w == pytest.approx(-math.sqrt(0.627 / 69.0), rel=1e-4)  # mz w' = -b - Zww |w| w
    assert 0.0 < z < 5.0 - 2.0
    track = run(v, 60.0, 0.0)  # it reaches the surface: buoyancy off above z = height / 2, it floats
    assert min(z for z, _ in track) >= 0.0
    assert track[-1][0] < 0.5 * 0.254 and abs(track[-1][1]) < 0.02
    zs = [z for z, _ in run(v, 30.0, 0.0)]  # and stays there
    assert max(zs) < 0.5 * 0.254 and min(zs) >= 0.0


def test_the_surface_stops_a_vehicle_pushed_up() -> None:
    v = vehicle(**{"plant.initial.z": 1.0})
    track = run(v, 20.0, -25.74)  # full z stick up
    assert min(z for z, _ in track) == 0.0 and track[-1] == (0.0, 0.0)
    run(v, 5.0, 0.0)
    assert v.x[6] == 0.0 and v.x[7] == 0.0  # at rest at the surface (no buoyancy there)


def test_heave_drag_and_the_floor() -> None:
    """Full z stick down: the terminal speed of the thrust against quadratic drag and buoyancy,
    then the vehicle rests on the floor (its centre height / 2 above it) until pushed up."""
    v = vehicle(**{"plant.floor_depth_m": 8.0, "plant.initial.z": 1.0})
    track = run(v, 6.0, 25.74)
    assert track[-1][1] == pytest.approx(math.sqrt((25.74 - 0.627) / 69.0), rel=1e-3)
    track = run(v, 20.0, 25.74)
    assert max(z for z, _ in track) == 8.0 - 0.127 and track[-1] == (8.0 - 0.127, 0.0)
    run(v, 2.0, -25.74)
    assert v.x[6] < 8.0 - 0.127 - 0.5 and v.x[7] < -0.3


def test_a_heavy_vehicle_sinks_at_neutral_and_linear_damping_acts() -> None:
    v = vehicle(**{"plant.buoyancy_n": -3.0, "plant.Zw": 5.0, "plant.Zww": 0.0, "plant.initial.z": 2.0})
    track = run(v, 30.0, 0.0)
    assert track[-1][1] == pytest.approx(3.0 / 5.0, rel=1e-4)  # Zw w = -b


def test_horizontal_state_is_the_3dof_plants_bit_for_bit() -> None:
    busy = {"disturbance.random_std": (3.0, 2.0, 0.5), "disturbance.sine_amplitude": (2.0, 1.0, 0.3),
            "disturbance.current_variation": 0.1, "disturbance.current_ned": (0.2, -0.1),
            "plant.thruster_lag_s": 0.05, "plant.thrust_limits": (40.0, 40.0, 8.0)}
    three = SimulatedVehicle(replace(Config(), **busy))
    four = SimulatedVehicle(replace(Config(), **{**HEAVE, **busy, "plant.initial.z": 3.0}))
    assert len(three.x) == 6 and len(four.x) == 8 and len(four.tau_actual) == 4
    rng = np.random.default_rng(3)
    for k in range(200):
        tau = rng.uniform(-60.0, 60.0, 4)
        dt = (0.001, 0.02, 0.007, 0.5)[k % 4]
        three.step(dt, tau[:3])
        four.step(dt, tau)
        assert four.x[:6].tolist() == three.x.tolist() and four.tau_actual[:3].tolist() == three.tau_actual.tolist()
    assert four.eta.tolist() == three.eta.tolist() and four.nu.tolist() == three.nu.tolist()
    assert four.x[6] != 3.0


def test_a_three_entry_wrench_is_no_heave_force() -> None:
    a, b = vehicle(**{"plant.initial.z": 2.0}), vehicle(**{"plant.initial.z": 2.0})
    a.step(1.0, np.array([5.0, 0.0, 0.0]))
    b.step(1.0, np.array([5.0, 0.0, 0.0, 0.0]))
    assert a.x.tolist() == b.x.tolist() and a.tau_actual.tolist() == b.tau_actual.tolist()


def test_initial_depth_and_velocity() -> None:
    v = vehicle(**{"plant.initial.z": 4.0, "plant.initial.w": 0.3})
    assert v.x[6:].tolist() == [4.0, 0.3]
    assert dataclasses.replace(Config()).dof == 3 and len(SimulatedVehicle(Config()).x) == 6


def test_the_4dof_bluerov2_flies_its_horizontal_run_as_the_3dof_one_and_dives() -> None:
    """config/bluerov2.yaml is dof 4 and flies 4-DOF control: its horizontal run is its dof-3 twin's
    to the bit (heave has motors of its own and a row of its own in the block-diagonal law), and the
    vehicle dives from the surface to the mission's 2 m and holds it."""
    from pathlib import Path

    from auvftc import config
    from auvftc.missions.offline import run as offline_run

    four = config.replace(config.load(Path(__file__).resolve().parents[2] / "config" / "bluerov2.yaml"),
                          **{"simulation.duration_s": 20.0})
    three = config.replace(four, dof=3)
    assert four.dof == 4
    a, b = offline_run(four), offline_run(three)
    np.testing.assert_array_equal(a.eta_true[:, :3], b.eta_true)
    assert {ax: v for ax, v in a.metrics["rmse"].items() if ax != "z"} == b.metrics["rmse"]
    assert a.eta_true[0, 3] == 0.0 and abs(a.eta_true[-1, 3] - 2.0) < 0.02  # dived 2 m (10 s at 0.2 m/s)
    assert np.abs(a.e[a.t >= 12.0, 3]).max() < 0.03  # and holds it
