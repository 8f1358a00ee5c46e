"""The simulated vehicle: plant + disturbances + actuators, advanced with RK4 under a held tau.

One implementation for `auvftc simulate` and the SITL endpoint. Time is the vehicle's own
(``t`` seconds since start); nothing here reads a clock.
"""

from __future__ import annotations

import math

import numpy as np

from auvftc.schema import Config
from auvftc.sim_bridge.plant import plant_model, xdot


class Disturbance:
    """d(t) = A sin(w t) + band-limited random force; current_ned(t) slowly varying.

    The random part is a first-order Gauss-Markov process sampled at the plant rate and held
    within a step (deterministic for a seed).
    """

    def __init__(self, cfg: Config, dt: float):
        dc = cfg.disturbance
        self.amp = np.array(dc.sine_amplitude)
        self.omega = dc.sine_omega
        self.current = np.array(dc.current_ned, dtype=float)
        self.cur_var = dc.current_variation
        self.cur_period = dc.current_period_s
        self.std = np.array(dc.random_std)
        self.a = math.exp(-2.0 * math.pi * dc.random_bandwidth_hz * dt)
        self.rng = np.random.default_rng(dc.seed)
        self.w = np.zeros(3)

    def advance(self) -> None:
        if self.std.any():
            self.w = self.a * self.w + math.sqrt(1.0 - self.a**2) * self.std * self.rng.standard_normal(3)

    def force(self, t: float) -> np.ndarray:
        return self.amp * math.sin(self.omega * t) + self.w

    def current_ned(self, t: float) -> np.ndarray:
        if self.cur_var == 0.0:
            return self.current
        speed = float(np.hypot(*self.current))
        direction = self.current / speed if speed > 0 else np.array([1.0, 0.0])
        return self.current + direction * self.cur_var * math.sin(2.0 * math.pi * t / self.cur_period)


class SimulatedVehicle:
    """State x = [x, y, psi, u, v, r]; ``step(dt, tau)`` integrates at the plant rate."""

    def __init__(self, cfg: Config):
        pc = cfg.plant
        self.params = plant_model(pc)
        self.h = 1.0 / pc.rate_hz
        ini = pc.initial
        self.x = np.array([ini.x, ini.y, math.radians(ini.yaw_deg), ini.u, ini.v, ini.r], dtype=float)
        self.t = 0.0
        self.lag = pc.thruster_lag_s
        self.limits = None if pc.thrust_limits is None else np.array(pc.thrust_limits)
        self.tau_actual = np.zeros(3)  # what the thrusters deliver (after lag and limits)
        self.dist = Disturbance(cfg, self.h)
        self._steps = 0

    def step(self, dt: float, tau_cmd: np.ndarray) -> None:
        """Advance by dt (rounded to whole plant steps) holding the commanded tau (ZOH).

        Classical RK4 of :func:`plant.xdot` written out on plain floats (with a 6-state plant,
        numpy's per-call overhead costs ~5x the arithmetic); tests/reference/plant.py holds the
        same step in numpy (matrix form of eq. (1), generic RK4) and the tests compare them.
        """
        tc0, tc1, tc2 = (float(v) for v in tau_cmd)
        if self.limits is not None:  # clip to +-limits
            l0, l1, l2 = (float(v) for v in self.limits)
            tc0, tc1, tc2 = min(max(tc0, -l0), l0), min(max(tc1, -l1), l1), min(max(tc2, -l2), l2)
        n = max(1, round(dt / self.h))
        h, p, dist = self.h, self.params, self.dist
        half = 0.5 * h
        sixth = h / 6.0
        lag = 1.0 - math.exp(-h / self.lag) if self.lag > 0.0 else None
        ta0, ta1, ta2 = (float(v) for v in self.tau_actual)
        amp0, amp1, amp2 = (float(v) for v in dist.amp)
        w_dist = dist.omega
        x, y, psi, u, v, r = (float(e) for e in self.x)
        random = bool(dist.std.any())  # else w stays at 0 and advance() is a no-op
        steady = dist.cur_var == 0.0  # else the current varies with t
        vn, ve = (float(e) for e in dist.current_ned(self.t))
        w0, w1, w2 = (float(e) for e in dist.w)
        sin = math.sin
        t0 = self.t
        for _ in range(n):
            if lag is None:
                ta0, ta1, ta2 = tc0, tc1, tc2
            else:  # first-order thruster lag
                ta0, ta1, ta2 = ta0 + (tc0 - ta0) * lag, ta1 + (tc1 - ta1) * lag, ta2 + (tc2 - ta2) * lag
            if random:
                dist.advance()
                w0, w1, w2 = (float(e) for e in dist.w)
            if not steady:
                vn, ve = (float(e) for e in dist.current_ned(t0))
            # k1 .. k4 of x_dot = f(t, x) with tau held and d(t) = A sin(w t) + w_random
            s0 = sin(w_dist * t0)
            fx, fy, fn = ta0 + (amp0 * s0 + w0), ta1 + (amp1 * s0 + w1), ta2 + (amp2 * s0 + w2)
            a0, a1, a2, a3, a4, a5 = xdot(psi, u, v, r, fx, fy, fn, vn, ve, p)
            s1 = sin(w_dist * (t0 + half))
            fx, fy, fn = ta0 + (amp0 * s1 + w0), ta1 + (amp1 * s1 + w1), ta2 + (amp2 * s1 + w2)
            b0, b1, b2, b3, b4, b5 = xdot(psi + half * a2, u + half * a3, v + half * a4, r + half * a5,
                                          fx, fy, fn, vn, ve, p)
            c0, c1, c2, c3, c4, c5 = xdot(psi + half * b2, u + half * b3, v + half * b4, r + half * b5,
                                          fx, fy, fn, vn, ve, p)
            s4 = sin(w_dist * (t0 + h))
            fx, fy, fn = ta0 + (amp0 * s4 + w0), ta1 + (amp1 * s4 + w1), ta2 + (amp2 * s4 + w2)
            d0, d1, d2, d3, d4, d5 = xdot(psi + h * c2, u + h * c3, v + h * c4, r + h * c5,
                                          fx, fy, fn, vn, ve, p)
            x += sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            y += sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            psi += sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            u += sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            v += sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
            r += sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            self._steps += 1
            t0 = self._steps * h
        self.t = t0
        self.tau_actual = np.array([ta0, ta1, ta2])
        self.x = np.array([x, y, psi, u, v, r])

    @property
    def eta(self) -> np.ndarray:
        return self.x[:3]

    @property
    def nu(self) -> np.ndarray:
        return self.x[3:]
