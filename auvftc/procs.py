"""Child processes that die with their parent, and a stop helper: the one place subprocess
handling lives (``auvftc sitl``, ``auvftc bench``, the fault matrix start ``sim``/``run`` here).

:func:`spawn` starts a ``subprocess.Popen`` whose child asks the kernel for a signal when its
parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``, set between fork and exec): a SIGKILLed
orchestrator leaves no plant or service behind. The default signal is SIGTERM, so a service
child still sends its neutral setpoint and finishes its log. If the parent died before the
child set the signal (a fork/exec race), the child signals itself at once.

Two kernel rules to know: the signal fires when the *thread* that forked the child exits, not
only the process (spawn from a long-lived thread, e.g. the main thread); and it is cleared for
a child that runs a set-uid program. On systems without ``prctl`` (not Linux) :func:`spawn`
starts an ordinary child and :data:`PDEATHSIG_SUPPORTED` is False.

:func:`stop` ends a child: SIGTERM, then SIGKILL after a timeout, and reaps it.

On top of those: :class:`Lines` (a pipe read on its own thread, each line with its arrival
time, waited on with a deadline), :class:`Child` (a spawned child with both pipes drained, its
last ``--json`` line as its result), and the two auvftc children every orchestrator and test
starts: :class:`Plant` (``auvftc sim``, port from its listening line) and :class:`ServiceProc`
(``auvftc run`` against a plant). :func:`auvftc_cmd` is the argv of an ``auvftc`` child.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

from auvftc.errors import CommandError

PR_SET_PDEATHSIG = 1
STOP_TIMEOUT_S = 5.0
# `auvftc run`'s graceful stop has its own 8 s deadline (service.signals.SHUTDOWN_S) and systemd
# allows 15 s (systemd/auvftc.service TimeoutStopSec): a harness stopping a service waits that long
SERVICE_STOP_TIMEOUT_S = 15.0
START_TIMEOUT_S = 20.0


def _load_prctl() -> Callable[..., int] | None:
    """libc's prctl, resolved in the parent: the child between fork and exec only calls it."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.prctl
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    fn.restype = ctypes.c_int
    return fn


_PRCTL = _load_prctl()
PDEATHSIG_SUPPORTED = _PRCTL is not None


def _die_with(parent_pid: int, sig: int, then: Callable[[], None] | None) -> Callable[[], None]:
    """The ``preexec_fn``: runs in the child after fork, before exec (async-signal-safe work only:
    no imports, no allocation-heavy Python)."""
    prctl = _PRCTL

    def preexec() -> None:
        if prctl is not None:
            if prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0) != 0:
                os._exit(127)  # cannot promise to die with the parent: do not run at all
            if os.getppid() != parent_pid:  # the parent is already gone
                os.kill(os.getpid(), sig)
        if then is not None:
            then()

    return preexec


def spawn(cmd: Sequence[str], *, death_signal: int = signal.SIGTERM,
          preexec_fn: Callable[[], None] | None = None, **popen: Any) -> subprocess.Popen[Any]:
    """``subprocess.Popen(cmd, **popen)`` whose child gets ``death_signal`` when this process
    (more exactly: the calling thread) dies. ``preexec_fn`` still runs, after the prctl."""
    return subprocess.Popen(list(cmd), preexec_fn=_die_with(os.getpid(), int(death_signal), preexec_fn),
                            **popen)


def stop(proc: subprocess.Popen[Any], timeout: float = STOP_TIMEOUT_S) -> int:
    """SIGTERM, wait up to ``timeout`` s, then SIGKILL; returns the exit code (negative = signal)."""
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        except ProcessLookupError:
            proc.wait()
    return proc.returncode


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie (Linux: read from /proc)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
        return state not in (b"Z", b"X")
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def auvftc_cmd(command: str, config: str | Path, *extra: str) -> list[str]:
    """The argv of ``auvftc COMMAND --config CONFIG EXTRA...`` run by this interpreter (no
    checkout paths: the installed package)."""
    return [sys.executable, "-m", "auvftc", command, "--config", str(config), *extra]


def last_json(text: str) -> dict[str, Any] | None:
    """The last line of ``text`` that is a JSON object (a ``--json`` command's result)."""
    for line in reversed(text.strip().splitlines()):
        with contextlib.suppress(json.JSONDecodeError):
            obj = json.loads(line)
            if isinstance(obj, dict):
                return obj
    return None


class Lines:
    """A pipe read on its own thread: every line with its ``time.monotonic()``, optionally
    copied to ``forward`` as it arrives (so a child's pipe never fills)."""

    def __init__(self, pipe: IO[str], forward: IO[str] | None = None):
        self.lines: list[tuple[float, str]] = []
        self.closed = False  # the pipe reached EOF (the child closed it or exited)
        self.forward = forward  # may be set later: lines from then on are copied
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe: IO[str]) -> None:
        for line in pipe:
            forward = self.forward
            if forward is not None:
                with contextlib.suppress(OSError, ValueError):
                    forward.write(line)
            with self._cv:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
                self._cv.notify_all()
        with self._cv:
            self.closed = True
            self._cv.notify_all()

    def wait_for(self, text: str, timeout: float) -> float | None:
        """Monotonic time of the first line containing ``text`` (None on timeout or EOF)."""
        end = time.monotonic() + timeout
        with self._cv:
            while True:
                for t, line in self.lines:
                    if text in line:
                        return t
                left = end - time.monotonic()
                if left <= 0 or self.closed:
                    return None
                self._cv.wait(left)

    def expect(self, text: str, timeout: float) -> float:
        """:meth:`wait_for`, or TimeoutError showing what was read."""
        t = self.wait_for(text, timeout)
        if t is None:
            raise TimeoutError(f"{text!r} not seen within {timeout:g} s in:\n{self.text()[-3000:]}")
        return t

    def text(self) -> str:
        with self._cv:
            return "\n".join(line for _, line in self.lines)

    def join(self, timeout: float = 5.0) -> None:
        self._thread.join(timeout)


