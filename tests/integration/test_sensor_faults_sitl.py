"""Scheduled sensor faults (sensors.faults) arrive over MAVLink from ``auvftc sim`` in lockstep as
configured: real UDP on 127.0.0.1, frames parsed by pymavlink, the plant a subprocess."""

from __future__ import annotations

import math

import pytest

from auvftc.service.core.frames import geodetic_to_ned

LAT0, LON0 = 47.3769, 8.5417

FAULTS_YAML = """
sim: {mode: lockstep, truth_rate_hz: 50}
plant: {initial: {x: 1.0, y: 2.0, yaw_deg: 30.0}}
sensors:
  faults:
    - {kind: jump, stream: position, start_s: 2.0, duration_s: 1.0, north_m: 8.0, east_m: -3.0}
    - {kind: dropout, stream: yaw, start_s: 4.0, duration_s: 1.0}
    - {kind: nan, stream: yaw, start_s: 5.5, duration_s: 0.1}
"""


def test_jump_dropout_and_nan_arrive_as_configured(start_sim, clients):
    sim = start_sim(FAULTS_YAML)
    c = clients(sim.port)
    c.hello()
    c.until_marker()  # the t = 0 step (its messages may have gone before we said hello: not judged)
    msgs = []
    heartbeats_in_dropout = 0
    for _ in range(300):  # 6 s of sim time, no thrust (disarmed): the vehicle stays put
        step = c.step()
        msgs += step
        if c.marker_ms == 4200:  # inside the ATTITUDE dropout: let the wall-clock heartbeat come
            hb = c.wait("HEARTBEAT", 3.0)
            heartbeats_in_dropout += hb is not None
            msgs.append(hb)
    stats = sim.stop()
    assert stats["sim_time_s"] == pytest.approx(6.0)
    gpi = {m.time_boot_ms: m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"}
    att = {m.time_boot_ms: m for m in msgs if m.get_type() == "ATTITUDE"}
    truth = [m for m in msgs if m.get_type() == "DEBUG_FLOAT_ARRAY"]
    assert sorted(gpi) == list(range(100, 6001, 100))  # the position stream never stops
    for t, m in gpi.items():
        pn, pe = geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, LAT0, LON0)
        jumped = 2000 <= t < 3000
        assert (pn, pe) == (pytest.approx(9.0 if jumped else 1.0, abs=0.02),
                            pytest.approx(-1.0 if jumped else 2.0, abs=0.02)), t
    # the truth keeps the true pose through the jump
    assert truth and all(abs(m.data[0] - 1.0) < 0.01 and abs(m.data[1] - 2.0) < 0.01 for m in truth)
    # ATTITUDE (compass 20 Hz, every 50 ms): none in [4, 5) s while the heartbeat went on
    assert heartbeats_in_dropout == 1
    assert [t for t in att if 4000 <= t < 5000] == []
    assert {3950, 5000} <= set(att) and len([t for t in att if t < 4000]) == 79
    nan = [t for t, m in att.items() if math.isnan(m.yaw)]
    assert nan == [5500, 5550]
    assert all(m.yaw == pytest.approx(math.radians(30.0)) for t, m in att.items() if t not in nan)


LINK_YAML = """
sim: {mode: lockstep}
sensors:
  faults:
    - {kind: dropout, stream: link, start_s: 1.0, duration_s: 0.5}
    - {kind: latency, stream: link, start_s: 2.0, duration_s: 0.5, latency_s: 0.2}
"""


def test_link_faults_in_lockstep_silence_and_delay_the_vehicle_the_steps_go_on(start_sim, clients):
    sim = start_sim(LINK_YAML)
    c = clients(sim.port)
    c.hello()
    c.until_marker()
    arrived: dict[int, int] = {}  # GLOBAL_POSITION_INT stamp -> the marker it came with
    for _ in range(150):  # 3 s of sim time: every setpoint in the dropout is lost, each step still ends
        for m in c.step():
            if m.get_type() == "GLOBAL_POSITION_INT":
                arrived[m.time_boot_ms] = c.marker_ms
    stats = sim.stop()
    assert stats["sim_time_s"] == pytest.approx(3.0)
    assert stats["link_faults"]["lost_in"] == 25  # the setpoints of the 25 steps in [1.0, 1.5) s
    assert [t for t in arrived if 1000 <= t < 1500] == []  # the vehicle silent
    late = {t: arrived[t] - t for t in arrived if 2000 <= t < 2500}
    assert late == {t: 200 for t in range(2000, 2500, 100)}  # sent 0.2 s later, with their own stamps
    assert all(arrived[t] == t for t in arrived if t < 1000 or 1500 <= t < 2000 or t > 2700)
