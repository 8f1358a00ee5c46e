"""`auvftc run` against the SITL plant: real processes, real UDP on 127.0.0.1, real frames.

Scenarios: start-up and tracking (lockstep) ending with SIGTERM and a finished MCAP; no
vehicle -> one-line error; pose dropout and heartbeat loss through a UDP relay that drops
frames (realtime), with foreign traffic injected (ignored and counted); serial (pty) and TCP
transports of the link.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import UdpRelay, wait_until
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import procs
from auvftc.missions.sitl import free_udp_port
from auvftc.service.io.mavlink_link import MavlinkLink
from auvftc.service.signals import SHUTDOWN_S
from auvftc.tools import metrics
from auvftc.tools.logs import logread, runseries

ROOT = Path(__file__).resolve().parents[2]
SITL = ROOT / "config" / "sitl_paper.yaml"
S = 1_000_000_000


def write_config(tmp_path: Path, **overrides: dict) -> Path:
    """config/sitl_paper.yaml with sections merged from ``overrides``."""
    data = yaml.safe_load(SITL.read_text())
    for section, values in overrides.items():
        data.setdefault(section, {}).update(values)
    data.setdefault("recorder", {})["directory"] = str(tmp_path / "logs")
    path = tmp_path / "test.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def start_sim(config: Path, port: int, mode: str) -> procs.Plant:
    sim = procs.Plant(config, mode=mode, port=port, timeout=15.0)
    assert sim.port == port
    return sim


def start_run(config: Path, port: int, *extra: str) -> procs.ServiceProc:
    return procs.ServiceProc(config, port, None, *extra)


def wait_recorded_ticks(log_dir: Path, ticks: int, timeout: float) -> None:
    """Poll the (unfinished, flushed every second) MCAP until it holds ``ticks`` /loop records."""

    def recorded() -> bool:
        logs = sorted(log_dir.glob("*.mcap"))
        return bool(logs) and len(logread.scan(logs[-1], topics={"/loop"}).messages.get("/loop", ())) >= ticks

    wait_until(recorded, timeout, 0.2, f"{ticks} ticks recorded")


def decode(data: bytes):
    return mavlink.MAVLink(None).parse_buffer(data) or []


# ---------------------------------------------------------------------- lockstep + SIGTERM
def test_startup_tracking_and_sigterm_leave_a_finished_log(tmp_path):
    cfg = write_config(tmp_path)
    port = free_udp_port()
    sim = start_sim(cfg, port, "lockstep")
    try:
        run = start_run(cfg, port, "--lockstep")
        run.err.expect("tracking at 50 Hz", 20)
        assert "MANUAL_CONTROL goes from sysid 255 to target 1" in run.stderr_text()
        wait_recorded_ticks(tmp_path / "logs", 250, 60)  # the service's own record, not a wall-clock wait
        t0 = time.monotonic()
        rc, stats = run.stop(10)
        assert time.monotonic() - t0 < SHUTDOWN_S + 1.0  # the stop keeps its deadline
        assert rc == 0, run.stderr_text()
    finally:
        sim.stop(5)
    assert stats is not None
    # a loaded 2-core machine may delay a few ticks past their period (timing targets: auvftc bench)
    assert stats["ticks"] > 200 and stats["missed_deadlines"] <= 0.02 * stats["ticks"]
    assert stats["pose"]["accepted"] >= stats["ticks"] - 1
    assert stats["rates_hz"]["LOCAL_POSITION_NED"] == pytest.approx(50, rel=0.05)
    log = Path(stats["log"])
    with log.open("rb") as f:  # the indexed reader needs the summary written by finish()
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        out_frames = [m for _, ch, m in reader.iter_messages(topics=["/mavlink/out"])]
    msgs = [decode(base64.b64decode(json.loads(m.data)["data"]))[0] for m in out_frames]
    manual = [m for m in msgs if m.get_type() == "MANUAL_CONTROL"]
    assert len(manual) >= stats["ticks"] and (manual[-1].x, manual[-1].y, manual[-1].r) == (0, 0, 0)
    assert {m.get_type() for m in msgs} >= {"HEARTBEAT", "COMMAND_LONG", "MANUAL_CONTROL", "STATUSTEXT"}
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 255, 191)
    scan = logread.scan(log)
    last_2s = metrics.summarize(scan, steady_from_s=metrics.summarize(scan)["duration_s"] - 2.0)
    assert last_2s["rmse_steady"] is not None and max(last_2s["rmse_steady"].values()) < 0.05
    rs = runseries.run_series(logread.scan(log))
    assert np.max(np.abs(rs.e[-50:, :2])) < 0.05  # tracking the circle after the transient
    assert rs.nu_true is not None and np.isfinite(rs.nu_true[-1]).all()  # /truth recorded


def test_no_vehicle_is_a_one_line_error(tmp_path):
    cfg = write_config(tmp_path, link={"heartbeat_wait_s": 1.0})
    run = start_run(cfg, free_udp_port())
    rc, _ = run.wait(20)
    assert rc == 1
    lines = [line for line in run.stderr_text().splitlines() if line.strip()]
    assert lines[-1].startswith("auvftc run: no HEARTBEAT from vehicle 1/1 on udpout:127.0.0.1:")


def test_no_vehicle_ends_a_short_run_within_about_its_duration(tmp_path):
    """``--duration 1`` and nobody there: the run waits for a HEARTBEAT about that long (at
    least two of the vehicle's 1 Hz ones), not the 30 s of ``link.heartbeat_wait_s``."""
    cfg = write_config(tmp_path, link={"heartbeat_wait_s": 30.0})
    t0 = time.monotonic()
    run = start_run(cfg, free_udp_port(), "--duration", "1")
    rc, _ = run.wait(40)
    took = time.monotonic() - t0
    assert rc == 1
    assert run.stderr_text().strip().splitlines()[-1].endswith(" within 2 s"), run.stderr_text()
    assert took < 10, took  # 2 s of waiting plus the interpreter's start-up on a loaded machine


# ---------------------------------------------------------------------- relay scenarios
POSE = {"LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT"}


class Relay(UdpRelay):
    """UDP relay service <-> plant that can drop frames by type and inject foreign frames."""

    def __init__(self, sim_port: int):
        super().__init__(sim_port)
        self.drop: set[str] = set()
        self.dropped = 0
        self.setpoints: list[tuple[int, object]] = []  # (monotonic ns, MANUAL_CONTROL)
        self.first_setpoint_ns: int | None = None
        self.foreign = [
            mavlink.MAVLink(None, 42, 1), mavlink.MAVLink(None, 1, 2), mavlink.MAVLink(None, 42, 190)]

    def from_service(self, data: bytes) -> bool:
        for m in decode(data):
            if m.get_type() == "MANUAL_CONTROL":
                now = time.monotonic_ns()
                self.first_setpoint_ns = self.first_setpoint_ns or now
                self.setpoints.append((now, m))
        return True

    def to_service(self, data: bytes) -> bool | bytes:
        msgs = decode(data)
        keep = [m for m in msgs if m.get_type() not in self.drop]
        if len(keep) == len(msgs):
            return True
        self.dropped += len(msgs) - len(keep)
        return b"".join(m.get_msgbuf() for m in keep)

    def inject_foreign(self) -> None:
        """Traffic the service must ignore: another system, another component, a second pilot."""
        if self.service is None:
            return
        other, camera, gcs = self.foreign
        frames = [
            mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, 3, 0, 0, 0, 3).pack(other),
            mavlink.MAVLink_local_position_ned_message(0, 900.0, 900.0, 0, 0, 0, 0).pack(other),
            mavlink.MAVLink_attitude_message(0, 0, 0, 3.0, 0, 0, 0).pack(camera),
            mavlink.MAVLink_manual_control_message(1, 1000, 0, 500, 0, 0).pack(gcs),
        ]
        for f in frames:
            self.inject(f)


