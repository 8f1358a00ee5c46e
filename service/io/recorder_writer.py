"""The recorder's writer: encodes each message as JSON (non-finite numbers as null), writes zstd
MCAP chunks with one JSON-schema channel per topic, flushes every ``flush_interval_s`` of wall
time, rotates after ``rotate_mb`` / ``rotate_s``, keeps at most ``keep_files`` files, states the
newest message of each ``LATCHED`` topic at the start of a rotated file and hands every encoded
message to the taps. It runs in the recorder process (``recorder_proc``) or inline
(``Recorder(synchronous=True)``); the file metadata is described in ``recorder``.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from auvftc import __version__
from auvftc.schema import RecorderConfig
from auvftc.service.codes import Code
from auvftc.service.io.topics import (
    TOPICS,
    log_message,
    ned_frame_transform,
    raw_frame_message,
    stamp,
    tick_messages,
)

_ENCODING = "json"
_SCHEMA_ENCODING = "jsonschema"
# channels with a Foxglove ``timestamp`` field (well-known schemas): stamped with the log time
_STAMPED = frozenset(t.name for t in TOPICS.values() if t.schema_name.startswith("foxglove."))

Tap = Callable[[str, int, bytes], None]
LATCHED = ("/origin",)  # the frame the positions are in: every rotated file states it at its start


def _sanitize(obj: Any) -> Any:
    """Replace non-finite floats by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_sanitize(v) for v in obj]
    return obj


def encode(payload: dict[str, Any]) -> bytes:
    """Compact strict JSON; non-finite numbers become null."""
    try:
        text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    except ValueError:
        text = json.dumps(_sanitize(payload), separators=(",", ":"), allow_nan=False)
    return text.encode()


@functools.lru_cache(maxsize=512)
def mavlink_name(msg_id: int) -> str:
    """MAVLink message name for an id (ardupilotmega dialect, includes common)."""
    from pymavlink.dialects.v20 import ardupilotmega

    cls = ardupilotmega.mavlink_map.get(msg_id)
    return cls.msgname if cls is not None else f"UNKNOWN_{msg_id}"


def call_taps(taps: list[Tap], topic: str, log_ns: int, data: bytes) -> int:
    """Hand one encoded message to every tap; a tap that raises is removed (returns how many)."""
    failed = 0
    for tap in list(taps):
        try:
            tap(topic, log_ns, data)
        except Exception:  # a live view's failure never touches the file
            failed += 1
            taps.remove(tap)
    return failed


class _McapFile:
    """One open MCAP file with every channel registered."""

    def __init__(self, path: Path, meta: dict[str, dict[str, str]]):
        self.path = path
        self.stream: IO[bytes] = open(path, "xb")  # noqa: SIM115 (closed in close())
        try:
            self.writer = Writer(self.stream, compression=CompressionType.ZSTD)
            self.writer.start(profile="", library=f"auvftc {__version__}")
            for name, data in meta.items():
                self.writer.add_metadata(name, data)
            schema_ids: dict[str, int] = {}
            self.channels: dict[str, int] = {}
            for topic in TOPICS.values():
                if topic.schema_name not in schema_ids:
                    schema_ids[topic.schema_name] = self.writer.register_schema(
                        topic.schema_name, _SCHEMA_ENCODING,
                        json.dumps(topic.schema).encode())
                self.channels[topic.name] = self.writer.register_channel(
                    topic.name, _ENCODING, schema_ids[topic.schema_name])
            self.writer.flush()
        except BaseException:
            self.stream.close()
            raise
        self.messages = 0
        self.first_t_ns: int | None = None
        self.last_t_ns = 0

    def add(self, topic: str, t_ns: int, data: bytes) -> None:
        if self.first_t_ns is None:
            self.first_t_ns = t_ns
            self.writer.add_message(self.channels["/tf"], t_ns, encode(ned_frame_transform(t_ns)),
                                    t_ns)
        self.writer.add_message(self.channels[topic], t_ns, data, t_ns)
        self.messages += 1
        self.last_t_ns = max(self.last_t_ns, t_ns)

    def size(self) -> int:
        return self.stream.tell()

    def close(self) -> None:
        try:
            self.writer.finish()
        finally:
            self.stream.close()


