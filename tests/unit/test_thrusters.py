"""Actuator maps: ArduSub's stick -> mixer -> thrust path forward, and its per-tick inverse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvftc.schema import ActuationConfig, ThrustCurve, ThrustersConfig
from auvftc.service.core.thrusters import LinearMap, ThrusterMap, actuator

ARDUSUB = ThrusterMap(ThrustersConfig())
stick_values = st.integers(-1000, 1000)


def test_forward_map_matches_ardusub_facts() -> None:
    # full stick at gain 0.5: each motor at output 0.5 -> 51.48 * 0.25 N, four of them
    assert ARDUSUB.wrench([1000, 0, 0]) == pytest.approx([51.48, 0.0, 0.0])
    # stick 500 is a quarter of that force, not half (quadratic thrust)
    assert ARDUSUB.wrench([500, 0, 0])[0] == pytest.approx(51.48 / 4)
    # yaw moment through the 0.25 m arm
    assert ARDUSUB.wrench([0, 0, 1000]) == pytest.approx([0.0, 0.0, 51.48 * 0.25])
    # the ESC dead band: |PWM - 1500| < 25 us gives nothing (stick 120 at gain 0.5 -> 24 us)
    assert ARDUSUB.wrench([120, 0, 0]) == pytest.approx([0.0, 0.0, 0.0])
    assert ARDUSUB.wrench([130, 0, 0])[0] > 0.8


def test_per_motor_saturation_couples_axes() -> None:
    # all three axes at full stick: motor 2 would need output -1.5 and is clipped at -1
    assert ARDUSUB.outputs([1000, 1000, 1000]) == pytest.approx([0.5, -1.0, 0.5, 0.5])
    both = ARDUSUB.wrench([1000, 1000, 1000])
    assert both == pytest.approx([64.35, 64.35, 16.0875])  # not (51.48, 51.48, 12.87): axes couple


@settings(max_examples=150, deadline=None, derandomize=True)
@given(stick_values, stick_values, stick_values)
def test_inverse_reproduces_any_producible_wrench(x: int, y: int, r: int) -> None:
    m = ThrusterMap(ThrustersConfig())
    target = m.wrench([x, y, r])
    stick, produced = m.solve(target)
    assert np.all(np.abs(stick) <= 1000) and np.all(stick == np.rint(stick))
    assert produced == pytest.approx(m.wrench(stick))  # the wrench reported is the stick's own
    # within the stick's resolution (plus the dead band's jump) of the request on every axis
    assert np.all(np.abs(produced - target) <= 0.02 * m.full), (target, stick, produced)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.floats(-60, 60), st.floats(-60, 60), st.floats(-15, 15))
def test_inverse_is_nearest_achievable_when_out_of_reach(X: float, Y: float, N: float) -> None:
    m = ThrusterMap(ThrustersConfig())
    stick, produced = m.solve([X, Y, N])
    err = np.abs((produced - [X, Y, N]) / m.full).max()
    # no single-axis corner (the obvious candidates) does better than the solution by more than
    # the rounding of the stick
    for cand in ([1000, 0, 0], [-1000, 0, 0], [0, 1000, 0], [0, -1000, 0], [0, 0, 1000], [0, 0, -1000], [0, 0, 0]):
        other = np.abs((m.wrench(cand) - [X, Y, N]) / m.full).max()
        assert err <= other + 0.02


def test_small_requests_leave_the_dead_band_only_when_nearer() -> None:
    m = ThrusterMap(ThrustersConfig())
    edge = m.wrench([125, 0, 0])[0]  # first thrust past the dead band
    assert m.solve([0.3 * edge, 0, 0])[0].tolist() == [0, 0, 0]
    stick, produced = m.solve([0.8 * edge, 0, 0])
    assert stick[0] >= 125 and produced[0] == pytest.approx(edge, rel=0.05)


def test_linear_and_table_curves() -> None:
    lin = ThrusterMap(ThrustersConfig(curve=ThrustCurve(kind="linear", deadband=0.0, max_thrust_n=40.0)))
    assert lin.wrench([500, 0, 0])[0] == pytest.approx(4 * 40.0 * 0.25)
    table = ThrustCurve(kind="table", table=((-1.0, -40.0), (-0.1, 0.0), (0.1, 0.0), (1.0, 50.0)))
    tab = ThrusterMap(ThrustersConfig(gain=1.0, curve=table))
    assert tab.wrench([1000, 0, 0])[0] == pytest.approx(4 * 50.0 / 2 + 2 * 40.0)  # f = -1 on two motors
    assert tab.wrench([50, 0, 0])[0] == pytest.approx(0.0)
    stick, produced = tab.solve([20.0, 0.0, 0.0])
    assert produced[0] == pytest.approx(20.0, abs=0.2)


def test_linear_map_is_the_simple_case() -> None:
    m = actuator(ActuationConfig(full_scale=(100.0, 100.0, 25.0)))
    assert isinstance(m, LinearMap)
    stick, produced = m.solve([50.0, -250.0, 2.5])
    assert stick.tolist() == [500, -1000, 100] and produced.tolist() == [50.0, -100.0, 2.5]
    assert isinstance(actuator(ActuationConfig(map="thrusters")), ThrusterMap)