@pytest.fixture(scope="module")
def relay_run(tmp_path_factory):
    """One realtime run: pose dropout of 1 s at +2 s, heartbeat loss of 4.5 s at +5 s."""
    tmp_path = tmp_path_factory.mktemp("relay")
    cfg = write_config(tmp_path, failsafe={"conflict_action": "report", "stop_action": "neutral"},
                       link={"heartbeat_timeout_s": 2.0, "heartbeat_grace_s": 0.0})  # the HEARTBEAT alone
    sim_port = free_udp_port()
    sim = start_sim(cfg, sim_port, "realtime")
    relay = Relay(sim_port)
    relay.start()
    marks: dict[str, int] = {}
    try:
        # 12.5 s: the heartbeat comes back at +9.5 s (harness clock) and the service must see it
        # before its run ends, with room for a late harness on a loaded machine
        run = start_run(cfg, relay.port, "--duration", "12.5")
        t0 = wait_until(lambda: relay.first_setpoint_ns, 20, what="the service's first setpoint")
        schedule = [(2.0, "pose_off", POSE), (3.0, "pose_on", set()), (5.0, "hb_off", {"HEARTBEAT"}),
                    (9.5, "hb_on", set())]
        for at, name, drop in schedule:
            while time.monotonic_ns() < t0 + at * S:
                relay.inject_foreign()
                time.sleep(0.05)
            relay.drop = drop
            marks[name] = time.monotonic_ns()
        rc, stats = run.wait(30)
        assert rc == 0, run.stderr_text()
    finally:
        relay.close()
        sim.stop(5)
    assert stats is not None
    scan = logread.scan(stats["log"])
    return stats, scan, marks, relay


