"""MAVLink 2 signing: key file checks, persisted timestamp, rejects by reason.

Every frame here is a real pymavlink frame, packed by one ``MAVLink`` object and parsed by
another with ``parse_buffer`` (robust parsing, as the service and the plant do).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.errors import CommandError
from auvftc.service.io import signing as sg

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
T0 = 1_700_000_000.0  # a fixed Unix time for the wall clock


class Capture:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


def sender(key: bytes | None, sysid: int = 255, compid: int = 191, **kw) -> tuple[mavlink.MAVLink, Capture]:
    cap = Capture()
    mav = mavlink.MAVLink(cap, sysid, compid)
    if key is not None:
        sg.setup_signing(mav, key, **kw)
    return mav, cap


def manual(mav: mavlink.MAVLink, x: int = 100) -> None:
    mav.manual_control_send(1, x, 0, 500, 0, 0)


def receiver(signing: sg.Signing) -> mavlink.MAVLink:
    rx = mavlink.MAVLink(None, 1, 1)
    rx.robust_parsing = True
    return signing.attach(rx)


def parse(rx: mavlink.MAVLink, frame: bytes) -> list:
    return [m for m in (rx.parse_buffer(frame) or []) if m.get_type() != "BAD_DATA"]


def write_key(path: Path, data: bytes = KEY, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


# ---------------------------------------------------------------------- key file
def test_key_file_ok_raw_and_hex(tmp_path: Path) -> None:
    assert sg.load_key(write_key(tmp_path / "k")) == KEY
    assert sg.load_key(write_key(tmp_path / "h", (KEY.hex() + "\n").encode())) == KEY


@pytest.mark.parametrize("mode, words", [(0o640, "group"), (0o604, "others"), (0o666, "group and others"),
                                         (0o620, "group")])
def test_key_file_too_open_is_refused(tmp_path: Path, mode: int, words: str) -> None:
    path = write_key(tmp_path / "k", mode=mode)
    with pytest.raises(sg.SigningError) as exc:
        sg.load_key(path)
    msg = str(exc.value)
    assert "\n" not in msg and f"{mode:04o}" in msg and f"({words} can" in msg and "chmod 600" in msg


@pytest.mark.parametrize("data, expect", [(b"", "got 0 bytes"), (KEY[:31], "got 31 bytes"),
                                          (KEY + b"\n", "got 33 bytes"), (b"zz" * 32, "got 64 bytes"),
                                          (bytes(32), "all zero")])
def test_key_file_wrong_content(tmp_path: Path, data: bytes, expect: str) -> None:
    with pytest.raises(sg.SigningError, match=expect):
        sg.load_key(write_key(tmp_path / "k", data))


def test_key_file_missing_or_directory(tmp_path: Path) -> None:
    with pytest.raises(sg.SigningError, match="no such file"):
        sg.load_key(tmp_path / "absent")
    d = tmp_path / "dir"
    d.mkdir(mode=0o700)
    with pytest.raises(sg.SigningError, match="not a regular file"):
        sg.load_key(d)
    assert issubclass(sg.SigningError, CommandError)  # the CLI prints it as one line, exit 2


def test_generate_key(tmp_path: Path) -> None:
    key = sg.generate_key(tmp_path / "new")
    assert len(key) == 32 and sg.load_key(tmp_path / "new") == key
    assert (tmp_path / "new").stat().st_mode & 0o777 == 0o600
    with pytest.raises(sg.SigningError, match="cannot create"):
        sg.generate_key(tmp_path / "new")  # never overwrites


def test_cli_reports_bad_key_in_one_line(tmp_path: Path) -> None:
    """The message reaches the user through CommandError (auvftc.cli prints it)."""
    from auvftc import cli

    path = write_key(tmp_path / "k", mode=0o644)
    try:
        sg.open_signing(path)
    except CommandError as exc:
        assert exc.exit_code == 2 and "too open" in str(exc)
    else:
        pytest.fail("no error")
    assert cli  # imported fine


# ---------------------------------------------------------------------- frames
def test_signed_frame_accepted_and_signed_on_wire() -> None:
    tx, cap = sender(KEY, initial_timestamp=1000)
    manual(tx)
    frame = cap.frames[0]
    assert frame[0] == 0xFD and frame[2] & mavlink.MAVLINK_IFLAG_SIGNED and len(frame) == 10 + frame[1] + 2 + 13
    rx = sg.Signing(KEY, wall=lambda: T0, initial_timestamp=500)
    msgs = parse(receiver(rx), frame)
    assert [m.get_type() for m in msgs] == ["MANUAL_CONTROL"] and msgs[0].x == 100
    assert rx.accepted == 1 and sum(rx.rejects.values()) == 0


def test_unsigned_rejected_and_counted() -> None:
    tx, cap = sender(None)
    for i in range(3):
        manual(tx, i)
    rx = sg.Signing(KEY, wall=lambda: T0)
    mav = receiver(rx)
    for f in cap.frames:
        assert parse(mav, f) == []
    assert rx.rejects["unsigned"] == 3 and rx.accepted == 0


def test_unsigned_allowed_when_configured() -> None:
    tx, cap = sender(None)
    manual(tx)
    heartbeat_only = sg.Signing(KEY, allow_unsigned=lambda _mav, msg_id: msg_id == 0)
    assert parse(receiver(heartbeat_only), cap.frames[0]) == []  # MANUAL_CONTROL is not id 0
    assert heartbeat_only.rejects["unsigned"] == 1
    allow = sg.Signing(KEY, allow_unsigned=True)
    assert len(parse(receiver(allow), cap.frames[0])) == 1 and allow.accepted_unsigned == 1


def test_wrong_key_rejected_even_if_unsigned_allowed() -> None:
    tx, cap = sender(OTHER_KEY, initial_timestamp=sg.wall_timestamp(T0))
    manual(tx)
    rx = sg.Signing(KEY, wall=lambda: T0, allow_unsigned=True)
    assert parse(receiver(rx), cap.frames[0]) == []
    assert rx.rejects["bad_signature"] == 1 and rx.accepted_unsigned == 0


def test_tampered_payload_rejected() -> None:
    tx, cap = sender(KEY, initial_timestamp=sg.wall_timestamp(T0))
    manual(tx, 100)
    frame = bytearray(cap.frames[0])
    frame[10] ^= 0x01  # payload byte: x changes; fix the CRC so only the signature can catch it
    crc = mavlink.x25crc(frame[1:10 + frame[1]])
    crc.accumulate(bytes([mavlink.MAVLink_manual_control_message.crc_extra]))
    frame[10 + frame[1]:12 + frame[1]] = crc.crc.to_bytes(2, "little")
    rx = sg.Signing(KEY, wall=lambda: T0)
    assert parse(receiver(rx), bytes(frame)) == []
    assert rx.rejects["bad_signature"] == 1


def test_replayed_frame_rejected() -> None:
    tx, cap = sender(KEY, initial_timestamp=sg.wall_timestamp(T0))
    for i in range(3):
        manual(tx, i)
    rx = sg.Signing(KEY, wall=lambda: T0)
    mav = receiver(rx)
    assert [len(parse(mav, f)) for f in cap.frames] == [1, 1, 1]
    assert parse(mav, cap.frames[0]) == [] and parse(mav, cap.frames[2]) == []  # old and equal timestamps
    assert rx.rejects["replay"] == 2 and rx.accepted == 3


def test_old_capture_from_new_stream_rejected() -> None:
    """A capture more than a minute older than the receiver's clock (e.g. replayed after the
    receiver restarted, so its stream table is empty) is rejected."""
    tx, cap = sender(KEY, initial_timestamp=sg.wall_timestamp(T0 - 120))
    manual(tx)
    rx = sg.Signing(KEY, wall=lambda: T0)
    assert parse(receiver(rx), cap.frames[0]) == []
    assert rx.rejects["replay"] == 1
    fresh = sg.Signing(KEY, wall=lambda: T0 - 90)  # within a minute: accepted
    assert len(parse(receiver(fresh), cap.frames[0])) == 1


def test_forged_future_timestamp_does_not_lock_out_the_sender() -> None:
    """pymavlink's own check stores a frame's timestamp before checking the signature, so a
    forged frame with a huge timestamp blocks the genuine stream; ours does not."""
    ts = sg.wall_timestamp(T0)
    good, good_cap = sender(KEY, initial_timestamp=ts)
    evil, evil_cap = sender(OTHER_KEY, initial_timestamp=2**47)  # same link id/sysid/compid
    manual(evil, 1000)
    manual(good, 1)
    ours = sg.Signing(KEY, wall=lambda: T0)
    mav = receiver(ours)
    assert parse(mav, evil_cap.frames[0]) == []
    assert len(parse(mav, good_cap.frames[0])) == 1
    assert ours.rejects["bad_signature"] == 1 and ours.accepted == 1
    # the stock pymavlink check on the same frames (documents the upstream weakness)
    stock = mavlink.MAVLink(None, 1, 1)
    stock.robust_parsing = True
    stock.signing.secret_key = KEY
    stock.signing.timestamp = ts
    assert parse(stock, evil_cap.frames[0]) == []
    assert parse(stock, good_cap.frames[0]) == []  # locked out upstream


def test_shared_state_across_per_datagram_parsers() -> None:
    """The link parses each datagram with a fresh MAVLink: replay protection must survive."""
    tx, cap = sender(KEY, initial_timestamp=sg.wall_timestamp(T0))
    manual(tx)
    rx = sg.Signing(KEY, wall=lambda: T0)
    assert len(parse(receiver(rx), cap.frames[0])) == 1
    assert parse(receiver(rx), cap.frames[0]) == []
    assert rx.rejects["replay"] == 1


def test_two_way_link_and_timestamp_follows_peer() -> None:
    a_tx, a_cap = sender(KEY, sysid=255, initial_timestamp=sg.wall_timestamp(T0) + 5000)
    b = sg.Signing(KEY, wall=lambda: T0)
    b_cap = Capture()
    b_tx = b.attach(mavlink.MAVLink(b_cap, 1, 1))
    manual(a_tx)
    assert len(parse(receiver(b), a_cap.frames[0])) == 1
    assert b.timestamp >= sg.wall_timestamp(T0) + 5000  # never behind what it has seen
    b_tx.heartbeat_send(12, 0, 0, 0, 0)
    a = sg.Signing(KEY, wall=lambda: T0)
    assert [m.get_type() for m in parse(receiver(a), b_cap.frames[0])] == ["HEARTBEAT"]


# ---------------------------------------------------------------------- timestamps
def test_refresh_keeps_timestamp_on_wall_clock() -> None:
    """pymavlink adds 1 per frame only: without refresh a long run falls behind real time
    and a receiver that restarts rejects the stream as too old."""
    now = [T0]
    s = sg.Signing(KEY, wall=lambda: now[0])
    cap = Capture()
    tx = s.attach(mavlink.MAVLink(cap, 255, 191))
    now[0] += 600  # ten minutes pass
    manual(tx)
    late = sg.Signing(KEY, wall=lambda: now[0])  # receiver (re)started now
    assert parse(receiver(late), cap.frames[-1]) == [] and late.rejects["replay"] == 1
    s.refresh()
    manual(tx)
    late2 = sg.Signing(KEY, wall=lambda: now[0])
    assert len(parse(receiver(late2), cap.frames[-1])) == 1


def test_timestamp_persisted_and_never_reused(tmp_path: Path) -> None:
    """A board without a real-time clock (wall = 1970) still never reuses a timestamp, even
    after a crash (no close()): the reservation is on disk before it is used."""
    key = write_key(tmp_path / "k")
    store = sg.TimestampStore(sg.state_path(key))
    s1 = sg.Signing(KEY, wall=lambda: 0.0, store=store)
    assert s1.timestamp == 0
    cap = Capture()
    tx = s1.attach(mavlink.MAVLink(cap, 255, 191))
    for _ in range(50):
        manual(tx)
        s1.refresh()
    used = s1.timestamp
    assert (tmp_path / "k.timestamp").stat().st_mode & 0o777 == 0o600
    s2 = sg.Signing(KEY, wall=lambda: 0.0, store=store)  # "crash": s1 never closed
    assert s2.timestamp > used
    s2.close()
    s3 = sg.Signing(KEY, wall=lambda: 0.0, store=store)
    assert s3.timestamp > s2.timestamp


def test_reservation_is_renewed_before_it_is_reached(tmp_path: Path) -> None:
    store = sg.TimestampStore(tmp_path / "state")
    now = [T0]
    s = sg.Signing(KEY, wall=lambda: now[0], store=store)
    for _ in range(10):
        now[0] += 45.0
        s.refresh()
        assert store.load() > s.timestamp


def test_state_dir_and_errors(tmp_path: Path) -> None:
    key = write_key(tmp_path / "k")
    sdir = tmp_path / "state"
    sdir.mkdir()
    s = sg.open_signing(key, state_dir=sdir)
    assert (sdir / "k.timestamp").exists() and s.timestamp > 0
    (sdir / "k.timestamp").write_text("garbage")
    with pytest.raises(sg.SigningError, match="not a timestamp file"):
        sg.open_signing(key, state_dir=sdir)
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(sg.SigningError, match="cannot write"):
            sg.open_signing(key, state_dir=ro)
    assert sg.open_signing(key, state_dir=tmp_path / "missing", persist=False).store is None


def test_refresh_survives_state_file_failure(tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root can write anywhere")
    d = tmp_path / "d"
    d.mkdir()
    now = [T0]
    s = sg.Signing(KEY, wall=lambda: now[0], store=sg.TimestampStore(d / "ts"))
    d.chmod(0o500)
    try:
        now[0] += 100
        s.refresh()  # does not raise
        assert s.save_errors >= 1 and s.timestamp >= sg.wall_timestamp(now[0])
    finally:
        d.chmod(0o700)
