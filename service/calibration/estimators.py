"""Velocity from successive poses: least-squares slopes over trailing windows (the manoeuvre
pilot's speed, yaw-rate and, 4-DOF, depth limits)."""

from __future__ import annotations

from collections import deque

from auvftc.service.core.frames import wrap

SPEED_WINDOW_S = 0.5  # speed: least-squares slope of x, y over this much of the latest poses
YAW_WINDOW_S = 0.3  # yaw rate: the same over the unwrapped heading


class SlidingSlope:
    """Least-squares slopes d(values)/dt over a trailing time window, from running sums.

    Times should be small (relative to a start: the sums hold t^2); the sums are rebuilt from the
    stored points every ``REBUILD`` additions so rounding cannot accumulate."""

    REBUILD = 1000

    def __init__(self, window_s: float, width: int):
        self.window_s = window_s
        self.width = width
        self._pts: deque[tuple[float, tuple[float, ...]]] = deque()
        self._added = 0
        self._reset()

    def _reset(self) -> None:
        self.n, self.st, self.stt = 0, 0.0, 0.0
        self.sv = [0.0] * self.width
        self.stv = [0.0] * self.width

    def _acc(self, t: float, vs: tuple[float, ...], sign: float) -> None:
        self.n += 1 if sign > 0 else -1
        self.st += sign * t
        self.stt += sign * t * t
        for k, v in enumerate(vs):
            self.sv[k] += sign * v
            self.stv[k] += sign * t * v

    def add(self, t: float, *vs: float) -> None:
        self._pts.append((t, vs))
        self._acc(t, vs, 1.0)
        while self._pts[0][0] < t - self.window_s - 1e-9:
            self._acc(*self._pts.popleft(), -1.0)
        self._added += 1
        if self._added % self.REBUILD == 0:
            self._reset()
            for p in self._pts:
                self._acc(*p, 1.0)

    def slopes(self) -> list[float]:
        """Zeros until the window holds two distinct times."""
        n = self.n
        den = n * self.stt - self.st * self.st if n >= 2 else 0.0
        if den <= 1e-12 * max(1.0, n * self.stt):
            return [0.0] * self.width
        return [(n * tv - self.st * v) / den for v, tv in zip(self.sv, self.stv)]


class RateEstimator:
    """Velocity from successive poses: least-squares slopes over trailing windows.

    Fed once per control tick with the latest pose (a fix repeated between GPS samples is a
    staircase; the slope over a window of several samples still measures its speed)."""

    def __init__(self, speed_window_s: float = SPEED_WINDOW_S, yaw_window_s: float = YAW_WINDOW_S):
        self._pos = SlidingSlope(speed_window_s, 2)
        self._yaw = SlidingSlope(yaw_window_s, 1)
        self._depth = SlidingSlope(speed_window_s, 1)
        self._psi: float | None = None
        self._psi_u = 0.0

    def add(self, t: float, x: float, y: float, psi: float, z: float | None = None) -> None:
        """t relative to a start [s]; x, y [m]; psi [rad] (unwrapped here); z the depth [m] (4-DOF)."""
        self._psi_u = psi if self._psi is None else self._psi_u + wrap(psi - self._psi)
        self._psi = psi
        self._pos.add(t, x, y)
        self._yaw.add(t, self._psi_u)
        if z is not None:
            self._depth.add(t, z)

    def heave_rate(self) -> float:
        """The depth's rate (heave velocity, down positive) [m/s]."""
        return self._depth.slopes()[0]

    def ned_velocity(self) -> tuple[float, float]:
        """(north, east) speed [m/s]."""
        vn, ve = self._pos.slopes()
        return vn, ve

    def yaw_rate(self) -> float:
        """[rad/s]"""
        return self._yaw.slopes()[0]