def transitions(scan):
    """(service clock [ns], from, to, reason): log times are Unix time, the marks monotonic."""
    off = scan.control_offset_ns()
    return [(t - off, p["from"], p["to"], p["reason"]) for t, p in scan.payloads("/failsafe")]


def received(scan, name: str) -> np.ndarray:
    """Service clock [ns] of the vehicle's (1/1) frames of this type the service received (its
    /mavlink/in; the relay's foreign frames are there too)."""
    off = scan.control_offset_ns()
    return np.array([t - off for t, p in scan.payloads("/mavlink/in")
                     if p["name"] == name and (p["sysid"], p["compid"]) == (1, 1)], dtype=np.int64)


def ticks_between(scan, t0: int, t1: int) -> int:
    """Control ticks the service ran strictly between t0 and t1 (service clock)."""
    off = scan.control_offset_ns()
    return sum(1 for t, _ in scan.payloads("/loop") if t0 < t - off < t1)


def assert_held_and_back_on_time(scan, frames: np.ndarray, reason: str, timeout_s: float, window) -> tuple:
    """The hold for ``reason`` came at the first tick once the newest of ``frames`` was older than
    the timeout (never before), and tracking at the first tick after the frames came back: judged
    on the service's own clock (its log), not the harness's, so a loaded machine cannot move it."""
    tr = transitions(scan)
    hold = next(x for x in tr if reason in x[3])
    back = next(x for x in tr if x[0] > hold[0])
    assert back[2] == "tracking", tr
    last = int(frames[frames < hold[0]].max())
    first_back = int(frames[frames > hold[0]].min())
    assert window[0] < first_back and last < window[1]  # the silence is the relay's window
    assert hold[0] - last >= timeout_s * 0.99 * S, (hold[0] - last) / S
    assert ticks_between(scan, last + round(timeout_s * S), hold[0]) <= 1  # no tracking tick past it
    assert first_back <= back[0] and ticks_between(scan, first_back, back[0]) <= 1
    return hold, back


