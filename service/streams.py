"""The vehicle's streams as the service asks for them: ``link.stream_rates`` and the readiness
streams requested at start-up (``preflight``), the achieved rates measured on the service clock
every ``link.rate_check_s`` (``rates.RateMonitor``) and what falls short asked for again, and
every stream asked for again after a reboot (a rebooted autopilot forgets the rates).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any

from auvftc.schema import LinkConfig
from auvftc.service import preflight
from auvftc.service.clock import Clock
from auvftc.service.rates import RateMonitor, requested_rates
from auvftc.service.supervision import Readiness

Spawn = Callable[[Coroutine[Any, Any, None]], "asyncio.Task[None]"]


class Streams:
    """:meth:`request` at start-up, :meth:`monitor` as a task, :meth:`rerequest` after a reboot
    (once :attr:`ready`; one request at a time)."""

    def __init__(self, lc: LinkConfig, stream_rates: dict[str, float], clock: Clock, readiness: Readiness,
                 note: preflight.Event, stderr: Callable[[str], None]):
        self.lc = lc
        self.clock = clock
        self.readiness = readiness
        self.note = note
        self.stderr = stderr
        self.rates = RateMonitor(requested_rates(stream_rates))
        self.link: preflight.Link | None = None
        self.ready = False  # start-up is over: a reboot's re-request is ours to make
        self._rerequest: asyncio.Task[None] | None = None

    async def request(self) -> None:
        """The configured rates, and the readiness streams (waited for if the vehicle accepts them)."""
        assert self.link is not None
        await preflight.request_streams(self.link, self.rates.requested, self.lc, self.note)
        expect_ekf, expect_gps = await preflight.request_readiness(self.link, self.lc, self.note)
        self.readiness.expect_ekf = self.readiness.expect_ekf or expect_ekf
        self.readiness.expect_gps = self.readiness.expect_gps or expect_gps

    def rerequest(self, spawn: Spawn) -> None:
        """A rebooted autopilot forgot the stream rates: ask again (``spawn`` runs the request)."""
        if not self.ready or (self._rerequest is not None and not self._rerequest.done()):
            return
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # no running event loop (the handler used directly)
            return
        self._rerequest = spawn(self.request())

    async def monitor(self) -> None:
        """Measure achieved stream rates on the service clock; re-request what falls short."""
        assert self.link is not None
        window_s = self.lc.rate_check_s
        t_next = self.clock.now_ns()
        self.rates.reset()
        while True:
            t_next += round(window_s * 1e9)
            await self.clock.sleep_until(t_next)
            check = self.rates.check(window_s)
            for line in check.lines:
                self.stderr(line)
            if check.short:
                await preflight.request_streams(self.link, {i: self.rates.requested[i] for i in check.short},
                                                self.lc, self.note)
