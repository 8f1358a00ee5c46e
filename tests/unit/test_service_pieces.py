"""The service's pure pieces on their own: vehicle monitor, frame anchor, command authority,
stream rates, retry backoff, shutdown deadline. Real pymavlink messages, no sockets."""

from __future__ import annotations

import re
import threading

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import EKF_POS_OK, EKF_UNINITIALIZED
from auvftc.service.authority import CONFLICT_QUIET_S, CommandAuthority
from auvftc.service.inputs import log_dir_problem
from auvftc.service.messages import PoseSample
from auvftc.service.origin import FrameAnchor
from auvftc.service.preflight import Backoff, result_name
from auvftc.service.rates import RateMonitor
from auvftc.service.signals import ShutdownDeadline
from auvftc.service.supervision import CLOCK_STEP, REBOOT, RESET, STATUSTEXT, VehicleMonitor, describe

LAT, LON = 473976000, 85000000
GOOD = EKF_POS_OK | mavlink.EKF_ATTITUDE


def hb(armed: bool = True, mode: int = 19):
    return mavlink.MAVLink_heartbeat_message(12, 3, mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0, mode, 4, 3)


def att(ms: int):
    return mavlink.MAVLink_attitude_message(ms, 0, 0, 0.0, 0, 0, 0)


def text(severity: int, s: str):
    return mavlink.MAVLink_statustext_message(severity, s.encode())


def ekf(flags: int):
    return mavlink.MAVLink_ekf_status_report_message(flags, 0, 0, 0, 0, 0)


# ---------------------------------------------------------------------- VehicleMonitor
def test_heartbeat_sets_the_status_the_loop_reads() -> None:
    v = VehicleMonitor()
    assert v.on_message(hb(True, 19), 5.0) == []
    assert (v.status.heartbeat_t, v.status.armed, v.status.custom_mode) == (5.0, True, 19)
    v.on_message(hb(False, 0), 6.0)
    assert (v.status.armed, v.status.custom_mode) == (False, 0)


def test_reboot_detected_per_stream_not_on_wrap() -> None:
    v = VehicleMonitor()
    v.on_message(hb(), 0.0)
    v.on_message(att(50_000), 0.0)
    assert v.on_message(att(49_500), 0.0) == []  # 0.5 s back: reordering, not a reboot
    notes = v.on_message(att(100), 0.0)
    assert [n.kind for n in notes] == [REBOOT] and "ATTITUDE time_boot_ms 50000 -> 100 ms" in notes[0].text
    assert "was armed" in notes[0].text
    assert not v.status.armed and v.status.custom_mode is None and v.reboots == 1
    w = VehicleMonitor()
    w.on_message(att(2**32 - 1000), 0.0)
    assert w.on_message(att(500), 1.5) == [] and w.reboots == w.clock_steps == 0  # uint32 wrap, 1.5 s on


def gpi(ms: int):
    return mavlink.MAVLink_global_position_int_message(ms, LAT, LON, 0, 0, 0, 0, 0, 0)


def feed(v: VehicleMonitor, make, stamps, t0_s: float, period_s: float, *, lockstep: bool = False):
    """Messages ``make(stamp)`` received every ``period_s`` from ``t0_s``; (their stamps as the
    monitor left them, the notes). Lockstep: the wall clock runs 10x slower than the service's."""
    out, notes = [], []
    for i, ms in enumerate(stamps):
        t = t0_s + i * period_s
        m = make(ms)
        notes += v.on_message(m, t / 10 if lockstep else t, round(t * 1e9))
        out.append(m.time_boot_ms)
    return out, notes


def test_a_stamp_step_while_the_stream_goes_on_is_a_clock_step_rebased_not_a_reboot() -> None:
    v = VehicleMonitor()
    v.on_message(hb(), 0.0)
    before, _ = feed(v, gpi, range(100_000, 101_000, 100), 100.0, 0.1)
    assert before == list(range(100_000, 101_000, 100))
    # 5 s back for 3 s, then forward again (the plant's time_step fault): both steps seen, the stamps
    # downstream go on 100 ms apart, as the stream arrived, and the vehicle is still armed in MANUAL
    stepped = [101_000 - 5000 + 100 * i for i in range(30)] + [104_000 + 100 * i for i in range(10)]
    seen, notes = feed(v, gpi, stepped, 101.0, 0.1)
    assert [n.kind for n in notes] == [CLOCK_STEP, CLOCK_STEP], describe(notes)
    assert "GLOBAL_POSITION_INT time_boot_ms 100900 -> 96000 ms (-4.900 s" in notes[0].text
    assert "shifted by +5000 ms" in notes[0].text and "shifted by +0 ms" in notes[1].text
    assert seen == list(range(101_000, 105_000, 100))
    assert v.status.armed and v.status.custom_mode == 19 and (v.reboots, v.clock_steps) == (0, 2)
    # another stream is not shifted by this one's step
    assert v.on_message(att(105_000), 105.0, 105 * 10**9) == []