def test_pose_dropout_goes_neutral_within_one_timeout_and_recovers(relay_run):
    stats, scan, marks, relay = relay_run
    hold, back = assert_held_and_back_on_time(scan, received(scan, "LOCAL_POSITION_NED"), "pose_stale", 0.5,
                                              (marks["pose_off"], marks["pose_on"]))
    # what the service sent while holding (its log: send times on its clock) was neutral, and
    # it reached the wire (the relay); after the recovery it commands again
    off = scan.control_offset_ns()
    sent = [(t - off, decode(base64.b64decode(p["data"]))[0]) for t, p in scan.payloads("/mavlink/out")
            if p["name"] == "MANUAL_CONTROL"]
    neutral = [m for t, m in sent if hold[0] <= t < back[0]]
    assert neutral and all((m.x, m.y, m.r, m.z) == (0, 0, 0, 500) for m in neutral)
    assert any((m.x, m.y, m.r, m.z) == (0, 0, 0, 500) for t, m in relay.setpoints if hold[0] < t < back[0] + S)
    assert any(m.x != 0 or m.y != 0 for t, m in sent if t > back[0])


def test_heartbeat_loss_holds_and_recovers(relay_run):
    stats, scan, marks, relay = relay_run
    assert_held_and_back_on_time(scan, received(scan, "HEARTBEAT"), "heartbeat_lost", 2.0,
                                 (marks["hb_off"], marks["hb_on"]))
    assert stats["failsafe_state"] == "tracking"


def test_foreign_traffic_is_ignored_and_counted(relay_run):
    stats, scan, marks, relay = relay_run
    ignored = stats["link"]["ignored"]
    assert ignored["other_system"] >= 100 and ignored["other_component"] >= 30
    assert stats["conflicts"] >= 30
    pose = logread.series(scan, "/pose")
    assert np.max(np.abs(pose["x"])) < 100  # the 900 m fix of sysid 42 never reached the loop
    logs = [(p["code"], p["message"]) for _, p in scan.payloads("/log")]
    assert any(code == "command_conflict" and "42/190" in text for code, text in logs)


# ---------------------------------------------------------------------- transports
def _heartbeat_frame() -> bytes:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, 0, 0, 19, 0, 3).pack(
        mavlink.MAVLink(None, 1, 1))


async def _exchange(link: MavlinkLink, feed, read, connected=None) -> None:
    """Open the link, feed it a frame (plus a partial one), send one back and read it."""
    got: list = []
    link.handlers.append(lambda m, t: got.append(m))
    await link.open()
    if connected is not None:
        await connected()
    feed(_heartbeat_frame() + _heartbeat_frame()[:5])  # one frame and the start of the next
    for _ in range(100):
        if got:
            break
        await asyncio.sleep(0.01)
    assert [m.get_type() for m in got] == ["HEARTBEAT"]
    link.send(mavlink.MAVLink_manual_control_message(1, 1, 2, 500, 3, 0))
    msgs = decode(await read())
    assert msgs[0].get_type() == "MANUAL_CONTROL" and msgs[0].get_srcSystem() == 255
    link.close()


def _link(url: str) -> MavlinkLink:
    return MavlinkLink(url, source_system=255, source_component=191, vehicle_system=1,
                       vehicle_component=1, clock_ns=time.monotonic_ns)


def test_serial_link_over_a_pty():
    master, slave = os.openpty()
    try:
        async def read() -> bytes:
            await asyncio.sleep(0.05)
            return os.read(master, 4096)

        asyncio.run(_exchange(_link(f"{os.ttyname(slave)},57600"), lambda b: os.write(master, b), read))
    finally:
        os.close(master)
        os.close(slave)


def test_tcp_link():
    async def go():
        peer: dict = {}
        accepted = asyncio.Event()

        async def accept(reader, writer):
            peer.update(r=reader, w=writer)
            accepted.set()

        server = await asyncio.start_server(accept, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]

        async def read() -> bytes:
            return await asyncio.wait_for(peer["r"].read(4096), 2)

        await _exchange(_link(f"tcp:127.0.0.1:{port}"), lambda b: peer["w"].write(b), read, accepted.wait)
        peer["w"].close()
        server.close()

    asyncio.run(go())


