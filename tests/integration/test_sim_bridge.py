"""The SITL plant over real UDP on 127.0.0.1 with real pymavlink frames, as a subprocess."""

from __future__ import annotations

import json
import math
import signal
import socket
import statistics
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.service.core.frames import geodetic_to_ned

LAT0, LON0 = 47.3769, 8.5417
U_SS = (-12.0 + math.sqrt(12.0**2 + 4 * 2.5 * 50.0)) / (2 * 2.5)  # 2.5 u^2 + 12 u = 50 N


def of(msgs, kind):
    return [m for m in msgs if m.get_type() == kind]


def distinct(msgs, kind, stamp="time_boot_ms"):
    """Lockstep: the messages of ``kind``, one per sim time stamp. A client late by more than
    ``sim.lockstep_resend_s`` of wall time (a loaded machine) gets the last step again, same
    stamps (the protocol's re-send, bridge.py); a re-sent copy must carry the same fields."""
    out = {}
    for m in of(msgs, kind):
        t = getattr(m, stamp)
        if t in out:
            assert m.to_dict() == out[t].to_dict(), (out[t], m)  # a re-send, not a new sample
        else:
            out[t] = m
    return list(out.values())


def named(client, name, timeout=10.0):  # a 1 Hz counter: generous on a loaded machine
    return client.wait("NAMED_VALUE_INT", timeout, lambda m: m.name == name).value


def test_gcs_session_lockstep_surge_steady_state(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep, initial_mode: 0}")
    c = clients(sim.port)
    hb = c.hello()
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == 0 and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    c.arm_manual()
    hb = c.wait("HEARTBEAT", 3.0, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.custom_mode == 19
    ack = c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50_000)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    gpi, truth = [], []
    for _ in range(500):  # 10 s at 50 Hz
        msgs = c.step(x=500)
        gpi += msgs
        truth += of(msgs, "DEBUG_FLOAT_ARRAY")
    late = [m for m in distinct(gpi, "GLOBAL_POSITION_INT") if m.time_boot_ms > 1000]
    assert len(late) == 180  # 20 Hz over (1, 10] s of sim time
    assert {b.time_boot_ms - a.time_boot_ms for a, b in zip(late, late[1:])} == {50}
    last = truth[-1]
    assert last.name == "SIM_STATE" and last.time_usec == 10_000_000
    assert last.data[3] == pytest.approx(U_SS, rel=0.01)
    assert last.data[6] == pytest.approx(50.0)  # tau_x applied [N]
    assert late[-1].vx == pytest.approx(U_SS * 100, rel=0.01)
    stats = sim.stop()
    assert stats["manual_control"]["accepted"] == 500
    assert stats["sim_time_s"] == pytest.approx(10.0)


def test_rejected_setpoints_are_ignored_and_counted(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep}")
    gcs, other = clients(sim.port), clients(sim.port, sysid=42)
    gcs.hello()
    other.hello()
    gcs.arm_manual()
    truth = []
    for _ in range(20):
        truth += of(other.step(x=1000), "DEBUG_FLOAT_ARRAY")
    gcs.marker_ms = other.marker_ms
    for _ in range(10):
        truth += of(gcs.step(x=1000, target=7), "DEBUG_FLOAT_ARRAY")
    assert all(m.data[3] == 0.0 and m.data[6] == 0.0 for m in truth)  # never moved
    assert named(gcs, "REJ_SYSID") == 20
    assert named(gcs, "REJ_TARGET") == 10
    stats = sim.stop()
    mc = stats["manual_control"]
    assert (mc["wrong_sysid"], mc["wrong_target"], mc["accepted"]) == (20, 10, 0)


def test_disarmed_gives_no_thrust(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep}")
    c = clients(sim.port)
    c.hello()
    msgs = []
    for _ in range(50):
        msgs += c.step(x=1000, y=1000, r=1000)
    assert all(max(map(abs, m.data[:9])) == 0.0 for m in of(msgs, "DEBUG_FLOAT_ARRAY"))
    texts = [m for m in of(msgs, "STATUSTEXT") if "disarmed" in m.text]
    assert len(texts) == 1 and texts[0].severity == mavlink.MAV_SEVERITY_WARNING
    assert sim.stop()["manual_control"]["disarmed"] == 50


