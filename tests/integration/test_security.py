"""MAVLink 2 signing end to end: real processes, real UDP on 127.0.0.1.

The SITL plant (``sim.require_signing``) and the service (``link.signing_key_file``) share a key;
the service's traffic goes through a transparent relay that records its signed frames and the
plant's ground truth. While the service tracks, three foreign senders talk straight to the
plant, each impersonating the service (sysid 255 / compid 191, the GCS sysid the plant obeys):

- without the key (unsigned frames),
- with a wrong key (signed, and with a timestamp far in the future, to try to lock out the
  genuine stream),
- replaying signed MANUAL_CONTROL frames captured from the service a few seconds earlier.

They send MANUAL_CONTROL full reverse/sideways/yaw, disarm (forced) and a mode change to
STABILIZE. The plant must reject every one of them (counted by reason), stay armed in MANUAL,
never apply their setpoint (ground truth), and accept no more setpoints than the service sent;
the service must keep tracking. Forged vehicle frames (disarmed HEARTBEAT, a 900 m position)
injected into the service itself are rejected and counted there too.

Also: a key file group/others can read -> ``auvftc run`` / ``auvftc sim`` exit 2 with one line.
"""

from __future__ import annotations

import base64
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import UdpRelay, controlled, udp_drops, unexplained_holds, wait_until
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc import procs
from auvftc.contract import TRUTH_FIELDS
from auvftc.service.io import signing as sg
from auvftc.tools.logs import logread, runseries
from auvftc.tools.robustness import faults as F

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))
ATTACK = (-1000, 1000, -1000)  # stick x, y, r the attackers send (the service never sends this)
TAU_CMD = [TRUTH_FIELDS.index(f) for f in ("tau_cmd_x", "tau_cmd_y", "tau_cmd_n")]


def _decode(data: bytes) -> list:
    rx = mavlink.MAVLink(None)  # no key: parses signed frames without checking them
    rx.robust_parsing = True
    try:
        return [m for m in rx.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    except Exception:
        return []


class Relay(UdpRelay):
    """service <-> relay <-> plant, transparent; records what the tests need."""

    def __init__(self, plant_port: int):
        super().__init__(plant_port)
        self.setpoints = 0  # MANUAL_CONTROL frames the service sent
        self.setpoint_times: list[float] = []  # their time.monotonic()
        self.statustexts: list[tuple[float, str]] = []  # the service's STATUSTEXT
        self.to_service_n = 0  # datagrams plant -> service
        self.captured: list[bytes] = []  # the service's signed MANUAL_CONTROL frames (raw)
        self.truth: list[tuple[float, np.ndarray]] = []  # (monotonic, tau_cmd)
        self.rej_sign = 0  # the plant's REJ_SIGN NAMED_VALUE_INT, last value seen
        self.tracking_since: float | None = None

    def from_service(self, data: bytes) -> bool:
        for m in _decode(data):
            if m.get_type() == "STATUSTEXT":
                self.statustexts.append((time.monotonic(), m.text.rstrip("\x00")))
            if m.get_type() == "MANUAL_CONTROL":
                self.setpoints += 1
                self.setpoint_times.append(time.monotonic())
                buf = bytes(m.get_msgbuf())
                if len(self.captured) < 100 and buf[0] == 0xFD and buf[2] & 0x01:  # signed
                    self.captured.append(buf)
        return True

    def to_service(self, data: bytes) -> bool:
        self.to_service_n += 1
        for m in _decode(data):
            kind = m.get_type()
            if kind == "DEBUG_FLOAT_ARRAY":
                self.truth.append((time.monotonic(), np.array([m.data[i] for i in TAU_CMD])))
            elif kind == "NAMED_VALUE_INT" and m.name.rstrip("\x00") == "REJ_SIGN":
                self.rej_sign = m.value
        return True


def _signer(key: bytes | None, sysid: int, compid: int, timestamp: int | None = None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, sysid, compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = timestamp if timestamp is not None else sg.wall_timestamp()
    return mav


def _attack_frames(mav: mavlink.MAVLink) -> list[bytes]:
    x, y, r = ATTACK
    return [
        mavlink.MAVLink_manual_control_message(1, x, y, 500, r, 0).pack(mav),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                             0, 21196, 0, 0, 0, 0, 0).pack(mav),
        mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                             1, 0, 0, 0, 0, 0, 0).pack(mav),
    ]


