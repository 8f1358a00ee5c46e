"""MCAP flight recorder: one file per run, JSON-schema channels, never blocks.

The control loop calls :meth:`Recorder.write`, :meth:`Recorder.write_tick` and
:meth:`Recorder.write_raw`; these only put a tuple on a queue (bounded: past
``queue_size`` messages are dropped and counted). A writer thread encodes JSON, writes zstd
chunks, calls ``Writer.flush()`` every ``flush_interval_s`` of wall time (so a SIGKILL loses at
most that much), rotates files after ``rotate_mb`` / ``rotate_s`` and keeps at most
``keep_files`` ``*.mcap`` files in the directory. Failures on the writer side (disk full, the
directory removed) never raise into the caller: they set :attr:`Recorder.error`, call
``on_error`` once, and from then on messages are dropped and counted.

``synchronous=True`` does the same work inline, for offline simulation.

Log time is Unix time [ns] (so Foxglove's timeline shows the real date of the dive): the
caller's ``t_ns`` (the control clock) plus a fixed offset. For a monotonic service clock the
offset is ``time.time_ns() - time.monotonic_ns()`` (log time = receive time on the wall clock);
for sim time (lockstep SITL, offline simulation) it is the run's start epoch (log time = start +
sim time). The control clock itself stays in each message (``t``), and the log tools compute
metrics on it. The ``timestamp`` of the Foxglove well-known schemas is set to the log time.

Each file holds: metadata ``config`` (``config``: the resolved config as JSON,
``config_hash``: its sha256 as ``auvftc.config.config_hash`` computes it) and ``run`` (run
name, file index, start time; ``log_time: unix_ns``, ``control_clock: monotonic|sim``,
``control_offset_ns``: log time = control clock + this; ``unix_offset_ns: 0``, what a reader
adds to log time to get Unix time: files of earlier versions logged the control clock and put
the offset there), and a static ``foxglove.FrameTransform`` ``map`` -> ``ned`` on ``/tf`` at
the file's first message.

Taps (:meth:`Recorder.add_tap`, e.g. the live view of ``service/io/live.py``) get every
message as ``(topic, log_time_ns, json_bytes)`` on the writer thread, after encoding: they add
nothing to the caller's side.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import queue
import threading
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from auvftc import __version__
from auvftc.config import config_digest, to_dict
from auvftc.schema import RecorderConfig
from auvftc.service.io.topics import (
    TOPICS,
    log_message,
    ned_frame_transform,
    raw_frame_message,
    stamp,
    tick_messages,
)

_BATCH = object()  # queue-item tag: every (topic, payload) of one tick


def _count(item: tuple[str, int, Any]) -> int:
    """Messages in one queue item (a tick batch counts each of its topics)."""
    return len(item[2]) if item[0] is _BATCH else 1


_STOP = object()
_FLUSH = object()
_ENCODING = "json"
_SCHEMA_ENCODING = "jsonschema"
# channels with a Foxglove ``timestamp`` field (well-known schemas): stamped with the log time
_STAMPED = frozenset(t.name for t in TOPICS.values() if t.schema_name.startswith("foxglove."))

Tap = Callable[[str, int, bytes], None]


class RecorderError(Exception):
    """The recorder cannot start (e.g. the log directory is not writable)."""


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


class Recorder:
    """Records one run into MCAP files.

    :param cfg: the ``recorder`` section of the config.
    :param config: the resolved config (a ``Config`` or its ``to_dict``) for the metadata.
    :param run_name: file name prefix (directory mode).
    :param path: write exactly this file (rotations get ``_001``, ... suffixes) instead of a
        new ``{run_name}_{UTC time}.mcap`` in ``cfg.directory``; no retention then.
    :param synchronous: encode and write inline (offline simulation) instead of on a thread.
    :param unix_offset_ns: log time = ``t_ns`` + this, Unix time: ``time.time_ns() -
        time.monotonic_ns()`` for a monotonic service clock. None: ``t_ns`` is sim time and
        the offset is the run's start epoch (now).
    :param control_clock: what ``t_ns`` is, for the metadata (default: ``monotonic`` when
        ``unix_offset_ns`` is given, else ``sim``).
    :param on_error: called once, from the writer thread, with the first writer error.
    :raises RecorderError: the first file cannot be created.
    """

    def __init__(self, cfg: RecorderConfig, config: Any = None, *, run_name: str = "run",
                 path: str | Path | None = None, synchronous: bool = False,
                 unix_offset_ns: int | None = None, control_clock: str | None = None,
                 on_error: Callable[[str], None] | None = None):
        self.cfg = cfg
        self.error: str | None = None
        self._on_error = on_error
        self._explicit = Path(path) if path is not None else None
        self._dir = self._explicit.parent if self._explicit else Path(cfg.directory)
        self._run_name = run_name
        self._stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        cfg_dict = to_dict(config) if dataclasses.is_dataclass(config) else config
        self._config_meta = {} if cfg_dict is None else {
            "config": json.dumps(cfg_dict, sort_keys=True), "config_hash": config_digest(cfg_dict)}
        self._started_ns = time.time_ns()
        self._offset_ns = self._started_ns if unix_offset_ns is None else int(unix_offset_ns)
        self._control_clock = control_clock or ("sim" if unix_offset_ns is None else "monotonic")
        self._taps: list[Tap] = []
        self.tap_errors = 0
        self.files: list[Path] = []
        self.messages = 0
        self._dropped_caller = 0
        self._dropped_writer = 0
        self._reported_drops = 0
        self._closed = False
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._interval = cfg.flush_interval_s
        self._next_flush = time.monotonic() + self._interval
        try:
            self._dir.mkdir(parents=True, exist_ok=True)
            self._file: _McapFile | None = self._open(0)
        except OSError as exc:
            raise RecorderError(f"cannot write logs to {self._dir}: "
                                f"{exc.strerror or exc}") from None
        self._sync = synchronous
        self._thread: threading.Thread | None = None
        if not synchronous:
            self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
            self._thread.start()

    # ------------------------------------------------------------------ caller side
    @property
    def path(self) -> Path | None:
        """The file being written (None after a failure or close)."""
        return self._file.path if self._file else None

    @property
    def dropped(self) -> int:
        """Messages not recorded: queue full, writer failed, or written after close."""
        return self._dropped_caller + self._dropped_writer

    @property
    def offset_ns(self) -> int:
        """log time = control clock ``t_ns`` + this (Unix epoch nanoseconds)."""
        return self._offset_ns

    def add_tap(self, tap: Tap) -> None:
        """Also hand every recorded message, as ``(topic, log_time_ns, json_bytes)``, to ``tap``,
        called on the writer thread (inline when synchronous). A tap that raises is dropped
        (counted in ``tap_errors``); the file is never affected. Add taps before recording."""
        self._taps.append(tap)

    def write(self, topic: str, t_ns: int, payload: dict[str, Any]) -> None:
        """Queue one message on ``topic`` (see ``topics.TOPICS``) at log time ``t_ns``."""
        if topic not in TOPICS:
            raise ValueError(f"unknown topic {topic!r}")
        self._put((topic, int(t_ns), payload))

    def write_tick(self, tick: Any, t_ns: int, limits: Any = None) -> None:
        """Queue every topic of one control tick (``topics.tick_messages``) as one queue item:
        the payloads are plain data already, so the writer thread does all the encoding."""
        t_ns = int(t_ns)
        self._put((_BATCH, t_ns, tick_messages(tick, t_ns, limits)))

    def write_raw(self, direction: str, t_ns: int, data: bytes, msg_id: int, sysid: int,
                  compid: int, name: str | None = None) -> None:
        """Queue one raw MAVLink frame (``direction`` "in" or "out"); no-op if raw_frames off."""
        if not self.cfg.raw_frames:
            return
        if direction not in ("in", "out"):
            raise ValueError(f"direction must be 'in' or 'out', got {direction!r}")
        self._put((f"/mavlink/{direction}", int(t_ns),
                   (direction, bytes(data), msg_id, sysid, compid, name)))

    def flush(self) -> None:
        """Ask for a flush now (inline in synchronous mode)."""
        if self._sync:
            self._flush()
        elif not self._closed:
            self._queue.put(_FLUSH)

    def _put(self, item: tuple[str, int, Any]) -> None:
        if self._closed or self.error is not None:
            self._dropped_caller += _count(item)
        elif self._sync:
            self._handle(item)
            if time.monotonic() >= self._next_flush:
                self._flush()
        elif self._queue.qsize() >= self.cfg.queue_size:
            self._dropped_caller += _count(item)
        else:
            self._queue.put(item)

    def close(self, timeout: float = 10.0) -> dict[str, Any]:
        """Drain the queue, finish the file (summary, indexes) and return :meth:`stats`."""
        if not self._closed:
            self._closed = True
            if self._thread is not None:
                self._queue.put(_STOP)
                self._thread.join(timeout)
                if self._thread.is_alive():  # leave the file to the thread: it stays flushed
                    self._report(f"recorder: writer did not finish within {timeout:g} s")
            else:
                self._finish()
        return self.stats()

    def stats(self) -> dict[str, Any]:
        """Files written, messages recorded and dropped, bytes on disk, error."""
        size = sum(p.stat().st_size for p in self.files if p.exists())
        return {"files": [str(p) for p in self.files], "messages": self.messages,
                "dropped": self.dropped, "bytes": size, "error": self.error,
                "tap_errors": self.tap_errors}

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writer side
    def _run(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=max(0.0, self._next_flush - time.monotonic()))
            except queue.Empty:
                item = None
            if item is _STOP:
                break
            if item is _FLUSH:
                self._flush()
            elif item is not None:
                self._handle(item)
            if time.monotonic() >= self._next_flush:
                self._flush()
        self._finish()

    def _handle(self, item: tuple[str, int, Any]) -> None:
        if item[0] is _BATCH:
            for topic, payload in item[2]:
                self._handle((topic, item[1], payload))
            return
        topic, t_ns, payload = item
        log_ns = t_ns + self._offset_ns
        if self._file is None and not self._taps:
            self._dropped_writer += 1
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
        if self._file is None:
            self._dropped_writer += 1
            return
        try:
            first = self._file.first_t_ns
            if self.cfg.rotate_s > 0 and first is not None and log_ns - first >= self.cfg.rotate_s * 1e9:
                self._rotate()
            self._file.add(topic, log_ns, data)
            self.messages += 1
        except Exception as exc:  # reported, never raised into the loop
            self._fail(f"recorder: {exc}")

    def _tap(self, topic: str, log_ns: int, data: bytes) -> None:
        for tap in list(self._taps):
            try:
                tap(topic, log_ns, data)
            except Exception:  # a live view's failure never touches the file
                self.tap_errors += 1
                self._taps.remove(tap)

    def _flush(self) -> None:
        self._next_flush = time.monotonic() + self._interval
        if self._file is None:
            return
        try:
            drops = self.dropped
            if drops > self._reported_drops and self._file.first_t_ns is not None:
                log_ns = self._file.last_t_ns  # already log time
                data = encode(log_message(log_ns, f"recorder dropped {drops - self._reported_drops} messages",
                                          "warning", name="recorder"))
                self._file.add("/log", log_ns, data)
                self._tap("/log", log_ns, data)
                self._reported_drops = drops
            self._file.writer.flush()
            if self.cfg.rotate_mb > 0 and self._file.size() >= self.cfg.rotate_mb * 1e6:
                self._rotate()
        except Exception as exc:
            self._fail(f"recorder: {exc}")

    def _finish(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except Exception as exc:
                self._fail(f"recorder: {exc}")
            self._file = None

    def _report(self, message: str) -> None:
        if self.error is None:
            self.error = message
            if self._on_error is not None:
                self._on_error(message)

    def _fail(self, message: str) -> None:
        """Report and abandon the file (it stays readable up to its last flush)."""
        self._report(message)
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.stream.close()
            self._file = None

    # ------------------------------------------------------------------ files
    def _rotate(self) -> None:
        assert self._file is not None
        self._file.close()
        self._file = None
        self._file = self._open(len(self.files))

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
        if self._explicit is None and self.cfg.keep_files > 0:
            self._retain(path)
        return f

    def _retain(self, current: Path) -> None:
        """Delete the oldest ``*.mcap`` in the directory beyond ``keep_files``."""
        others = sorted((p for p in self._dir.glob("*.mcap") if p != current),
                        key=lambda p: (p.stat().st_mtime, p.name))
        for old in others[: max(0, len(others) + 1 - self.cfg.keep_files)]:
            old.unlink(missing_ok=True)