def test_pilot_input_failsafe_lockstep(start_sim, clients):
    sim = start_sim("sim: {mode: lockstep, pilot_timeout_s: 1.0}")
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    for _ in range(25):  # 0.5 s of valid input
        c.step(x=1000)
    msgs = []
    for _ in range(60):  # only rejected setpoints for 1.2 s: failsafe at 0.5 + 1.0 s
        msgs += c.step(x=1000, target=9)
    texts = [m for m in of(msgs, "STATUSTEXT") if "failsafe" in m.text]
    assert texts and texts[0].severity == mavlink.MAV_SEVERITY_CRITICAL
    tau = {m.time_usec: m.data[6] for m in of(msgs, "DEBUG_FLOAT_ARRAY")}
    assert tau[1_480_000] == 100.0 and tau[1_500_000] == 0.0 and tau[1_700_000] == 0.0
    msgs = c.step(x=1000)  # a valid setpoint clears it
    assert any("cleared" in m.text for m in of(msgs, "STATUSTEXT"))
    assert sim.stop()["manual_control"]["pilot_failsafes"] == 1


def test_realtime_rates_and_failsafe(start_sim, clients):
    """Stream intervals and the pilot-input timeout judged on the plant's own clock (the stamps
    it puts in its messages; one socket, so arrival order = send order): a loaded machine may
    delay the datagrams but not move a sample off its grid."""
    t_spawn = time.monotonic()
    sim = start_sim("sim: {pilot_timeout_s: 0.5}")
    c = clients(sim.port)
    c.hello()
    ack = c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50_000)
    assert ack.result == 0
    c.mav.command_long_send(1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 33, 0, 0, 0, 0, 0, 0)
    assert c.wait("MESSAGE_INTERVAL").interval_us == 50_000
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1).result == 0  # ATTITUDE off
    assert c.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e5).result == mavlink.MAV_RESULT_DENIED
    c.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19)
    assert c.wait("COMMAND_ACK", cond=lambda m: m.command == 11).result == 0
    c.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    msgs = []  # everything after the arm command, in arrival (= send) order
    t_arm_us = t_last_us = None  # sim time of the first / latest truth sample after the arm's COMMAND_ACK
    end = time.monotonic() + 30.0  # generous: the window is 2 s of the plant's clock
    while time.monotonic() < end:
        m = c.recv(0.5)
        if m is None:
            continue
        msgs.append(m)
        if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            assert m.result == 0
            msgs = [m]
        elif m.get_type() == "DEBUG_FLOAT_ARRAY" and msgs[0].get_type() == "COMMAND_ACK":
            t_arm_us = t_arm_us if t_arm_us is not None else m.time_usec
            t_last_us = m.time_usec
            if t_last_us >= t_arm_us + 2_000_000:
                break
    w_last = time.monotonic()
    assert t_arm_us is not None and t_last_us >= t_arm_us + 2_000_000, "the plant's clock stalled"
    # realtime: sim time never runs ahead of the wall clock since the plant was spawned
    assert t_last_us / 1e6 <= w_last - t_spawn
    gpi = [m.time_boot_ms for m in of(msgs, "GLOBAL_POSITION_INT")]
    truth = [m.time_usec for m in of(msgs, "DEBUG_FLOAT_ARRAY")]
    assert len(gpi) >= 39 and set(np.diff(gpi)) == {50}  # 20 Hz, every sample, none twice
    assert len(truth) >= 100 and set(np.diff(truth)) == {20_000}  # 50 Hz truth
    assert not of(msgs, "ATTITUDE")
    assert 1 <= len(of(msgs, "HEARTBEAT")) <= 3  # 1 Hz on wall time, over ~2 s
    # the pilot-input failsafe 0.5 s of sim time after arming (no MANUAL_CONTROL came): the truth
    # samples just after the arm's ACK and just after the STATUSTEXT are one truth period late at most
    fs = next(i for i, m in enumerate(msgs) if m.get_type() == "STATUSTEXT" and "failsafe" in m.text)
    t_fs_us = next(m.time_usec for m in msgs[fs:] if m.get_type() == "DEBUG_FLOAT_ARRAY")
    assert 480_000 <= t_fs_us - t_arm_us <= 520_000, (t_arm_us, t_fs_us)
    sim.stop()


