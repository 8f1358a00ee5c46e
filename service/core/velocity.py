"""The vehicle's own velocity reports (its EKF's; ``observer.velocity_source``), validated.

ArduSub reports its estimate of the horizontal velocity in NED: ``GLOBAL_POSITION_INT`` vx, vy
[cm/s] and ``LOCAL_POSITION_NED`` vx, vy [m/s] (the one of ``link.position_source`` is read),
and the yaw rate in ``ATTITUDE`` yawspeed [rad/s]. Each is checked, every reject counted by
reason in :attr:`VelocityReports.rejects`:

``non_finite``    a NaN/inf field
``implausible``   a speed beyond ``failsafe.max_speed_mps``, or a yaw rate beyond ``MAX_RATE``
                  (what an int16 field of a non-finite number, -32768 cm/s, gives)

:meth:`VelocityReports.latest` gives (vn, ve, r) while both parts are at most
``observer.velocity_timeout_s`` old (service clock at reception), else None: the controller
then uses the observer's nu_hat. Time ``t_ns`` is the caller's; no clock is read here.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from auvftc.schema import Config

MAX_RATE = 2 * math.pi  # [rad/s]: no vehicle of this kind turns faster
POSITION_MSGS = {"global": "GLOBAL_POSITION_INT", "local": "LOCAL_POSITION_NED"}  # per link.position_source


class VelocityReports:
    """Feed it vehicle messages; :meth:`latest` is the newest valid, fresh report."""

    def __init__(self, cfg: Config):
        self.position_msg = POSITION_MSGS[cfg.link.position_source]
        self.kinds = ("ATTITUDE", self.position_msg)  # what :meth:`on_message` reads
        self.max_speed = cfg.failsafe.max_speed_mps
        self.timeout_ns = round(cfg.observer.velocity_timeout_s * 1e9)
        self.ned: tuple[float, float, int] | None = None  # (vn, ve [m/s], t_ns received)
        self.rate: tuple[float, int] | None = None  # (r [rad/s], t_ns received)
        self.rejects: Counter[str] = Counter()
        self.accepted = 0

    def on_message(self, msg: Any, t_ns: int) -> None:
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self.on_rate(float(msg.yawspeed), t_ns)
        elif kind == self.position_msg:
            scale = 0.01 if kind == "GLOBAL_POSITION_INT" else 1.0
            self.on_ned(float(msg.vx) * scale, float(msg.vy) * scale, t_ns)

    def on_ned(self, vn: float, ve: float, t_ns: int) -> None:
        """A NED velocity report [m/s] received at ``t_ns`` (the offline simulation calls this)."""
        if self._valid(math.hypot(vn, ve), self.max_speed):
            self.ned = (vn, ve, t_ns)

    def on_rate(self, r: float, t_ns: int) -> None:
        """A yaw-rate report [rad/s] received at ``t_ns``."""
        if self._valid(abs(r), MAX_RATE):
            self.rate = (r, t_ns)

    def _valid(self, size: float, limit: float) -> bool:
        if not math.isfinite(size):
            self.rejects["non_finite"] += 1
            return False
        if size > limit:
            self.rejects["implausible"] += 1
            return False
        self.accepted += 1
        return True

    def latest(self, now_ns: int) -> tuple[float, float, float] | None:
        """(vn, ve, r): the NED velocity [m/s] and the yaw rate [rad/s], None if either is missing
        or older than the timeout."""
        ned, rate = self.ned, self.rate
        if ned is None or rate is None or now_ns - ned[2] > self.timeout_ns or now_ns - rate[1] > self.timeout_ns:
            return None
        return ned[0], ned[1], rate[0]
