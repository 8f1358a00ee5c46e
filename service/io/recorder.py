"""MCAP flight recorder: one file per run, JSON-schema channels, never blocks the caller.

The control loop calls :meth:`Recorder.write`, :meth:`Recorder.write_tick` and
:meth:`Recorder.write_raw`. In the service these do one non-blocking hand-off: the message's
plain data (a tick: its vectors as lists) ``marshal``-ed into a length-prefixed frame and
written to an ``os.pipe`` opened ``O_NONBLOCK`` (capacity ``queue_size`` x 128 bytes, at most
1 MiB). When the pipe is full the message is dropped and counted, never waited for. A child
process (``recorder_proc``, started with ``auvftc.procs.spawn``: SIGTERM when the service dies)
does the rest, off the service's GIL (``recorder_writer.LogWriter``): it encodes JSON, writes
zstd chunks, calls ``Writer.flush()`` every ``flush_interval_s`` of wall time, rotates files after
``rotate_mb`` / ``rotate_s`` and keeps at most ``keep_files`` ``*.mcap`` files in the directory.
The frames on the pipes are ``recorder_ipc``'s.

Crash behaviour. SIGKILL of the service: the process reads the pipe to its end (EOF: every
write end is gone), writes the summary and indexes and exits, so the file is complete and
valid; what is lost is at most one partly written frame. SIGKILL of the recorder process: the
service's next write gets EPIPE and its reader thread sees EOF on the process's status pipe;
:attr:`Recorder.error` is set, ``on_error`` is called once (the service prints it on stderr and
puts it in its stats as ``recorder.error``), the service keeps controlling and every message
from then on is counted as dropped. The file stays readable up to its last flush
(``auvftc log recover``). Failures on the writer side (disk full, the directory removed) are
reported the same way: they never raise into the caller.

``synchronous=True`` does the same work inline, in this process (offline simulation, tests).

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

A rotated file starts with the newest message of each ``LATCHED`` topic (``/origin``: the frame
its positions are in), so every file can be read on its own.

Taps (:meth:`Recorder.add_tap`, e.g. the live view of ``service/io/live.py``) get every
message as ``(topic, log_time_ns, json_bytes)``, the bytes the file gets. The encoding is done
once, in the recorder process, which sends the encoded messages back on its status pipe (only
once a tap is added); the taps run in the service on the recorder's reader thread, not on the
loop's thread. (Running the live view's server in the recorder process would take the last
JSON work out of the service too, but ties the WebSocket server's life to the logger's.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import select
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from auvftc.config import config_digest, to_dict
from auvftc.schema import RecorderConfig
from auvftc.service.io.recorder_ipc import frame, plain, tick_fields, unframe
from auvftc.service.io.recorder_writer import LogWriter, Tap, call_taps
from auvftc.service.io.topics import TICK_TOPICS, TOPICS


class RecorderError(Exception):
    """The recorder cannot start (e.g. the log directory is not writable)."""


class Recorder:
    """Records one run into MCAP files.

    :param cfg: the ``recorder`` section of the config.
    :param config: the resolved config (a ``Config`` or its ``to_dict``) for the metadata.
    :param run_name: file name prefix (directory mode).
    :param path: write exactly this file (rotations get ``_001``, ... suffixes) instead of a
        new ``{run_name}_{UTC time}.mcap`` in ``cfg.directory``; no retention then.
    :param synchronous: encode and write inline (offline simulation) instead of in the recorder
        process.
    :param unix_offset_ns: log time = ``t_ns`` + this, Unix time: ``time.time_ns() -
        time.monotonic_ns()`` for a monotonic service clock. None: ``t_ns`` is sim time and
        the offset is the run's start epoch (now).
    :param control_clock: what ``t_ns`` is, for the metadata (default: ``monotonic`` when
        ``unix_offset_ns`` is given, else ``sim``).
    :param on_error: called once with the first writer error (from the recorder's reader
        thread; inline when synchronous), or when the recorder process dies.
    :param wait_when_full: a full hand-off waits for the recorder process (up to
        ``WAIT_S`` a message) instead of dropping: for sim time (lockstep), where the loop runs
        as fast as it can and no deadline is real. The hand-off then holds at most
        ``WAIT_PIPE_BYTES`` (~100 ticks) and the process runs at the service's priority: the
        loop waits for the writer rather than leaving it seconds of backlog to drain at close
        (on a loaded machine a niced writer fell 700 ticks behind and missed the stop deadline).
    :raises RecorderError: the first file cannot be created, or the process does not start.
    """

    def __init__(self, cfg: RecorderConfig, config: Any = None, *, run_name: str = "run",
                 path: str | Path | None = None, synchronous: bool = False,
                 unix_offset_ns: int | None = None, control_clock: str | None = None,
                 on_error: Callable[[str], None] | None = None, wait_when_full: bool = False):
        self.cfg = cfg
        self.error: str | None = None
        self._on_error = on_error
        self._wait = wait_when_full
        self._lock = threading.Lock()
        explicit = Path(path) if path is not None else None
        self._dir = explicit.parent if explicit else Path(cfg.directory)
        cfg_dict = to_dict(config) if dataclasses.is_dataclass(config) else config
        config_meta = {} if cfg_dict is None else {
            "config": json.dumps(cfg_dict, sort_keys=True), "config_hash": config_digest(cfg_dict)}
        started_ns = time.time_ns()
        self._offset_ns = started_ns if unix_offset_ns is None else int(unix_offset_ns)
        init = {"cfg": dataclasses.asdict(cfg), "config_meta": config_meta, "run_name": run_name,
                "explicit": None if explicit is None else str(explicit),
                "stamp": datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ"), "offset_ns": self._offset_ns,
                "control_clock": control_clock or ("sim" if unix_offset_ns is None else "monotonic"),
                "nice": not wait_when_full}
        self._taps: list[Tap] = []
        self._tap_errors = 0
        self._dropped_caller = 0
        self._closed = False
        self._sync = synchronous
        self._w: LogWriter | None = None
        self._proc: Any = None
        if synchronous:
            try:
                self._w = LogWriter(cfg, config_meta, run_name=run_name, explicit=explicit, stamp=init["stamp"],
                                  offset_ns=self._offset_ns, control_clock=init["control_clock"],
                                  on_error=self._report)
            except OSError as exc:
                raise RecorderError(f"cannot write logs to {self._dir}: {exc.strerror or exc}") from None
            self._w.taps = self._taps
        else:
            self._start_process(init)

    # ------------------------------------------------------------------ caller side
    @property
    def path(self) -> Path | None:
        """The file being written (None after a failure or close)."""
        if self._w is not None:
            return self._w.file.path if self._w.file else None
        return self._files[-1] if self._files and not self._closed and self.error is None else None

    @property
    def files(self) -> list[Path]:
        """Every file of the run so far, oldest first."""
        return self._w.files if self._w is not None else list(self._files)

    @property
    def messages(self) -> int:
        """Messages written to the file."""
        return self._w.messages if self._w is not None else self._messages

    @property
    def dropped(self) -> int:
        """Messages not recorded: hand-off full, writer failed, or written after close."""
        return self._dropped_caller + (self._w.dropped if self._w is not None else self._dropped_writer)

    @property
    def offset_ns(self) -> int:
        """log time = control clock ``t_ns`` + this (Unix epoch nanoseconds)."""
        return self._offset_ns

    @property
    def pid(self) -> int | None:
        """The recorder process's pid (None when synchronous)."""
        return None if self._proc is None else self._proc.pid

    @property
    def tap_errors(self) -> int:
        return self._w.tap_errors if self._w is not None else self._tap_errors

    def add_tap(self, tap: Tap) -> None:
        """Also hand every recorded message, as ``(topic, log_time_ns, json_bytes)``, to ``tap``:
        encoded in the recorder process and called on this process's recorder reader thread
        (inline when synchronous). A tap that raises is dropped (counted in ``tap_errors``); the
        file is never affected. Add taps before recording."""
        self._taps.append(tap)
        if self._w is None and len(self._taps) == 1:
            self._hand_off(("tap",), 0)

    def write(self, topic: str, t_ns: int, payload: dict[str, Any]) -> None:
        """Hand over one message on ``topic`` (see ``topics.TOPICS``) at log time ``t_ns``."""
        if topic not in TOPICS:
            raise ValueError(f"unknown topic {topic!r}")
        if self._w is not None:
            self._inline(topic, int(t_ns), payload)
        else:
            self._hand_off(("w", topic, int(t_ns), payload), 1)

    def write_tick(self, tick: Any, t_ns: int, limits: Any = None) -> None:
        """Hand over every topic of one control tick (``topics.tick_messages``) as one item: the
        tick's numbers as plain lists; the recorder process builds the messages."""
        t_ns = int(t_ns)
        if self._w is not None:
            if self._closed or self.error is not None:
                self._dropped_caller += _TICK_TOPICS
            else:
                self._w.handle_tick(tick, t_ns, limits)
                self._w.maybe_flush()
        else:
            self._hand_off(("t", t_ns, tick_fields(tick), None if limits is None else plain(limits)), _TICK_TOPICS)

    def write_raw(self, direction: str, t_ns: int, data: bytes, msg_id: int, sysid: int,
                  compid: int, name: str | None = None) -> None:
        """Hand over one raw MAVLink frame (``direction`` "in" or "out"); no-op if raw_frames off."""
        if not self.cfg.raw_frames:
            return
        if direction not in ("in", "out"):
            raise ValueError(f"direction must be 'in' or 'out', got {direction!r}")
        topic, raw = f"/mavlink/{direction}", (direction, bytes(data), msg_id, sysid, compid, name)
        if self._w is not None:
            self._inline(topic, int(t_ns), raw)
        else:
            self._hand_off(("r", topic, int(t_ns), raw), 1)

    def flush(self) -> None:
        """Ask for a flush now (inline in synchronous mode)."""
        if self._w is not None:
            self._w.flush()
        elif not self._closed:
            self._hand_off(("f",), 0)

    def _inline(self, topic: str, t_ns: int, payload: Any) -> None:
        assert self._w is not None
        if self._closed or self.error is not None:
            self._dropped_caller += 1
        else:
            self._w.handle(topic, t_ns, payload)
            self._w.maybe_flush()

    def close(self, timeout: float = 10.0) -> dict[str, Any]:
        """Finish the file (summary, indexes) and return :meth:`stats`: in process mode, end the
        hand-off and wait up to ``timeout`` s for the process to drain it and finish."""
        if not self._closed:
            self._closed = True
            if self._w is not None:
                self._w.finish()
            else:
                self._stop_process(timeout)
        return self.stats()

    def stats(self) -> dict[str, Any]:
        """Files written, messages recorded and dropped, bytes on disk, error (and, in process
        mode once closed, ``writer_cpu_ns``: the recorder process's CPU time after its start-up)."""
        files = self.files
        size = sum(p.stat().st_size for p in files if p.exists())
        out = {"files": [str(p) for p in files], "messages": self.messages,
               "dropped": self.dropped, "bytes": size, "error": self.error,
               "tap_errors": self.tap_errors}
        if self._w is None:
            out["writer_cpu_ns"] = self._cpu_ns
        return out

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _report(self, message: str) -> None:
        with self._lock:
            if self.error is not None:
                return
            self.error = message
        if self._on_error is not None:
            self._on_error(message)

    # ------------------------------------------------------------------ process mode
    def _start_process(self, init: dict[str, Any]) -> None:
        from auvftc import procs  # the spawn helper (PDEATHSIG); imported only for process mode

        self._files: list[Path] = []
        self._messages = 0
        self._dropped_writer = 0
        self._cpu_ns: int | None = None  # the process's CPU time after its start-up, once done
        self._cpu_start_ns = 0
        self._pending = b""  # the unwritten tail of a frame larger than the pipe took
        self._told_drops = 0
        self._dead = False  # a write met EPIPE: the process is gone
        self._send_lock = threading.Lock()
        self._ready = threading.Event()
        self._done = threading.Event()
        self._fatal: str | None = None
        rfd, self._fd = os.pipe()
        try:
            os.write(self._fd, frame(("init", init)))  # blocking: the pipe is empty
            with contextlib.suppress(OSError):  # past pipe-max-size or the user's pipe quota: the default
                fcntl.fcntl(self._fd, fcntl.F_SETPIPE_SZ, _pipe_bytes(self.cfg.queue_size, self._wait))
            os.set_blocking(self._fd, False)
            self._proc = procs.spawn([sys.executable, "-m", "auvftc.service.io.recorder_proc", str(rfd)],
                                     pass_fds=(rfd,), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     bufsize=0)
        except BaseException:
            os.close(self._fd)
            raise
        finally:
            os.close(rfd)
        self._reader = threading.Thread(target=self._read_status, name="mcap-recorder-status", daemon=True)
        self._reader.start()
        if not self._ready.wait(_START_TIMEOUT_S) or self._fatal is not None:
            reason = self._fatal or f"the recorder process did not start within {_START_TIMEOUT_S:g} s"
            self._closed = True
            os.close(self._fd)
            with contextlib.suppress(OSError):
                self._proc.kill()
            self._proc.wait()
            raise RecorderError(reason)

    def _hand_off(self, item: tuple[Any, ...], n: int) -> None:
        """The caller's side: one non-blocking write of one frame, or ``n`` messages counted as
        dropped. Thread-safe (an uncontended lock: the loop's thread is the one writer)."""
        if self._closed or self.error is not None or self._dead:
            self._dropped_caller += n
            return
        data = frame(item)
        with self._send_lock:
            if self._dropped_caller != self._told_drops:
                self._told_drops = self._dropped_caller
                data = frame(("d", self._told_drops)) + data
            if self._wait:
                self._pending += data
                self._write_pending(time.monotonic() + WAIT_S)
                return
            try:
                if self._pending:
                    k = os.write(self._fd, self._pending)
                    self._pending = self._pending[k:]
                    if self._pending:
                        self._dropped_caller += n
                        return
                k = os.write(self._fd, data)
            except BlockingIOError:  # the pipe is full (a frame up to PIPE_BUF is all or nothing)
                self._dropped_caller += n
                return
            except OSError:  # EPIPE: the recorder process is gone (the reader thread reports it)
                self._dropped_caller += n
                self._dead = True
                return
            if k < len(data):
                self._pending = data[k:]

    def _write_pending(self, deadline: float) -> None:
        """Write ``_pending`` until it is gone or ``deadline``: the tail stays for the next write."""
        try:
            while self._pending and time.monotonic() < deadline:
                if select.select([], [self._fd], [], max(0.0, deadline - time.monotonic()))[1]:
                    self._pending = self._pending[os.write(self._fd, self._pending):]
        except BlockingIOError:
            pass
        except OSError:  # EPIPE: the recorder process is gone (the reader thread reports it)
            self._pending = b""
            self._dead = True

    def _lost(self) -> None:
        """Report the process's death (the reader thread, once its exit status is known)."""
        code = self._proc.poll()
        how = f"exit code {code}" if code is not None and code >= 0 else (
            f"signal {-code}" if code is not None else "its output closed")
        self._report(f"recorder: the recorder process died ({how}); log data from now on is dropped")

    def _read_status(self) -> None:
        """The reader thread: files, counts, errors and tap messages from the process."""
        fd, buf = self._proc.stdout.fileno(), bytearray()
        while True:
            try:
                chunk = os.read(fd, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                break
            buf += chunk
            for item in unframe(buf):
                self._on_status(item)
        if not self._done.is_set():
            with contextlib.suppress(Exception):
                self._proc.wait(5.0)
            if self._ready.is_set():
                self._lost()
            else:
                self._fatal = self._fatal or "the recorder process exited before it started"
            self._ready.set()
            self._done.set()

    def _on_status(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        if kind == "tap":
            for topic, log_ns, data in item[1]:
                self._tap_errors += call_taps(self._taps, topic, log_ns, data)
        elif kind == "n":
            self._messages, self._dropped_writer = item[1], item[2]
        elif kind == "file":
            self._files.append(Path(item[1]))
        elif kind == "ready":
            self._cpu_start_ns = item[1]
            self._ready.set()
        elif kind == "error":
            self._report(item[1])
        elif kind == "fatal":
            self._fatal = item[1]
        elif kind == "done":
            self._messages, self._dropped_writer = item[1], item[2]
            self._cpu_ns = item[3] - self._cpu_start_ns
            self._done.set()

    def _stop_process(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        with self._send_lock:  # the tail of a large frame, then end of input
            self._write_pending(deadline)
        os.close(self._fd)
        if not self._done.wait(max(0.0, deadline - time.monotonic())):  # it goes on finishing the file
            self._report(f"recorder: writer did not finish within {timeout:g} s")
            return
        self._reader.join(max(0.0, deadline - time.monotonic()))
        with contextlib.suppress(Exception):
            self._proc.wait(max(0.0, deadline - time.monotonic()))


_START_TIMEOUT_S = 30.0
WAIT_S = 5.0  # wait_when_full: the longest one message waits for room in the pipe
_TICK_TOPICS = len(TICK_TOPICS)


WAIT_PIPE_BYTES = 1 << 16  # wait_when_full: ~100 ticks of ~530 bytes, ~25 ms of the writer's work


def _pipe_bytes(queue_size: int, wait: bool = False) -> int:
    """Pipe capacity for ``queue_size`` messages (~128 bytes each), within Linux's default
    unprivileged maximum (1 MiB, /proc/sys/fs/pipe-max-size): ~10 s of a 50 Hz run; at most
    ``WAIT_PIPE_BYTES`` when the caller waits for room."""
    return max(4096, min(WAIT_PIPE_BYTES if wait else 1 << 20, queue_size * 128))