SENSOR_YAML = """
sim: {mode: lockstep, truth_rate_hz: 50}
sensors:
  gps: {rate_hz: 50, noise_std_m: 0.2, bias_m: [1.0, -0.5], latency_s: 0.1}
  compass: {rate_hz: 25, noise_std_deg: 2.0, bias_deg: 5.0}
"""


def test_noise_bias_latency_and_rate_of_received_stream(start_sim, clients):
    sim = start_sim(SENSOR_YAML)
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    msgs = []
    for _ in range(750):  # 15 s; the vehicle accelerates to ~2.7 m/s north, heading 0
        msgs += c.step(x=500)
    sim.stop()
    truth = {m.time_usec // 1000: m.data for m in of(msgs, "DEBUG_FLOAT_ARRAY")}
    gpi = [m for m in distinct(msgs, "GLOBAL_POSITION_INT") if 5000 <= m.time_boot_ms < 15000]
    assert len(gpi) == 500  # 50 Hz in sim time over [5, 15) s
    north, east, lag_north = [], [], []
    for m in gpi:
        pn, pe = geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, LAT0, LON0)
        north.append(pn - truth[m.time_boot_ms - 100][0])  # vs truth 100 ms earlier
        east.append(pe - truth[m.time_boot_ms - 100][1])
        lag_north.append(pn - truth[m.time_boot_ms][0])
    assert statistics.mean(north) == pytest.approx(1.0, abs=0.04)
    assert statistics.mean(east) == pytest.approx(-0.5, abs=0.04)
    assert statistics.stdev(north) == pytest.approx(0.2, rel=0.1)
    assert statistics.stdev(east) == pytest.approx(0.2, rel=0.1)
    # measured against truth at the send time, the fix lags by u * latency
    assert statistics.mean(lag_north) - 1.0 == pytest.approx(-U_SS * 0.1, abs=0.04)
    yaw = [math.degrees(m.yaw) for m in distinct(msgs, "ATTITUDE") if 5000 <= m.time_boot_ms < 15000]
    assert len(yaw) == 250
    assert statistics.mean(yaw) == pytest.approx(5.0, abs=0.4)
    assert statistics.stdev(yaw) == pytest.approx(2.0, rel=0.12)


IMPAIR_YAML = """
sim:
  truth_rate_hz: 200
  impair_in: {delay_s: 0.05}
  impair_out: {loss: 0.2, duplicate: 0.1, reorder: 0.1, delay_s: 0.03, jitter_s: 0.02}
"""


def test_link_impairments(start_sim, clients):
    sim = start_sim(IMPAIR_YAML)
    c = clients(sim.port)
    c.hello()
    rtts = []
    for msg_id in (33, 24, 30, 32, 2, 350, 33, 24, 30, 32):  # a duplicate must not match
        t = time.monotonic()
        c.mav.command_long_send(1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, msg_id, 0, 0, 0,
                                0, 0, 0)
        try:
            c.wait("MESSAGE_INTERVAL", 0.5, lambda m, i=msg_id: m.message_id == i)
        except AssertionError:  # lost on the way back
            continue
        rtts.append(time.monotonic() - t)
    # the delay lines hold every datagram >= delay_s each way (0.05 + 0.03 s): a lower bound that
    # no load can break (the release times themselves are unit-tested on injected time)
    assert rtts and min(rtts) >= 0.075, rtts
    stamps = []
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        m = c.recv(0.5)
        if m is not None and m.get_type() == "DEBUG_FLOAT_ARRAY":
            stamps.append(m.time_usec)
    stats = sim.stop()["impair_out"]
    unique = set(stamps)
    sent = (max(unique) - min(unique)) // 5000 + 1
    assert 1 - len(unique) / sent == pytest.approx(0.2, abs=0.05)  # loss
    assert (len(stamps) - len(unique)) / len(unique) == pytest.approx(0.1, abs=0.04)
    backwards = sum(b < a for a, b in zip(stamps, stamps[1:]))
    assert backwards > 0.03 * len(stamps)  # reordering (held back and jitter)
    assert stats["lost"] / stats["pushed"] == pytest.approx(0.2, abs=0.03)


