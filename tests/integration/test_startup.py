"""`auvftc run` start-up against a vehicle that behaves like a freshly booted ArduSub.

The vehicle is a small pymavlink peer in this file (real frames over real UDP on 127.0.0.1):
it beats, answers commands, and streams ATTITUDE, GLOBAL_POSITION_INT, GPS_RAW_INT and
EKF_STATUS_REPORT. It refuses the first arm with a STATUSTEXT reason (as ArduSub does with
"Arm: Battery 1 unhealthy"), and its EKF first reports a dead-reckoned position
(no EKF_POS_HORIZ_ABS, off by ``DR_OFFSET_M``) and only later uses GPS. The service runs as a
real subprocess (``python -m auvftc run``). Checked:

- the refusal's reason is on stderr, the arm is retried until accepted, every attempt and its
  MAV_RESULT logged;
- READY (the "tracking" line) waits for EKF_POS_HORIZ_ABS, and the NED origin is a fix the
  vehicle stood by (no dead-reckoning offset in the pose);
- an EKF origin reset later (flags lose POS_HORIZ_ABS, the position comes back 8 m away) holds
  neutral and re-anchors: the pose the controller sees has no 8 m step;
- two SIGINTs still end in a neutral setpoint and a finished MCAP;
- a vehicle whose position never becomes good: exit 1 with one line naming what is missing;
- a vehicle that keeps refusing: exit 1 with one line giving the vehicle's reason;
- ``--connection bogus:xx``: exit 2 and no log file.
"""

from __future__ import annotations

import base64
import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import procs
from auvftc.tools.logs import logread

LAT0, LON0 = 47.3976, 8.5000
DR_OFFSET_M = 20.0  # the dead-reckoned position before the EKF uses GPS
RESET_STEP_M = 8.0  # where the position comes back after the EKF origin reset
M_PER_DEG = 111_195.0
EKF_GOOD = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_REL
            | mavlink.EKF_POS_HORIZ_ABS)
EKF_DEAD_RECKONING = mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_REL
REASON = "Arm: Battery 1 unhealthy"


class Vehicle(threading.Thread):
    """A booting ArduSub as far as the service can tell, on a UDP socket.

    ``refuse_arms``: how many arm commands are refused (MAV_RESULT_FAILED + STATUSTEXT).
    The EKF uses GPS ``gps_after_s`` after arming (None: never); :meth:`origin_reset` makes it
    lose POS_HORIZ_ABS for ``lost_s`` and come back ``RESET_STEP_M`` north.
    """

    def __init__(self, refuse_arms: int = 1, gps_after_s: float | None = 1.5):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.refuse_arms = refuse_arms
        self.gps_after_s = gps_after_s
        self.peer: tuple[str, int] | None = None
        self.armed = False
        self.mode = 0
        self.arm_results: list[int] = []
        self.armed_at: float | None = None
        self.gps_at: float | None = None  # when EKF_POS_HORIZ_ABS was first reported
        self.setpoints: list[tuple[float, object]] = []  # (monotonic, MANUAL_CONTROL)
        self.north_m = DR_OFFSET_M  # position error of the estimate [m]
        self.flags = EKF_DEAD_RECKONING
        self._reset_until: float | None = None
        self.running = True
        self.lock = threading.Lock()

    def send(self, msg) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def origin_reset(self, lost_s: float = 1.0) -> None:
        with self.lock:
            self._reset_until = time.monotonic() + lost_s
            self.flags = EKF_DEAD_RECKONING

    def run(self) -> None:
        t_boot = time.monotonic()
        next_hb = next_pos = next_slow = 0.0
        while self.running:
            try:
                data, addr = self.sock.recvfrom(65536)
                self.peer = addr
                rx = mavlink.MAVLink(None)
                rx.robust_parsing = True
                for m in rx.parse_buffer(data) or []:
                    self._handle(m)
            except TimeoutError:
                pass
            now = time.monotonic()
            ms = int((now - t_boot) * 1000)
            with self.lock:
                self._ekf_phase(now)
                flags, north = self.flags, self.north_m
            if now >= next_hb:
                next_hb = now + 0.2
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE,
                                                            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                                                            mavlink.MAV_STATE_STANDBY, 3))
            if now >= next_pos:
                next_pos = now + 0.05
                self.send(mavlink.MAVLink_attitude_message(ms, 0, 0, 0.0, 0, 0, 0))
                lat = round((LAT0 + north / M_PER_DEG) * 1e7)
                self.send(mavlink.MAVLink_global_position_int_message(ms, lat, round(LON0 * 1e7), 0, 0, 0, 0, 0,
                                                                      0))
            if now >= next_slow:
                next_slow = now + 0.25
                self.send(mavlink.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.1))
                self.send(mavlink.MAVLink_gps_raw_int_message(ms * 1000, 3, round(LAT0 * 1e7),
                                                              round(LON0 * 1e7), 0, 100, 100, 0, 65535, 12))

    def _ekf_phase(self, now: float) -> None:
        if self._reset_until is not None:
            if now >= self._reset_until:
                self._reset_until = None
                self.flags, self.north_m = EKF_GOOD, RESET_STEP_M
            return
        if (self.flags != EKF_GOOD and self.gps_after_s is not None and self.armed_at is not None
                and now >= self.armed_at + self.gps_after_s and self.gps_at is None):
            self.flags, self.north_m, self.gps_at = EKF_GOOD, 0.0, now

    def _ack(self, m, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(m.command, result, 0, 0, m.get_srcSystem(),
                                                      m.get_srcComponent()))

    def _handle(self, m) -> None:
        kind = m.get_type()
        if kind == "MANUAL_CONTROL":
            self.setpoints.append((time.monotonic(), m))
        elif kind == "PARAM_REQUEST_READ" and m.param_id.rstrip("\x00") == "SYSID_MYGCS":
            self.send(mavlink.MAVLink_param_value_message(b"SYSID_MYGCS", 255.0, mavlink.MAV_PARAM_TYPE_INT32, 1, 0))
        elif kind == "COMMAND_LONG":
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1:
                if len(self.arm_results) < self.refuse_arms:
                    self.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_CRITICAL, REASON.encode()))
                    result = mavlink.MAV_RESULT_FAILED
                else:
                    result = mavlink.MAV_RESULT_ACCEPTED
                    if not self.armed:
                        self.armed, self.armed_at = True, time.monotonic()
                self.arm_results.append(result)
                self._ack(m, result)
            elif m.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.mode = int(m.param2)
                self._ack(m, mavlink.MAV_RESULT_ACCEPTED)
            else:
                self._ack(m, mavlink.MAV_RESULT_ACCEPTED)

    def close(self) -> None:
        self.running = False
        self.join(2)
        self.sock.close()


