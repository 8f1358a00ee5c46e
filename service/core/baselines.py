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
from typing import Any, NamedTuple

import numpy as np

from auvftc.service.core.controller import ControlTerms, _f3, nominal_model
from auvftc.service.core.current import CurrentEstimator, drifts
from auvftc.service.core.frames import ZERO3, J, Vec3, vec3, wrap
from auvftc.service.core.heave import HeavePID
from auvftc.service.core.hold import hold_energy, hold_step, through_water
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
        self._i: Vec3 = ZERO3  # the integral of e_b [m s, m s, rad s] (floats; ``integral``: as an array)
        self._gains: tuple[Vec3, ...] | None = None  # M, kp, kd, ki, the clamp, cmd_limit, tolerance as floats (start)
        self._hold_e: float | None = None  # nu_hat's energy when the current hold began
        self.theta_norm = 0.0
        act = cfg.actuation
        full = actuator(act, cfg.dof).full  # the wrench at full stick, per axis
        self.current = CurrentEstimator.from_config(cfg, self.model)  # controller.current, fed forward
        self.drift, self.predict_drift = drifts(cfg, self.current)  # the hold's and the delay line's, or None
        self.heave = HeavePID(cfg, float(full[3]), self.current) if cfg.dof == 4 else None
        full = full[:3]
        self.cmd_limit = np.minimum(np.array(act.limits), full) if act.saturation else np.array(full, dtype=float)
        self.tolerance = 0.01 * full  # applied vs commanded: stick rounding is far below this

    @property
    def integral(self) -> np.ndarray:
        return np.array(self._i)

    @integral.setter
    def integral(self, value) -> None:
        self._i = vec3(value)

    def _make_gains(self) -> None:
        """The per-axis gains as floats (the attributes may be set after construction), with the
        integral's clamp i_limit / (M ki) (0 where ki = 0)."""
        M, kp, kd, ki = (_f3(v) for v in (self.M, self.kp, self.kd, self.ki))
        clamp = tuple(lim / max(m * k, 1e-12) if k > 0 else 0.0 for lim, m, k in zip(_f3(self.i_limit), M, ki))
        self._gains = (M, kp, kd, ki, clamp, _f3(self.cmd_limit), _f3(self.tolerance))

    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        self._make_gains()
        if self.heave is not None:
            self.heave.start(float(eta[3]))
            eta = eta[:3]
        self.observer.reset(eta)
        self._i = ZERO3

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

    def observe(self, dt: float, eta: Any, moment: float = 0.0) -> None:
        """A hold tick: the observer (6) with tau = 0 (or the heading hold's yaw ``moment``) and the
        nominal model's damping (``hold.hold_step``); eta None: no measurement (an axis None:
        not measured)."""
        obs = self.observer
        self._hold_e = hold_energy(self._hold_e, self.model, through_water(self.drift, obs.eh[2], obs.nh), moment, dt)
        if self.heave is not None:
            self.heave.observe(dt, 1, None if eta is None or eta[3] is None else float(eta[3]))
        obs.eh, obs.nh = hold_step(dt, 1, obs, self.model, eta, self._hold_e, moment, self.drift)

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
        # J^T eta_hat_dot = nu_hat + J^T K1 eta_tilde (observer (6), its pose rate); J's products stay
        # numpy's (BLAS's rounding), the elementwise rest is on floats (the same operations)
        k1 = o.gains.K1
        nu_d = o.nu_hat + Jm.T @ np.array((k1[0] * eta_tilde[0], k1[1] * eta_tilde[1], k1[2] * eta_tilde[2]))
        e_b_dot = Jm.T @ eta_d_dot - nu_d
        if self._gains is None:
            self._make_gains()
        M, kp, kd, ki = self._gains[:4]
        b, d, i = e_b.tolist(), e_b_dot.tolist(), self._i
        tau = [M[k] * (kp[k] * b[k] + kd[k] * d[k] + ki[k] * i[k]) for k in range(3)]
        cur = self.current
        if cur is not None:  # - M f_c: the current's force cancelled (at its observer's velocity)
            nu = o.nh if cur.eh is None else cur.nh
            mf = self.model.times_M(*cur.accel(math.cos(eta[2]), math.sin(eta[2]), nu))
            tau = [t - f for t, f in zip(tau, mf)]
        law = PIDTerms(Jm, eta_tilde, e_b, e_b_dot)
        return ControlTerms(vec3(z1), (-d[0], -d[1], -d[2]), ZERO3, ZERO3, ZERO3, (tau[0], tau[1], tau[2]), law)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        law: PIDTerms = terms.law
        cmd = [float(v) for v in terms.tau_cmd]
        applied = [float(v) for v in tau_applied]
        if self.heave is not None:
            z1, _, tz, zt = terms.heave
            self.heave.advance(dt, float(eta[3]), z1, zt, tz, applied[3])
            cmd, applied = cmd[:3], applied[:3]
        if self._gains is None:
            self._make_gains()
        clamp, cmd_limit, tol = self._gains[4:]
        b, i = law.e_b.tolist(), self._i
        new = []
        for k in range(3):  # integrate an axis not saturated, clamped (np.clip's max then min, its signed zeros)
            c, a = cmd[k], applied[k]
            free = 1.0 if abs(c) <= cmd_limit[k] and abs(a - c) <= tol[k] else 0.0
            x, lo, hi = i[k] + dt * b[k] * free, -clamp[k], clamp[k]
            x = x if x > lo else lo
            new.append(x if x < hi else hi)
        self._i = (new[0], new[1], new[2])
        psi = float(eta[2])
        o = self.observer
        applied3 = (applied[0], applied[1], applied[2])
        o.eh, o.nh = observer_step(dt, math.cos(psi), math.sin(psi), o.eh, o.nh, law.eta_tilde, ZERO3,
                                   self.model.solve_M(*applied3), o.gains)
        cur = self.current
        if cur is not None:
            cur.update(dt, vec3(eta[:3]), o.nh, applied3, cur.learning((cmd[0], cmd[1], cmd[2]), applied3))