def _forged_vehicle_frames(mav: mavlink.MAVLink) -> list[bytes]:
    """What a spoofer would tell the service: vehicle 1/1 disarmed in STABILIZE, 900 m away."""
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, 0, 0, 0, 0, 3).pack(mav),
        mavlink.MAVLink_local_position_ned_message(10**9, 900.0, 900.0, 0, 0, 0, 0).pack(mav),
        mavlink.MAVLink_attitude_message(10**9, 0, 0, 3.0, 0, 0, 0).pack(mav),
    ]


def _key_file(path: Path, key: bytes = KEY, mode: int = 0o600) -> Path:
    path.write_bytes(key)
    path.chmod(mode)
    return path


def test_foreign_senders_cannot_command_a_signed_vehicle(tmp_path: Path) -> None:
    key = _key_file(tmp_path / "mav.key")
    state = tmp_path / "service-state"
    state.mkdir()
    cfg = F.write_yaml(tmp_path / "cfg.yaml", F.BASE, F.BASE_OVERRIDES, {
        "link": {"signing_key_file": str(key), "signing_state_dir": str(state)},
        "sim": {"require_signing": True, "signing_key_file": str(key)},
        "recorder": {"directory": str(tmp_path / "logs")},
    })
    full_scale = np.array(config_mod.load(cfg).actuation.full_scale, dtype=float)
    plant = procs.Plant(cfg, timeout=15.0)
    port = plant.port
    run = None
    relay = None
    sent = {"nokey": 0, "wrongkey": 0, "replay": 0, "forged_unsigned": 0, "forged_wrongkey": 0}
    try:
        relay = Relay(port)
        relay.start()
        run = procs.ServiceProc(cfg, relay.port, tmp_path / "logs", "--duration", "11")
        run.wait_tracking(20.0)
        # capture the service's signed setpoints (50 Hz: ~1 s; generous on a loaded machine)
        wait_until(lambda: len(relay.captured) >= 50, 20.0, what="50 signed setpoints from the service")
        nokey = _signer(None, 255, 191)
        wrong = _signer(WRONG_KEY, 255, 191, sg.wall_timestamp() + 3600 * sg.UNITS_PER_S)
        spoof_unsigned = _signer(None, 1, 1)
        spoof_wrong = _signer(WRONG_KEY, 1, 1)
        t_attack0 = time.monotonic()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as c:
            for i in range(150):  # 3 s at 50 Hz
                for f in _attack_frames(nokey):
                    a.sendto(f, ("127.0.0.1", port))
                    sent["nokey"] += 1
                for f in _attack_frames(wrong):
                    b.sendto(f, ("127.0.0.1", port))
                    sent["wrongkey"] += 1
                c.sendto(relay.captured[i % len(relay.captured)], ("127.0.0.1", port))
                sent["replay"] += 1
                if i % 5 == 0:
                    for f in _forged_vehicle_frames(spoof_unsigned):
                        relay.inject(f)
                        sent["forged_unsigned"] += 1
                    for f in _forged_vehicle_frames(spoof_wrong):
                        relay.inject(f)
                        sent["forged_wrongkey"] += 1
                time.sleep(0.02)
        t_attack1 = time.monotonic()
        rc, stats = run.wait(30.0)
        assert rc == 0 and stats is not None, run.err.text()[-2000:]
        # the plant's REJ_SIGN counter (NAMED_VALUE_INT, 1 Hz) on the link, through the relay
        wait_until(lambda: relay.rej_sign > 0, 10.0, what="REJ_SIGN > 0 from the plant")
    finally:
        if run is not None:
            run.kill()
        if relay is not None:
            relay.close()
        _, sim = plant.stop(10)
    assert sim is not None, plant.stderr_text()
    print(f"\nsigning: sent {sent}; plant rejects {sim['signing']['rejects']} accepted {sim['signing']['accepted']}, "
          f"MC_OK {sim['manual_control']['accepted']} of {relay.setpoints} service setpoints; service rejects "
          f"{stats['link']['signing']['rejects']} accepted {stats['link']['signing']['accepted']}")

    # the vehicle: still armed in MANUAL, every foreign frame rejected by reason, none applied
    assert sim["armed"] and sim["custom_mode"] == 19, sim
    rej = sim["signing"]["rejects"]
    assert rej["unsigned"] >= 0.9 * sent["nokey"], (rej, sent)
    assert rej["bad_signature"] >= 0.9 * sent["wrongkey"], (rej, sent)
    assert rej["replay"] >= 0.9 * sent["replay"], (rej, sent)
    mc = sim["manual_control"]
    assert mc["bad_signature"] == sum(rej.values()) and relay.rej_sign > 0  # REJ_SIGN, also on the link
    assert mc["accepted"] <= relay.setpoints, (mc, relay.setpoints)  # only the service's setpoints
    assert mc["wrong_sysid"] == 0 and mc["disarmed"] == 0 and mc["not_manual"] == 0, mc
    during = [tau for t, tau in relay.truth if t_attack0 <= t <= t_attack1 + 0.5]
    assert len(during) > 100
    attack_tau = np.array(ATTACK) / 1000.0 * full_scale
    assert not any(np.allclose(tau, attack_tau) for tau in during)  # ground truth: never applied
    # the genuine stream was not locked out by the wrong key's far-future timestamp
    late = [tau for t, tau in relay.truth if t > t_attack1 + 0.5]
    assert late and sim["signing"]["accepted"] > 0

    # the service: kept tracking (no hold but one its starved input explains: a loaded machine),
    # forged vehicle frames rejected and counted
    log = logread.scan(stats["log"])
    assert stats["failsafe_state"] in ("tracking", "hold") and not unexplained_holds(log), (
        unexplained_holds(log), stats)
    srej = stats["link"]["signing"]["rejects"]
    assert srej["unsigned"] >= 0.9 * sent["forged_unsigned"], (srej, sent)
    assert srej["bad_signature"] >= 0.9 * sent["forged_wrongkey"], (srej, sent)
    assert stats["link"]["signing"]["accepted"] > 500
    assert stats["reboots"] == 0
    rs = runseries.run_series(log)
    pose = logread.series(log, "/pose")
    assert np.max(np.abs(pose["x"])) < 50 and np.max(np.abs(pose["y"])) < 50  # no forged 900 m fix
    # tracking from the attack's start to the end (fault-matrix nominal RMS ~0.15 m), on every
    # 2 s window the service logged as controlled: a starved one (a loaded machine: its holds are
    # the explained ones above) is the machine's, not the attack's; at least one is judged
    a0 = round(t_attack0 * 1e9) + log.control_offset_ns()
    t_end = max(t for t, _ in log.payloads("/loop"))
    windows = [(a, a + 2 * 10**9) for a in range(a0, t_end - 2 * 10**9 + 1, 5 * 10**8)]
    judged = {(a - a0) / 1e9: float(np.sqrt(np.mean(np.sum(rs.e[(rs.tick_ns >= a) & (rs.tick_ns <= b), :2] ** 2,
                                                              axis=1))))
              for a, b in windows if controlled(log, a, b)}
    print(f"\nsigning: tracking RMS [m] of the controlled 2 s windows (s from the attack): {judged}; "
          f"{len(windows) - len(judged)} of {len(windows)} starved")
    assert judged and max(judged.values()) < 0.5, judged

    # timestamps persisted, one file per signer, 0600
    for f in (state / "mav.key.timestamp", tmp_path / "mav.key.sim.timestamp"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
        assert sg.TimestampStore(f).load() >= sg.wall_timestamp() - 60 * sg.UNITS_PER_S


@pytest.mark.parametrize("command", ["run", "sim"])
def test_world_readable_key_is_a_one_line_error(tmp_path: Path, command: str) -> None:
    key = _key_file(tmp_path / "mav.key", mode=0o644)
    section = "link" if command == "run" else "sim"
    cfg = F.write_yaml(tmp_path / "cfg.yaml", "sitl_paper.yaml",
                       {"sim": {"port": 0}, "recorder": {"directory": str(tmp_path / "logs")}},
                       {section: {"signing_key_file": str(key)}})
    p = subprocess.run([sys.executable, "-m", "auvftc", command, "--config", str(cfg)],
                       capture_output=True, text=True, timeout=30)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, p.stderr
    reason = f"signing key {key}: permissions 0644 are too open (group and others can access it); run: chmod 600 {key}"
    if command == "run":  # a config problem (auvftc run --check-config finds it too): file:line, key
        line = next(i for i, ln in enumerate(cfg.read_text().splitlines(), 1) if "signing_key_file" in ln)
        assert lines == ["auvftc run: invalid configuration (1 problem):",
                         f"  {cfg}:{line}: link.signing_key_file: {reason}"], lines
    else:
        assert lines == [f"auvftc sim: {reason}"], lines
    assert not list((tmp_path / "logs").glob("*.mcap"))  # refused before any log was opened


# ---------------------------------------------------------------------- flood
def _plain_run(tmp_path: Path, **sections: dict) -> tuple[Path, procs.Plant, int]:
    cfg = F.write_yaml(tmp_path / "cfg.yaml", F.BASE, F.BASE_OVERRIDES,
                       {"recorder": {"directory": str(tmp_path / "logs")}}, sections)
    plant = procs.Plant(cfg, timeout=15.0)
    return cfg, plant, plant.port


def _flood_frames(n: int, rng: np.random.Generator) -> tuple[list[bytes], dict[str, int]]:
    """``n`` datagrams: valid frames from other systems/components, garbage, bad CRC, truncated."""
    other, camera = mavlink.MAVLink(None, 42, 1), mavlink.MAVLink(None, 1, 2)
    valid = [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, 3, 0, 0, 0, 3),
        mavlink.MAVLink_local_position_ned_message(1, 900.0, 900.0, 0, 0, 0, 0),
        mavlink.MAVLink_attitude_message(1, 0, 0, 3.0, 0, 0, 0),
        mavlink.MAVLink_global_position_int_message(1, 470000000, 85000000, 0, 0, 0, 0, 0, 0),
    ]
    out: list[bytes] = []
    kinds = dict.fromkeys(("other_system", "other_component", "garbage", "bad_crc", "truncated"), 0)
    for i in range(n):
        m = valid[i % len(valid)]
        k = i % 10
        if k < 5:
            out.append(m.pack(other))
            kinds["other_system"] += 1
        elif k < 7:
            out.append(m.pack(camera))
            kinds["other_component"] += 1
        elif k == 7:
            out.append(bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)))
            kinds["garbage"] += 1
        elif k == 8:
            f = bytearray(m.pack(other))
            f[-1] ^= 0xFF
            out.append(bytes(f))
            kinds["bad_crc"] += 1
        else:
            out.append(m.pack(other)[:-3])
            kinds["truncated"] += 1
    return out, kinds


