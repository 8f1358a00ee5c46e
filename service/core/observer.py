"""NN state observer (6) and the adaptive law (32), on floats.

    eta_hat_dot = J nu_hat + K1 eta_tilde
    nu_hat_dot  = theta_hat^T phi(nu_hat) + M^-1 tau + K2 J^T eta_tilde   (correction in body axes)
    theta_hat_dot = Gamma phi(nu_hat) nu2^T - sigma theta_hat            (sign that cancels in V2)

eta_tilde = eta - eta_hat with its yaw part wrapped; eta_hat's yaw is kept continuous.
3-vectors are tuples of three floats; theta_hat and phi live in :class:`NNWeights` (numpy).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvftc.service.core.frames import ZERO3, Vec3, vec3, wrap_float
from auvftc.service.core.rbf import RBF


class ObserverGains(NamedTuple):
    K1: Vec3
    K2: Vec3


def innovation(eta: Vec3, eta_hat: Vec3) -> Vec3:
    """eta_tilde = eta - eta_hat, yaw wrapped."""
    return eta[0] - eta_hat[0], eta[1] - eta_hat[1], wrap_float(eta[2] - eta_hat[2])


def partial_innovation(meas: tuple, eta_hat: Vec3) -> Vec3:
    """:func:`innovation` of a measurement with None for an axis not measured (zero there)."""
    x, y, psi = meas
    return (0.0 if x is None else x - eta_hat[0], 0.0 if y is None else y - eta_hat[1],
            0.0 if psi is None else wrap_float(psi - eta_hat[2]))


def observer_step(h: float, c: float, s: float, eta_hat: Vec3, nu_hat: Vec3, eta_tilde: Vec3, f_hat: Vec3,
                  m_inv_tau: Vec3, g: ObserverGains) -> tuple[Vec3, Vec3]:
    """One explicit Euler step of (6): the new (eta_hat, nu_hat).

    (c, s) = (cos psi, sin psi) of J(psi); ``m_inv_tau`` = M^-1 tau; ``f_hat`` the NN (and
    nominal model) estimate of the unknown dynamics.
    """
    K1x, K1y, K1n = g.K1
    K2x, K2y, K2n = g.K2
    etx, ety, etn = eta_tilde
    ehx, ehy, ehn = eta_hat
    nhx, nhy, nhn = nu_hat
    fx, fy, fn = f_hat
    mx, my, mn = m_inv_tau
    return ((ehx + h * (c * nhx - s * nhy + K1x * etx), ehy + h * (s * nhx + c * nhy + K1y * ety),
             ehn + h * (nhn + K1n * etn)),
            (nhx + h * (fx + mx + K2x * (c * etx + s * ety)),
             nhy + h * (fy + my + K2y * (-s * etx + c * ety)),
             nhn + h * (fn + mn + K2n * etn)))


class NNObserver:
    """Observer state (eta_hat, nu_hat) as floats (``eh``, ``nh``), numpy copies on read, and its
    gains; theta_hat belongs to the owner of the adaptive law."""

    def __init__(self, gains: ObserverGains):
        self.gains = gains
        self.eh: Vec3 = ZERO3
        self.nh: Vec3 = ZERO3

    @property
    def eta_hat(self) -> np.ndarray:
        return np.array(self.eh)

    @eta_hat.setter
    def eta_hat(self, value) -> None:
        self.eh = vec3(value)

    @property
    def nu_hat(self) -> np.ndarray:
        return np.array(self.nh)

    @nu_hat.setter
    def nu_hat(self, value) -> None:
        self.nh = vec3(value)

    def reset(self, eta) -> None:
        """Start-up: eta_hat = first measured eta, nu_hat = 0."""
        self.eh = vec3(eta)
        self.nh = ZERO3


class NNWeights:
    """theta_hat (N x 3) and the activations phi = phi(nu_hat) (N) of the controller's hot path.

    Both live in one (4, N) array P = [theta^T; phi^T], so that f_hat = theta^T phi is one
    product and one explicit Euler step of (32),

        theta <- theta + h (Gamma phi nu2^T - sigma theta) = (1 - h sigma) theta + phi (h Gamma nu2)^T,

    is one (3 x 4) @ (4 x N) product, [(1 - h sigma) I | h Gamma nu2] P, into a second array
    (the two alternate). Equal to the explicit Euler step of (32) to rounding (tests/reference).
    """

    def __init__(self, rbf: RBF):
        self.rbf = rbf
        self._into = rbf.into  # (bound once: the hot path's call)
        self._P = [np.zeros((4, rbf.size)), np.zeros((4, rbf.size))]
        self._views = [(P[:3], P[3]) for P in self._P]  # (theta^T, phi) of each array
        self._cur = 0
        self._B = np.zeros((3, 4))  # [a I | w] of :meth:`step`
        self._Bf = self._B.reshape(-1)  # flat view: w at 3, 7, 11; a at 0, 5, 10
        self._decay = 0.0  # the a now in _B

    @property
    def theta(self) -> np.ndarray:
        """theta_hat, (N, 3): a view of the current weights (changes with :meth:`step`)."""
        return self._P[self._cur][:3].T

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        self._P[self._cur][:3] = np.asarray(value, dtype=float).T

    @property
    def phi(self) -> np.ndarray:
        """The activations of the last :meth:`evaluate` (a view)."""
        return self._P[self._cur][3]

    @phi.setter
    def phi(self, value: np.ndarray) -> None:
        self._P[self._cur][3] = value

    def evaluate(self, nu_hat: tuple[float, float, float]) -> list[float]:
        """phi = phi(nu_hat) (kept for :meth:`step`) and f_hat = theta^T phi as three floats."""
        theta_t, phi = self._views[self._cur]
        self._into(nu_hat, phi)
        return theta_t.dot(phi).tolist()

    def step(self, nu2: tuple[float, float, float], h_gamma: float, decay: float) -> None:
        """theta <- decay theta + phi (h_gamma nu2)^T with the phi of the last :meth:`evaluate`;
        decay = 1 - h sigma."""
        B = self._Bf
        if decay != self._decay:  # the same every step at a fixed rate
            B[0] = B[5] = B[10] = self._decay = decay
        B[3], B[7], B[11] = h_gamma * nu2[0], h_gamma * nu2[1], h_gamma * nu2[2]
        nxt = 1 - self._cur
        self._B.dot(self._P[self._cur], out=self._views[nxt][0])
        self._cur = nxt

    def norm(self) -> float:
        """||theta_hat||_F."""
        t = self._views[self._cur][0]
        return math.sqrt(np.vdot(t, t))