def test_garbage_is_counted_and_survived(start_sim, clients):
    sim = start_sim()
    c = clients(sim.port)
    c.hello()
    frame = c.mav.command_long_encode(1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 33, 0, 0,
                                      0, 0, 0, 0).pack(c.mav)
    bad_crc = frame[:-1] + bytes([frame[-1] ^ 0xFF])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for junk in (b"\x00garbage\xff" * 20, frame[:7], bad_crc, bytes(range(256)), b"\xfd"):
            s.sendto(junk, ("127.0.0.1", sim.port))
    assert c.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 33).result == 0
    assert named(c, "BAD_FRAME") >= 4
    assert sim.stop()["manual_control"]["bad_frames"] >= 4


def test_signing_required(start_sim, clients, tmp_path):
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    (tmp_path / "key").chmod(0o600)  # signing.load_key refuses a key group/others can read
    sim = start_sim(f"sim: {{require_signing: true, signing_key_file: {tmp_path / 'key'}}}")
    unsigned = clients(sim.port, sysid=200)
    unsigned.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    signed = clients(sim.port)
    signed.conn.setup_signing(key, sign_outgoing=True)
    hb = signed.hello()
    assert hb.get_signed()
    assert signed.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
    with pytest.raises(AssertionError):
        unsigned.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 33, timeout=0.5)
    assert sim.stop()["manual_control"]["bad_signature"] >= 2


def _lockstep_run(start_sim, clients, steps):
    sim = start_sim("disturbance: {sine_amplitude: 0.1, random_std: 0.5}\n"
                    "sensors: {gps: {noise_std_m: 0.05}}\nsim: {mode: lockstep}")
    c = clients(sim.port)
    c.hello()
    c.arm_manual()
    truth = {}
    for k in range(steps):
        stick = (round(600 * math.sin(0.01 * k)), round(300 * math.cos(0.02 * k)), 200)
        for m in of(c.step(*stick), "DEBUG_FLOAT_ARRAY"):
            truth[m.time_usec] = tuple(m.data[:17])
    sim.stop(signal.SIGTERM)
    return truth


def test_lockstep_120_s_one_step_per_setpoint(start_sim, clients):
    """6000 setpoints -> exactly 120 s of sim time, each step's truth once (re-sent copies share
    its stamp). How fast lockstep runs is `auvftc bench`'s (lockstep_speedup), not a test's."""
    truth = _lockstep_run(start_sim, clients, 6000)
    assert max(truth) == 120_000_000 and len([t for t in truth if t > 0]) == 6000
    assert np.ptp([v[2] for v in truth.values()]) > 10  # it went round in circles


def test_lockstep_same_seed_and_inputs_bit_identical(start_sim, clients):
    truth1 = _lockstep_run(start_sim, clients, 1500)  # 30 s
    truth2 = _lockstep_run(start_sim, clients, 1500)
    common = [t for t in truth1 if t > 0]  # t = 0 arrives only if a re-send was caught
    assert len(common) == 1500
    assert [truth1[t] for t in common] == [truth2[t] for t in common]