def _lateness(log: str, t0: float, t1: float) -> dict[str, float]:
    """Loop lateness between t0 and t1 [s, the service's monotonic clock = ours]."""
    s = logread.scan(log, topics={"/loop"})
    loop = [(t - s.control_offset_ns(), p) for t, p in s.payloads("/loop")]  # log time is Unix time
    late = np.array([p["lateness_ms"] for t, p in loop if t0 * 1e9 <= t <= t1 * 1e9])
    missed = sum(p["missed"] for t, p in loop if t0 * 1e9 <= t <= t1 * 1e9)
    return {"ticks": len(late), "p99_ms": float(np.percentile(late, 99)), "max_ms": float(late.max()),
            "missed": int(missed)}


def test_flood_of_foreign_frames_and_garbage(tmp_path: Path) -> None:
    """10x the normal frame rate for 5 s into the service's port (through the plant side, the
    only source its connected socket accepts): deadline kept, memory bounded, rejects by reason."""
    cfg, plant, port = _plain_run(tmp_path)
    relay = Relay(port)
    relay.start()
    run = procs.ServiceProc(cfg, relay.port, tmp_path / "logs", "--duration", "12")
    try:
        run.wait_tracking(20.0)
        n0, t0 = relay.to_service_n, time.monotonic()
        time.sleep(2.0)
        normal_hz = (relay.to_service_n - n0) / (time.monotonic() - t0)
        rss0 = run.rss_kb()
        flood_hz = 10 * normal_hz
        frames, kinds = _flood_frames(int(flood_hz * 5.0), np.random.default_rng(7))
        drops0 = udp_drops(relay.port)  # the service's socket (connected to the relay)
        t_flood0 = time.monotonic()
        batch = max(1, int(flood_hz / 100))  # 100 bursts a second
        for i in range(0, len(frames), batch):
            for f in frames[i:i + batch]:
                relay.inject(f)
            time.sleep(max(0.0, t_flood0 + (i + batch) / flood_hz - time.monotonic()))
        t_flood1 = time.monotonic()
        drops1 = udp_drops(relay.port)
        rss1 = run.rss_kb()
        rc, stats = run.wait(30.0)
        assert rc == 0 and stats is not None, run.err.text()[-2000:]
    finally:
        run.kill()
        relay.close()
        plant.stop(10)
    achieved_hz = len(frames) / (t_flood1 - t_flood0)
    before = _lateness(stats["log"], t_flood0 - 2.0, t_flood0)
    during = _lateness(stats["log"], t_flood0, t_flood1)
    print(f"\nflood: normal {normal_hz:.0f} datagrams/s, flood {achieved_hz:.0f}/s for {t_flood1 - t_flood0:.1f} s "
          f"({len(frames)} datagrams {kinds}); lateness before {before}, during {during}; "
          f"RSS {rss0} -> {rss1} kB; ignored {stats['link']['ignored']}; kernel drops {drops0} -> {drops1}")
    # no wall-clock thresholds (2 shared cores; speed is `auvftc bench`'s): the loop kept
    # ticking through the flood, and by its own logged schedule every period is accounted for
    # (run, or counted as missed): input handling never stalled it silently
    assert len(frames) >= 9 * normal_hz * 5.0 and during["ticks"] > 0, during
    sched = [(p["t_sched_ns"], p["missed"]) for _, p in logread.scan(stats["log"], topics={"/loop"}).payloads("/loop")
             if t_flood0 * 1e9 <= p["t_sched_ns"] <= t_flood1 * 1e9]
    period = 1e9 / config_mod.load(cfg).controller.rate_hz
    for (a, _), (b, missed) in zip(sched, sched[1:]):
        assert round((b - a) / period) == 1 + missed, (a, b, missed)
    assert rss0 is not None and rss1 is not None and rss1 - rss0 < 20_000  # kB
    # every flood datagram that reached the service is counted by reason; what the kernel dropped
    # at its socket (a full receive buffer: the service descheduled on a loaded machine) never did
    assert drops0 is not None and drops1 is not None
    lost = drops1 - drops0
    ign = stats["link"]["ignored"]
    assert ign["other_system"] >= 0.98 * kinds["other_system"] - lost, (ign, lost)
    assert ign["other_component"] >= 0.98 * kinds["other_component"] - lost, (ign, lost)
    assert ign["bad_frame"] >= 0.98 * (kinds["bad_crc"] + kinds["truncated"] + kinds["garbage"]) - lost, (ign, lost)
    log = logread.scan(stats["log"])
    assert stats["failsafe_state"] in ("tracking", "hold") and not unexplained_holds(log), (
        unexplained_holds(log), stats)  # the flood never made it hold
    pose = logread.series(log, "/pose")
    assert np.max(np.abs(pose["x"])) < 50  # no foreign 900 m fix