class Child:
    """A child started with :func:`spawn`, stdout and stderr drained by :class:`Lines` (``out``,
    ``err``; ``err`` starts later for a subclass that reads the first lines itself)."""

    def __init__(self, cmd: Sequence[str], *, read_err: bool = True, forward: IO[str] | None = None,
                 **popen: Any):
        self.proc: subprocess.Popen[str] = spawn(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                 text=True, **popen)
        self.out = Lines(self.proc.stdout)  # type: ignore[arg-type]
        self.err: Lines | None = Lines(self.proc.stderr, forward) if read_err else None  # type: ignore[arg-type]

    @property
    def pid(self) -> int:
        return self.proc.pid

    def send(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout: float) -> tuple[int, dict[str, Any] | None]:
        """Wait for the exit (SIGKILL after ``timeout``); exit code and the last JSON line of stdout."""
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.out.join()
        if self.err is not None:
            self.err.join()
        return self.proc.returncode, last_json(self.out.text())

    def stop(self, timeout: float = STOP_TIMEOUT_S, sig: int = signal.SIGTERM) -> tuple[int, dict[str, Any] | None]:
        """``sig`` (default SIGTERM: the clean stop), then :meth:`wait`."""
        self.send(sig)
        return self.wait(timeout)

    def kill(self) -> int:
        self.send(signal.SIGKILL)
        return self.wait(10)[0]

    def stderr_text(self) -> str:
        return "" if self.err is None else self.err.text()


class Plant(Child):
    """``auvftc sim --json`` as a child; ``port`` from its listening line (CommandError, with the
    end of its stderr, if it does not announce one within ``timeout``)."""

    def __init__(self, config: str | Path, *args: str, mode: str | None = None, port: int | None = None,
                 timeout: float = START_TIMEOUT_S, forward: IO[str] | None = None):
        from auvftc.contract import LISTENING, listening_port  # (pymavlink: only where a plant starts)

        self.config = config
        extra = [*(("--mode", mode) if mode else ()), *(("--port", str(port)) if port is not None else ())]
        super().__init__(auvftc_cmd("sim", config, *extra, "--json", *args))
        assert self.err is not None
        found = None
        if self.err.wait_for(LISTENING, timeout) is not None:
            found = next(p for _, line in list(self.err.lines) if (p := listening_port(line)) is not None)
        self.err.forward = forward  # from now on (what came before is in ``err``)
        if found is None:
            self.kill()
            raise CommandError(f"the SITL plant did not start (exit {self.proc.returncode})"
                               + (f": {self.stderr_text()[-2000:]}" if self.stderr_text() else ""), exit_code=1)
        self.port: int = found

    def pause(self) -> None:
        self.send(signal.SIGSTOP)

    def resume(self) -> None:
        self.send(signal.SIGCONT)

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGTERM) -> tuple[int, dict[str, Any] | None]:
        self.resume()  # a paused plant cannot act on the signal
        return super().stop(timeout, sig)


class ServiceProc(Child):
    """``auvftc run --json`` against a plant on ``port`` of 127.0.0.1, logging to ``log_dir``."""

    def __init__(self, config: str | Path, port: int, log_dir: str | Path | None, *extra: str,
                 preexec_fn: Callable[[], None] | None = None):
        args = ["--connection", f"udpout:127.0.0.1:{port}", *(("--log-dir", str(log_dir)) if log_dir else ()),
                "--json", *extra]
        self.t_start = time.monotonic()
        self.log_dir = None if log_dir is None else Path(log_dir)
        super().__init__(auvftc_cmd("run", config, *args), preexec_fn=preexec_fn)

    def stop(self, timeout: float = SERVICE_STOP_TIMEOUT_S,
             sig: int = signal.SIGTERM) -> tuple[int, dict[str, Any] | None]:
        """SIGTERM (default), then :meth:`wait` up to the time systemd would give the service."""
        return super().stop(timeout, sig)

    def wait_tracking(self, timeout: float = START_TIMEOUT_S) -> float:
        """Monotonic time of the "tracking at" line (RuntimeError with its stderr if none)."""
        t = self.err.wait_for("tracking at", timeout) if self.err is not None else None
        if t is None:
            self.kill()
            raise RuntimeError(f"the service did not start tracking:\n{self.stderr_text()[-3000:]}")
        return t

    def rss_kb(self) -> int | None:
        """Resident set size of the service process [kB] (Linux /proc)."""
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        except OSError:
            return None
        return None

    def logs(self) -> list[Path]:
        """The MCAP files in ``log_dir``, oldest first."""
        if self.log_dir is None:
            return []
        return sorted(self.log_dir.glob("*.mcap"), key=lambda p: p.stat().st_mtime)
