"""Finite-time MIMO command filter (15)-(17), one channel per component of alpha1.

    e = phi1 - alpha1
    theta_f = -r1 |e|^(1/2) atan(kappa e) + phi2     (16), X_2c_dot = theta_f
    phi1_dot = theta_f                               (15), X_2c = phi1
    phi2_dot = -r2 atan(phi2 - theta_f)              (17)

kappa = 1 is the paper; kappa ~ 10 sharpens atan towards sign and cuts the steady error.
"""

from __future__ import annotations

import numpy as np


class CommandFilter:
    def __init__(self, r1: np.ndarray, r2: np.ndarray, kappa: float = 1.0):
        self.r1 = np.asarray(r1, dtype=float)
        self.r2 = np.asarray(r2, dtype=float)
        self.kappa = float(kappa)
        self.phi1 = np.zeros(3)
        self.phi2 = np.zeros(3)

    def reset(self, alpha1: np.ndarray) -> None:
        """Start-up (SPEC §3): phi1 = alpha1(0), phi2 = 0."""
        self.phi1 = np.array(alpha1, dtype=float)
        self.phi2 = np.zeros(3)

    def output(self, alpha1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(X_2c, X_2c_dot) for the current input alpha1."""
        e = self.phi1 - alpha1
        rate = -self.r1 * np.sqrt(np.abs(e)) * np.arctan(self.kappa * e) + self.phi2
        return self.phi1, rate

    def derivatives(self, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(phi1_dot, phi2_dot) given X_2c_dot = rate."""
        return rate, -self.r2 * np.arctan(self.phi2 - rate)
