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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvftc.service.config import Config
from auvftc.service.core.command_filter import CommandFilter
from auvftc.service.core.frames import J, sig, wrap
from auvftc.service.core.observer import NNObserver, adaptive_law
from auvftc.service.core.rbf import RBF
from auvftc.service.core.trajectory import RefSample

_ZERO = np.zeros(3)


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


def nominal_inertia(cfg: Config) -> np.ndarray:
    """diag(M_hat) from the nominal plant parameters (SPEC §3: not the paper's scalar m)."""
    p = cfg.plant
    return np.array([p.m11, p.m22, p.m33])


class PaperController:
    """The paper's method (or, with compensation=False and s = 0, the DSC baseline)."""

    name = "paper"

    def __init__(self, cfg: Config, *, compensation: bool = True, fractional: bool = True):
        c, o = cfg.controller, cfg.observer
        self.M = nominal_inertia(cfg)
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
        self.theta = np.zeros((self.rbf.size, 3))
        self.xi1 = np.zeros(3)
        self.xi2 = np.zeros(3)

    # ------------------------------------------------------------------ per tick
    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        """Start-up of SPEC §3: eta_hat = eta, nu_hat = 0, phi1 = alpha1(0), phi2 = xi = theta = 0."""
        self.observer.reset(eta)
        self.xi1 = np.zeros(3)
        self.xi2 = np.zeros(3)
        self.theta = np.zeros_like(self.theta)
        z1 = self._z1(eta, ref)
        self.filter.reset(self._alpha1(J(eta[2]), z1, ref))

    def resume(self, eta: np.ndarray, ref: RefSample) -> None:
        """After a failsafe hold: re-anchor observer and filter, keep the learnt weights."""
        theta = self.theta
        self.start(eta, ref)
        self.theta = theta

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms:
        """tau_cmd of (22) and the intermediate signals, from the current state.

        With ``feedback: observer`` the tracking error z1 uses the observer's eta_hat instead
        of the raw measurement: a model-based input filter for noisy GPS (not in the paper).
        """
        eta_fb = self.observer.eta_hat if self.use_estimate else eta
        Jm = J(eta_fb[2])
        z1 = self._z1(eta_fb, ref)
        alpha1 = self._alpha1(Jm, z1, ref)
        x2c, x2c_dot = self.filter.output(alpha1)
        nu_hat = self.observer.nu_hat
        z2 = nu_hat - x2c
        nu2 = z2 - self.xi2
        phi = self.rbf(nu_hat)
        f_hat = phi @ self.theta
        tau = self.M * (-self.k2 * z2 + x2c_dot - Jm.T @ z1 - f_hat - self.s2 * sig(nu2, self.r))
        return ControlTerms(Jm, self.observer.innovation(eta), z1, z2, nu2, alpha1, x2c, x2c_dot,
                            phi, f_hat, tau)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        """Advance all states by dt (explicit Euler, ``substeps`` steps) with tau held."""
        h = dt / self.substeps
        windup = self.M_inv * (tau_applied - terms.tau_cmd) if self.anti_windup else _ZERO
        for k in range(self.substeps):
            t = terms if k == 0 else self.compute(eta, ref)
            Jm = t.Jm
            d_phi1, d_phi2 = self.filter.derivatives(t.x2c_dot)
            d_eta_hat, d_nu_hat = self.observer.derivatives(Jm, t.eta_tilde, t.f_hat, tau_applied)
            if self.compensation:
                d_xi1 = -self.C1 * self.xi1 + Jm @ (t.x2c - t.alpha1) + Jm @ self.xi2 - self.s1 * sig(self.xi1, self.r)
                d_xi2 = -self.C2 * self.xi2 - Jm.T @ self.xi1 - self.s2 * sig(self.xi2, self.r) + windup
                self.xi1 = self.xi1 + h * d_xi1
                self.xi2 = self.xi2 + h * d_xi2
            if self.adapt:
                self.theta = self.theta + h * adaptive_law(self.theta, t.phi, t.nu2, self.gamma, self.sigma)
            self.filter.phi1 = self.filter.phi1 + h * d_phi1
            self.filter.phi2 = self.filter.phi2 + h * d_phi2
            self.observer.eta_hat = self.observer.eta_hat + h * d_eta_hat
            self.observer.nu_hat = self.observer.nu_hat + h * d_nu_hat

    @property
    def theta_norm(self) -> float:
        return float(np.linalg.norm(self.theta))

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _z1(eta: np.ndarray, ref: RefSample) -> np.ndarray:
        z1 = eta - ref.eta
        z1[2] = wrap(z1[2])
        return z1

    def _alpha1(self, Jm: np.ndarray, z1: np.ndarray, ref: RefSample) -> np.ndarray:
        nu1 = z1 - self.xi1
        return Jm.T @ (-self.k1 * z1 + ref.eta_dot - self.s1 * sig(nu1, self.r))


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
