"""Fuzzing the decoder-facing code (issue 7) with hypothesis.

Bytes in -> ``MavlinkLink._on_bytes`` (pymavlink ``parse_buffer``, source filter, counters) ->
the service's pieces (``PoseDecoder``, ``VehicleMonitor``, ``FrameAnchor``, ``CommandAuthority``,
``RateMonitor``) exactly as a UDP datagram would arrive, only without the socket and without a
whole service. Properties:

- nothing raises, whatever the bytes (random, truncated, bad CRC, hostile field values);
- a pose that is accepted is finite, its yaw in (-pi, pi];
- every position message is either accepted or counted under exactly one reject reason;
- every frame decoded is counted and delivered or ignored by its source; undecodable input is
  counted (``bad_frame``, ``unknown_message``), never delivered;
- the vehicle monitor's state stays well-formed (flags, fix, origins) whatever it is fed.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import pytest
from helpers import plant_datagram
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc.service.io.mavlink_link import MavlinkLink
from auvftc.service.pose import GATE_REASONS, PoseDecoder

CONFIG = Path(__file__).resolve().parents[2] / "config"
FUZZ = settings(max_examples=int(os.environ.get("AUVFTC_FUZZ_EXAMPLES", "200")), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
VEHICLE = (1, 1)
POSITION_TYPES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")

floats32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
hostile_floats = st.one_of(floats32, st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38,
                                                      1e-45, 0.0, -0.0, math.pi, -math.pi, 2 * math.pi]))
int32 = st.integers(-(2**31), 2**31 - 1)
uint32 = st.integers(0, 2**32 - 1)
lat_e7 = st.one_of(int32, st.sampled_from([0, 900000000, 900000001, -900000001, 1800000001, -(2**31)]),
                   st.integers(473976000 - 1000, 473976000 + 1000))
lon_e7 = st.one_of(int32, st.sampled_from([0, 1800000000, 1800000001, -1800000001, 2**31 - 1]),
                   st.integers(85000000 - 1000, 85000000 + 1000))
hdg = st.one_of(st.integers(0, 65535), st.sampled_from([65535, 35999, 36000, 65534]))


class Capture:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


def pack(msg: mavlink.MAVLink_message, src: tuple[int, int] = VEHICLE) -> bytes:
    cap = Capture()
    mavlink.MAVLink(cap, *src).send(msg)
    return cap.frames[0]


@functools.cache
def vehicle_cfg(position_source: str = "global") -> config_mod.Config:
    """The default config for vehicle 1/1 (loaded once: the config is frozen)."""
    cfg = config_mod.load(CONFIG / "default.yaml")
    return config_mod.replace(cfg, **{"link.position_source": position_source, "link.vehicle_system": 1,
                                      "link.vehicle_component": 1})


def make_link(cfg: config_mod.Config, t: list[int]) -> tuple[MavlinkLink, list]:
    lc = cfg.link
    link = MavlinkLink("udpout:127.0.0.1:9", source_system=lc.source_system,
                       source_component=lc.source_component, vehicle_system=lc.vehicle_system,
                       vehicle_component=lc.vehicle_component, clock_ns=lambda: t[0])
    seen: list = []
    link.handlers.append(lambda m, t_ns: seen.append(m))
    return link, seen


def assert_pose_sane(dec: PoseDecoder) -> None:
    p = dec.latest
    if p is not None:
        assert math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(p.psi)
        assert -math.pi < p.psi <= math.pi


# ---------------------------------------------------------------------- strategies
@st.composite
def attitude(draw):
    return mavlink.MAVLink_attitude_message(draw(uint32), draw(hostile_floats), draw(hostile_floats),
                                            draw(hostile_floats), draw(hostile_floats),
                                            draw(hostile_floats), draw(hostile_floats))


@st.composite
def global_pos(draw):
    return mavlink.MAVLink_global_position_int_message(
        draw(uint32), draw(lat_e7), draw(lon_e7), draw(int32), draw(int32),
        draw(st.integers(-32768, 32767)), draw(st.integers(-32768, 32767)),
        draw(st.integers(-32768, 32767)), draw(hdg))


@st.composite
def local_pos(draw):
    return mavlink.MAVLink_local_position_ned_message(draw(uint32), *(draw(hostile_floats) for _ in range(6)))


vehicle_msgs = st.one_of(attitude(), global_pos(), local_pos())


# ---------------------------------------------------------------------- bytes level
def assert_accounted(link: MavlinkLink, seen: list) -> None:
    """Every frame decoded is counted, and is either delivered (from the vehicle) or ignored
    under the one reason that says whose it was."""
    foreign = sum(link.ignored[r] for r in ("own_echo", "other_system", "other_component"))
    assert link.frames_in == len(seen) + foreign
    for m in seen:
        assert (m.get_srcSystem(), m.get_srcComponent()) == VEHICLE


any_frame = st.builds(pack, vehicle_msgs, st.sampled_from([VEHICLE, (1, 2), (7, 1), (255, 190)]))


@FUZZ
@given(parts=st.lists(st.one_of(st.binary(max_size=80), any_frame), min_size=1, max_size=8))
def test_random_bytes_never_raise_and_are_counted(parts: list[bytes]) -> None:
    """Junk with whole frames (the vehicle's and strangers') between it: nothing raises, every
    decoded frame is accounted for, and a datagram never vanishes uncounted."""
    data = b"".join(parts)
    link, seen = make_link(vehicle_cfg(), [0])
    link._on_bytes(data, True)
    assert_accounted(link, seen)
    if data:  # delivered, ignored by source, or counted as bad
        assert link.frames_in + link.ignored["bad_frame"] + link.ignored["unknown_message"] >= 1
    link._on_bytes(data, False)  # the stream (tcp/serial) parser too
    assert_accounted(link, seen)


@FUZZ
@given(msg=vehicle_msgs, cut=st.integers(1, 60))
def test_truncated_frames_are_counted_not_delivered(msg, cut: int) -> None:
    frame = pack(msg)
    short = frame[: max(0, len(frame) - cut)]
    link, seen = make_link(vehicle_cfg(), [0])
    link._on_bytes(short, True)
    assert seen == []
    if short:
        assert link.ignored["bad_frame"] >= 1 or short[0] not in (0xFD, 0xFE)


@FUZZ
@given(msg=vehicle_msgs, pos=st.integers(0, 400), xor=st.integers(1, 255))
def test_corrupted_frames_never_delivered_with_wrong_content(msg, pos: int, xor: int) -> None:
    """One corrupted byte anywhere: the CRC covers every byte but the magic (and a frame with a
    corrupted magic is no frame), so nothing of the frame is delivered, whatever message type the
    corruption leaves, and it is counted: as a bad frame, or as an unknown message when the
    message id became one outside the dialect (a CRC-16 collision aside: a changed length byte
    makes the parser check other bytes, which match with probability 2^-16)."""
    frame = bytearray(pack(msg))
    i = pos % len(frame)
    frame[i] ^= xor
    link, seen = make_link(vehicle_cfg(), [0])
    link._on_bytes(bytes(frame), True)
    assert [m.to_dict() for m in seen] == []  # what got through, if anything
    assert link.frames_in == 0 and link.ignored["bad_frame"] + link.ignored["unknown_message"] >= 1


@FUZZ
@given(msg=vehicle_msgs)
def test_bad_crc_is_counted(msg) -> None:
    frame = bytearray(pack(msg))
    frame[-1] ^= 0xFF  # last CRC byte (unsigned frame)
    link, seen = make_link(vehicle_cfg(), [0])
    link._on_bytes(bytes(frame), True)
    assert seen == [] and link.ignored["bad_frame"] == 1


def test_several_frames_in_one_datagram_one_bad() -> None:
    """A bad frame in the middle of a datagram must not hide the good ones after it."""
    good = pack(mavlink.MAVLink_attitude_message(1, 0, 0, 0.5, 0, 0, 0))
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    link, seen = make_link(vehicle_cfg(), [0])
    link._on_bytes(good + bytes(bad) + good, True)
    assert len(seen) == 2 and link.ignored["bad_frame"] == 1


# ---------------------------------------------------------------------- pose decoding
@FUZZ
@given(msgs=st.lists(vehicle_msgs, min_size=1, max_size=30), source=st.sampled_from(["global", "local"]),
       dts=st.lists(st.integers(0, 2_000_000_000), min_size=30, max_size=30))
def test_hostile_fields_never_give_a_bad_pose(msgs, source: str, dts: list[int]) -> None:
    cfg = vehicle_cfg(source)
    t = [10**12]
    link, _ = make_link(cfg, t)
    dec = PoseDecoder(cfg)
    link.handlers.append(lambda m, t_ns: dec.on_message(m, t_ns))
    for msg, dt in zip(msgs, dts):
        t[0] += dt
        before = dec.accepted + sum(dec.rejects.values())
        link._on_bytes(pack(msg), True)
        after = dec.accepted + sum(dec.rejects.values())
        kind = msg.get_type()
        if (kind, source) in (("GLOBAL_POSITION_INT", "global"), ("LOCAL_POSITION_NED", "local")):
            assert after == before + 1, "a position message must be accepted or rejected by one reason"
        assert_pose_sane(dec)
    assert set(dec.rejects) <= {"non_finite", "no_fix", "bad_latlon", "no_yaw", "stale", "jump", "speed",
                                "innovation", "yaw_innovation", "frozen"}


def test_specific_hostile_values_rejected_by_reason() -> None:
    cfg = vehicle_cfg("global")
    dec = PoseDecoder(cfg)
    t = 10**12
    on = dec.on_message
    on(mavlink.MAVLink_attitude_message(1, 0, 0, math.nan, 0, 0, 0), t)
    on(mavlink.MAVLink_attitude_message(1, 0, 0, math.inf, 0, 0, 0), t)
    assert dec.rejects["non_finite"] == 2
    on(mavlink.MAVLink_global_position_int_message(1, 0, 0, 0, 0, 0, 0, 0, 65535), t)
    assert dec.rejects["no_fix"] == 1
    on(mavlink.MAVLink_global_position_int_message(1, 900000001, 0, 0, 0, 0, 0, 0, 0), t)
    on(mavlink.MAVLink_global_position_int_message(1, 0, -1800000001, 0, 0, 0, 0, 0, 0), t)
    assert dec.rejects["bad_latlon"] == 2
    on(mavlink.MAVLink_global_position_int_message(1, 473976000, 85000000, 0, 0, 0, 0, 0, 65535), t)
    assert dec.rejects["no_yaw"] == 1 and dec.latest is None  # hdg unknown and no ATTITUDE
    assert on(mavlink.MAVLink_global_position_int_message(2, 473976000, 85000000, 0, 0, 0, 0, 0, 9000), t)
    assert dec.latest.psi == pytest.approx(math.pi / 2)
    on(mavlink.MAVLink_global_position_int_message(2, 473976000, 85000000, 0, 0, 0, 0, 0, 9000), t + 10**7)
    assert dec.rejects["stale"] == 1  # duplicate time_boot_ms
    on(mavlink.MAVLink_global_position_int_message(3, 473986000, 85000000, 0, 0, 0, 0, 0, 9000), t + 2 * 10**7)
    assert dec.rejects["jump"] == 1  # ~111 m in 1 ms
    on(mavlink.MAVLink_attitude_message(5, 0, 0, 4 * math.pi + 0.1, 0, 0, 0), t + 3 * 10**7)
    assert dec.latest.psi == pytest.approx(0.1)  # yaw jump by 2*pi multiples: wrapped
    local = PoseDecoder(vehicle_cfg("local"))
    local.on_message(mavlink.MAVLink_attitude_message(1, 0, 0, 0.0, 0, 0, 0), t)
    local.on_message(mavlink.MAVLink_local_position_ned_message(1, math.nan, 0, 0, 0, 0, 0), t)
    local.on_message(mavlink.MAVLink_local_position_ned_message(2, 0, math.inf, 0, 0, 0, 0), t)
    assert local.rejects["non_finite"] == 2 and local.latest is None


# ---------------------------------------------------------------------- the service's pieces
class Pieces:
    """The service's input pieces wired as ``auvftc run`` wires them, minus sockets and files."""

    def __init__(self, cfg: config_mod.Config):
        from auvftc.service.authority import CommandAuthority
        from auvftc.service.origin import FrameAnchor
        from auvftc.service.rates import RateMonitor, requested_rates
        from auvftc.service.supervision import RESET, VehicleMonitor

        self.reset_kind = RESET
        self.t = [10**12]
        self.wall = 0.0
        self.link, _ = make_link(cfg, self.t)
        self.pose = PoseDecoder(cfg)
        self.monitor = VehicleMonitor()
        self.monitor.mark_started()
        self.anchor = FrameAnchor(cfg.link.origin_reset_action)
        self.authority = CommandAuthority(cfg.link.vehicle_system, "stop")
        self.rates = RateMonitor(requested_rates(config_mod.to_dict(cfg.link.stream_rates)))
        self.notes: list = []
        self.link.handlers.append(self.on_vehicle)
        self.link.on_foreign = self.on_foreign

    def on_vehicle(self, m, t_ns: int) -> None:
        self.rates.count(m.get_msgId())
        self.notes += self.monitor.on_message(m, self.wall)
        for note in self.notes:
            if note.kind == self.reset_kind:
                self.anchor.on_reset(note.text, self.pose.latest)
        before = dict(self.pose.rejects)
        sample = self.pose.on_message(m, t_ns)
        if m.get_type() in POSITION_TYPES:
            reason = next((r for r, n in self.pose.rejects.items() if n != before.get(r, 0)), None)
            if sample is None and self.anchor.state != "ok" and reason in GATE_REASONS:
                self.pose.reanchor()  # as the service: a pending re-anchor takes the position as it is
            if sample is not None:
                self.anchor.on_fix(sample, self.monitor.position_ok)

    def on_foreign(self, m) -> None:
        if m.get_type() == "MANUAL_CONTROL":
            self.authority.on_manual_control(m.get_srcSystem(), m.get_srcComponent(), m.target, self.wall)