# ---------------------------------------------------------------------- command authority
def _conflict_run(tmp_path: Path, action: str) -> dict:
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg, plant, port = _plain_run(tmp_path, failsafe={"conflict_action": action})
    relay = Relay(port)
    relay.start()
    run = procs.ServiceProc(cfg, relay.port, tmp_path / "logs", "--duration", "9")
    other = mavlink.MAVLink(None, 255, 190)  # a second GCS application on the pilot's sysid
    try:
        t_track = run.wait_tracking(20.0)
        time.sleep(max(0.0, t_track + 2.0 - time.monotonic()))
        t_conflict = time.monotonic()
        for _ in range(10):  # 1 s at 10 Hz
            relay.inject(mavlink.MAVLink_manual_control_message(1, 300, 0, 500, 0, 0).pack(other))
            time.sleep(0.1)
        time.sleep(1.0)
        t_resume = time.monotonic()
        run.proc.send_signal(signal.SIGUSR2)  # operator resume
        rc, stats = run.wait(30.0)
        assert rc == 0 and stats is not None, run.err.text()[-2000:]
    finally:
        run.kill()
        relay.close()
        plant.stop(10)
    return {"stats": stats, "t_conflict": t_conflict, "t_resume": t_resume, "relay": relay,
            "err": run.err.text()}


