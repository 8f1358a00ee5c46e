"""``--lockstep``: the plant's step markers (SYSTEM_TIME, its sim time) set the service clock, so
the loop ticks once per plant step. While start-up waits (:attr:`StepMarkers.idle`) each marker is
answered with a neutral setpoint, so the plant's time moves on; a repeated marker means our
setpoint was lost: the last one is sent again (docs/mavlink.md, "Lockstep")."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from auvftc.contract import lockstep_tag, manual_control
from auvftc.service.clock import ManualClock
from auvftc.service.loop import ControlLoop
from auvftc.service.step import NEUTRAL


class StepMarkers:
    """Call it with each marker's time [ns]."""

    def __init__(self, clock: ManualClock, loop: ControlLoop, target: int, send: Callable[[Any], None]):
        self.clock = clock
        self.loop = loop
        self.target = target
        self.send = send
        self.idle = False  # answer each marker with neutral (start-up waits)

    def __call__(self, t_ns: int) -> None:
        neutral = manual_control(NEUTRAL, self.target, lockstep_tag(t_ns // 1_000_000))
        now = self.clock.now_ns()
        if t_ns > now:
            self.clock.set(t_ns)
            if self.idle:
                self.send(neutral)
        elif t_ns == now and self.idle:
            self.send(neutral)  # the last one was lost
        elif t_ns == now and self.loop.last_setpoint_t_ns == t_ns:
            self.loop.resend()
