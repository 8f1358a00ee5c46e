"""Observer-based adaptive NN finite-time controller (SPEC §3), and its DSC variant.

Per tick, from the measured eta, the reference (X_d, X_d_dot) and the internal state:

    z1 = eta - X_d (yaw wrapped)                           (14)
    nu1 = z1 - xi1                                          (18)
    alpha1 = J^T (-k1 z1 + X_d_dot - s1 sig(nu1)^r)         (21)
    X_2c, X_2c_dot = command filter(alpha1)                 (15)-(17)
    z2 = nu_hat - X_2c,  nu2 = z2 - xi2                     (14), (18)
    tau = M (-k2 z2 + X_2c_dot - J^T z1 - theta^T phi(nu_hat) - s2 sig(nu2)^r)   (22)

and the states advance by explicit Euler steps:

    xi1_dot = -C1 xi1 + J (X_2c - alpha1) + J xi2 - s1 sig(xi1)^r          (19)
    xi2_dot = -C2 xi2 - J^T xi1 - s2 sig(xi2)^r [+ M^-1 (tau_applied - tau)] (20) + anti-windup
    theta_dot = Gamma phi nu2^T - sigma theta                              (32)
    observer (6); command filter (15)-(17).

``compensation=False`` with s1 = s2 = 0 gives the `dsc` baseline (command-filtered
backstepping without compensation or fractional terms, same observer and NN).

Implementation note (docs/performance.md): every gain is diagonal and J(psi) is a planar
rotation, so the law is written per channel on plain Python floats (3-vectors as tuples,
J v as ``c v_x - s v_y, s v_x + c v_y, v_psi``): numpy's per-call overhead on 3-vectors cost
~10x the arithmetic. Only the RBF activations phi (N values) and theta (N x 3) stay numpy,
evaluated into preallocated buffers. The public state (``observer.eta_hat``/``nu_hat``,
``filter.phi1``/``phi2``, ``xi1``, ``xi2``, ``theta``) is numpy as before, read at the start
of :meth:`compute`/:meth:`advance` and written back at the end of :meth:`advance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc.schema import Config
from auvftc.service.core import observer as _observer
from auvftc.service.core.command_filter import CommandFilter
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import NNObserver, NNWeights, adaptive_law
from auvftc.service.core.rbf import RBF
from auvftc.service.core.trajectory import RefSample

_ZERO = np.zeros(3)
_TWO_PI = 2.0 * math.pi


@dataclass
class ControlTerms:
    """Everything one tick computes before saturation (all (3,) arrays unless noted)."""

    Jm: np.ndarray  # J(psi_measured), (3, 3)
    eta_tilde: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    nu2: np.ndarray
    alpha1: np.ndarray
    x2c: np.ndarray
    x2c_dot: np.ndarray
    phi: np.ndarray  # RBF activations, (N,)
    f_hat: np.ndarray
    tau_cmd: np.ndarray
    law: Any = None  # the controller's own float form of the same terms (PaperController._law)


def nominal_model(cfg: Config) -> VesselModel:
    """The controller's model (the ``model`` section): M_hat is its inertia, not the paper's
    scalar m; with ``controller.nominal_model`` its damping and Coriolis terms too."""
    return VesselModel.from_config(cfg.model)


def _f3(v: Any) -> tuple[float, float, float]:
    """A per-channel gain (scalar or 3-vector) as three floats."""
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,))
    return float(a[0]), float(a[1]), float(a[2])


def _floats(v: Any) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(e) for e in v]


def _wrap(a: float) -> float:
    """frames.wrap on a float, inlined."""
    return math.pi - (math.pi - a) % _TWO_PI


class PaperController:
    """The paper's method (or, with compensation=False and s = 0, the DSC baseline)."""

    name = "paper"

    def __init__(self, cfg: Config, *, compensation: bool = True, fractional: bool = True):
        c, o = cfg.controller, cfg.observer
        self.model = nominal_model(cfg)
        self.nominal = c.nominal_model
        self.M = np.array([self.model.m11, self.model.m22, self.model.m33])  # diag(M_hat)
        self.M_inv = 1.0 / self.M
        self.k1, self.k2 = np.array(c.k1), np.array(c.k2)
        self.C1, self.C2 = np.array(c.C1), np.array(c.C2)
        self.s1 = np.array(c.s1) if fractional else _ZERO
        self.s2 = np.array(c.s2) if fractional else _ZERO
        self.r = c.r
        self.gamma, self.sigma = c.gamma, c.sigma
        self.adapt = c.adapt
        self.use_estimate = c.feedback == "observer"
        self.substeps = c.substeps
        self.compensation = compensation
        self.anti_windup = cfg.actuation.saturation and cfg.actuation.anti_windup
        self.rbf = RBF.grid(o.rbf.u_grid, o.rbf.v_grid, o.rbf.r_grid, o.rbf.width)
        self.observer = NNObserver(np.array(o.K1), np.array(o.K2), self.M_inv)
        self.filter = CommandFilter(np.array(c.filter_r1), np.array(c.filter_r2), c.filter_kappa)
        self.nn = NNWeights(self.rbf)  # theta_hat and phi(nu_hat) of the current sub-step
        self.xi1 = np.zeros(3)
        self.xi2 = np.zeros(3)
        self._gains: tuple | None = None  # float copies of the gains (_make_gains), made on first use
        self._last_law: tuple | None = None  # the latest _law result (its phi is in self.nn)

    @property
    def theta(self) -> np.ndarray:
        """theta_hat (N, 3): a view of the current weights."""
        return self.nn.theta

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        self.nn.theta = value

    # ------------------------------------------------------------------ per tick
    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        """Start-up of SPEC §3: eta_hat = eta, nu_hat = 0, phi1 = alpha1(0), phi2 = xi = theta = 0."""
        self._gains = None  # gains may have been set after construction (DSCController)
        self.observer.reset(eta)
        self.xi1 = np.zeros(3)
        self.xi2 = np.zeros(3)
        self.theta = np.zeros_like(self.theta)
        x, y, psi = _floats(eta)
        (xd, yd, psid), eta_d_dot = ref.eta.tolist(), ref.eta_dot.tolist()
        z1 = (x - xd, y - yd, _wrap(psi - psid))
        alpha1 = self._alpha1(math.cos(psi), math.sin(psi), z1, (0.0, 0.0, 0.0), eta_d_dot)
        self.filter.reset(np.array(alpha1))

    def resume(self, eta: np.ndarray, ref: RefSample) -> None:
        """After a failsafe hold: re-anchor observer and filter, keep the learnt weights."""
        theta = self.theta.copy()
        self.start(eta, ref)
        self.theta = theta

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms:
        """tau_cmd of (22) and the intermediate signals, from the current state.

        With ``feedback: observer`` the tracking error z1 uses the observer's eta_hat instead
        of the raw measurement: a model-based input filter for noisy GPS (not in the paper).
        """
        law = self._law(_floats(eta), ref.eta.tolist(), ref.eta_dot.tolist(), self._state())
        c, s, eta_tilde, z1, alpha1, x2c, x2c_dot, z2, nu2, f_hat, tau = law
        a = np.array
        return ControlTerms(a([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), a(eta_tilde), a(z1), a(z2),
                            a(nu2), a(alpha1), a(x2c), a(x2c_dot), self.nn.phi.copy(), a(f_hat), a(tau),
                            law=law)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        """Advance all states by dt (explicit Euler, ``substeps`` steps) with tau held."""
        if self._gains is None:
            self._make_gains()
        C1x, C1y, C1n, C2x, C2y, C2n, r2x, r2y, r2n, K1x, K1y, K1n, K2x, K2y, K2n = self._step_gains
        s1x, s1y, s1n, s2x, s2y, s2n = self._gains[10:16]
        r, frac, comp = self.r, self._fractional, self.compensation
        atan, copysign = math.atan, math.copysign
        h = dt / self.substeps
        tax, tay, tan = _floats(tau_applied)
        eta_l = _floats(eta)
        ref_eta, ref_dot = ref.eta.tolist(), ref.eta_dot.tolist()
        eh, nh, p1, p2, xi1, xi2 = st = self._state()
        # the first sub-step uses the terms compute() returned (as before: tau_cmd is theirs)
        law, nn = terms.law, self.nn
        if law is None:
            law = self._law(eta_l, ref_eta, ref_dot, st)
        elif law is not self._last_law:
            nn.phi = terms.phi
        if self.anti_windup:
            tcx, tcy, tcn = law[10]
            wx, wy, wn = self.model.solve_M(tax - tcx, tay - tcy, tan - tcn)
        else:
            wx = wy = wn = 0.0
        mtx, mty, mtn = self.model.solve_M(tax, tay, tan)  # M^-1 tau_applied, held over the sub-steps
        fused_adapt = adaptive_law is _observer.adaptive_law  # else a test replaced (32): call it
        h_gamma, decay = h * self.gamma, 1.0 - h * self.sigma
        for k in range(self.substeps):
            if k:
                law = self._law(eta_l, ref_eta, ref_dot, (eh, nh, p1, p2, xi1, xi2))
            c, s, (etx, ety, etn), _, (ax, ay, an), (x2x, x2y, x2n), rate, _, nu2, (fx, fy, fn), _ = law
            rx, ry, rn = rate
            # command filter (15), (17): phi1_dot = X_2c_dot, phi2_dot = -r2 atan(phi2 - X_2c_dot)
            p1x, p1y, p1n = p1
            p2x, p2y, p2n = p2
            p1 = (p1x + h * rx, p1y + h * ry, p1n + h * rn)
            p2 = (p2x + h * (-r2x * atan(p2x - rx)), p2y + h * (-r2y * atan(p2y - ry)),
                  p2n + h * (-r2n * atan(p2n - rn)))
            # observer (6): eta_hat_dot = J nu_hat + K1 eta_tilde,
            #               nu_hat_dot = f_hat + M^-1 tau + K2 J^T eta_tilde
            ehx, ehy, ehn = eh
            nhx, nhy, nhn = nh
            eh = (ehx + h * (c * nhx - s * nhy + K1x * etx), ehy + h * (s * nhx + c * nhy + K1y * ety),
                  ehn + h * (nhn + K1n * etn))
            nh = (nhx + h * (fx + mtx + K2x * (c * etx + s * ety)),
                  nhy + h * (fy + mty + K2y * (-s * etx + c * ety)),
                  nhn + h * (fn + mtn + K2n * etn))
            if comp:
                q1x, q1y, q1n = xi1
                q2x, q2y, q2n = xi2
                # (19): xi1_dot = -C1 xi1 + J (X_2c - alpha1) + J xi2 - s1 sig(xi1)^r
                ex, ey = x2x - ax, x2y - ay
                d1x = -C1x * q1x + (c * ex - s * ey) + (c * q2x - s * q2y)
                d1y = -C1y * q1y + (s * ex + c * ey) + (s * q2x + c * q2y)
                d1n = -C1n * q1n + (x2n - an) + q2n
                # (20): xi2_dot = -C2 xi2 - J^T xi1 - s2 sig(xi2)^r + M^-1 (tau_applied - tau)
                d2x = -C2x * q2x - (c * q1x + s * q1y)
                d2y = -C2y * q2y - (-s * q1x + c * q1y)
                d2n = -C2n * q2n - q1n
                if frac:
                    d1x -= s1x * copysign(abs(q1x) ** r, q1x)
                    d1y -= s1y * copysign(abs(q1y) ** r, q1y)
                    d1n -= s1n * copysign(abs(q1n) ** r, q1n)
                    d2x -= s2x * copysign(abs(q2x) ** r, q2x)
                    d2y -= s2y * copysign(abs(q2y) ** r, q2y)
                    d2n -= s2n * copysign(abs(q2n) ** r, q2n)
                xi1 = (q1x + h * d1x, q1y + h * d1y, q1n + h * d1n)
                xi2 = (q2x + h * (d2x + wx), q2y + h * (d2y + wy), q2n + h * (d2n + wn))
            if self.adapt:  # (32), with phi = phi(nu_hat) of this sub-step (held by self.nn)
                if fused_adapt:
                    nn.step(nu2, h_gamma, decay)
                else:
                    self.theta = self.theta + h * adaptive_law(self.theta, nn.phi.copy(), np.array(nu2),
                                                                self.gamma, self.sigma)
        a = np.array
        self.filter.phi1, self.filter.phi2 = a(p1), a(p2)
        self.observer.eta_hat, self.observer.nu_hat = a(eh), a(nh)
        if comp:
            self.xi1, self.xi2 = a(xi1), a(xi2)

    @property
    def theta_norm(self) -> float:
        return self.nn.norm()

    # ------------------------------------------------------------------ the law on floats
    def _make_gains(self) -> None:
        """Float copies of the per-channel gains: (k1, k2, r1, kappa, s1, s2, M) for the law,
        (C1, C2, r2, K1, K2, M^-1) for the sub-step."""
        o, f = self.observer, self.filter
        self._fractional = bool(np.any(self.s1) or np.any(self.s2))
        self._gains = (*_f3(self.k1), *_f3(self.k2), *_f3(f.r1), f.kappa, *_f3(self.s1), *_f3(self.s2))
        self._step_gains = (*_f3(self.C1), *_f3(self.C2), *_f3(f.r2), *_f3(o.K1), *_f3(o.K2))

    def _state(self) -> tuple:
        """(eta_hat, nu_hat, phi1, phi2, xi1, xi2) as lists of floats."""
        o, f = self.observer, self.filter
        return (o.eta_hat.tolist(), o.nu_hat.tolist(), f.phi1.tolist(), f.phi2.tolist(),
                self.xi1.tolist(), self.xi2.tolist())

    def _alpha1(self, c: float, s: float, z1, xi1, eta_d_dot) -> tuple[float, float, float]:
        """(21): alpha1 = J^T (-k1 z1 + X_d_dot - s1 sig(nu1)^r), nu1 = z1 - xi1 (18)."""
        if self._gains is None:
            self._make_gains()
        k1x, k1y, k1n = self._gains[0:3]
        s1x, s1y, s1n = self._gains[10:13]
        (z1x, z1y, z1n), (dx, dy, dn) = z1, eta_d_dot
        vx, vy, vn = -k1x * z1x + dx, -k1y * z1y + dy, -k1n * z1n + dn
        if self._fractional:
            r, copysign = self.r, math.copysign
            n1x, n1y, n1n = z1x - xi1[0], z1y - xi1[1], z1n - xi1[2]
            vx -= s1x * copysign(abs(n1x) ** r, n1x)
            vy -= s1y * copysign(abs(n1y) ** r, n1y)
            vn -= s1n * copysign(abs(n1n) ** r, n1n)
        return c * vx + s * vy, -s * vx + c * vy, vn

    def _law(self, eta, eta_d, eta_d_dot, st: tuple) -> tuple:
        """Every term of one evaluation of the law, on floats; phi(nu_hat) is kept in self.nn.

        Returns (cos psi, sin psi, eta_tilde, z1, alpha1, X_2c, X_2c_dot, z2, nu2, f_hat, tau).
        """
        if self._gains is None:
            self._make_gains()
        (k1x, k1y, k1n, k2x, k2y, k2n, r1x, r1y, r1n, kappa, s1x, s1y, s1n, s2x, s2y, s2n) = self._gains
        eh, nh, p1, p2, (q1x, q1y, q1n), (q2x, q2y, q2n) = st
        sqrt, atan, copysign = math.sqrt, math.atan, math.copysign
        x, y, psi = eh if self.use_estimate else eta
        c, s = math.cos(psi), math.sin(psi)
        # (14): z1 = eta - X_d (yaw wrapped)
        z1x, z1y, z1n = x - eta_d[0], y - eta_d[1], _wrap(psi - eta_d[2])
        # (21): alpha1 = J^T v, v = -k1 z1 + X_d_dot - s1 sig(nu1)^r, nu1 = z1 - xi1 (18)
        dx, dy, dn = eta_d_dot
        vx, vy, vn = -k1x * z1x + dx, -k1y * z1y + dy, -k1n * z1n + dn
        frac, r = self._fractional, self.r
        if frac:
            n1x, n1y, n1n = z1x - q1x, z1y - q1y, z1n - q1n
            vx -= s1x * copysign(abs(n1x) ** r, n1x)
            vy -= s1y * copysign(abs(n1y) ** r, n1y)
            vn -= s1n * copysign(abs(n1n) ** r, n1n)
        ax, ay, an = c * vx + s * vy, -s * vx + c * vy, vn
        # (16): e = phi1 - alpha1, X_2c = phi1, X_2c_dot = -r1 |e|^1/2 atan(kappa e) + phi2
        p1x, p1y, p1n = p1
        p2x, p2y, p2n = p2
        ex, ey, en = p1x - ax, p1y - ay, p1n - an
        rx = -r1x * sqrt(abs(ex)) * atan(kappa * ex) + p2x
        ry = -r1y * sqrt(abs(ey)) * atan(kappa * ey) + p2y
        rn = -r1n * sqrt(abs(en)) * atan(kappa * en) + p2n
        # (14), (18): z2 = nu_hat - X_2c, nu2 = z2 - xi2
        nhx, nhy, nhn = nh
        z2x, z2y, z2n = nhx - p1x, nhy - p1y, nhn - p1n
        n2x, n2y, n2n = z2x - q2x, z2y - q2y, z2n - q2n
        # NN: f_hat = theta^T phi(nu_hat)
        fx, fy, fn = self.nn.evaluate(nh)
        if self.nominal:  # + the model's -M^-1 (C + D) nu_hat: the NN learns only the rest
            ax0, ay0, an0 = self.model.accel(nhx, nhy, nhn, 0.0, 0.0, 0.0)
            fx, fy, fn = fx + ax0, fy + ay0, fn + an0
        # (22): tau = M (-k2 z2 + X_2c_dot - J^T z1 - f_hat - s2 sig(nu2)^r)
        tx = -k2x * z2x + rx - (c * z1x + s * z1y) - fx
        ty = -k2y * z2y + ry - (-s * z1x + c * z1y) - fy
        tn = -k2n * z2n + rn - z1n - fn
        if frac:
            tx -= s2x * copysign(abs(n2x) ** r, n2x)
            ty -= s2y * copysign(abs(n2y) ** r, n2y)
            tn -= s2n * copysign(abs(n2n) ** r, n2n)
        # eta_tilde = eta - eta_hat (yaw wrapped), for the observer
        eta_tilde = (eta[0] - eh[0], eta[1] - eh[1], _wrap(eta[2] - eh[2]))
        self._last_law = law = (c, s, eta_tilde, (z1x, z1y, z1n), (ax, ay, an), (p1x, p1y, p1n),
                                (rx, ry, rn), (z2x, z2y, z2n), (n2x, n2y, n2n), (fx, fy, fn),
                                self.model.times_M(tx, ty, tn))
        return law


class DSCController(PaperController):
    """Baseline `dsc`: command-filtered backstepping, no compensation, no fractional terms."""

    name = "dsc"

    def __init__(self, cfg: Config):
        super().__init__(cfg, compensation=False, fractional=False)
        own = cfg.controller.dsc
        if own.k1 is not None:
            self.k1 = np.array(own.k1)
        if own.k2 is not None:
            self.k2 = np.array(own.k2)