def service_config(tmp_path: Path, **link) -> Path:
    data = {
        "link": {"connection": "udpout:127.0.0.1:9", "arm_on_start": True, "set_manual_on_start": True,
                 "heartbeat_wait_s": 10, "command_timeout_s": 0.5, "param_check_timeout_s": 1.0,
                 "arm_timeout_s": 15, "ready_timeout_s": 20, **link},
        "failsafe": {"stop_timeout_s": 30, "stop_action": "neutral", "conflict_action": "report",
                     "max_position_jump_m": 3, "max_speed_mps": 3},
        "trajectory": {"kind": "hold", "relative": True},
        "recorder": {"directory": str(tmp_path / "logs")},
    }
    path = tmp_path / "service.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def start_run(config: Path, port: int, *extra: str) -> tuple[procs.ServiceProc, procs.Lines, procs.Lines]:
    proc = procs.ServiceProc(config, port, None, *extra)
    assert proc.err is not None
    return proc, proc.out, proc.err


def finish(proc: procs.ServiceProc, timeout: float = 20) -> int:
    return proc.wait(timeout)[0]


def out_frames(log: Path) -> list:
    with log.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # finished: summary and indexes written
        msgs = []
        for _, _, m in reader.iter_messages(topics=["/mavlink/out"]):
            msgs += mavlink.MAVLink(None).parse_buffer(base64.b64decode(json.loads(m.data)["data"])) or []
    return msgs