def test_a_step_of_the_whole_vehicle_clock_rebases_timesync_too() -> None:
    """Every stream and the TIMESYNC replies step 30 s on at once (a resync, not a reboot): each
    stream is re-based on its own, so the clock estimate fed from them never sees the step."""
    v = VehicleMonitor()
    out = []
    for k in range(20):
        step = 30_000 if k >= 10 else 0
        t = 50.0 + k
        sync = mavlink.MAVLink_timesync_message((100_000 + 1000 * k + step) * 1_000_000, 7)
        fix = gpi(100_000 + 1000 * k + step)
        notes = v.on_message(sync, t, round(t * 1e9)) + v.on_message(fix, t, round(t * 1e9))
        out.append((sync.tc1 // 1_000_000, fix.time_boot_ms, [n.kind for n in notes]))
    assert [(a, b) for a, b, _ in out] == [(100_000 + 1000 * k,) * 2 for k in range(20)]
    assert out[10][2] == [CLOCK_STEP, CLOCK_STEP] and all(not n for i, (_, _, n) in enumerate(out) if i != 10)
    assert v.reboots == 0 and v.clock_steps == 2


def test_latency_dropouts_and_reordering_are_no_clock_step() -> None:
    v = VehicleMonitor()
    _, a = feed(v, gpi, range(0, 3000, 100), 1.0, 0.1)
    _, b = feed(v, gpi, range(3000, 4000, 100), 4.0, 0.5)  # each fix 0.4 s later than the last (latency)
    _, c = feed(v, gpi, range(4000, 5000, 100), 9.0, 0.0)  # the backlog leaves at once
    _, d = feed(v, gpi, [11_000, 10_900, 11_100], 15.0, 0.1)  # a 6 s dropout, then a reordered pair
    w = VehicleMonitor()  # lockstep: the service clock is sim time, the wall clock runs slower
    _, e = feed(w, gpi, range(20_000, 30_000, 100), 20.0, 0.1, lockstep=True)
    _, f = feed(w, gpi, range(40_000, 41_000, 100), 40.0, 0.1, lockstep=True)  # a 10 s dropout in sim time
    assert a + b + c + d + e + f == [] and v.clock_steps == w.clock_steps == 0


def test_a_reboot_restarts_near_zero_after_a_silence_and_clears_the_shifts() -> None:
    v = VehicleMonitor()
    v.on_message(hb(), 0.0)
    feed(v, gpi, range(60_000, 61_000, 100), 60.0, 0.1)
    _, steps = feed(v, gpi, [80_000], 61.0, 0.1)  # 19 s forward in 0.1 s: a clock step
    assert [n.kind for n in steps] == [CLOCK_STEP]
    # the vehicle reboots: 3.1 s of silence, then it counts from 0 again (first stamp 2.5 s)
    seen, notes = feed(v, gpi, [2500, 2600], 64.1, 0.1)
    assert [n.kind for n in notes] == [REBOOT] and "after 3.1 s of silence" in notes[0].text
    assert seen == [2500, 2600] and not v.status.armed and v.reboots == 1  # the shift is gone
    # a lockstep plant restarted: its sim time did not advance ours, the wall clock did
    w = VehicleMonitor()
    w.on_message(att(50_000), 10.0, 50 * 10**9)
    assert [n.kind for n in w.on_message(att(20), 12.0, 50 * 10**9)] == [REBOOT]


def test_statustext_warnings_on_screen_during_startup_then_once_per_text() -> None:
    v = VehicleMonitor()
    crit, info = mavlink.MAV_SEVERITY_CRITICAL, mavlink.MAV_SEVERITY_INFO
    a = v.on_message(text(crit, "Arm: Battery 1 unhealthy"), 1.0)
    b = v.on_message(text(crit, "Arm: Battery 1 unhealthy"), 2.0)
    assert [(n.kind, n.level, n.screen) for n in a + b] == [(STATUSTEXT, "error", True)] * 2
    assert not v.on_message(text(info, "Armed"), 3.0)[0].screen  # info: logged only
    assert v.warning_since(1.5) == "Arm: Battery 1 unhealthy" and v.warning_since(2.5) is None
    v.mark_started()
    c = v.on_message(text(mavlink.MAV_SEVERITY_WARNING, "Leak detected"), 4.0)
    d = v.on_message(text(mavlink.MAV_SEVERITY_WARNING, "Leak detected"), 5.0)
    e = v.on_message(text(crit, "Arm: Battery 1 unhealthy"), 6.0)
    assert (c[0].level, c[0].screen, d[0].screen, e[0].screen) == ("warning", True, False, False)
    assert v.statustexts == 6


def test_readiness_needs_the_flags_and_the_fix_the_vehicle_sends() -> None:
    v = VehicleMonitor()
    assert v.missing() == []  # a vehicle that says nothing is taken at its word
    v.readiness.expect_ekf = True
    assert v.missing() == ["no EKF_STATUS_REPORT yet"]
    v.on_message(ekf(EKF_UNINITIALIZED), 0.0)
    assert v.missing() == ["EKF uninitialized", "EKF flags lack EKF_POS_HORIZ_ABS"]
    v.on_message(ekf(GOOD | EKF_UNINITIALIZED), 0.0)
    assert v.missing() == ["EKF uninitialized"]
    v.on_message(ekf(GOOD), 0.0)
    assert v.position_ok
    v.on_message(mavlink.MAVLink_gps_raw_int_message(0, 2, LAT, LON, 0, 0, 0, 0, 0, 5), 0.0)
    assert v.missing() == ["GPS fix_type 2 < 3"]
    v.on_message(mavlink.MAVLink_gps_raw_int_message(0, 3, LAT, LON, 0, 0, 0, 0, 0, 5), 0.0)
    assert v.position_ok


def test_resets_only_after_startup_and_one_at_a_time() -> None:
    v = VehicleMonitor()
    v.on_message(ekf(GOOD), 0.0)
    origin = mavlink.MAVLink_gps_global_origin_message(LAT, LON, 0)
    assert v.on_message(origin, 0.0) == []
    assert v.on_message(mavlink.MAVLink_gps_global_origin_message(LAT + 1000, LON, 0), 0.0) == []  # start-up
    v.mark_started()
    assert v.on_message(mavlink.MAVLink_gps_global_origin_message(LAT + 1002, LON, 0), 0.0) == []  # 2 cm
    notes = v.on_message(mavlink.MAVLink_gps_global_origin_message(LAT, LON, 0), 0.0)
    assert [n.kind for n in notes] == [RESET] and notes[0].text == "GPS_GLOBAL_ORIGIN moved 11.1 m"
    assert v.on_message(ekf(mavlink.EKF_ATTITUDE), 0.0) == []  # a reset is already pending
    v.clear_reset()
    v.on_message(ekf(GOOD), 0.0)
    assert v.on_message(ekf(mavlink.EKF_ATTITUDE), 0.0)[0].text == "EKF flags lost EKF_POS_HORIZ_ABS"
    assert v.resets == 2


# ---------------------------------------------------------------------- FrameAnchor
def pose(x: float, y: float) -> PoseSample:
    return PoseSample(0, x, y, 0.0)


def test_anchor_holds_then_reanchors_continuously() -> None:
    a = FrameAnchor("hold")
    assert a.pose(pose(1, 2)) == pose(1, 2)
    assert "neutral until" in a.on_reset("EKF flags lost EKF_POS_HORIZ_ABS", pose(1, 2))
    assert a.pose(pose(9, 2)) is None and not a.stopped
    assert a.on_fix(pose(9, 2), position_ok=False) is None  # not yet: the vehicle does not stand by it
    text = a.on_fix(pose(9.5, 2), position_ok=True)
    assert text is not None and "NED offset moved to -8.50, +0.00 m" in text
    seen = a.pose(pose(9.6, 2.1))
    assert seen.x == pytest.approx(1.1) and seen.y == pytest.approx(2.1)
    a.on_reset("HOME_POSITION moved 3.0 m", pose(9.6, 2.1))  # offsets add up across resets
    a.on_fix(pose(20, 2.1), True)
    assert a.pose(pose(20, 2.1)).x == pytest.approx(1.1) and a.reanchors == 2


def test_anchor_with_configured_origin_keeps_the_frame() -> None:
    a = FrameAnchor("hold", shift=False)
    a.on_reset("EKF flags lost EKF_POS_HORIZ_ABS", pose(1, 2))
    assert "frame kept" in a.on_fix(pose(9, 2), True)
    assert a.pose(pose(9, 2)) == pose(9, 2)


def test_anchor_stop_waits_for_operator_resume() -> None:
    a = FrameAnchor("stop")
    assert "stopped commanding" in a.on_reset("GPS_GLOBAL_ORIGIN moved 5.0 m", pose(0, 0))
    assert a.stopped and a.on_fix(pose(5, 0), True) is None and a.pose(pose(5, 0)) is None
    a.resume()
    assert not a.stopped and a.on_fix(pose(5, 0), True) is not None and a.pose(pose(5, 0)).x == 0
    with pytest.raises(ValueError):
        FrameAnchor("explode")


# ---------------------------------------------------------------------- CommandAuthority
def test_conflicts_reported_once_per_source_and_again_after_quiet() -> None:
    auth = CommandAuthority(1, "report")
    assert auth.on_manual_control(42, 190, 2, 0.0) is None  # not for our vehicle
    first = auth.on_manual_control(42, 190, 1, 0.0)
    assert first is not None and first.text == "MANUAL_CONTROL also from 42/190" and not auth.stopped
    assert auth.on_manual_control(42, 190, 1, 1.0) is None
    assert auth.on_manual_control(7, 1, 1, 1.0) is not None  # another source
    assert auth.on_manual_control(42, 190, 1, 1.0 + CONFLICT_QUIET_S + 0.1) is not None
    assert auth.conflicts == 4 and sorted(auth.sources) == ["42/190", "7/1"]


def test_conflict_stop_until_resume() -> None:
    auth = CommandAuthority(1, "stop")
    c = auth.on_manual_control(42, 190, 1, 0.0)
    assert c.stop and c.text.endswith("; stopping") and auth.stopped
    auth.resume()
    assert not auth.stopped


# ---------------------------------------------------------------------- RateMonitor
def test_rates_first_window_and_shortfalls() -> None:
    att_id, gpi = mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    r = RateMonitor({att_id: 20.0, gpi: 10.0})
    for _ in range(40):
        r.count(att_id)
    for _ in range(20):
        r.count(gpi)
    c = r.check(2.0)
    assert c.achieved == {"ATTITUDE": 20.0, "GLOBAL_POSITION_INT": 10.0} and c.short == []
    assert len(c.lines) == 2  # the first window is always shown
    for _ in range(30):
        r.count(att_id)
    for _ in range(20):
        r.count(gpi)
    c = r.check(2.0)
    assert c.short == [att_id] and c.lines == ["ATTITUDE: 15.0 Hz (requested 20 Hz)"]


# ---------------------------------------------------------------------- preflight, shutdown, inputs
def test_backoff_doubles_caps_and_stops_at_the_timeout() -> None:
    b = Backoff(10.0)
    assert [b.delay(k, 0.0) for k in range(1, 6)] == [0.5, 1.0, 2.0, 4.0, 4.0]
    assert b.delay(3, 9.5) == 0.5  # the last wait ends at the timeout
    assert b.delay(1, 10.0) is None
    assert result_name(4) == "MAV_RESULT 4 (FAILED)" and result_name(0) == "MAV_RESULT 0 (ACCEPTED)"


def test_shutdown_deadline_overrun_and_done() -> None:
    fired = threading.Event()
    d = ShutdownDeadline(30.0, on_overrun=fired.set)
    d.start()
    assert d.left_s() > 20
    d.shorten(0.05)  # the second signal: the stop must end now
    assert fired.wait(10), "a stop past its deadline is cut short"
    calm = threading.Event()
    ok = ShutdownDeadline(0.2, on_overrun=calm.set)
    ok.start()
    ok.done()
    assert not calm.wait(0.5)


def test_log_dir_checked_without_creating_anything(tmp_path) -> None:
    assert log_dir_problem(str(tmp_path / "a" / "b")) is None
    assert not (tmp_path / "a").exists()
    (tmp_path / "file").write_text("x")
    assert re.fullmatch("cannot write logs to .*: Not a directory", log_dir_problem(str(tmp_path / "file" / "logs")))
