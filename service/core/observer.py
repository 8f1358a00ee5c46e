"""NN state observer (6) and adaptive law (32), as resolved in SPEC §3.

    eta_hat_dot = J nu_hat + K1 eta_tilde
    nu_hat_dot  = theta_hat^T phi(nu_hat) + M^-1 tau + K2 J^T eta_tilde   (correction in body axes)
    theta_hat_dot = Gamma phi(nu_hat) nu2^T - sigma theta_hat            (sign that cancels in V2)

eta_tilde = eta - eta_hat with its yaw part wrapped; eta_hat's yaw is kept continuous.
"""

from __future__ import annotations

import numpy as np

from auvftc.service.core.frames import wrap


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
