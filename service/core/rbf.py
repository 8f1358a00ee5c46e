"""Gaussian RBF network (Lemma 3): phi_i(x) = exp(-||x - mu_i||^2 / b^2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class RBF:
    """Fixed centres on a grid over the expected velocity box; output f_hat = theta^T phi(x)."""

    def __init__(self, centres: np.ndarray, width: float):
        self.centres = np.asarray(centres, dtype=float)  # (N, 3)
        self.inv_b2 = 1.0 / (width * width)
        # -||x - mu_i||^2 / b^2 = [2 mu_i / b^2, -||mu_i||^2 / b^2, 1] . [x, 1, -||x||^2 / b^2]:
        # one matrix-vector product for all centres (:meth:`into`, the controller's per-sub-step call)
        c = self.centres
        self._aug = np.hstack([2.0 * self.inv_b2 * c, -self.inv_b2 * np.einsum("ij,ij->i", c, c)[:, None],
                               np.ones((c.shape[0], 1))])
        self._v = np.ones(c.shape[1] + 2)

    @classmethod
    def grid(cls, u: tuple, v: tuple, r: tuple, width: float) -> RBF:
        """Centres on the product grid; each axis given as (lo, hi, count)."""
        axes = [np.linspace(lo, hi, int(n)) if int(n) > 1 else np.array([(lo + hi) / 2]) for lo, hi, n in (u, v, r)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return cls(np.stack([m.ravel() for m in mesh], axis=1), width)

    @property
    def size(self) -> int:
        return self.centres.shape[0]

    def into(self, x: Sequence[float], out: np.ndarray) -> np.ndarray:
        """phi(x) written into ``out`` (shape (N,)), with two numpy calls and no allocation
        (``ndarray.dot`` with ``out``: the cheapest call into the same BLAS product).

        The exponent is expanded (see ``_aug``): equal to exp(-||x - mu_i||^2 / b^2) to rounding
        (relative ~1e-14 over the grid, the expansion's cancellation; tests/reference).
        """
        v = self._v
        v[0], v[1], v[2] = x
        v[-1] = -self.inv_b2 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        self._aug.dot(v, out=out)
        return np.exp(out, out=out)