def test_cli_one_line_errors_and_clean_exit(tmp_path):
    run = [sys.executable, "-m", "auvftc", "sim"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        busy = s.getsockname()[1]
        r = subprocess.run([*run, "--port", str(busy)], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "cannot bind" in r.stderr
    r = subprocess.run([*run, "--port", "0", "--duration", "0.3"], capture_output=True, text=True,
                       timeout=20)
    assert r.returncode == 0
    assert r.stderr.startswith("auvftc sim: listening on udp 127.0.0.1:")
    r = subprocess.run([*run, "--port", "0", "--duration", "0.3", "--json"], capture_output=True, text=True,
                       timeout=20)
    assert r.returncode == 0 and "manual_control" in json.loads(r.stdout)  # one JSON object
    r = subprocess.run([*run, "--duration", "-1"], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2 and "--duration" in r.stderr


async def _gcs_socket(sim):
    """Start an in-process plant; a non-blocking UDP socket to it and a GCS's MAVLink encoder."""
    host, port = await sim.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    sock.connect((host, port))
    return sock, mavlink.MAVLink(None, 255, 191)


def test_in_process_bridge_lockstep():
    import asyncio

    from auvftc.config import replace
    from auvftc.schema import Config
    from auvftc.sim_bridge.bridge import SimBridge

    cfg = replace(Config(), **{"sim.port": 0, "sim.mode": "lockstep"})

    async def scenario():
        sim = SimBridge(cfg)
        sock, gcs = await _gcs_socket(sim)
        loop = asyncio.get_running_loop()
        markers = []
        for _ in range(5):
            await loop.sock_sendall(sock, gcs.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs))
            while True:
                data = await asyncio.wait_for(loop.sock_recv(sock, 4096), 2.0)
                msgs = [m for m in gcs.parse_buffer(data) or [] if m.get_type() == "SYSTEM_TIME"]
                if msgs:
                    markers.append(msgs[0].time_boot_ms)
                    break
        sock.close()
        await sim.stop()
        return markers, sim.stats()

    markers, stats = asyncio.run(scenario())
    assert markers == [20, 40, 60, 80, 100]
    assert stats["lockstep_steps"] == 5 and stats["manual_control"]["disarmed"] == 5


STREAMED = {"ATTITUDE", "DEBUG_FLOAT_ARRAY", "SYSTEM_TIME", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
            "GPS_RAW_INT", "EKF_STATUS_REPORT"}


@pytest.mark.parametrize("impaired", [False, True])
def test_lockstep_step_is_one_datagram_unless_the_output_is_impaired(impaired):
    """A step's messages and its marker leave as one datagram (frames whole, marker last); with an
    output impairment (acting per message) every frame is its own datagram, as before."""
    import asyncio

    from auvftc.config import replace
    from auvftc.schema import Config
    from auvftc.sim_bridge.bridge import SimBridge

    changes = {"sim.port": 0, "sim.mode": "lockstep", "sim.truth_rate_hz": 50.0}
    if impaired:
        changes["sim.impair_out.delay_s"] = 0.001
    cfg = replace(Config(), **changes)

    async def scenario():
        sim = SimBridge(cfg)
        sock, gcs = await _gcs_socket(sim)
        loop = asyncio.get_running_loop()
        steps = []  # per step: the message types of each datagram
        for _ in range(3):
            await loop.sock_sendall(sock, gcs.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs))
            datagrams = []
            while not datagrams or datagrams[-1][-1] != "SYSTEM_TIME":
                data = await asyncio.wait_for(loop.sock_recv(sock, 65536), 2.0)
                rx = mavlink.MAVLink(None, 255, 191)
                types = [m.get_type() for m in rx.parse_buffer(data) or []]
                assert rx.buf_len() == 0 and "BAD_DATA" not in types
                datagrams.append(types)
            steps.append([d for d in datagrams if STREAMED & set(d)])  # not the wall-time HEARTBEATs
        sock.close()
        await sim.stop()
        return steps

    for datagrams in asyncio.run(scenario())[1:]:
        types = [t for d in datagrams for t in d]
        assert {"ATTITUDE", "DEBUG_FLOAT_ARRAY"} <= set(types) and types[-1] == "SYSTEM_TIME"
        assert len(datagrams) == (len(types) if impaired else 1)


def test_timesync_answer_is_never_a_request():
    """At sim time 0 (lockstep, before the first step) TIMESYNC is answered with tc1 = 1 ns, not 0:
    tc1 = 0 means "request", and a peer answering it would ping-pong with us until the first step."""
    import asyncio

    from auvftc.config import replace
    from auvftc.schema import Config
    from auvftc.sim_bridge.bridge import SimBridge

    cfg = replace(Config(), **{"sim.port": 0, "sim.mode": "lockstep"})

    async def scenario():
        sim = SimBridge(cfg)
        sock, gcs = await _gcs_socket(sim)
        loop = asyncio.get_running_loop()
        answers = []
        for ts1, step in ((123, False), (456, True)):
            if step:
                await loop.sock_sendall(sock, gcs.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs))
            await loop.sock_sendall(sock, gcs.timesync_encode(0, ts1).pack(gcs))
            while len(answers) < (2 if step else 1):
                data = await asyncio.wait_for(loop.sock_recv(sock, 65536), 2.0)
                answers += [(m.tc1, m.ts1) for m in gcs.parse_buffer(data) or [] if m.get_type() == "TIMESYNC"]
        sock.close()
        await sim.stop()
        return answers

    assert asyncio.run(scenario()) == [(1, 123), (20_000_000, 456)]


