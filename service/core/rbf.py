"""Gaussian RBF network (Lemma 3): phi_i(x) = exp(-||x - mu_i||^2 / b^2), f_hat = theta^T phi(x).

The network's per-sub-step arithmetic is :func:`output` (:func:`output_norm`), on the arrays of
:class:`RBF` and :class:`~auvftc.service.core.observer.NNWeights`: plain numpy on the vehicle
(the service runs it as it reads), compiled from this same source by numba offline
(``auvftc.jit``: simulate, campaigns, tuning), where numpy's per-call overhead on a 125-centre
problem, not the arithmetic, was the cost.
"""

from __future__ import annotations

import numpy as np

from auvftc.jit import jit


@jit
def output(aug: np.ndarray, v: np.ndarray, x0: float, x1: float, x2: float, inv_b2: float, theta_t: np.ndarray,
           phi: np.ndarray) -> np.ndarray:
    """phi = phi(x) of Lemma 3 written into ``phi`` (N,), and f_hat = theta^T phi returned (3,)
    (``theta_t`` = theta^T, (3, N)).

    The exponent expanded, -||x - mu_i||^2 / b^2 = (aug v)_i with the rows of ``aug``
    [2 mu_i / b^2, -||mu_i||^2 / b^2, 1] (:class:`RBF`) and v = [x, 1, -||x||^2 / b^2] (``v``
    a work vector, set here): one product for all centres, equal to exp(-||x - mu_i||^2 / b^2)
    to rounding (relative ~1e-14 over the grid, the expansion's cancellation; tests/reference).
    """
    v[0], v[1], v[2] = x0, x1, x2
    v[-1] = -inv_b2 * (x0 * x0 + x1 * x1 + x2 * x2)
    np.exp(aug.dot(v), phi)
    return theta_t.dot(phi)


@jit
def output_norm(aug: np.ndarray, v: np.ndarray, x0: float, x1: float, x2: float, inv_b2: float,
                theta_t: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`output`'s f_hat, and phi^T phi (the robust law's step: adaptation.BoundedWeights)."""
    return output(aug, v, x0, x1, x2, inv_b2, theta_t, phi), phi.dot(phi)


class RBF:
    """Fixed centres on a grid over the expected velocity box; output f_hat = theta^T phi(x)."""

    def __init__(self, centres: np.ndarray, width: float):
        self.centres = np.asarray(centres, dtype=float)  # (N, 3)
        self.inv_b2 = 1.0 / (width * width)
        # the rows [2 mu_i / b^2, -||mu_i||^2 / b^2, 1] of :func:`output`'s one product
        c = self.centres
        self.aug = np.hstack([2.0 * self.inv_b2 * c, -self.inv_b2 * np.einsum("ij,ij->i", c, c)[:, None],
                              np.ones((c.shape[0], 1))])
        self.v = np.ones(c.shape[1] + 2)  # its work vector [x, 1, -||x||^2 / b^2]

    @classmethod
    def grid(cls, u: tuple, v: tuple, r: tuple, width: float) -> RBF:
        """Centres on the product grid; each axis given as (lo, hi, count)."""
        axes = [np.linspace(lo, hi, int(n)) if int(n) > 1 else np.array([(lo + hi) / 2]) for lo, hi, n in (u, v, r)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return cls(np.stack([m.ravel() for m in mesh], axis=1), width)

    @property
    def size(self) -> int:
        return self.centres.shape[0]
