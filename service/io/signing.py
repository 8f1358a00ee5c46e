"""MAVLink 2 message signing (docs/mavlink.md): key file, persisted timestamp, counted rejects.

pymavlink implements signing in ``MAVLink.decode``/``check_signature`` with a shared
``MAVLinkSigning`` state; this module wraps it so that both ends (the service's
``mavlink_link`` and the SITL plant's ``bridge``) use it the same way::

    signing = open_signing(key_file, state_dir=None)      # SigningError: one-line reason
    signing.attach(mav)                                    # tx MAVLink: signs what it sends
    ...
    rx = mavlink.MAVLink(None, sysid, compid)              # a per-datagram parser
    signing.attach(rx)                                     # same state, same checks
    ...
    signing.refresh()                                      # about once a second
    signing.close()                                        # persist the timestamp
    signing.stats()                                        # counters by reason

Key file: exactly 32 raw bytes (or 64 hex digits and an optional newline), a regular file
that neither group nor others may read or write (``chmod 600``), else :class:`SigningError`.

Timestamps (MAVLink 2: 10 µs units since 2015-01-01 UTC, must never go backwards for one
link): the outgoing timestamp starts at ``max(wall clock, persisted reservation)``, is moved
forward to the wall clock by :meth:`Signing.refresh` (pymavlink only adds 1 per frame, so
without this a long run falls minutes behind real time and a receiver that restarted rejects
the whole stream as too old), and a *reservation* ``RESERVE_S`` ahead of the current value is
written to the state file (atomically, mode 0600) before the timestamp can pass it: after a
crash or on a board without a real-time clock the next run starts above every timestamp
already used.

Incoming frames, with signing on (``allow_unsigned`` False unless configured), are counted in
:attr:`Signing.rejects` by reason:

``unsigned``       no signature (when unsigned frames are not allowed)
``bad_signature``  signature does not match the key (a foreign sender, a wrong key)
``replay``         signature valid but timestamp not newer than the last one of its stream
                   (link id, sysid, compid), or a new stream more than a minute older than
                   our own timestamp (an old capture replayed)

and accepted ones in :attr:`Signing.accepted`. Unlike pymavlink's own ``check_signature``
(which stores a frame's timestamp *before* checking its signature, so one forged frame with a
huge timestamp locks out the genuine sender), the signature is verified first and only an
authentic frame advances its stream.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import os
import stat
import struct
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.errors import CommandError

SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z
UNITS_PER_S = 100_000  # timestamps count 10 µs
KEY_LEN = 32
NEW_STREAM_WINDOW = 60 * UNITS_PER_S  # a new stream may be this far behind us (MAVLink spec)
RESERVE_S = 60.0  # the persisted reservation runs this far ahead of the used timestamp
STATE_SUFFIX = ".timestamp"
REASONS = ("unsigned", "bad_signature", "replay")

AllowUnsigned = Callable[[Any, int], bool]


class SigningError(CommandError):
    """The signing key or its state file cannot be used (message: one line)."""


# ---------------------------------------------------------------------- key file
def load_key(path: str | os.PathLike[str]) -> bytes:
    """The 32-byte key in ``path``; :class:`SigningError` if missing, malformed or too open."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY)
    except FileNotFoundError:
        raise SigningError(f"signing key {p}: no such file") from None
    except OSError as exc:
        raise SigningError(f"signing key {p}: cannot open: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SigningError(f"signing key {p}: not a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o066:
            who = " and ".join(w for w, bits in (("group", 0o060), ("others", 0o006)) if mode & bits)
            raise SigningError(f"signing key {p}: permissions {mode:04o} are too open ({who} can access it); "
                               f"run: chmod 600 {p}")
        data = os.read(fd, 4 * KEY_LEN + 2)
    except OSError as exc:
        raise SigningError(f"signing key {p}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    return parse_key(data, str(p))


def parse_key(data: bytes, name: str = "signing key") -> bytes:
    """32 raw bytes, or 64 hex digits (optionally newline-terminated) -> the 32-byte key."""
    if len(data) == KEY_LEN:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_LEN else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_LEN:
            raise SigningError(f"signing key {name}: expected {KEY_LEN} raw bytes or {2 * KEY_LEN} hex digits, "
                               f"got {len(data)} bytes")
    if key == bytes(KEY_LEN):
        raise SigningError(f"signing key {name}: all zero")
    return key


def generate_key(path: str | os.PathLike[str]) -> bytes:
    """Write a new random key to ``path`` (mode 0600, refuses to overwrite); returns it."""
    key = os.urandom(KEY_LEN)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise SigningError(f"signing key {path}: cannot create: {exc.strerror or exc}") from None
    with os.fdopen(fd, "wb") as f:
        f.write(key)
    return key


# ---------------------------------------------------------------------- timestamps
def wall_timestamp(now_s: float | None = None) -> int:
    """The MAVLink 2 signing timestamp of Unix time ``now_s`` (default: now); 0 before 2015."""
    t = time.time() if now_s is None else now_s
    return max(0, int((t - SIGNING_EPOCH_S) * UNITS_PER_S))


def state_path(key_path: str | os.PathLike[str], state_dir: str | os.PathLike[str] | None = None,
               role: str | None = None) -> Path:
    """Where the timestamp of ``key_path`` is kept: ``KEY.timestamp`` or ``STATE_DIR/KEYNAME.timestamp``
    (``KEYNAME.ROLE.timestamp`` with a ``role``: two signers sharing one key and directory, e.g.
    the SITL plant and the service on one host, each keep their own)."""
    key = Path(key_path)
    name = key.name + (f".{role}" if role else "") + STATE_SUFFIX
    return (key.parent if state_dir is None else Path(state_dir)) / name


class TimestampStore:
    """A small JSON file ``{"timestamp": N}`` written atomically (temp file + rename, 0600)."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    def load(self) -> int | None:
        """The stored timestamp; None if there is no file; SigningError if it is corrupt."""
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise SigningError(f"signing state {self.path}: cannot read: {exc.strerror or exc}") from None
        try:
            value = json.loads(text)["timestamp"]
            if not isinstance(value, int) or not 0 <= value < 2**48:
                raise ValueError(value)
        except (ValueError, KeyError, TypeError):
            # a torn write cannot happen (rename), so this is tampering or a foreign file
            raise SigningError(f"signing state {self.path}: not a timestamp file "
                               f"(delete it to start from the clock)") from None
        return value

    def save(self, timestamp: int) -> None:
        """Persist ``timestamp`` (SigningError if the directory is not writable)."""
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")  # per writer: no clash
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps({"timestamp": int(timestamp)}))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise SigningError(f"signing state {self.path}: cannot write: {exc.strerror or exc}") from None


# ---------------------------------------------------------------------- signing
class Signing:
    """One signing setup (key, timestamp, stream table, counters) shared by a link's parsers.

    :param key: the 32-byte secret key.
    :param sign_outgoing: sign what an attached ``MAVLink`` sends.
    :param allow_unsigned: accept unsigned frames too (counted in ``accepted_unsigned``);
        or a pymavlink-style callback ``(mav, msg_id) -> bool`` deciding per message.
    :param initial_timestamp: start value (default: the wall clock, or the persisted
        reservation if that is later).
    :param link_id: our link id in outgoing signatures (0..255).
    :param store: where the timestamp reservation is persisted (None = not persisted).
    :param wall: Unix time source (tests).
    """

    def __init__(self, key: bytes, *, sign_outgoing: bool = True,
                 allow_unsigned: bool | AllowUnsigned = False, initial_timestamp: int | None = None,
                 link_id: int = 0, store: TimestampStore | None = None,
                 wall: Callable[[], float] = time.time):
        if len(key) != KEY_LEN:
            raise SigningError(f"signing key: expected {KEY_LEN} bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise SigningError(f"signing link id: expected 0..255, got {link_id}")
        self.store = store
        self.wall = wall
        self.rejects: Counter[str] = Counter({r: 0 for r in REASONS})
        self.accepted = 0
        self.accepted_unsigned = 0
        self.save_errors = 0
        self.last_error: str | None = None
        self._allow = allow_unsigned
        persisted = store.load() if store is not None else None
        start = wall_timestamp(wall()) if initial_timestamp is None else int(initial_timestamp)
        if persisted is not None:
            start = max(start, persisted + 1)
        self.state = mavlink.MAVLinkSigning()
        self.state.secret_key = bytes(key)
        self.state.sign_outgoing = sign_outgoing
        self.state.link_id = link_id
        self.state.timestamp = start
        # pymavlink asks the callback about every frame that fails the signature check;
        # ours decides and counts (see _check_signature for how reasons are told apart)
        self.state.allow_unsigned_callback = self._unsigned_callback
        self._reserved = persisted or 0
        self._verdict: str | None = None
        self._reserve()

    # ------------------------------------------------------------------ wiring
    def attach(self, mav: Any) -> Any:
        """Make ``mav`` (a pymavlink ``MAVLink``) sign/verify with this state; returns it."""
        mav.signing = self.state
        mav.check_signature = self._check_signature  # instance attribute: decode() calls it
        return mav

    @property
    def timestamp(self) -> int:
        return self.state.timestamp

    def refresh(self) -> None:
        """Move the outgoing timestamp up to the wall clock and keep the reservation ahead.

        Call about once a second (e.g. with the HEARTBEAT). Never raises: a state file that
        cannot be written is counted in ``save_errors`` (signing itself keeps working).
        """
        self.state.timestamp = max(self.state.timestamp, wall_timestamp(self.wall()))
        if self.state.timestamp + RESERVE_S * UNITS_PER_S / 2 >= self._reserved:
            self._reserve()

    def close(self) -> None:
        """Persist the final timestamp (call at shutdown)."""
        self._save(self.state.timestamp + 1)

    def stats(self) -> dict[str, Any]:
        return {"accepted": self.accepted, "accepted_unsigned": self.accepted_unsigned,
                "rejects": dict(self.rejects), "timestamp": self.state.timestamp,
                "save_errors": self.save_errors}

    # ------------------------------------------------------------------ persistence
    def _reserve(self) -> None:
        self._save(self.state.timestamp + int(RESERVE_S * UNITS_PER_S))

    def _save(self, value: int) -> None:
        if self.store is None:
            self._reserved = max(self._reserved, value)
            return
        try:
            self.store.save(value)
        except SigningError as exc:
            self.save_errors += 1
            self.last_error = str(exc)
            return
        self._reserved = value

    # ------------------------------------------------------------------ verification
    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """Replacement for ``MAVLink.check_signature``: signature first, then freshness."""
        st = self.state
        link_id = msgbuf[-13]
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow | thigh << 32
        digest = hashlib.sha256(st.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self._verdict = "bad_signature"
            return False
        key = (link_id, src_system, src_component)
        last = st.stream_timestamps.get(key)
        if (timestamp <= last) if last is not None else (timestamp + NEW_STREAM_WINDOW < st.timestamp):
            self._verdict = "replay"
            return False
        st.stream_timestamps[key] = timestamp
        st.timestamp = max(st.timestamp, timestamp)
        self.accepted += 1
        return True

    def _unsigned_callback(self, mav: Any, msg_id: int) -> bool:
        """Called by pymavlink for an unsigned frame or after a failed signature check."""
        verdict, self._verdict = self._verdict, None
        if verdict is not None:  # signed, but failed: never let the unsigned policy rescue it
            self.rejects[verdict] += 1
            return False
        allow = self._allow(mav, msg_id) if callable(self._allow) else bool(self._allow)
        if allow:
            self.accepted_unsigned += 1
        else:
            self.rejects["unsigned"] += 1
        return allow


# ---------------------------------------------------------------------- entry points
def setup_signing(mav: Any, secret_key: bytes, sign_outgoing: bool = True,
                  allow_unsigned_callback: bool | AllowUnsigned | None = None,
                  initial_timestamp: int | None = None, link_id: int = 0,
                  store: TimestampStore | None = None) -> Signing:
    """Enable signing on ``mav`` (pymavlink ``MAVLink``) the way ``mavutil.setup_signing``
    does, with the stricter verification and counters of :class:`Signing`; returns it."""
    signing = Signing(secret_key, sign_outgoing=sign_outgoing,
                      allow_unsigned=allow_unsigned_callback or False,
                      initial_timestamp=initial_timestamp, link_id=link_id, store=store)
    signing.attach(mav)
    return signing


def open_signing(key_file: str | os.PathLike[str], *, state_dir: str | os.PathLike[str] | None = None,
                 allow_unsigned: bool = False, link_id: int = 0, persist: bool = True,
                 role: str | None = None) -> Signing:
    """Key file -> :class:`Signing` with its timestamp persisted next to the key (or in
    ``state_dir``; file name see :func:`state_path`). SigningError (a CommandError, one line)
    on any problem with either file."""
    key = load_key(key_file)
    store = TimestampStore(state_path(key_file, state_dir, role)) if persist else None
    signing = Signing(key, allow_unsigned=allow_unsigned, link_id=link_id, store=store)
    if persist and signing.save_errors:
        raise SigningError(signing.last_error or f"signing state for {key_file}: cannot write")
    return signing