def test_paced_lockstep_keeps_to_the_wall_clock():
    """``speed`` 2: each step waits for its wall time (sim time / 2), a second answer to a waiting
    step changes nothing, and the steps are still one per answer."""
    import asyncio
    import time

    from auvftc.config import replace
    from auvftc.schema import Config
    from auvftc.sim_bridge.bridge import SimBridge
    from auvftc.sim_bridge.pacing import REANCHOR_S, Pacer

    cfg = replace(Config(), **{"sim.port": 0, "sim.mode": "lockstep"})

    async def scenario():
        sim = SimBridge(cfg, speed=2.0)
        sock, gcs = await _gcs_socket(sim)
        loop = asyncio.get_running_loop()
        markers, t0 = [], None
        for _ in range(26):
            for _ in range(2):  # the answer twice: the second arrives while the step waits
                await loop.sock_sendall(sock, gcs.manual_control_encode(1, 0, 0, 500, 0, 0).pack(gcs))
            while True:
                data = await asyncio.wait_for(loop.sock_recv(sock, 65536), 2.0)
                msgs = [m for m in gcs.parse_buffer(data) or [] if m.get_type() == "SYSTEM_TIME"]
                if msgs and (not markers or msgs[-1].time_boot_ms > markers[-1]):
                    markers.append(msgs[-1].time_boot_ms)
                    break
            t0 = t0 or time.monotonic()  # from the first step on (it goes at once)
        took = time.monotonic() - t0
        sock.close()
        await sim.stop()
        return markers, took, sim.stats()

    markers, took, stats = asyncio.run(scenario())
    assert markers[:3] == [20, 40, 60] and markers == sorted(set(markers))
    assert stats["lockstep_steps"] <= len(markers) + 1  # never two steps for one (doubled) answer
    assert took >= 0.8 * (markers[-1] - markers[0]) / 1000 / 2.0, took  # 25 steps of 20 ms at 2x: 0.25 s
    p = Pacer(1.0)  # the schedule itself: due on the wall clock, a stall moves the origin
    assert p.delay(0.02, 100.0) == 0.0 and p.delay(0.04, 100.0) == pytest.approx(0.02)
    assert p.delay(0.06, 100.03) == pytest.approx(0.01)
    assert p.delay(0.08, 100.02 + 0.06 + REANCHOR_S + 0.1) == 0.0 and p.reanchors == 1
    assert p.delay(0.10, 100.02 + 0.06 + REANCHOR_S + 0.1) == pytest.approx(0.02)
