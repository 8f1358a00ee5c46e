"""Baseline `pid`: per-axis PID on the body-frame pose error, derivative from the observer.

What an autopilot's position hold does: e_b = J^T (X_d - eta) (yaw wrapped),
e_b_dot = J^T (X_d_dot - eta_hat_dot), tau = M (Kp e_b + Kd e_b_dot + Ki int e_b), with
Kp = wn^2, Kd = 2 zeta wn, Ki = integral_ratio wn Kp per axis (gains per unit inertia,
so they are set by natural frequency and damping).

- Derivative: eta_hat_dot = J nu_hat + K1 eta_tilde is the observer's (6) estimate of the pose
  rate. The observer runs without NN (f_hat = 0), so its nu_hat alone has no model of the
  damping and is biased by it (a steady eta_tilde makes up the difference); K1 eta_tilde
  removes that bias: J^T eta_hat_dot = nu_hat + J^T K1 eta_tilde.
- Anti-windup (conditional integration): an axis integrates only while its command is inside
  what the actuator can give (``actuation.limits`` when saturation is on, and the full-stick
  wrench of the ``actuation`` map) and the applied wrench is within 1 % of full stick of the
  command, so the rounding of the command to integer stick steps does not freeze it. The
  integral is clamped to ``integral_limit``.

With ``dof: 4`` the heave axis is a PID of its own (``heave.HeavePID``).

The `dsc` baseline is :class:`auvftc.service.core.controller.DSCController`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvftc.service.core.controller import ControlTerms, _f3, hold_step, kinetic, nominal_model
from auvftc.service.core.current import CurrentEstimator
from auvftc.service.core.frames import ZERO3, J, Vec3, vec3, wrap
from auvftc.service.core.heave import HeavePID
from auvftc.service.core.interfaces import LawSections
from auvftc.service.core.observer import NNObserver, ObserverGains, innovation, observer_step
from auvftc.service.core.thrusters import actuator
from auvftc.service.core.trajectory import RefSample


class PIDTerms(NamedTuple):
    """The PID's record of one tick (``ControlTerms.law``)."""

    Jm: np.ndarray  # J(psi_measured), (3, 3)
    eta_tilde: Vec3  # the observer's innovation
    e_b: np.ndarray  # body-frame pose error J^T (X_d - eta)
    e_b_dot: np.ndarray  # its rate J^T (X_d_dot - eta_hat_dot)


