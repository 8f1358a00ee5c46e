"""Signals and the graceful stop (``auvftc run``, docs in ``service/app.py``).

SIGTERM/SIGINT -> graceful stop within ``SHUTDOWN_S`` (:class:`ShutdownDeadline`); a second SIGINT
shortens the deadline to ``SECOND_SIGNAL_S`` but the stop still sends neutral and finishes the
log. SIGUSR1 = operator stop (neutral, hold), SIGUSR2 = operator resume (also leaves a latched
failsafe stop, a conflict stop or an origin-reset stop: the caller's ``on_resume``).
"""

from __future__ import annotations

import asyncio
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from auvftc.service.codes import Code
from auvftc.service.events import EventLog

SHUTDOWN_S = 8.0  # the whole graceful stop: neutral, STOPPING=1, tasks, log finished (systemd: TimeoutStopSec=15s)
SECOND_SIGNAL_S = 2.0  # a second SIGINT: what is left of the stop, at most


class ShutdownDeadline:
    """Bounds the graceful stop: a thread that ends the process if the stop overruns.

    :meth:`start` arms it (``SHUTDOWN_S``), :meth:`shorten` moves it closer (second signal),
    :meth:`done` disarms it. Only a stop that passes its deadline is cut short (``os._exit``).
    """

    def __init__(self, budget_s: float = SHUTDOWN_S, on_overrun: Any = None):
        self.budget_s = budget_s
        self.deadline: float | None = None
        self._cut: float | None = None
        self._done = threading.Event()
        self._changed = threading.Event()
        self._on_overrun = on_overrun or self._overrun
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None:
            return
        self.deadline = time.monotonic() + self.budget_s
        if self._cut is not None:
            self.deadline = min(self.deadline, self._cut)
        self._thread = threading.Thread(target=self._watch, name="shutdown-deadline", daemon=True)
        self._thread.start()

    def shorten(self, left_s: float) -> None:
        cut = time.monotonic() + left_s
        self._cut = cut if self._cut is None else min(self._cut, cut)
        if self.deadline is not None:
            self.deadline = min(self.deadline, cut)
            self._changed.set()

    def left_s(self) -> float:
        """Seconds left (the whole budget before :meth:`start`)."""
        if self.deadline is None:
            return self.budget_s if self._cut is None else min(self.budget_s, self._cut - time.monotonic())
        return self.deadline - time.monotonic()

    def done(self) -> None:
        self._done.set()
        self._changed.set()

    def _watch(self) -> None:
        while not self._done.is_set():
            left = self.left_s()
            if left <= 0:
                self._on_overrun()
                return
            self._changed.wait(left)
            self._changed.clear()

    def _overrun(self) -> None:
        print(f"auvftc run: stop did not finish within its deadline ({self.budget_s:g} s): exiting now",
              file=sys.stderr, flush=True)
        os._exit(1)


class Operator:
    """The signals' handlers (module docstring): :attr:`stop_requested` ends the run,
    :attr:`stopped` is the operator stop in force (a conflict stop sets it too)."""

    def __init__(self, deadline: ShutdownDeadline, events: EventLog, on_resume: Callable[[], None]):
        self.deadline = deadline
        self.events = events
        self.on_resume = on_resume
        self.stopped = False
        self.stop_requested: asyncio.Event | None = None
        self._sigints = 0

    def install(self, install: bool = True) -> None:
        """Install (or, False, remove) the handlers on the running event loop."""
        loop = asyncio.get_running_loop()
        if install:
            self.stop_requested = asyncio.Event()
        handlers = {signal.SIGTERM: self.request_stop, signal.SIGINT: self._sigint,
                    signal.SIGUSR1: lambda: self.operator(True), signal.SIGUSR2: lambda: self.operator(False)}
        for sig, handler in handlers.items():
            if install:
                loop.add_signal_handler(sig, handler)
            else:
                loop.remove_signal_handler(sig)

    def request_stop(self) -> None:
        if self.stop_requested is not None:
            self.stop_requested.set()

    def _sigint(self) -> None:
        self._sigints += 1
        if self._sigints > 1:
            self.deadline.shorten(SECOND_SIGNAL_S)  # hurry, but still neutral + log finished
        self.request_stop()

    def operator(self, stop: bool) -> None:
        """SIGUSR1 (``stop``) / SIGUSR2."""
        self.stopped = stop
        if not stop:
            self.on_resume()
        self.events(Code.OPERATOR_STOP if stop else Code.OPERATOR_RESUME,
                    "operator stop" if stop else "operator resume", "warning" if stop else "info")