def test_refused_arm_retried_ready_waits_for_ekf_origin_reset_and_two_sigints(tmp_path: Path) -> None:
    vehicle = Vehicle(refuse_arms=1, gps_after_s=1.5)
    vehicle.start()
    proc, out, err = start_run(service_config(tmp_path), vehicle.port)
    try:
        t_tracking = err.expect("tracking at 50 Hz", 40)
        # A1/A2: the refusal and its reason on screen, retried until accepted
        assert vehicle.arm_results[:2] == [mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_ACCEPTED]
        text = err.text()
        assert f"vehicle: {REASON}" in text
        assert f"arming: attempt 1 MAV_RESULT 4 (FAILED); vehicle: {REASON}; retrying in" in text
        assert "arming: attempt 2 MAV_RESULT 0 (ACCEPTED)" in text
        # which model the controller flies with, and a warning that it is the paper's vessel
        assert "controller model: m11 25.8 kg" in text and "the built-in paper vessel" in text
        # A3: ready waited for EKF_POS_HORIZ_ABS, and said so
        assert vehicle.gps_at is not None and t_tracking > vehicle.gps_at
        assert "waiting for the vehicle's position: EKF flags lack EKF_POS_HORIZ_ABS" in text
        assert all(t > vehicle.gps_at for t, _ in vehicle.setpoints)  # nothing commanded before
        n_before = len(vehicle.setpoints)
        deadline = time.monotonic() + 20
        while len(vehicle.setpoints) < n_before + 50 and time.monotonic() < deadline:
            time.sleep(0.05)
        # A4: an origin reset: hold, then re-anchor
        t_reset = time.monotonic()
        vehicle.origin_reset(lost_s=1.0)
        err.expect("re-anchored after EKF flags lost EKF_POS_HORIZ_ABS", 20)
        n_after = len(vehicle.setpoints)
        while len(vehicle.setpoints) < n_after + 50 and time.monotonic() < deadline + 20:
            time.sleep(0.05)
        # B3: two SIGINTs: still neutral and a finished log
        proc.send(signal.SIGINT)
        proc.send(signal.SIGINT)
        rc = finish(proc)
    finally:
        proc.kill()
        vehicle.close()
    assert rc == 0, err.text()
    assert "origin reset (EKF flags lost EKF_POS_HORIZ_ABS): neutral until" in err.text()
    stats = json.loads(out.text().strip().splitlines()[-1])
    assert stats["origin_resets"] == 1 and stats["reanchors"] == 1, err.text()
    assert t_reset > 0
    last = vehicle.setpoints[-1][1]
    assert (last.x, last.y, last.r, last.z) == (0, 0, 0, 500)  # the stop's neutral reached the vehicle
    log = Path(stats["log"])
    manual = [m for m in out_frames(log) if m.get_type() == "MANUAL_CONTROL"]
    assert (manual[-1].x, manual[-1].y, manual[-1].r) == (0, 0, 0)
    scan = logread.scan(log)
    xs = list(logread.series(scan, "/pose")["x"])
    assert max(abs(x) for x in xs) < 1.0, "the pose carries the dead-reckoning offset or the reset step"
    logs = [(p["code"], p["message"]) for _, p in scan.payloads("/log")]
    assert ("statustext", REASON) in logs and [c for c, _ in logs].count("default_model") == 1
    assert [c for c, _ in logs if c in ("origin_reset", "reanchor")] == ["origin_reset", "reanchor"]
    # the service's own record: hold (no pose) across the reset, neutral sent all along it
    transitions = [(t, p["to"], p["reason"]) for t, p in scan.payloads("/failsafe")]
    hold = next((t, to) for t, to, why in transitions if to == "hold" and "pose_missing" in why)
    back = next(t for t, to, _ in transitions if t > hold[0] and to == "tracking")
    held = [p for t, p in scan.payloads("/setpoint") if hold[0] <= t < back]
    assert held and all((p["x"], p["y"], p["r"]) == (0, 0, 0) for p in held)


def test_position_never_good_is_a_one_line_error(tmp_path: Path) -> None:
    vehicle = Vehicle(refuse_arms=0, gps_after_s=None)
    vehicle.start()
    proc, out, err = start_run(service_config(tmp_path, ready_timeout_s=1.5), vehicle.port)
    try:
        rc = finish(proc)
    finally:
        vehicle.close()
    assert rc == 1, err.text()
    assert err.lines[-1][1] == ("auvftc run: vehicle position not ready within 1.5 s: "
                                "EKF flags lack EKF_POS_HORIZ_ABS")
    assert vehicle.setpoints == []  # no MANUAL_CONTROL on a position the vehicle does not stand by


def test_arm_refused_until_the_timeout_names_the_vehicle_reason(tmp_path: Path) -> None:
    vehicle = Vehicle(refuse_arms=100)
    vehicle.start()
    proc, out, err = start_run(service_config(tmp_path, arm_timeout_s=1.2), vehicle.port)
    try:
        rc = finish(proc)
    finally:
        vehicle.close()
    assert rc == 1, err.text()
    last = err.lines[-1][1]
    assert last.startswith("auvftc run: arming: vehicle refused ") and last.endswith(
        f"last MAV_RESULT 4 (FAILED); vehicle: {REASON}"), last
    assert len(vehicle.arm_results) >= 2  # retried
    attempts = [line for _, line in err.lines if "arming: attempt" in line]
    assert len(attempts) == len(vehicle.arm_results) - 1  # every refusal but the last one logged


@pytest.mark.parametrize("url", ["bogus:xx", "udpout:127.0.0.1:notaport"])
def test_bad_connection_is_refused_before_any_log_is_opened(tmp_path: Path, url: str) -> None:
    cfg = service_config(tmp_path)
    p = subprocess.run([sys.executable, "-m", "auvftc", "run", "--config", str(cfg), "--connection", url],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines == ["auvftc run: invalid configuration (1 problem):",
                     f"  {cfg} (with link.connection): link.connection: expected udpout:HOST:PORT, udpin:HOST:PORT, "
                     f"tcp:HOST:PORT or /dev/ttyX[,BAUD], got {url!r}"], p.stderr
    assert not (tmp_path / "logs").exists() or not list((tmp_path / "logs").iterdir())