class LogWriter:
    """The writer side: encodes JSON, writes zstd chunks, flushes every ``flush_interval_s`` of
    wall time, rotates and keeps ``keep_files``. Runs inline (synchronous mode) or in the recorder
    process (``recorder_proc``). Never raises after construction: the first failure sets
    :attr:`error`, calls ``on_error`` and abandons the file (readable up to its last flush).

    :raises OSError: the first file cannot be created.
    """

    def __init__(self, cfg: RecorderConfig, config_meta: dict[str, str], *, run_name: str,
                 explicit: Path | None, stamp: str, offset_ns: int, control_clock: str,
                 on_error: Callable[[str], None] | None = None,
                 on_file: Callable[[Path], None] | None = None):
        self.cfg = cfg
        self.error: str | None = None
        self._on_error = on_error
        self._on_file = on_file
        self._explicit = explicit
        self._dir = explicit.parent if explicit else Path(cfg.directory)
        self._run_name = run_name
        self._stamp = stamp
        self._config_meta = config_meta
        self._offset_ns = offset_ns
        self._control_clock = control_clock
        self.taps: list[Tap] = []
        self.tap_errors = 0
        self.files: list[Path] = []
        self.messages = 0
        self.dropped = 0  # writer side: after a failure
        self.caller_dropped = 0  # caller side, told by the caller (for the /log drop notices)
        self._reported_drops = 0
        self._interval = cfg.flush_interval_s
        self.next_flush = time.monotonic() + self._interval
        self._latched: dict[str, bytes] = {}  # LATCHED topics: their newest message, encoded
        self._dir.mkdir(parents=True, exist_ok=True)
        self.file: _McapFile | None = self._open(0)

    def handle(self, topic: str, t_ns: int, payload: Any) -> None:
        """Encode and write one message (``payload``: a dict, or a raw-frame tuple)."""
        log_ns = t_ns + self._offset_ns
        if self.file is None and not self.taps:
            self.dropped += 1
            return
        try:
            if isinstance(payload, tuple):
                direction, data, msg_id, sysid, compid, name = payload
                payload = raw_frame_message(direction, data, msg_id, sysid, compid,
                                            name or mavlink_name(msg_id))
            elif topic in _STAMPED:
                payload = {**payload, "timestamp": stamp(log_ns)}
            data = encode(payload)
        except Exception as exc:  # reported, never raised into the loop
            self._fail(f"recorder: {exc}")
            return
        self._tap(topic, log_ns, data)
        if self.file is None:
            self.dropped += 1
            return
        if topic in LATCHED:
            self._latched[topic] = data
        try:
            first = self.file.first_t_ns
            if self.cfg.rotate_s > 0 and first is not None and log_ns - first >= self.cfg.rotate_s * 1e9:
                self._rotate(log_ns)
            self.file.add(topic, log_ns, data)
            self.messages += 1
        except Exception as exc:  # reported, never raised into the loop
            self._fail(f"recorder: {exc}")

    def handle_tick(self, tick: Any, t_ns: int, limits: Any) -> None:
        for topic, payload in tick_messages(tick, t_ns, limits):
            self.handle(topic, t_ns, payload)

    def maybe_flush(self) -> None:
        if time.monotonic() >= self.next_flush:
            self.flush()

    def _tap(self, topic: str, log_ns: int, data: bytes) -> None:
        self.tap_errors += call_taps(self.taps, topic, log_ns, data)

    def flush(self) -> None:
        self.next_flush = time.monotonic() + self._interval
        if self.file is None:
            return
        try:
            drops = self.dropped + self.caller_dropped
            if drops > self._reported_drops and self.file.first_t_ns is not None:
                log_ns = self.file.last_t_ns  # already log time
                data = encode(log_message(log_ns, f"recorder dropped {drops - self._reported_drops} messages",
                                          "warning", name="recorder", code=Code.RECORDER_DROPPED))
                self.file.add("/log", log_ns, data)
                self._tap("/log", log_ns, data)
                self._reported_drops = drops
            self.file.writer.flush()
            if self.cfg.rotate_mb > 0 and self.file.size() >= self.cfg.rotate_mb * 1e6:
                self._rotate(self.file.last_t_ns)
        except Exception as exc:
            self._fail(f"recorder: {exc}")

    def finish(self) -> None:
        """Summary and indexes: the file is complete."""
        if self.file is not None:
            try:
                self.file.close()
            except Exception as exc:
                self._fail(f"recorder: {exc}")
            self.file = None

    def _report(self, message: str) -> None:
        if self.error is None:
            self.error = message
            if self._on_error is not None:
                self._on_error(message)

    def _fail(self, message: str) -> None:
        """Report and abandon the file (it stays readable up to its last flush)."""
        self._report(message)
        if self.file is not None:
            with contextlib.suppress(OSError):
                self.file.stream.close()
            self.file = None

    # ------------------------------------------------------------------ files
    def _rotate(self, log_ns: int | None) -> None:
        """The next file; it starts with the newest message of each LATCHED topic (at ``log_ns``)."""
        assert self.file is not None
        self.file.close()
        self.file = None
        self.file = self._open(len(self.files))
        if log_ns is not None:
            for topic, data in self._latched.items():
                self.file.add(topic, log_ns, data)
                self.messages += 1

    def _name(self, index: int) -> Path:
        if self._explicit is not None:
            p = self._explicit
            return p if index == 0 else p.with_name(f"{p.stem}_{index:03d}{p.suffix}")
        base = f"{self._run_name}_{self._stamp}"
        name = self._dir / (f"{base}.mcap" if index == 0 else f"{base}_{index:03d}.mcap")
        n = 1
        while name.exists():  # two runs started in the same second
            name = self._dir / f"{base}_{index:03d}-{n}.mcap"
            n += 1
        return name

    def _open(self, index: int) -> _McapFile:
        path = self._name(index)
        if self._explicit is not None and path.exists():
            path.unlink()
        meta = {"run": {"run_name": self._run_name, "file_index": str(index),
                        "started_utc": self._stamp, "auvftc_version": __version__,
                        "log_time": "unix_ns", "control_clock": self._control_clock,
                        "control_offset_ns": str(self._offset_ns),
                        "log_time_is": "control clock [ns] + control_offset_ns (Unix epoch ns)",
                        "unix_offset_ns": "0"}}
        if self._config_meta:
            meta["config"] = self._config_meta
        f = _McapFile(path, meta)
        self.files.append(path)
        if self._on_file is not None:
            self._on_file(path)
        if self._explicit is None and self.cfg.keep_files > 0:
            self._retain(path)
        return f

    def _retain(self, current: Path) -> None:
        """Delete the oldest ``*.mcap`` in the directory beyond ``keep_files``."""
        others = sorted((p for p in self._dir.glob("*.mcap") if p != current),
                        key=lambda p: (p.stat().st_mtime, p.name))
        for old in others[: max(0, len(others) + 1 - self.cfg.keep_files)]:
            old.unlink(missing_ok=True)
