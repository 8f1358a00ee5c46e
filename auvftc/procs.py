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
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import Any

PR_SET_PDEATHSIG = 1
STOP_TIMEOUT_S = 5.0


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
