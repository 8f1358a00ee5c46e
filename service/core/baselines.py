"""Baseline `pid`: per-axis PID on the body-frame pose error, derivative from the observer.

What an autopilot's position hold does: e_b = J^T (X_d - eta) (yaw wrapped),
e_b_dot = J^T X_d_dot - nu_hat, tau = M (Kp e_b + Kd e_b_dot + Ki int e_b), with
Kp = wn^2, Kd = 2 zeta wn, Ki = integral_ratio wn Kp per axis (gains per unit inertia,
so they are set by natural frequency and damping), the integral clamped to
``integral_limit`` and frozen while the output saturates (anti-windup). The `dsc` baseline
is :class:`auvftc.service.core.controller.DSCController`.
"""

from __future__ import annotations

import numpy as np

from auvftc.schema import Config
from auvftc.service.core.controller import ControlTerms, nominal_model
from auvftc.service.core.frames import J, wrap
from auvftc.service.core.observer import NNObserver
from auvftc.service.core.trajectory import RefSample

_ZERO = np.zeros(3)


class PIDController:
    name = "pid"

    def __init__(self, cfg: Config):
        p = cfg.controller.pid
        wn, zeta = np.array(p.wn), np.array(p.zeta)
        model = nominal_model(cfg)
        self.M = np.array([model.m11, model.m22, model.m33])
        self.kp = wn**2
        self.kd = 2.0 * zeta * wn
        self.ki = p.integral_ratio * wn * self.kp
        self.i_limit = np.array(p.integral_limit)
        o = cfg.observer
        # the PID has no NN: the observer runs with f_hat = 0
        self.observer = NNObserver(np.array(o.K1), np.array(o.K2), 1.0 / self.M)
        self.integral = np.zeros(3)  # of e_b [m s, m s, rad s]
        self.theta_norm = 0.0

    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        self.observer.reset(eta)
        self.integral = np.zeros(3)

    def resume(self, eta: np.ndarray, ref: RefSample) -> None:
        self.observer.reset(eta)

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms:
        Jm = J(eta[2])
        z1 = eta - ref.eta
        z1[2] = wrap(z1[2])
        e_b = -(Jm.T @ z1)
        e_b_dot = Jm.T @ ref.eta_dot - self.observer.nu_hat
        tau = self.M * (self.kp * e_b + self.kd * e_b_dot + self.ki * self.integral)
        return ControlTerms(Jm, self.observer.innovation(eta), z1, -e_b_dot, _ZERO, _ZERO, _ZERO,
                            _ZERO, np.zeros(0), _ZERO, tau)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        e_b = -(terms.Jm.T @ terms.z1)
        free = np.isclose(tau_applied, terms.tau_cmd)  # integrate only where not saturated
        limit = np.where(self.ki > 0, self.i_limit / np.maximum(self.M * self.ki, 1e-12), 0.0)
        self.integral = np.clip(self.integral + dt * e_b * free, -limit, limit)
        d_eta_hat, d_nu_hat = self.observer.derivatives(terms.Jm, terms.eta_tilde, _ZERO, tau_applied)
        self.observer.eta_hat = self.observer.eta_hat + dt * d_eta_hat
        self.observer.nu_hat = self.observer.nu_hat + dt * d_nu_hat
