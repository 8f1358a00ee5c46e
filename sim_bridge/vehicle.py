"""The simulated vehicle: plant + disturbances + actuators, advanced with RK4 under a held tau.

One implementation for `auvftc simulate` and the SITL endpoint. Time is the vehicle's own
(``t`` seconds since start); nothing here reads a clock.
"""

from __future__ import annotations

import math

import numpy as np

from auvftc.service.config import Config
from auvftc.sim_bridge.integrate import rk4_step
from auvftc.sim_bridge.plant import PlantParams, f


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
        self.params = PlantParams.from_config(pc)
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
        """Advance by dt (rounded to whole plant steps) holding the commanded tau (ZOH)."""
        tau_cmd = np.asarray(tau_cmd, dtype=float)
        if self.limits is not None:
            tau_cmd = np.clip(tau_cmd, -self.limits, self.limits)
        n = max(1, round(dt / self.h))
        for _ in range(n):
            if self.lag > 0.0:
                self.tau_actual = self.tau_actual + (tau_cmd - self.tau_actual) * (1.0 - math.exp(-self.h / self.lag))
            else:
                self.tau_actual = tau_cmd
            self.dist.advance()
            t0 = self.t
            vc = self.dist.current_ned(t0)
            tau = self.tau_actual
            p, dist = self.params, self.dist
            self.x = rk4_step(lambda t, x, tau=tau, vc=vc: f(t, x, tau, dist.force(t), vc, p), t0, self.x, self.h)
            self._steps += 1
            self.t = self._steps * self.h

    @property
    def eta(self) -> np.ndarray:
        return self.x[:3]

    @property
    def nu(self) -> np.ndarray:
        return self.x[3:]
