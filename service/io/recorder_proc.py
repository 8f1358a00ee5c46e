"""The recorder process: ``python -m auvftc.service.io.recorder_proc FD`` (started by
``Recorder``, never by hand).

Reads the frames ``Recorder`` hands off on pipe ``FD`` (see ``recorder_ipc``: the first is the
init frame), does the encoding, compression, flushing and rotation of ``recorder_writer.LogWriter``,
and reports on stdout (files, counts, errors, encoded messages for taps). End of input (the
service closed the recorder, or died: the kernel closes its write end) finishes the file
(summary and indexes) and exits. SIGTERM (the death signal ``procs.spawn`` sets, or a stop)
reads what is left for at most ``TERM_DRAIN_S`` and then finishes the same way; SIGINT is
ignored (a Ctrl-C reaches the whole process group: the service stops, then input ends).
It runs at ``nice`` +``NICE``: logging has seconds of pipe to catch up in, the control loop
has none; on a loaded machine the scheduler then prefers the service. Not in lockstep (the init
frame's ``nice`` false): there the loop waits for the writer, so a starved writer slows the run.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from auvftc.schema import RecorderConfig
from auvftc.service.io.recorder_ipc import frame, tick_from_fields, unframe
from auvftc.service.io.recorder_writer import LogWriter

TERM_DRAIN_S = 2.0
READ_BYTES = 1 << 20
NICE = 10  # below the service: the control loop's thread never waits for a core behind the logger
BATCH_S = 0.02  # the process reads this often, on its own timer (the pipe holds seconds of messages):
# waiting in select() on the pipe instead would have every hand-off wake it, and a woken
# process may preempt the service's loop on its core mid-tick (measured: more missed deadlines at 200 Hz)


class _Status:
    """Frames to the service on stdout; a service that is gone is ignored (the file matters)."""

    def __init__(self, fd: int):
        self.fd = fd
        self.gone = False

    def send(self, item: tuple[Any, ...]) -> None:
        if self.gone:
            return
        data = frame(item)
        try:
            while data:
                data = data[os.write(self.fd, data):]
        except OSError:
            self.gone = True


def _read_frames(fd: int, buf: bytearray) -> tuple[list[Any], bool]:
    """The complete frames available now, and whether input ended."""
    chunk = os.read(fd, READ_BYTES)
    if not chunk:
        return [], True
    buf += chunk
    return unframe(buf), False


def _drain(fd: int, buf: bytearray) -> tuple[list[Any], bool]:
    """Every complete frame waiting in the (non-blocking) pipe, and whether input ended."""
    while len(buf) < 8 * READ_BYTES:
        try:
            chunk = os.read(fd, READ_BYTES)
        except BlockingIOError:
            break
        if not chunk:
            return unframe(buf), True
        buf += chunk
    return unframe(buf), False


def main(argv: list[str]) -> int:
    fd = int(argv[0])
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    term_at: list[float] = []
    signal.signal(signal.SIGTERM, lambda *_: term_at.append(time.monotonic()))
    status = _Status(sys.stdout.fileno())
    buf = bytearray()
    items: list[Any] = []
    while not items:
        items, eof = _read_frames(fd, buf)
        if eof:
            return 1
    kind, init = items.pop(0)
    assert kind == "init", kind
    if init.get("nice", True):
        with contextlib.suppress(OSError):
            os.nice(NICE)
    explicit = Path(init["explicit"]) if init["explicit"] else None
    cfg = RecorderConfig(**init["cfg"])
    try:
        w = LogWriter(cfg, init["config_meta"], run_name=init["run_name"], explicit=explicit,
                    stamp=init["stamp"], offset_ns=init["offset_ns"], control_clock=init["control_clock"],
                    on_error=lambda msg: status.send(("error", msg)),
                    on_file=lambda p: status.send(("file", str(p))))
    except OSError as exc:
        where = explicit.parent if explicit else Path(cfg.directory)
        status.send(("fatal", f"cannot write logs to {where}: {exc.strerror or exc}"))
        return 1
    status.send(("ready", time.process_time_ns()))
    os.set_blocking(fd, False)  # from now on read on a timer: the service's writes never wake us
    tapped: list[tuple[str, int, bytes]] = []
    eof = False
    while True:
        flushed = False
        for item in items:
            flushed = _apply(w, item, tapped) or flushed
        if tapped:
            status.send(("tap", tapped))
            tapped.clear()
        if w.next_flush <= time.monotonic():
            w.flush()
            flushed = True
        if flushed:
            status.send(("n", w.messages, w.dropped))
        if eof or (term_at and time.monotonic() - term_at[0] > TERM_DRAIN_S):
            break
        time.sleep(BATCH_S)
        items, eof = _drain(fd, buf)
    w.finish()
    status.send(("done", w.messages, w.dropped, time.process_time_ns()))
    return 0


def _apply(w: LogWriter, item: tuple[Any, ...], tapped: list[tuple[str, int, bytes]]) -> bool:
    """Act on one frame; True if it was a flush."""
    kind = item[0]
    if kind == "t":
        w.handle_tick(tick_from_fields(item[2]), item[1], item[3])
    elif kind in ("w", "r"):
        w.handle(item[1], item[2], item[3])
    elif kind == "f":
        w.flush()
        return True
    elif kind == "d":
        w.caller_dropped = item[1]
    elif kind == "tap" and not w.taps:
        w.taps.append(lambda topic, log_ns, data: tapped.append((topic, log_ns, data)))
    return False


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
