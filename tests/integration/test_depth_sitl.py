"""The SITL plant speaks depth (``dof: 4``): MANUAL_CONTROL z and RC channel 3 drive the vertical
motors, the depth sensor (``sensors.depth``: its rate, latency, noise and bias) feeds
LOCAL_POSITION_NED z, GLOBAL_POSITION_INT alt / relative_alt and SCALED_PRESSURE2 (their vz:
the heave velocity when the position is sampled), and the truth carries z, w. Real ``auvftc
sim`` subprocesses, real UDP on 127.0.0.1, pymavlink."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_ardusub_plant import of, rc_step, read_param, set_param, sync

from auvftc.contract import TRUTH_FIELDS, TRUTH_FIELDS_4DOF

HEAVE = "{mz: 10.5, Zww: 69.0, buoyancy_n: 0.627}"
DIVE_YAML = f"""
dof: 4
plant: {{mz: 10.5, Zww: 69.0, buoyancy_n: 0.627, initial: {{z: 2.0}}, thrusters: {{gain: 0.5}}}}
model: {HEAVE}
sensors: {{depth: {{rate_hz: 5, latency_s: 0.2, bias_m: 0.05}}}}
sim: {{mode: lockstep}}
"""
Z, W, TAU_Z, TAU_CMD_Z = (TRUTH_FIELDS_4DOF.index(k) for k in ("z", "w", "tau_z", "tau_cmd_z"))


def truth(msgs) -> list:
    return of(msgs, "DEBUG_FLOAT_ARRAY")


def armed(start_sim, clients, yaml_text: str):
    """A lockstep plant, armed in MANUAL by a client synchronised to its step: (sim, client)."""
    sim = start_sim(yaml_text)
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    sync(c)
    return sim, c


def test_z_stick_dives_and_the_depth_streams_carry_the_sensor(start_sim, clients):
    sim, c = armed(start_sim, clients, DIVE_YAML)
    msgs = []
    for _ in range(150):  # 3 s of full z stick down: 25.74 N (gain 0.5), ~0.6 m/s at the end
        msgs += c.step(z=0)
    t = truth(msgs)
    assert len(TRUTH_FIELDS_4DOF) == len(TRUTH_FIELDS) + 4 and t[-1].data[TAU_CMD_Z] == pytest.approx(25.74, rel=1e-6)
    assert t[-1].data[TAU_Z] == pytest.approx(25.74, rel=1e-6)
    assert t[-1].data[Z] > 2.0 + 1.0 and t[-1].data[W] == pytest.approx(math.sqrt((25.74 - 0.627) / 69.0), rel=0.02)
    # the depth sensor at 5 Hz (SCALED_PRESSURE2 every 0.2 s), its reading 0.2 s late and 0.05 m deep
    press = of(msgs, "SCALED_PRESSURE2")
    gaps = np.diff([m.time_boot_ms for m in press])
    assert len(press) >= 14 and set(gaps.tolist()) == {200}
    true_z = {m.time_usec // 1000: m.data[Z] for m in t}
    for m in press[2:]:
        depth = (m.press_abs * 100.0 - 101325.0) / (1023.6 * 9.80665)
        assert depth == pytest.approx(true_z[m.time_boot_ms - 200] + 0.05, abs=2e-4)  # float32 hPa
    # LOCAL_POSITION_NED z and GLOBAL_POSITION_INT relative_alt: the newest reading when sent (10 Hz)
    local, gpi = of(msgs, "LOCAL_POSITION_NED"), of(msgs, "GLOBAL_POSITION_INT")
    assert len(local) >= 28 and len(gpi) >= 28
    for m in local[4:]:
        reading = max((p for p in press if p.time_boot_ms <= m.time_boot_ms), key=lambda p: p.time_boot_ms)
        sampled = reading.time_boot_ms - 200
        assert m.z == pytest.approx(true_z[sampled] + 0.05, abs=1e-5)
        # the vertical velocity is the EKF's, like vx, vy: w when the position was sampled
        assert m.vz == pytest.approx(next(x.data[W] for x in t if x.time_usec // 1000 == m.time_boot_ms), abs=1e-5)
    for m in gpi[4:]:
        lp = next(x for x in local if x.time_boot_ms == m.time_boot_ms)
        assert m.relative_alt == m.alt == round(-1000.0 * lp.z) and m.relative_alt < -2000
        assert m.vz == round(100.0 * lp.vz) > 0  # down positive
    # full z stick up: the heave force reverses, the vehicle rises
    msgs = []
    for _ in range(100):
        msgs += c.step(z=1000)
    assert truth(msgs)[-1].data[TAU_CMD_Z] == pytest.approx(-25.74, rel=1e-6) and truth(msgs)[-1].data[W] < -0.3
    assert sim.stop()["manual_control"]["accepted"] == 250


def test_rc_throttle_drives_heave_and_js_thr_gain_scales_manual_control(start_sim, clients):
    sim, c = armed(start_sim, clients, DIVE_YAML)
    # RC 1900 on the throttle is full motor input whatever the gains: 2 x 51.48 N up
    assert truth(rc_step(c, ch3=1900))[-1].data[TAU_CMD_Z] == pytest.approx(-2 * 51.48, rel=1e-6)
    assert truth(rc_step(c, ch3=1100))[-1].data[TAU_CMD_Z] == pytest.approx(2 * 51.48, rel=1e-6)
    assert truth(rc_step(c, ch3=0))[-1].data[TAU_CMD_Z] == 0.0  # released: neutral
    # roll (channel 2) on the vertical pair at full throttle: one motor clamps, less heave
    c.mav.rc_channels_override_send(1, 1, 65535, 1700, 1900, 65535, 65535, 65535, 65535, 65535)
    assert truth(c.until_marker())[-1].data[TAU_CMD_Z] == pytest.approx(-(0.25 * 51.48 + 51.48), rel=1e-6)
    c.mav.rc_channels_override_send(1, 1, 65535, 0, 0, 65535, 65535, 65535, 65535, 65535)
    c.until_marker()
    assert read_param(c, "JS_THR_GAIN").param_value == 1.0
    assert truth(c.step(z=1000))[-1].data[TAU_CMD_Z] == pytest.approx(-25.74, rel=1e-6)
    assert set_param(c, "JS_THR_GAIN", 2.0).param_value == 2.0  # throttle 1500 + 500 * 0.8 * 0.5 * 2 = 1900
    assert truth(c.step(z=1000))[-1].data[TAU_CMD_Z] == pytest.approx(-2 * 51.48, rel=1e-6)
    assert truth(c.step(z=750))[-1].data[TAU_CMD_Z] == pytest.approx(-25.74, rel=1e-6)
    sim.stop()


def test_three_dof_ignores_z_and_throttle(start_sim, clients):
    sim, c = armed(start_sim, clients, "plant: {thrusters: {gain: 0.5}}\nsim: {mode: lockstep}")
    t = truth(c.step(x=1000, z=0))[-1]
    assert t.data[9:12] == pytest.approx([51.48, 0.0, 0.0], rel=1e-6) and t.data[len(TRUTH_FIELDS):] == [0.0] * (
        58 - len(TRUTH_FIELDS))
    msgs = rc_step(c, ch3=1900, ch5=1500)
    assert truth(msgs)[-1].data[9:12] == pytest.approx([0.0, 0.0, 0.0])
    assert not of(msgs, "SCALED_PRESSURE2") and all(m.z == 0.0 for m in of(msgs, "LOCAL_POSITION_NED"))
    with pytest.raises(AssertionError):
        read_param(c, "JS_THR_GAIN")
    sim.stop()
