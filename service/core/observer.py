"""NN state observer (6) and adaptive law (32), as resolved in SPEC §3.

    eta_hat_dot = J nu_hat + K1 eta_tilde
    nu_hat_dot  = theta_hat^T phi(nu_hat) + M^-1 tau + K2 J^T eta_tilde   (correction in body axes)
    theta_hat_dot = Gamma phi(nu_hat) nu2^T - sigma theta_hat            (sign that cancels in V2)

eta_tilde = eta - eta_hat with its yaw part wrapped; eta_hat's yaw is kept continuous.
"""

from __future__ import annotations

import math

import numpy as np

from auvftc.service.core.frames import wrap
from auvftc.service.core.rbf import RBF


class NNObserver:
    """Observer state (eta_hat, nu_hat); theta_hat is passed in by the owner of the adaptive law."""

    def __init__(self, K1: np.ndarray, K2: np.ndarray, M_inv: np.ndarray):
        self.K1 = np.asarray(K1, dtype=float)
        self.K2 = np.asarray(K2, dtype=float)
        self.M_inv = np.asarray(M_inv, dtype=float)  # diagonal, as a (3,) vector
        self.eta_hat = np.zeros(3)
        self.nu_hat = np.zeros(3)

    def reset(self, eta: np.ndarray) -> None:
        """Start-up (SPEC §3): eta_hat = first measured eta, nu_hat = 0."""
        self.eta_hat = np.array(eta, dtype=float)
        self.nu_hat = np.zeros(3)

    def innovation(self, eta: np.ndarray) -> np.ndarray:
        """eta_tilde = eta - eta_hat, yaw wrapped."""
        d = eta - self.eta_hat
        d[2] = wrap(d[2])
        return d

    def derivatives(self, Jm: np.ndarray, eta_tilde: np.ndarray, f_hat: np.ndarray,
                    tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eta_hat_dot, nu_hat_dot) of (6) with the body-frame correction."""
        eta_hat_dot = Jm @ self.nu_hat + self.K1 * eta_tilde
        nu_hat_dot = f_hat + self.M_inv * tau + self.K2 * (Jm.T @ eta_tilde)
        return eta_hat_dot, nu_hat_dot


def adaptive_law(theta: np.ndarray, phi: np.ndarray, nu2: np.ndarray, gamma: float,
                 sigma: float) -> np.ndarray:
    """theta_hat_dot of (32): Gamma phi nu2^T - sigma theta_hat (shape (N, 3))."""
    return gamma * np.outer(phi, nu2) - sigma * theta



class NNWeights:
    """theta_hat (N x 3) and the activations phi = phi(nu_hat) (N) of the controller's hot path.

    Both live in one (4, N) array P = [theta^T; phi^T], so that f_hat = theta^T phi is one
    product and one explicit Euler step of (32),

        theta <- theta + h (Gamma phi nu2^T - sigma theta) = (1 - h sigma) theta + phi (h Gamma nu2)^T,

    is one (3 x 4) @ (4 x N) product, [(1 - h sigma) I | h Gamma nu2] P, into a second array
    (the two alternate). Equal to ``theta + h * adaptive_law(...)`` to rounding.
    """

    def __init__(self, rbf: RBF):
        self.rbf = rbf
        self._P = [np.zeros((4, rbf.size)), np.zeros((4, rbf.size))]
        self._views = [(P[:3], P[3]) for P in self._P]  # (theta^T, phi) of each array
        self._cur = 0
        self._B = np.zeros((3, 4))  # [a I | w] of :meth:`step`
        self._Bf = self._B.reshape(-1)  # flat view: w at 3, 7, 11; a at 0, 5, 10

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
        self.rbf.into(nu_hat, phi)
        return theta_t.dot(phi).tolist()

    def step(self, nu2: tuple[float, float, float], h_gamma: float, decay: float) -> None:
        """theta <- decay theta + phi (h_gamma nu2)^T with the phi of the last :meth:`evaluate`;
        decay = 1 - h sigma."""
        B = self._Bf
        B[0] = B[5] = B[10] = decay
        B[3], B[7], B[11] = h_gamma * nu2[0], h_gamma * nu2[1], h_gamma * nu2[2]
        nxt = 1 - self._cur
        np.matmul(self._B, self._P[self._cur], out=self._views[nxt][0])
        self._cur = nxt

    def norm(self) -> float:
        """||theta_hat||_F."""
        t = self._P[self._cur][:3]
        return math.sqrt(np.vdot(t, t))
