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


# ---------------------------------------------------------------------- 4-DOF: the vertical motors
HEAVE = ThrusterMap(ThrustersConfig(), dof=4)
HEAVE_SOLVE, HORIZONTAL_SOLVE = ThrusterMap(ThrustersConfig(), dof=4), ThrusterMap(ThrustersConfig())


def test_z_stick_drives_the_vertical_motors_as_ardusub() -> None:
    """Throttle PWM 1500 + (z - 500) 0.8 gain JS_THR_GAIN: at gain 0.5 full z stick is +-200 us,
    output 0.5 on motors 5 and 6, 2 x 0.25 x 51.48 = 25.74 N; z > 500 is up (Z < 0, NED)."""
    assert HEAVE.wrench([0, 0, 0, 1000]) == pytest.approx([0.0, 0.0, 0.0, -25.74])
    assert HEAVE.wrench([0, 0, 0, 0]) == pytest.approx([0.0, 0.0, 0.0, 25.74])
    assert HEAVE.wrench([0, 0, 0, 750]) == pytest.approx([0.0, 0.0, 0.0, -25.74 / 4])  # half: a quarter
    # the same ESC dead band: z 562 is t = 0.062 (24.8 us), nothing; 563 is past it
    assert HEAVE.wrench([0, 0, 0, 562])[3] == 0.0 and HEAVE.wrench([0, 0, 0, 563])[3] < -0.2
    assert HEAVE.wrench([0, 0, 0, 500]).tolist() == [0.0, 0.0, 0.0, 0.0]
    assert HEAVE.wrench([1000, 0, 0]) == pytest.approx([51.48, 0.0, 0.0, 0.0])  # no z: neutral heave
    assert HEAVE.wrench([0, 0, 0, 5000]) == pytest.approx(HEAVE.wrench([0, 0, 0, 1000]))  # z clipped to 0..1000
    assert HEAVE.full == pytest.approx([51.48, 51.48, 12.87, 25.74])
    # the horizontal axes are the 3-DOF map's, whatever the z stick
    for s in ([300, -200, 700], [1000, 1000, 1000], [-60, 0, 0]):
        assert HEAVE.wrench([*s, 900])[:3].tolist() == ARDUSUB.wrench(s).tolist()


def test_throttle_is_clipped_and_the_roll_pair_couples_through_the_clamp() -> None:
    """JS_THR_GAIN 3 at gain 0.5: z = 1000 asks t = 1.5, clipped to 1 (both motors at -1); with a
    roll input of 0.5 motor 5 gets -1 + 0.5 and motor 6 -1 - 0.5 -> -1 (clamped): less heave."""
    m = ThrusterMap(ThrustersConfig(throttle_gain=3.0), dof=4)
    assert m.wrench([0, 0, 0, 1000])[3] == pytest.approx(-2 * 51.48)
    assert m.wrench([0, 0, 0, 1000, 500])[3] == pytest.approx(-(0.25 * 51.48 + 51.48))
    assert m.wrench([0, 0, 0, 500, 500])[3] == pytest.approx(0.0)  # roll alone: the pair cancels in Z


@settings(max_examples=150, deadline=None, derandomize=True)
@given(stick_values, stick_values, stick_values, st.integers(0, 1000))
def test_inverse_reproduces_any_producible_wrench_in_4_dof(x: int, y: int, r: int, z: int) -> None:
    m = HEAVE_SOLVE  # (one map for every example, as the service keeps one: its warm start included)
    target = m.wrench([x, y, r, z])
    stick, produced = m.solve(target)
    assert len(stick) == 4 and 0 <= stick[3] <= 1000 and np.all(stick == np.rint(stick))
    assert produced.tolist() == m.wrench(stick).tolist()
    assert np.all(np.abs(produced - target) <= 0.02 * m.full), (target, stick, produced)
    # heave alone: the exact one-axis inverse (the nearest producible Z, the stick's own rounding)
    if abs(target[3]) > 0:
        assert abs(produced[3] - target[3]) <= abs(m.wrench([0, 0, 0, z + 1])[3] - m.wrench([0, 0, 0, z - 1])[3])
    # the horizontal solution is the 3-DOF map's (given the same requests before)
    assert stick[:3].tolist() == HORIZONTAL_SOLVE.solve(target[:3])[0].tolist()


def test_heave_inverse_out_of_reach_and_in_the_dead_band() -> None:
    m = ThrusterMap(ThrustersConfig(), dof=4)
    assert m.solve([0, 0, 0, -100.0])[0][3] == 1000 and m.solve([0, 0, 0, 100.0])[0][3] == 0
    edge = m.wrench([0, 0, 0, 563])[3]  # the first force past the dead band (up)
    assert m.solve([0, 0, 0, 0.3 * edge])[0][3] == 500
    assert m.solve([0, 0, 0, 0.8 * edge])[0][3] == 563


def test_linear_map_in_4_dof_has_a_heave_full_scale() -> None:
    m = actuator(ActuationConfig(full_scale=(100.0, 100.0, 25.0), full_scale_z=40.0), dof=4)
    assert isinstance(m, LinearMap) and m.full.tolist() == [100.0, 100.0, 25.0, 40.0]
    assert m.wrench([0, 0, 0, 1000]).tolist() == [0.0, 0.0, 0.0, -40.0]
    assert m.wrench([100, 0, 0]).tolist() == [10.0, 0.0, 0.0, 0.0]  # no z: neutral
    stick, produced = m.solve([50.0, 0.0, 0.0, 10.0])
    assert stick.tolist() == [500, 0, 0, 375] and produced.tolist() == [50.0, 0.0, 0.0, 10.0]
    assert m.solve([0, 0, 0, -400.0])[0][3] == 1000
    assert isinstance(actuator(ActuationConfig(map="thrusters"), dof=4), ThrusterMap)