service_msgs = st.one_of(
    vehicle_msgs,
    st.builds(mavlink.MAVLink_heartbeat_message, st.integers(0, 255), st.integers(0, 255),
              st.integers(0, 255), uint32, st.integers(0, 255), st.integers(0, 255)),
    st.builds(mavlink.MAVLink_system_time_message, st.integers(0, 2**64 - 1), uint32),
    st.builds(mavlink.MAVLink_statustext_message, st.integers(0, 255), st.binary(max_size=50)),
    st.builds(mavlink.MAVLink_debug_float_array_message, st.integers(0, 2**64 - 1),
              st.sampled_from([b"SIM_STATE", b"\xff\xfe", b""]), st.integers(0, 65535),
              st.lists(floats32, min_size=58, max_size=58)),
    st.builds(mavlink.MAVLink_manual_control_message, st.integers(0, 255), *[st.integers(-32768, 32767)] * 4,
              st.integers(0, 65535)),
    st.builds(mavlink.MAVLink_command_ack_message, st.integers(0, 65535), st.integers(0, 255)),
    st.builds(mavlink.MAVLink_ekf_status_report_message, st.integers(0, 65535), *[hostile_floats] * 5),
    st.builds(mavlink.MAVLink_gps_raw_int_message, st.integers(0, 2**64 - 1), st.integers(0, 255), lat_e7,
              lon_e7, int32, *[st.integers(0, 65535)] * 4, st.integers(0, 255)),
    st.builds(mavlink.MAVLink_gps_global_origin_message, lat_e7, lon_e7, int32),
    st.builds(mavlink.MAVLink_home_position_message, lat_e7, lon_e7, int32, *[hostile_floats] * 3,
              st.lists(hostile_floats, min_size=4, max_size=4), *[hostile_floats] * 3),
)


