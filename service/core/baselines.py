"""Baseline `pid`: per-axis PID on the body-frame pose error, derivative from the observer.

What an autopilot's position hold does: e_b = J^T (X_d - eta) (yaw wrapped),
e_b_dot = J^T X_d_dot - nu_hat, tau = M (Kp e_b + Kd e_b_dot + Ki int e_b), with
Kp = wn^2, Kd = 2 zeta wn, Ki = integral_ratio wn Kp per axis (gains per unit inertia,
so they are set by natural frequency and damping), the integral clamped to
``integral_limit`` and frozen while the output saturates (anti-windup). The `dsc` baseline
is :class:`auvftc.service.core.controller.DSCController`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvftc.schema import Config
from auvftc.service.core.controller import ControlTerms, _f3, nominal_model
from auvftc.service.core.frames import ZERO3, J, Vec3, vec3, wrap
from auvftc.service.core.observer import NNObserver, ObserverGains, innovation, observer_step
from auvftc.service.core.trajectory import RefSample

_ZERO = np.zeros(3)


class PIDTerms(NamedTuple):
    """The PID's record of one tick (``ControlTerms.law``)."""

    Jm: np.ndarray  # J(psi_measured), (3, 3)
    eta_tilde: Vec3  # the observer's innovation
    e_b: np.ndarray  # body-frame pose error J^T (X_d - eta)


class PIDController:
    name = "pid"

    def __init__(self, cfg: Config):
        p = cfg.controller.pid
        wn, zeta = np.array(p.wn), np.array(p.zeta)
        self.model = nominal_model(cfg)
        self.M = np.array([self.model.m11, self.model.m22, self.model.m33])
        self.kp = wn**2
        self.kd = 2.0 * zeta * wn
        self.ki = p.integral_ratio * wn * self.kp
        self.i_limit = np.array(p.integral_limit)
        o = cfg.observer
        # the PID has no NN: the observer runs with f_hat = 0
        self.observer = NNObserver(ObserverGains(_f3(o.K1), _f3(o.K2)))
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
        law = PIDTerms(Jm, innovation(vec3(eta), self.observer.eh), e_b)
        return ControlTerms(z1, -e_b_dot, _ZERO, _ZERO, _ZERO, tau, law)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        law: PIDTerms = terms.law
        free = np.isclose(tau_applied, terms.tau_cmd)  # integrate only where not saturated
        limit = np.where(self.ki > 0, self.i_limit / np.maximum(self.M * self.ki, 1e-12), 0.0)
        self.integral = np.clip(self.integral + dt * law.e_b * free, -limit, limit)
        psi = float(eta[2])
        o = self.observer
        o.eh, o.nh = observer_step(dt, math.cos(psi), math.sin(psi), o.eh, o.nh, law.eta_tilde, ZERO3,
                                   self.model.solve_M(*vec3(tau_applied)), o.gains)
