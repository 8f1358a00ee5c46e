"""systemd notify protocol client (sd_notify(3)) without a dependency.

``NOTIFY_SOCKET`` is a filesystem path or an abstract socket name starting with ``@``.
``notify`` never raises: outside systemd (no socket) or on any error it returns False.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Mapping


class SdNotifier:
    def __init__(self, env: Mapping[str, str] = os.environ):
        addr = env.get("NOTIFY_SOCKET", "")
        self._addr: str | None = "\0" + addr[1:] if addr.startswith("@") else (addr or None)
        self._env = env
        self._sock: socket.socket | None = None
        self._watchdog_s: float | None = None  # half the interval (inf: no watchdog)
        self._next_pet = 0.0

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    def notify(self, state: str) -> bool:
        """Send one state string such as ``READY=1`` or ``WATCHDOG=1``; True if it was sent."""
        if self._addr is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(state.encode(), self._addr)
            return True
        except (OSError, ValueError):
            return False

    def watchdog_interval_s(self) -> float | None:
        """The watchdog timeout from ``WATCHDOG_USEC`` [s], None if off or meant for another pid.

        Pet the watchdog at about half this interval.
        """
        pid = self._env.get("WATCHDOG_PID")
        try:
            if pid and int(pid) != os.getpid():
                return None
            usec = int(self._env.get("WATCHDOG_USEC", ""))
        except ValueError:
            return None
        return usec / 1e6 if usec > 0 else None

    def pet_watchdog(self) -> None:
        """``WATCHDOG=1``, at most every half watchdog interval (``time.monotonic``)."""
        now_s = time.monotonic()
        if self._watchdog_s is None:
            wd = self.watchdog_interval_s()
            self._watchdog_s = math.inf if wd is None else wd / 2
        if now_s >= self._next_pet:
            self._next_pet = now_s + self._watchdog_s
            if self._watchdog_s < math.inf:
                self.notify("WATCHDOG=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
