"""The simulated vehicle: plant + disturbances + actuators, advanced with RK4 under a held tau.

One implementation for `auvftc simulate` and the SITL endpoint. Time is the vehicle's own
(``t`` seconds since start); nothing here reads a clock.
"""

from __future__ import annotations

import math

import numpy as np

from auvftc.schema import Config
from auvftc.sim_bridge.noise import Noise
from auvftc.sim_bridge.plant import derivative, plant_model


class Disturbance:
    """d(t) = A sin(w t) + band-limited random force; current_ned(t) slowly varying.

    The random part is a first-order Gauss-Markov process sampled at the plant rate and held
    within a step (deterministic for a seed): w <- a w + sqrt(1 - a^2) std n, n ~ N(0, I3) drawn
    in blocks (:class:`Noise`).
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
        self.noise = Noise(self.rng)
        self.gain = (math.sqrt(1.0 - self.a**2) * self.std).tolist()  # sqrt(1 - a^2) std
        self.w = np.zeros(3)

    def advance(self) -> None:
        """One plant step of the random force (:meth:`SimulatedVehicle.step` inlines it)."""
        if self.std.any():
            a, (g0, g1, g2), (n0, n1, n2) = self.a, self.gain, self.noise.take(3)
            w0, w1, w2 = self.w.tolist()
            self.w = np.array([a * w0 + g0 * n0, a * w1 + g1 * n1, a * w2 + g2 * n2])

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
        # the step's constants, as floats
        self._xdot = derivative(self.params)
        self._limits = None if self.limits is None else self.limits.tolist()
        self._half, self._sixth = 0.5 * self.h, self.h / 6.0
        self._lag = 1.0 - math.exp(-self.h / self.lag) if self.lag > 0.0 else None
        self._amp = self.dist.amp.tolist()
        self._sine = any(self._amp)  # else A sin(w t) = 0 and the force is the same at every stage
        self._random = bool(self.dist.std.any())  # else w stays at 0 and advance() is a no-op

    def step(self, dt: float, tau_cmd: np.ndarray) -> None:
        """Advance by dt (rounded to whole plant steps) holding the commanded tau (ZOH).

        Classical RK4 of :func:`plant.derivative` written out on plain floats (with a 6-state
        plant, numpy's per-call overhead costs ~5x the arithmetic); tests/reference/plant.py
        holds the same step in numpy (matrix form of eq. (1), generic RK4) and the tests compare
        them. Without a sine disturbance the force is the same at the four stages of a step.
        """
        tc0, tc1, tc2 = (float(v) for v in tau_cmd)
        if self._limits is not None:  # clip to +-limits
            l0, l1, l2 = self._limits
            tc0, tc1, tc2 = min(max(tc0, -l0), l0), min(max(tc1, -l1), l1), min(max(tc2, -l2), l2)
        n = max(1, round(dt / self.h))
        h, half, sixth, lag, xdot, dist = self.h, self._half, self._sixth, self._lag, self._xdot, self.dist
        ta0, ta1, ta2 = self.tau_actual.tolist()
        amp0, amp1, amp2 = self._amp
        w_dist, sine, random, steady = dist.omega, self._sine, self._random, dist.cur_var == 0.0
        x, y, psi, u, v, r = self.x.tolist()
        vn, ve = dist.current_ned(self.t).tolist()
        w0, w1, w2 = dist.w.tolist()
        a_w, (g0, g1, g2), take = dist.a, dist.gain, dist.noise.take
        sin = math.sin
        steps = self._steps
        t0 = self.t
        for _ in range(n):
            if lag is None:
                ta0, ta1, ta2 = tc0, tc1, tc2
            else:  # first-order thruster lag
                ta0, ta1, ta2 = ta0 + (tc0 - ta0) * lag, ta1 + (tc1 - ta1) * lag, ta2 + (tc2 - ta2) * lag
            if random:  # Disturbance.advance
                n0, n1, n2 = take(3)
                w0, w1, w2 = a_w * w0 + g0 * n0, a_w * w1 + g1 * n1, a_w * w2 + g2 * n2
            if not steady:
                vn, ve = dist.current_ned(t0).tolist()
            # k1 .. k4 of x_dot = f(t, x) with tau held and d(t) = A sin(w t) + w_random
            if sine:
                s0 = sin(w_dist * t0)
                fx, fy, fn = ta0 + (amp0 * s0 + w0), ta1 + (amp1 * s0 + w1), ta2 + (amp2 * s0 + w2)
            else:
                fx, fy, fn = ta0 + w0, ta1 + w1, ta2 + w2
            a0, a1, a2, a3, a4, a5 = xdot(psi, u, v, r, fx, fy, fn, vn, ve)
            if sine:
                s1 = sin(w_dist * (t0 + half))
                fx, fy, fn = ta0 + (amp0 * s1 + w0), ta1 + (amp1 * s1 + w1), ta2 + (amp2 * s1 + w2)
            b0, b1, b2, b3, b4, b5 = xdot(psi + half * a2, u + half * a3, v + half * a4, r + half * a5,
                                          fx, fy, fn, vn, ve)
            c0, c1, c2, c3, c4, c5 = xdot(psi + half * b2, u + half * b3, v + half * b4, r + half * b5,
                                          fx, fy, fn, vn, ve)
            if sine:
                s4 = sin(w_dist * (t0 + h))
                fx, fy, fn = ta0 + (amp0 * s4 + w0), ta1 + (amp1 * s4 + w1), ta2 + (amp2 * s4 + w2)
            d0, d1, d2, d3, d4, d5 = xdot(psi + h * c2, u + h * c3, v + h * c4, r + h * c5, fx, fy, fn, vn, ve)
            x += sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            y += sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            psi += sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            u += sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            v += sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
            r += sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            steps += 1
            t0 = steps * h
        self._steps = steps
        self.t = t0
        self.tau_actual = np.array([ta0, ta1, ta2])
        self.x = np.array([x, y, psi, u, v, r])
        if random:
            dist.w = np.array([w0, w1, w2])

    @property
    def eta(self) -> np.ndarray:
        return self.x[:3]

    @property
    def nu(self) -> np.ndarray:
        return self.x[3:]
