"""The vehicle's clock against the service's, as the service keeps it (docs/mavlink.md, "Vehicle
time"): TIMESYNC requests at ``link.timesync_rate_hz`` and their replies, the vehicle's own
TIMESYNC requests answered as a ground station does, the stamps of its streams
(``timesync.VehicleClock``: the estimate and its steps), the measured delay from a setpoint to its
effect given to the pilot (half the best round trip, when ``observer.setpoint_delay_s`` is not
set; lockstep: none, the plant waits for the setpoint), ``/vehicle_time`` and the run's stats.
"""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.service.codes import Code
from auvftc.service.events import EventLog, Sender, Sink
from auvftc.service.io import topics
from auvftc.service.loop import ms_quantiles
from auvftc.service.timesync import StepEvent, VehicleClock

STAMPED = ("GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED")  # time_boot_ms: the vehicle's clock


class VehicleTime:
    """Feed it the stamped messages (:meth:`on_stamped`) and TIMESYNC (:meth:`on_timesync`); run
    :meth:`requests` as a task. ``set_setpoint_delay``: the pilot's (None: the delay is configured,
    or lockstep)."""

    def __init__(self, clock_ns: Callable[[], int], events: EventLog,
                 set_setpoint_delay: Callable[[float], None] | None):
        self.clock_ns = clock_ns
        self.events = events
        self.set_setpoint_delay = set_setpoint_delay
        self.vclock = VehicleClock()
        self.link: Sender | None = None
        self.recorder: Sink | None = None
        self._ts1_sent: collections.deque[int] = collections.deque(maxlen=8)  # our open requests
        self._pose_age_ns: collections.deque[float] = collections.deque(maxlen=100_000)

    def on_stamped(self, m: Any, t_ns: int) -> None:
        """A message with the vehicle's ``time_boot_ms`` (``STAMPED``), received at ``t_ns``."""
        self._step(self.vclock.on_stamp(m.time_boot_ms, t_ns))

    def fix_accepted(self, boot_ms: int, t_ns: int) -> None:
        """An accepted position fix: its age (the stats' ``pose_age_ms``)."""
        age = self.vclock.age_ns(boot_ms, t_ns)
        if age is not None:
            self._pose_age_ns.append(age)

    def on_timesync(self, m: Any, t_ns: int) -> None:
        """A TIMESYNC: the vehicle's answer to one of our requests (its clock), or its own request
        (answered with ours, as a ground station does)."""
        if m.tc1 == 0:
            if self.link is not None:
                self.link.send(mavlink.MAVLink_timesync_message(self.clock_ns(), m.ts1))
            return
        if m.ts1 not in self._ts1_sent:
            self.vclock.ignored += 1
            return
        self._step(self.vclock.on_timesync(m.tc1, m.ts1, t_ns))
        est = self.vclock.estimate
        if est is not None and est.source == "timesync" and self.set_setpoint_delay is not None:
            self.set_setpoint_delay(est.uncertainty_ns / 1e9)  # half the best round trip
        if est is not None and self.recorder is not None:
            self.recorder.write("/vehicle_time", t_ns, topics.vehicle_time_message(est, t_ns - m.ts1))

    async def requests(self, rate_hz: float) -> None:
        """TIMESYNC(tc1 = 0, ts1 = our clock) at ``rate_hz``: ArduPilot answers with its boot time."""
        while True:
            ts1 = self.clock_ns()
            self._ts1_sent.append(ts1)
            if self.link is not None:
                self.link.send(mavlink.MAVLink_timesync_message(0, ts1))
            await asyncio.sleep(1.0 / rate_hz)

    def _step(self, step: StepEvent | None) -> None:
        if step is not None:
            self.events(Code.CLOCK_ESTIMATE_STEP, f"vehicle clock stepped {step.step_ns / 1e6:+.1f} ms against ours "
                        f"({step.source}): offset estimate restarted", "warning", statustext=False)

    def stats(self, stream_steps: int) -> dict[str, Any]:
        """The vehicle clock estimate and the ages of the accepted position fixes [ms]
        (``stream_steps``: the clock steps the streams' stamps made, ``supervision``)."""
        est, vc = self.vclock.estimate, self.vclock
        return {"source": None if est is None else est.source,
                "offset_ms": None if est is None else est.offset_ns / 1e6,
                "uncertainty_ms": None if est is None else est.uncertainty_ns / 1e6,
                "drift_ppm": None if est is None else est.drift_ppm,
                "timesync_replies": vc.replies, "ignored": vc.ignored, "steps": vc.steps,
                "stream_steps": stream_steps,
                "pose_age_ms": ms_quantiles(self._pose_age_ns)}