# ---------------------------------------------------------------------- start-up commands
class AckDropper(UdpRelay):
    """service <-> relay <-> plant: every COMMAND_ACK of the mode and arm commands taken out of the
    plant's datagrams (the plant applies the commands; their answers are lost on the way)."""

    COMMANDS = (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)

    def __init__(self, plant_port: int):
        super().__init__(plant_port)
        self.dropped: list[int] = []  # the commands whose ACK was dropped

    def to_service(self, data: bytes) -> bool | bytes:
        msgs = decode(data)
        keep = [m for m in msgs if not (m.get_type() == "COMMAND_ACK" and m.command in self.COMMANDS)]
        self.dropped += [m.command for m in msgs if m not in keep]
        return True if len(keep) == len(msgs) else b"".join(m.get_msgbuf() for m in keep)


def test_a_lost_ack_of_an_applied_command_is_confirmed_by_the_heartbeat(tmp_path):
    """The plant puts itself in MANUAL and arms, but no COMMAND_ACK of either reaches the service: its
    HEARTBEAT (MANUAL, armed) is the confirmation, said so on stderr and /log, and the run tracks."""
    cfg = write_config(tmp_path, link={"command_tries": 5, "command_timeout_s": 1.0})
    sim_port = free_udp_port()
    sim = start_sim(cfg, sim_port, "realtime")
    relay = AckDropper(sim_port)
    relay.start()
    try:
        run = start_run(cfg, relay.port, "--duration", "2")
        rc, stats = run.wait(40)
    finally:
        relay.close()
        sim.stop(5)
    err = run.stderr_text()
    assert rc == 0, err
    for what in ("MANUAL mode", "arming"):
        assert f"{what}: attempt 1 confirmed by the vehicle's HEARTBEAT, no COMMAND_ACK received" in err, err
    assert "vehicle armed in MANUAL" in err and "no COMMAND_ACK for" not in err
    assert set(relay.dropped) == set(AckDropper.COMMANDS)  # the plant did answer: the relay took the answers
    lines = [p["message"] for _, p in logread.scan(stats["log"], topics={"/log"}).payloads("/log")]
    assert sum("confirmed by the vehicle's HEARTBEAT" in m for m in lines) == 2
    assert "tracking at 50 Hz" in err and stats["ticks"] > 0 and stats["failsafe_state"] == "tracking"


def test_startup_command_without_any_ack_names_the_command_and_the_tries(tmp_path):
    """A vehicle that beats but never answers COMMAND_LONG: one line, exit 1, 'no COMMAND_ACK'."""
    cfg = write_config(tmp_path, link={"set_manual_on_start": True, "command_tries": 2,
                                       "command_timeout_s": 0.2, "param_check_timeout_s": 0,
                                       "stream_rates": {"LOCAL_POSITION_NED": 0, "ATTITUDE": 0,
                                                        "GLOBAL_POSITION_INT": 0}})
    mute = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mute.bind(("127.0.0.1", 0))
    mute.settimeout(0.05)
    vehicle = mavlink.MAVLink(None, 1, 1)
    commands = []
    run = start_run(cfg, mute.getsockname()[1])
    try:
        deadline = time.monotonic() + 20
        peer = None
        while run.proc.poll() is None and time.monotonic() < deadline:
            try:
                data, peer = mute.recvfrom(65536)
                commands += [m.command for m in decode(data) if m.get_type() == "COMMAND_LONG"]
            except TimeoutError:
                pass
            if peer is not None:
                mute.sendto(mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_SUBMARINE, 0, 0, 0, 0, 3).pack(vehicle), peer)
        rc, _ = run.wait(10)
    finally:
        run.stop(5)
        mute.close()
    err = run.stderr_text()
    assert rc == 1, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines[-1] == ("auvftc run: MANUAL mode: no COMMAND_ACK for MAV_CMD_DO_SET_MODE after 2 tries "
                         "(0.2 s each)"), lines
    assert commands.count(mavlink.MAV_CMD_DO_SET_MODE) == 2, commands
