"""The SITL plant behaves like an ArduSub vehicle: heartbeat identity, RC overrides, parameters,
boot (refused arming, EKF phases) and the GCS failsafe. Real ``auvftc sim`` subprocesses, real
UDP on 127.0.0.1, pymavlink clients (tests/integration/conftest.py)."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import EKF_POS_OK, EKF_UNINITIALIZED
from auvftc.service.core.frames import geodetic_to_ned

LAT0, LON0 = 47.3769, 8.5417
TAU_CMD = slice(9, 12)  # TRUTH_FIELDS tau_cmd_x, tau_cmd_y, tau_cmd_n
THRUSTERS_YAML = "plant: {thrusters: {gain: 0.5}}\nsim: {mode: lockstep}"
FULL_MOTORS_N = 4 * 51.48  # every horizontal motor at output 1: 205.9 N surge (vectored frame)


def of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def texts(msgs):
    return [m.text for m in of(msgs, "STATUSTEXT")]


def sync(c) -> None:
    """Lockstep: take the current marker as seen, so the next step returns exactly its own messages."""
    c.marker_ms = c.wait("SYSTEM_TIME").time_boot_ms


def rc_step(c, ch3: int = 65535, ch4: int = 65535, ch5: int = 65535, ch6: int = 65535,
            target: tuple[int, int] = (1, 1)) -> list:
    """Lockstep: one RC_CHANNELS_OVERRIDE (channels 1, 2, 7, 8 left alone), up to the next marker."""
    c.mav.rc_channels_override_send(*target, 65535, 65535, ch3, ch4, ch5, ch6, 65535, 65535)
    return c.until_marker()


def tau_cmd(msgs) -> tuple[float, float, float]:
    """The gated command of the last ground-truth sample in msgs."""
    return tuple(of(msgs, "DEBUG_FLOAT_ARRAY")[-1].data[TAU_CMD])


def read_param(c, name: str = "", index: int = -1):
    c.mav.param_request_read_send(1, 1, name.encode(), index)
    return c.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == name if index < 0 else m.param_index == index)


def set_param(c, name: str, value: float):
    c.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    return c.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == name)


def test_heartbeat_says_ardusub_unless_generic(start_sim, clients):
    c = clients(start_sim().port)
    hb = c.hello()
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == 19 and hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert read_param(c, "FS_GCS_ENABLE").param_value == 0  # the GCS failsafe is off by default
    hb = clients(start_sim("sim: {autopilot: generic}").port).hello()
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC)


def test_rc_override_moves_the_vehicle_and_is_counted(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep, pilot_timeout_s: 1.0}")
    c, stranger = clients(sim.port), clients(sim.port, sysid=200)
    c.hello()
    c.arm_manual()
    sync(c)
    truth = []
    for _ in range(100):  # 2 s of forward 1700 µs = stick 500 = 50 N (linear map, full scale 100 N)
        truth += of(rc_step(c, ch3=1500, ch4=1500, ch5=1700, ch6=1500), "DEBUG_FLOAT_ARRAY")
    assert tuple(truth[-1].data[TAU_CMD]) == (50.0, 0.0, 0.0)
    assert truth[-1].data[3] > 0.5 and truth[-1].data[0] > truth[0].data[0] + 0.5  # u > 0.5 m/s, moved north
    # lateral 1400 = -250, yaw 1600 = 250 of full scale 100 N / 25 N m
    assert tau_cmd(rc_step(c, ch3=1500, ch4=1600, ch5=1700, ch6=1400)) == pytest.approx((50.0, -25.0, 6.25))
    # 65535 leaves a channel as it is, 0 releases it (neutral)
    assert tau_cmd(rc_step(c, ch4=65535, ch5=65535, ch6=0)) == pytest.approx((50.0, 0.0, 6.25))
    # garbage PWM, a stranger, a wrong target: rejected, counted, nothing changes
    msgs = rc_step(c, ch5=2500)
    assert any("chan5 2500" in t for t in texts(msgs)) and tau_cmd(msgs) == pytest.approx((50.0, 0.0, 6.25))
    stranger.mav.rc_channels_override_send(1, 1, 0, 0, 0, 0, 1100, 0, 0, 0)
    c.until_marker()  # the stranger's override advanced a step too
    rc_step(c, ch5=1100, target=(9, 1))
    msgs = rc_step(c)  # all channels left alone: accepted, nothing changes
    assert tau_cmd(msgs) == pytest.approx((50.0, 0.0, 6.25))
    # RC_OVERRIDE_TIME (pilot_timeout_s) holds the last input 1 s, then neutral
    msgs = []
    for _ in range(60):
        msgs += rc_step(c, ch5=1900, target=(9, 1))  # rejected: advances the step, refreshes nothing
    held = {m.time_usec: m.data[9] for m in of(msgs, "DEBUG_FLOAT_ARRAY")}
    last_ok = min(held) - 40_000  # received at the marker before the one that answered it
    assert held[last_ok + 980_000] == 50.0 and held[last_ok + 1_000_000] == 0.0
    assert any("failsafe" in t for t in texts(msgs))
    stats = sim.stop()
    mc = stats["manual_control"]
    assert mc["rc_override"] == 100 + 3 and mc["accepted"] == 0
    assert mc["bad_rc"] == 1 and mc["wrong_target"] == 61 and mc["wrong_sysid"] >= 1
    assert mc["pilot_failsafes"] == 1


def test_rc_override_gated_like_manual_control(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep, initial_mode: 0}")
    c = clients(sim.port)
    c.hello()
    sync(c)
    assert tau_cmd(rc_step(c, ch5=1900)) == (0.0, 0.0, 0.0)  # disarmed
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    msgs = rc_step(c, ch5=1900)  # armed but STABILIZE
    assert tau_cmd(msgs) == (0.0, 0.0, 0.0) and any("not in MANUAL" in t for t in texts(msgs))
    mc = sim.stop()["manual_control"]
    assert (mc["disarmed"], mc["not_manual"], mc["rc_override"]) == (1, 1, 0)


def test_thruster_gain_applies_to_manual_control_not_to_rc(start_sim, clients):
    sim = start_sim(THRUSTERS_YAML)
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    sync(c)
    # ArduSub: MANUAL_CONTROL x = 1000 at JS_GAIN_DEFAULT 0.5 is motor input 0.5: 4 * 0.25 * 51.48 N
    assert tau_cmd(c.step(x=1000))[0] == pytest.approx(FULL_MOTORS_N / 4)
    assert tau_cmd(rc_step(c, ch5=1900))[0] == pytest.approx(FULL_MOTORS_N)  # RC 1900 is full input
    assert read_param(c, "JS_GAIN_DEFAULT").param_value == 0.5
    assert set_param(c, "JS_GAIN_DEFAULT", 1.0).param_value == 1.0
    assert tau_cmd(c.step(x=1000))[0] == pytest.approx(FULL_MOTORS_N)  # the true gain changed
    assert set_param(c, "JS_GAIN_DEFAULT", 1.5).param_value == 1.0  # out of range: unchanged
    assert sim.stop()["params"]["JS_GAIN_DEFAULT"] == 1.0


def test_parameter_protocol(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep, gcs_failsafe_s: 4.0, pilot_timeout_s: 2.5}")
    c = clients(sim.port)
    c.hello()
    c.mav.param_request_list_send(1, 1)
    first = c.wait("PARAM_VALUE")
    got = {first.param_index: first}
    while len(got) < first.param_count:
        m = c.wait("PARAM_VALUE")
        got[m.param_index] = m
    assert set(got) == set(range(first.param_count)) and {m.param_count for m in got.values()} == {len(got)}
    values = {m.param_id: m.param_value for m in got.values()}
    assert values["SYSID_MYGCS"] == values["MAV_GCS_SYSID"] == 255 and values["SYSID_THISMAV"] == 1
    assert values["RC_OVERRIDE_TIME"] == values["FS_PILOT_TIMEOUT"] == 2.5
    assert (values["FS_GCS_ENABLE"], values["FS_GCS_TIMEOUT"]) == (2, 4.0)
    assert "JS_GAIN_DEFAULT" not in values  # a linear actuator map has no joystick gain
    i = next(k for k, m in got.items() if m.param_id == "FS_PILOT_INPUT")
    assert read_param(c, index=i).param_id == "FS_PILOT_INPUT"
    # read-only and out-of-range values: the unchanged value, a STATUSTEXT, counted
    assert set_param(c, "SYSID_THISMAV", 7).param_value == 1
    assert set_param(c, "FS_GCS_ENABLE", 7).param_value == 2
    assert set_param(c, "RC_OVERRIDE_TIME", float("nan")).param_value == 2.5
    # RC_OVERRIDE_TIME changes the hold: 0.5 s after the last accepted input, neutral
    assert set_param(c, "RC_OVERRIDE_TIME", 0.5).param_value == 0.5
    c.arm_manual()
    sync(c)
    c.step(x=1000)
    msgs = []
    for _ in range(40):
        msgs += c.step(x=1000, target=9)
    tau = {m.time_usec: m.data[9] for m in of(msgs, "DEBUG_FLOAT_ARRAY")}
    last_ok = min(tau) - 40_000
    assert tau[last_ok + 480_000] == 100.0 and tau[last_ok + 500_000] == 0.0
    # SYSID_MYGCS changes who may pilot
    assert set_param(c, "SYSID_MYGCS", 200).param_value == 200
    assert read_param(c, "MAV_GCS_SYSID").param_value == 200
    c.step(x=500)
    stats = sim.stop()
    assert stats["manual_control"]["param_refused"] == 3 and stats["manual_control"]["wrong_sysid"] == 1
    assert stats["params"]["SYSID_MYGCS"] == 200


def test_boot_refused_arm_and_ekf_phases(start_sim, clients):
    boot = ("sim: {ekf_status_rate_hz: 5, boot: {arm_refused_s: 4.0, arm_refused_text: 'Arm: Battery 1 unhealthy',"
            " ekf_origin_s: 3.0, ekf_gps_s: 6.0, ekf_offset_m: [3.0, -4.0]}}")
    sim = start_sim(boot)
    c = clients(sim.port)
    c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    msgs, acks = [], []
    end = time.monotonic() + 30.0
    next_arm = 0.0
    while time.monotonic() < end and not (acks and acks[-1].result == 0 and "EKF3 IMU0 is using GPS" in texts(msgs)
                                          and of(msgs, "EKF_STATUS_REPORT")[-1].flags & EKF_POS_OK):
        if time.monotonic() >= next_arm and not (acks and acks[-1].result == 0):
            c.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            next_arm = time.monotonic() + 0.5
        m = c.recv(0.1)
        if m is not None:
            msgs.append(m)
            if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                acks.append(m)
    # arming: refused (MAV_RESULT_FAILED + CRITICAL STATUSTEXT) first, then accepted
    assert acks[0].result == mavlink.MAV_RESULT_FAILED and acks[-1].result == mavlink.MAV_RESULT_ACCEPTED
    refusals = [m for m in of(msgs, "STATUSTEXT") if m.text == "Arm: Battery 1 unhealthy"]
    assert refusals and {m.severity for m in refusals} == {mavlink.MAV_SEVERITY_CRITICAL}
    assert texts(msgs).index("EKF3 IMU0 origin set") < texts(msgs).index("EKF3 IMU0 is using GPS")
    # the phases, in the order they happened: each stream switches once, the same way
    phase = []  # (kind, phase) in arrival order
    for m in msgs:
        if m.get_type() == "EKF_STATUS_REPORT":
            phase.append(("ekf", "uninit" if m.flags & EKF_UNINITIALIZED else "gps" if m.flags & EKF_POS_OK
                          else "no_gps"))
        elif m.get_type() == "GLOBAL_POSITION_INT":
            north, east = geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, LAT0, LON0) if m.lat else (None, None)
            if north is None:
                phase.append(("gpi", "uninit"))
            else:  # the vehicle rests at the origin: the EKF's offset, then the truth
                assert (north, east) == pytest.approx((3.0, -4.0), abs=0.01) or (north, east) == pytest.approx(
                    (0.0, 0.0), abs=0.01)
                phase.append(("gpi", "no_gps" if abs(north - 3.0) < 0.01 else "gps"))
        elif m.get_type() == "GPS_RAW_INT":
            assert m.fix_type in (mavlink.GPS_FIX_TYPE_NO_FIX, mavlink.GPS_FIX_TYPE_3D_FIX)
            phase.append(("raw", "gps" if m.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX else "no_fix"))
        elif m.get_type() == "LOCAL_POSITION_NED":
            phase.append(("local", "no_gps" if abs(m.x - 3.0) < 0.01 else "gps"))
    for kind, expected in (("ekf", ["uninit", "no_gps", "gps"]), ("gpi", ["uninit", "no_gps", "gps"]),
                           ("raw", ["no_fix", "gps"]), ("local", ["no_gps", "gps"])):
        seen = [p for k, p in phase if k == kind]
        assert [p for i, p in enumerate(seen) if i == 0 or seen[i - 1] != p] == expected, kind
    # LOCAL_POSITION_NED only once the EKF has its origin
    first_local = next(i for i, m in enumerate(msgs) if m.get_type() == "LOCAL_POSITION_NED")
    assert first_local > next(i for i, m in enumerate(msgs) if m.get_type() == "STATUSTEXT"
                              and m.text == "EKF3 IMU0 origin set")
    stats = sim.stop()
    assert stats["armed"] and stats["ekf"] == "gps" and stats["manual_control"]["arm_refused"] == len(refusals)


def test_forced_arm_skips_the_boot_checks(start_sim, clients):
    c = clients(start_sim("sim: {boot: {arm_refused_s: 600}}").port)
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_FAILED
    assert c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989).result == mavlink.MAV_RESULT_ACCEPTED


def test_gcs_heartbeat_loss_disarms(start_sim, clients):
    sim = start_sim("sim: {gcs_failsafe_s: 1.5}")
    c, other = clients(sim.port), clients(sim.port, sysid=200)
    c.hello()
    c.arm_manual()
    assert read_param(c, "FS_GCS_ENABLE").param_value == 2
    # heartbeats from another system do not count; the GCS falls silent
    end = time.monotonic() + 15.0
    lost = None
    while time.monotonic() < end and lost is None:
        other.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv(0.2)
        if m is not None and m.get_type() == "STATUSTEXT" and "heartbeat lost" in m.text:
            lost = m
    assert lost is not None and lost.text == "MYGCS: 255, heartbeat lost"
    assert lost.severity == mavlink.MAV_SEVERITY_CRITICAL
    hb = c.wait("HEARTBEAT", 3.0)
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)  # back: cleared
    c.wait("STATUSTEXT", 3.0, lambda m: m.text == "GCS failsafe cleared")
    stats = sim.stop()
    assert not stats["armed"] and stats["manual_control"]["gcs_failsafes"] == 1 and not stats["gcs_failsafe"]