def test_conflicting_manual_control_source_report_and_stop(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        report_, stop_ = pool.map(lambda a: _conflict_run(tmp_path / a, a), ["report", "stop"])
    for r, stopping in ((report_, False), (stop_, True)):
        stats, relay, tc = r["stats"], r["relay"], r["t_conflict"]
        text = "MANUAL_CONTROL also from 255/190" + ("; stopping" if stopping else "")
        assert stats["conflicts"] >= 9 and stats["conflict_sources"] == ["255/190"], stats
        assert any(text in line for line in r["err"].splitlines())  # stderr
        logs = [p["message"] for _, p in logread.scan(stats["log"], topics={"/log"}).payloads("/log")]
        assert sum(text in m for m in logs) == 1, logs  # reported once for the source
        st = [t for t, txt in relay.statustexts if text[:40] in txt]
        assert st and tc <= st[0], relay.statustexts  # STATUSTEXT on the link
        # ... sent while the service handled the first conflicting frame, before it read the next
        # (the service's own clock: its log, so no wall-clock bound on a loaded machine)
        s = logread.scan(stats["log"], topics={"/mavlink/in", "/mavlink/out"})
        foreign = [t for t, p in s.payloads("/mavlink/in")
                   if p["name"] == "MANUAL_CONTROL" and (p["sysid"], p["compid"]) == (255, 190)]
        told = [t for t, p in s.payloads("/mavlink/out") if p["name"] == "STATUSTEXT"
                and text[:40] in mavlink.MAVLink(None).decode(bytearray(base64.b64decode(p["data"]))).text]
        assert len(foreign) >= 9 and told and foreign[0] <= told[0] <= foreign[1], (foreign[:2], told)
        between = [t for t in relay.setpoint_times if st[0] + 0.05 < t < r["t_resume"]]
        after = [t for t in relay.setpoint_times if t > r["t_resume"] + 0.2]
        log = logread.scan(stats["log"], topics={"/failsafe", "/mavlink/in", "/loop"})
        fs = [(t, p["from"], p["to"], p["reason"]) for t, p in log.payloads("/failsafe")]
        # holds other than the conflict stop: only ones its starved input explains (a loaded machine)
        assert not unexplained_holds(log, allowed=("operator_stop",) if stopping else ()), fs
        if stopping:
            assert not between, len(between)  # stopped commanding: no MANUAL_CONTROL at all
            assert stats["setpoints_suppressed"] > 50
            t_stop = next(t for t, a, b, why in fs if (a, b, why) == ("tracking", "hold", "operator_stop"))
            # operator resume: commanding again
            assert after and any(b == "tracking" and t > t_stop for t, _, b, _ in fs), fs
        else:
            assert len(between) > 50 and stats["setpoints_suppressed"] == 0
            assert not any("operator_stop" in why for *_, why in fs), fs
