"""Delayed fixes, predicted to the instant the setpoint acts (pure).

A fix taken at time ``s`` (the vehicle's stamp on the service clock), used by the tick at ``t``
whose setpoint reaches the thrusters at ``t + ahead``::

    eta_pred = eta_meas + (eta_hat(t) - eta_hat(s)) + J(psi_hat) nu_hat * ahead

``eta_hat(s)`` comes from the history of the observer's own estimates (linear interpolation),
which already integrate every setpoint applied since ``s``. Fed to the observer (6) as the
measurement, ``eta_pred`` makes its innovation ``eta_meas - eta_hat(s)`` (plus the ahead term):
the fix corrects the estimate at the time it describes, never as if it were fresh. With
``s = t`` and ``ahead = 0`` the fix passes through unchanged.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque


class DelayCompensator:
    """The observer's recent estimates and the prediction of a delayed fix from them."""

    def __init__(self, history_s: float = 3.0):
        self.history_s = history_s
        self._t: deque[float] = deque()
        self._eta: deque[tuple[float, float, float]] = deque()
        self.compensated = 0
        self.too_old = 0  # fixes older than the history: used as they are

    def reset(self) -> None:
        """Forget the history (the observer was re-initialised)."""
        self._t.clear()
        self._eta.clear()

    def record(self, t: float, eta_hat: tuple[float, float, float]) -> None:
        """The observer's estimate valid at time ``t`` (increasing)."""
        if self._t and t <= self._t[-1]:
            self._t.pop()
            self._eta.pop()
        self._t.append(t)
        self._eta.append(eta_hat)
        while self._t and self._t[0] < t - self.history_s:
            self._t.popleft()
            self._eta.popleft()

    def estimate_at(self, s: float) -> tuple[float, float, float] | None:
        """eta_hat at time ``s``, interpolated; None outside the history."""
        ts = self._t
        if not ts or s < ts[0] or s > ts[-1]:
            return None
        i = bisect_left(ts, s)
        if ts[i] == s or i == 0:
            return self._eta[i]
        t0, t1 = ts[i - 1], ts[i]
        a, b = self._eta[i - 1], self._eta[i]
        w = (s - t0) / (t1 - t0)
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))

    def predict(self, eta_meas: tuple[float, float, float], s: float, t: float,
                eta_hat_now: tuple[float, float, float], nu_hat: tuple[float, float, float],
                ahead: float = 0.0) -> tuple[float, float, float]:
        """``eta_meas`` taken at ``s``, predicted to ``t + ahead`` (module docstring)."""
        x, y, psi = eta_meas
        if s < t:
            then = self.estimate_at(s)
            if then is None:
                self.too_old += 1
            else:
                self.compensated += 1
                x += eta_hat_now[0] - then[0]
                y += eta_hat_now[1] - then[1]
                psi += eta_hat_now[2] - then[2]
        if ahead > 0.0:
            u, v, r = nu_hat
            c, sn = math.cos(eta_hat_now[2]), math.sin(eta_hat_now[2])
            x += (c * u - sn * v) * ahead
            y += (sn * u + c * v) * ahead
            psi += r * ahead
        return (x, y, psi)