@FUZZ
@given(msgs=st.lists(st.tuples(service_msgs, st.sampled_from([VEHICLE, (1, 2), (7, 1), (255, 191)]),
                               st.integers(0, 200_000_000)), min_size=1, max_size=20))
def test_service_pieces_survive_hostile_vehicle_traffic(msgs) -> None:
    """Everything a datagram can carry, from the vehicle or from strangers, through the
    service's own pieces (pose, vehicle monitor, frame anchor, command authority, rates)."""
    p = Pieces(vehicle_cfg("global"))
    for m, src, dt in msgs:
        p.t[0] += dt
        p.wall += dt / 1e9
        before = p.link.frames_in
        p.link._on_bytes(pack(m, src), True)
        assert p.link.frames_in - before == 1
        assert_pose_sane(p.pose)
        seen = p.anchor.pose(p.pose.latest)
        assert seen is None or (math.isfinite(seen.x) and math.isfinite(seen.y))
    r = p.monitor.readiness
    assert r.ekf_flags is None or 0 <= r.ekf_flags <= 65535
    assert r.gps_fix is None or 0 <= r.gps_fix <= 255
    assert all(isinstance(text, str) for text in p.monitor.missing())
    assert all(n.kind in ("vehicle_reboot", "statustext", "origin_reset", "clock_step") and isinstance(n.text, str)
               for n in p.notes)
    assert p.anchor.state in ("ok", "hold", "stopped")
    assert p.authority.conflicts <= sum(m.get_type() == "MANUAL_CONTROL" for m, _, _ in msgs)