class PIDController:
    name = "pid"
    adapt = False  # no NN: nothing to learn

    @property
    def xi1(self) -> np.ndarray:
        """No compensation signals (19), (20): zeros."""
        return np.zeros(3 if self.heave is None else 4)

    @property
    def xi2(self) -> np.ndarray:
        return np.zeros(3 if self.heave is None else 4)

    def __init__(self, cfg: LawSections):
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
        self._hold_e: float | None = None  # nu_hat's energy when the current hold began
        self.theta_norm = 0.0
        act = cfg.actuation
        full = actuator(act, cfg.dof).full  # the wrench at full stick, per axis
        self.current = CurrentEstimator.from_config(cfg, self.model)  # controller.current, fed forward
        self.heave = HeavePID(cfg, float(full[3]), self.current) if cfg.dof == 4 else None
        full = full[:3]
        self.cmd_limit = np.minimum(np.array(act.limits), full) if act.saturation else np.array(full, dtype=float)
        self.tolerance = 0.01 * full  # applied vs commanded: stick rounding is far below this

    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        if self.heave is not None:
            self.heave.start(float(eta[3]))
            eta = eta[:3]
        self.observer.reset(eta)
        self.integral = np.zeros(3)

    def resume(self, eta: np.ndarray, ref: RefSample) -> None:
        """After a hold: eta_hat = eta, nu_hat (propagated by :meth:`observe`) and the integral kept."""
        nu = self.observer.nh
        self._hold_e = None
        if self.current is not None:
            self.current.restart()
        if self.heave is not None:
            self.heave.resume(float(eta[3]))
            eta = eta[:3]
        self.observer.reset(eta)
        self.observer.nh = nu

    def observe(self, dt: float, eta: np.ndarray | None) -> None:
        """A hold tick: the observer (6) with tau = 0 and the nominal model's damping
        (``controller.hold_step``); eta None: no measurement."""
        if self.heave is not None:
            self.heave.observe(dt, 1, None if eta is None else float(eta[3]))
            eta = None if eta is None else eta[:3]
        if self._hold_e is None:
            self._hold_e = kinetic(self.model, self.observer.nh)
        self.observer.eh, self.observer.nh = hold_step(dt, 1, self.observer, self.model, eta, self._hold_e)

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms:
        if self.heave is not None:  # the heave PID's (z1, -e_dot, Z, z_tilde) in the terms' heave
            hv = self.heave.compute(float(eta[3]), float(ref.eta[3]), float(ref.eta_dot[3]))
            t = self._compute(eta[:3], ref.eta[:3], ref.eta_dot[:3])
            return ControlTerms((*t.z1, hv[0]), (*t.z2, hv[1]), (*ZERO3, 0.0), (*ZERO3, 0.0), (*ZERO3, 0.0),
                                (*t.tau_cmd, hv[2]), t.law, hv)
        return self._compute(eta, ref.eta, ref.eta_dot)

    def _compute(self, eta: np.ndarray, eta_d: np.ndarray, eta_d_dot: np.ndarray) -> ControlTerms:
        Jm = J(eta[2])
        z1 = eta - eta_d
        z1[2] = wrap(z1[2])
        e_b = -(Jm.T @ z1)
        o = self.observer
        eta_tilde = innovation(vec3(eta), o.eh)
        # J^T eta_hat_dot = nu_hat + J^T K1 eta_tilde (observer (6), its pose rate)
        nu_d = o.nu_hat + Jm.T @ (np.array(o.gains.K1) * np.array(eta_tilde))
        e_b_dot = Jm.T @ eta_d_dot - nu_d
        tau = self.M * (self.kp * e_b + self.kd * e_b_dot + self.ki * self.integral)
        cur = self.current
        if cur is not None:  # - M f_c: the current's force cancelled (at its observer's velocity)
            nu = o.nh if cur.eh is None else cur.nh
            tau = tau - np.array(self.model.times_M(*cur.accel(math.cos(eta[2]), math.sin(eta[2]), nu)))
        law = PIDTerms(Jm, eta_tilde, e_b, e_b_dot)
        return ControlTerms(vec3(z1), vec3(-e_b_dot), ZERO3, ZERO3, ZERO3, vec3(tau), law)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        law: PIDTerms = terms.law
        cmd, tau_applied = np.array(terms.tau_cmd), np.array(tau_applied, dtype=float)
        if self.heave is not None:
            z1, _, tz, zt = terms.heave
            self.heave.advance(dt, float(eta[3]), z1, zt, tz, float(tau_applied[3]))
            cmd, tau_applied = cmd[:3], tau_applied[:3]
        free = (np.abs(cmd) <= self.cmd_limit) & (np.abs(tau_applied - cmd) <= self.tolerance)  # not saturated
        limit = np.where(self.ki > 0, self.i_limit / np.maximum(self.M * self.ki, 1e-12), 0.0)
        self.integral = np.clip(self.integral + dt * law.e_b * free, -limit, limit)
        psi = float(eta[2])
        o = self.observer
        o.eh, o.nh = observer_step(dt, math.cos(psi), math.sin(psi), o.eh, o.nh, law.eta_tilde, ZERO3,
                                   self.model.solve_M(*vec3(tau_applied)), o.gains)
        cur = self.current
        if cur is not None:
            applied = vec3(tau_applied)
            cur.update(dt, vec3(eta[:3]), o.nh, applied, cur.learning(vec3(cmd), applied))
