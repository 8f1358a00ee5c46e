"""Stream rates (pure): what the vehicle sends against what was requested.

:class:`RateMonitor` counts vehicle messages by id; :meth:`RateMonitor.check` closes a window
(``link.rate_check_s`` on the service clock) and says, per requested stream, the achieved
rate, which lines are worth showing (the first window, and every window below
``RATE_SHORTFALL`` of the request) and which streams to request again.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field

from auvftc.service.decode import msg_id, msg_name

RATE_SHORTFALL = 0.8


def requested_rates(stream_rates: Mapping[str, float]) -> dict[int, float]:
    """``link.stream_rates`` (name -> Hz) as msg id -> Hz, streams at 0 left out."""
    return {msg_id(name): float(rate) for name, rate in stream_rates.items() if rate > 0}


@dataclass(frozen=True)
class RateCheck:
    """One window's verdict."""

    achieved: dict[str, float]  # name -> Hz
    lines: list[str]  # for the operator
    short: list[int]  # msg ids to request again


@dataclass
class RateMonitor:
    requested: dict[int, float]
    achieved: dict[str, float] = field(default_factory=dict)
    counts: Counter[int] = field(default_factory=Counter)

    def count(self, i: int) -> None:
        self.counts[i] += 1

    def reset(self) -> None:
        """Start a window now (counts so far dropped)."""
        self.counts = Counter()

    def check(self, window_s: float) -> RateCheck:
        """Close the window of ``window_s`` seconds and start the next."""
        counts, self.counts = self.counts, Counter()
        lines, short = [], []
        for i, rate in self.requested.items():
            got = counts[i] / window_s
            name = msg_name(i)
            low = got < RATE_SHORTFALL * rate
            if name not in self.achieved or low:
                lines.append(f"{name}: {got:.1f} Hz (requested {rate:g} Hz)")
            self.achieved[name] = got
            if low:
                short.append(i)
        return RateCheck(dict(self.achieved), lines, short)
