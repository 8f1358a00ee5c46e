"""Gaussian RBF network (Lemma 3): phi_i(x) = exp(-||x - mu_i||^2 / b^2)."""

from __future__ import annotations

import numpy as np


class RBF:
    """Fixed centres on a grid over the expected velocity box; output f_hat = theta^T phi(x)."""

    def __init__(self, centres: np.ndarray, width: float):
        self.centres = np.asarray(centres, dtype=float)  # (N, 3)
        self.inv_b2 = 1.0 / (width * width)

    @classmethod
    def grid(cls, u: tuple, v: tuple, r: tuple, width: float) -> RBF:
        """Centres on the product grid; each axis given as (lo, hi, count)."""
        axes = [np.linspace(lo, hi, int(n)) if int(n) > 1 else np.array([(lo + hi) / 2]) for lo, hi, n in (u, v, r)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return cls(np.stack([m.ravel() for m in mesh], axis=1), width)

    @property
    def size(self) -> int:
        return self.centres.shape[0]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        d = self.centres - x
        q = np.einsum("ij,ij->i", d, d)  # ||x - mu_i||^2
        q *= -self.inv_b2
        return np.exp(q, out=q)
