"""Vehicle time: the offset between the vehicle's boot clock and the service clock (pure).

``offset = vehicle_ns - service_ns`` at one instant, so a sample the vehicle stamped
``time_boot_ms`` was taken at service time ``time_boot_ms * 1e6 - offset`` and its age now is
``now - that``. Two sources, the first preferred:

- **TIMESYNC round trips.** We send ``TIMESYNC(tc1 = 0, ts1 = our time [ns])``; ArduPilot answers
  with ``tc1`` = its boot time [ns] and our ``ts1`` echoed. Assuming the two legs take as long,
  ``offset = tc1 - (ts1 + t_recv) / 2``, within ``+- rtt / 2``.
- **Passive**, for a vehicle that does not answer: each stamped message gives
  ``time_boot - t_recv = offset - delay <= offset`` (delay >= 0), so the largest over the window
  is the estimate, biased low by the shortest delay seen (unknown: the uncertainty is reported as
  the spread of the window's samples, a loose bound).

The estimate is a straight line (offset at the newest sample, drift) fitted through the window's
best round trips (rtt at most twice the window's shortest), which keeps the clocks' drift out of
the ages. A sample whose offset is farther than ``step_ms`` from the line, twice in a row, is a
clock step (vehicle reboot, time re-sync): the window restarts from it and :meth:`update`
reports the step.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

WINDOW_S = 60.0  # samples older than this leave the fit [s]
STEP_CONFIRM = 2  # residuals beyond step_ms in a row that make a step
RTT_KEEP = 2.0  # round trips up to this multiple of the window's shortest enter the fit


@dataclass(frozen=True)
class TimeEstimate:
    """The current estimate: ``offset_ns`` at service time ``t_ns``, ``drift_ppm`` (vehicle clock
    rate - 1, in 1e-6), ``uncertainty_ns`` (half the best round trip, or the passive spread)."""

    t_ns: int
    offset_ns: float
    drift_ppm: float
    uncertainty_ns: float
    source: str  # "timesync" or "passive"
    samples: int

    def offset_at(self, t_ns: int) -> float:
        return self.offset_ns + self.drift_ppm * 1e-6 * (t_ns - self.t_ns)


@dataclass(frozen=True)
class StepEvent:
    """A step of the vehicle clock against ours (reboot, re-sync)."""

    t_ns: int
    step_ns: float
    source: str


class VehicleClock:
    """Offset and drift of the vehicle clock from TIMESYNC replies and message stamps."""

    def __init__(self, step_ms: float = 50.0, window_s: float = WINDOW_S):
        self.step_ns = step_ms * 1e6
        self.window_ns = int(window_s * 1e9)
        self._rt: deque[tuple[int, float, float]] = deque()  # (t_recv, offset, rtt)
        self._passive: deque[tuple[int, float]] = deque()  # (t_recv, time_boot - t_recv)
        self._pending: dict[str, list[tuple]] = {"timesync": [], "passive": []}
        self.estimate: TimeEstimate | None = None
        self.steps = 0
        self.replies = 0
        self.ignored = 0  # replies to no request of ours, or implausible

    # ------------------------------------------------------------------ input
    def on_timesync(self, tc1_ns: int, ts1_ns: int, t_recv_ns: int) -> StepEvent | None:
        """A TIMESYNC reply (``tc1`` != 0) to our request sent at ``ts1``."""
        rtt = t_recv_ns - ts1_ns
        if tc1_ns <= 0 or rtt < 0 or rtt > self.window_ns:
            self.ignored += 1
            return None
        self.replies += 1
        return self._add("timesync", (t_recv_ns, tc1_ns - (ts1_ns + t_recv_ns) / 2, float(rtt)))

    def on_stamp(self, time_boot_ms: int, t_recv_ns: int) -> StepEvent | None:
        """A message the vehicle stamped (``time_boot_ms``), received at ``t_recv_ns``."""
        return self._add("passive", (t_recv_ns, time_boot_ms * 1e6 - t_recv_ns))

    # ------------------------------------------------------------------ output
    def sample_time_ns(self, time_boot_ms: int) -> float | None:
        """Service time at which the vehicle took a sample stamped ``time_boot_ms`` (None: no estimate)."""
        est = self.estimate
        if est is None:
            return None
        t_v = time_boot_ms * 1e6
        return t_v - est.offset_at(int(t_v - est.offset_ns))

    def age_ns(self, time_boot_ms: int, now_ns: int) -> float | None:
        """How old, at ``now_ns``, a sample stamped ``time_boot_ms`` is (None: no estimate)."""
        t = self.sample_time_ns(time_boot_ms)
        return None if t is None else now_ns - t

    # ------------------------------------------------------------------ internals
    def _add(self, source: str, sample: tuple) -> StepEvent | None:
        """One sample ``(t_recv, offset[, rtt])``: an outlier of the current line is held back
        (``STEP_CONFIRM`` in a row that agree with each other are a step: the window restarts from
        them); the rest enter the window and the line is refitted."""
        t_ns, offset = sample[0], sample[1]
        timed = source == "timesync"
        if not timed and self._rt:  # round trips are the better source: stamps only wait as a fallback
            self._passive.append(sample)
            self._trim(t_ns)
            return None
        est, pending, step = self.estimate, self._pending[source], None
        if est is not None and (est.source == "timesync") == timed:
            residual = offset - est.offset_at(t_ns)
            if abs(residual) > self.step_ns + est.uncertainty_ns:
                if pending and abs(pending[-1][1] - offset) > self.step_ns:
                    pending.clear()  # outliers that disagree with each other: noise, not a step
                pending.append(sample)
                if len(pending) < STEP_CONFIRM:
                    return None
                self.steps += 1
                step = StepEvent(t_ns, residual, source)
                self._rt.clear()
                self._passive.clear()
                (self._rt if timed else self._passive).extend(pending)
                pending.clear()
                self._refit(t_ns)
                return step
        pending.clear()
        (self._rt if timed else self._passive).append(sample)
        self._trim(t_ns)
        self._refit(t_ns)
        return step

    def _trim(self, now_ns: int) -> None:
        for q in (self._rt, self._passive):
            while q and q[0][0] < now_ns - self.window_ns:
                q.popleft()

    def _refit(self, now_ns: int) -> None:
        if self._rt:
            best = min(r for _, _, r in self._rt)
            pts = [(t, o) for t, o, r in self._rt if r <= RTT_KEEP * best + 1e5]
            offset, drift = _line(pts, now_ns)
            self.estimate = TimeEstimate(now_ns, offset, drift, best / 2, "timesync", len(self._rt))
        elif self._passive:
            offsets = [o for _, o in self._passive]
            top = max(offsets)
            self.estimate = TimeEstimate(now_ns, top, 0.0, top - min(offsets), "passive", len(offsets))


def _line(pts: list[tuple[int, float]], at_ns: int) -> tuple[float, float]:
    """Least-squares offset(t) = a + b (t - at): (offset at ``at_ns``, slope in ppm)."""
    n = len(pts)
    if n < 3 or pts[-1][0] - pts[0][0] < 5e9:  # too short a span to tell drift from noise
        return sum(o for _, o in pts) / n, 0.0
    xs = [(t - at_ns) * 1e-9 for t, _ in pts]
    mx, my = sum(xs) / n, sum(o for _, o in pts) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    sxy = sum((x - mx) * (o - my) for x, (_, o) in zip(xs, pts))
    b = sxy / sxx  # ns per s
    return my - b * mx, b * 1e-3
