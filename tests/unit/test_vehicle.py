"""The one plant implementation (SimulatedVehicle) as the SITL plant relies on it, compiled and
as plain Python (the ``plant_path`` fixture), and the two bit for bit the same."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.sim_bridge.vehicle import SimulatedVehicle

CALM = {"disturbance.sine_amplitude": (0.0, 0.0, 0.0)}

pytestmark = pytest.mark.usefixtures("plant_path")


def test_surge_steady_state_matches_damping_balance():
    v = SimulatedVehicle(replace(Config(), **CALM))
    for _ in range(500):
        v.step(0.02, np.array([50.0, 0.0, 0.0]))
    u_ss = (-12.0 + math.sqrt(144.0 + 4 * 2.5 * 50.0)) / 5.0  # m11 u' = F - (Xu + Xuu|u|) u
    assert v.nu[0] == pytest.approx(u_ss, rel=1e-4)
    assert v.nu[1] == 0.0 and v.nu[2] == 0.0 and v.eta[1] == 0.0
    assert v.t == pytest.approx(10.0)


def test_rest_without_input_or_disturbance():
    v = SimulatedVehicle(replace(Config(), **CALM))
    v.step(1.0, np.zeros(3))
    assert not v.x.any()


def test_step_is_whole_plant_steps_and_deterministic():
    cfg = replace(Config(), **{"disturbance.random_std": (0.5, 0.5, 0.1)})
    a, b = SimulatedVehicle(cfg), SimulatedVehicle(cfg)
    for _ in range(50):
        a.step(0.02, np.array([10.0, 5.0, 1.0]))
    for _ in range(1000):
        b.step(0.001, np.array([10.0, 5.0, 1.0]))
    assert a.t == b.t == pytest.approx(1.0)
    np.testing.assert_array_equal(a.x, b.x)


def test_thrust_limits_and_lag():
    cfg = replace(Config(), **CALM, **{"plant.thrust_limits": (20.0, 20.0, 5.0),
                                       "plant.thruster_lag_s": 0.1})
    v = SimulatedVehicle(cfg)
    v.step(0.1, np.array([100.0, -100.0, 0.0]))
    assert v.tau_actual[0] == pytest.approx(20.0 * (1 - math.exp(-1.0)), rel=1e-3)
    v.step(2.0, np.array([100.0, -100.0, 0.0]))
    assert v.tau_actual[:2] == pytest.approx([20.0, -20.0], rel=1e-6)


def test_random_force_is_the_seeded_gauss_markov_sequence():
    """The random disturbance after each plant step is w <- a w + sqrt(1 - a^2) std n with n the
    seeded generator's draws, three per step, bit for bit (however the steps are grouped)."""
    cfg = replace(Config(), **{**CALM, "disturbance.random_std": (3.0, 2.0, 0.5), "disturbance.seed": 9})
    v = SimulatedVehicle(cfg)
    rng, a = np.random.default_rng(9), v.dist.a
    w = np.zeros(3)
    for dt in [0.02, 0.001, 0.5, 0.003] * 3:
        v.step(dt, np.zeros(3))
        for _ in range(round(dt / v.h)):
            w = a * w + math.sqrt(1.0 - a**2) * np.array([3.0, 2.0, 0.5]) * rng.standard_normal(3)
        assert v.dist.w.tolist() == w.tolist()
    assert np.abs(w).max() > 0.1