# ---------------------------------------------------------------------- the SITL plant's handler
@pytest.fixture
def bridge():
    from auvftc.sim_bridge.bridge import SimBridge

    return SimBridge(config_mod.load(CONFIG / "sim.yaml"))


command_params = st.lists(hostile_floats, min_size=7, max_size=7)
plant_msgs = st.one_of(
    st.builds(lambda cmd, p: mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p),
              st.sampled_from([400, 176, 511, 512, 520, 0, 65535]), command_params),
    st.builds(lambda cmd, p, x, y: mavlink.MAVLink_command_int_message(1, 1, 0, cmd, 0, 0, *p[:4], x, y, p[4]),
              st.sampled_from([400, 176, 511, 512]), command_params, int32, int32),
    st.builds(mavlink.MAVLink_set_mode_message, st.integers(0, 255), st.integers(0, 255), uint32),
    st.builds(mavlink.MAVLink_manual_control_message, st.integers(0, 255), *[st.integers(-32768, 32767)] * 4,
              st.integers(0, 65535)),
)


COMMANDS = {mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL}  # the ones the plant implements


@FUZZ
@given(msgs=st.lists(plant_msgs, min_size=1, max_size=10), junk=st.binary(max_size=64))
def test_plant_handler_survives_hostile_commands(bridge, msgs, junk: bytes) -> None:
    """The plant's datagram handler with hostile commands (NaN/inf params, unknown ids) and
    junk: every frame of the datagram is handled (an exception in ``datagram_received`` would
    lose the rest of it) and every command answered, in order, with a COMMAND_ACK for it:
    DENIED for a non-finite parameter, UNSUPPORTED for one the plant does not implement; a
    SET_MODE to us is answered as command 11 (as ArduPilot does)."""
    data = b"".join(pack(m, (255, 191)) for m in msgs) + junk
    frames_before = bridge.endpoint.frames_in
    replies = plant_datagram(bridge, data)
    assert bridge.endpoint.frames_in - frames_before == len(msgs)
    expected = []
    for m in msgs:
        if m.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            params = [m.param1, m.param2, m.param3, m.param4, getattr(m, "param5", 0.0), getattr(m, "param6", 0.0),
                      getattr(m, "param7", getattr(m, "z", 0.0))]
            result = (mavlink.MAV_RESULT_DENIED if not all(map(math.isfinite, params)) else
                      None if m.command in COMMANDS else mavlink.MAV_RESULT_UNSUPPORTED)
            expected.append((m.command, result))
        elif m.get_type() == "SET_MODE" and m.target_system == bridge.cfg.sim.system_id:
            expected.append((mavlink.MAVLINK_MSG_ID_SET_MODE, None))
    acks = [(a.command, a.result) for a in replies if a.get_type() == "COMMAND_ACK"]
    assert [c for c, _ in acks] == [c for c, _ in expected]
    assert [r for (_, r), (_, want) in zip(acks, expected) if want is not None] == [
        want for _, want in expected if want is not None]
    assert all(a.target_system == 255 and a.target_component == 191 for a in replies
               if a.get_type() == "COMMAND_ACK")
