"""Clocks: time is injected so the loop runs on wall time in deployment and exactly in tests.

All clocks give integer nanoseconds; ``sleep_until`` is the only way the loop waits.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int: ...

    async def sleep_until(self, t_ns: int) -> None: ...


class MonotonicClock:
    """Deployment clock: ``time.monotonic_ns`` and asyncio sleeps."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    async def sleep_until(self, t_ns: int) -> None:
        delay = (t_ns - time.monotonic_ns()) / 1e9
        if delay > 0:
            await asyncio.sleep(delay)


class ManualClock:
    """Test/lockstep clock: time moves only when ``advance``/``set`` is called.

    Waiters in ``sleep_until`` wake as soon as the clock reaches their deadline.
    """

    def __init__(self, start_ns: int = 0):
        self._t = int(start_ns)
        self._waiters: list[tuple[int, asyncio.Future[None]]] = []

    def now_ns(self) -> int:
        return self._t

    def set(self, t_ns: int) -> None:
        if t_ns < self._t:
            raise ValueError("ManualClock cannot go backwards")
        self._t = int(t_ns)
        still = []
        for deadline, fut in self._waiters:
            if deadline <= self._t:
                if not fut.done():
                    fut.set_result(None)
            else:
                still.append((deadline, fut))
        self._waiters = still

    def advance(self, dt_ns: int) -> None:
        self.set(self._t + int(dt_ns))

    async def sleep_until(self, t_ns: int) -> None:
        if t_ns <= self._t:
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiters.append((t_ns, fut))
        await fut
