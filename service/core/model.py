"""The 3-DOF vessel model of eq. (1), M nu_dot + C(nu) nu + D(nu) nu = tau, on plain floats.

One implementation for both sides: the simulator integrates it (with the true ``plant``
parameters and the current through the relative velocity) and the controller uses it as its
nominal model (``model`` section; ``controller.nominal_model``) and for M, M^-1.

    M = [[m11, 0, 0], [0, m22, m23], [0, m32, m33]]
    C(nu) nu = [-(m22 v + m23' r) r, m11 u r, (m22 v + m23' r) u - m11 u v],  m23' = (m23 + m32) / 2
    D(nu) nu = [(Xu + Xuu|u|) u, (Yv + Yvv|v|) v + Yr r, (Nr + Nrr|r|) r + Nv v]

(C as printed in Section 4 for a diagonal M; Fossen's form with the sway-yaw coupling.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from auvftc.schema import Vessel


@dataclass(frozen=True)
class VesselModel:
    m11: float
    m22: float
    m33: float
    m23: float = 0.0
    m32: float = 0.0
    Xu: float = 0.0
    Yv: float = 0.0
    Nr: float = 0.0
    Xuu: float = 0.0
    Yvv: float = 0.0
    Nrr: float = 0.0
    Yr: float = 0.0
    Nv: float = 0.0
    coriolis: bool = True
    _inv: tuple[float, ...] = field(init=False, repr=False, compare=False)  # 3 (diagonal) or 5 entries of M^-1
    _coef: tuple[float, ...] = field(init=False, repr=False, compare=False)  # what accel() takes

    def __post_init__(self) -> None:
        det = self.m22 * self.m33 - self.m23 * self.m32
        inv = ((1.0 / self.m11, 1.0 / self.m22, 1.0 / self.m33) if self.diagonal
               else (1.0 / self.m11, self.m33 / det, -self.m23 / det, -self.m32 / det, self.m22 / det))
        object.__setattr__(self, "_inv", inv)
        i11, i22, i23, i32, i33 = (inv[0], inv[1], 0.0, 0.0, inv[2]) if self.diagonal else inv
        coef = (self.m11, self.m22, 0.5 * (self.m23 + self.m32), self.Xu, self.Xuu, self.Yv, self.Yvv, self.Yr,
                self.Nr, self.Nrr, self.Nv, i11, i22, i23, i32, i33, float(self.coriolis), float(self.diagonal))
        object.__setattr__(self, "_coef", tuple(float(x) for x in coef))

    @classmethod
    def from_config(cls, v: Vessel, mass_factor: float = 1.0, damping_factor: float = 1.0) -> VesselModel:
        """The vessel keys of a ``model`` or ``plant`` section (inertia and damping scaled)."""
        mf, df = mass_factor, damping_factor
        return cls(v.m11 * mf, v.m22 * mf, v.m33 * mf, v.m23 * mf, v.m32 * mf,
                   v.Xu * df, v.Yv * df, v.Nr * df, v.Xuu * df, v.Yvv * df, v.Nrr * df, v.Yr * df, v.Nv * df,
                   v.coriolis)

    @property
    def diagonal(self) -> bool:
        return self.m23 == 0.0 and self.m32 == 0.0

    @property
    def M(self) -> np.ndarray:
        return np.array([[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m32, self.m33]])

    def times_M(self, a: float, b: float, c: float) -> tuple[float, float, float]:
        """M [a, b, c]."""
        return self.m11 * a, self.m22 * b + self.m23 * c, self.m32 * b + self.m33 * c

    def solve_M(self, a: float, b: float, c: float) -> tuple[float, float, float]:
        """M^-1 [a, b, c]."""
        inv = self._inv
        if len(inv) == 3:  # diagonal
            i11, i22, i33 = inv
            return i11 * a, i22 * b, i33 * c
        i11, i22, i23, i32, i33 = inv
        return i11 * a, i22 * b + i23 * c, i32 * b + i33 * c

    def accel(self, u: float, v: float, r: float, X: float, Y: float, N: float) -> tuple[float, float, float]:
        """nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu) for tau = (X, Y, N)."""
        return accel(self.coefficients, u, v, r, X, Y, N)

    @property
    def coefficients(self) -> tuple[float, ...]:
        """The model as :func:`accel` takes it (:data:`COEFFICIENTS`)."""
        return self._coef

    def accel_function(self) -> Callable[[float, float, float, float, float, float], tuple[float, float, float]]:
        """:meth:`accel` as one callable bound to this model's coefficients, for the hot paths
        (the nominal model once a controller sub-step)."""
        return partial(accel, self._coef)


# the entries of VesselModel.coefficients: m23' = (m23 + m32) / 2, M^-1 = [[i11, 0, 0], [0, i22, i23],
# [0, i32, i33]], and two flags as 1.0 / 0.0 (all floats: the compiled plant takes them as one array)
COEFFICIENTS = ("m11", "m22", "m23'", "Xu", "Xuu", "Yv", "Yvv", "Yr", "Nr", "Nrr", "Nv",
                "i11", "i22", "i23", "i32", "i33", "coriolis", "diagonal")


def accel(c: Sequence[float], u: float, v: float, r: float, X: float, Y: float, N: float
          ) -> tuple[float, float, float]:
    """Eq. (1) solved for nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu), tau = (X, Y, N), for the
    model c = :attr:`VesselModel.coefficients`.

    The one implementation of the vessel equations: the controller calls it as it is, the
    simulated plant (sim_bridge/kernel.py) compiles this same function when the accelerator is
    on (plain floats and a flat tuple, so numba can)."""
    m11, m22, mc, Xu, Xuu, Yv, Yvv, Yr, Nr, Nrr, Nv, i11, i22, i23, i32, i33, coriolis, diagonal = c
    if coriolis:  # tau - C(nu) nu - D(nu) nu
        mv = m22 * v + mc * r
        a = X - (-mv * r + (Xu + Xuu * abs(u)) * u)
        b = Y - (m11 * u * r + (Yv + Yvv * abs(v)) * v + Yr * r)
        n = N - (mv * u - m11 * u * v + (Nr + Nrr * abs(r)) * r + Nv * v)
    else:
        a = X - (Xu + Xuu * abs(u)) * u
        b = Y - ((Yv + Yvv * abs(v)) * v + Yr * r)
        n = N - ((Nr + Nrr * abs(r)) * r + Nv * v)
    if diagonal:  # M^-1
        return i11 * a, i22 * b, i33 * n
    return i11 * a, i22 * b + i23 * n, i32 * b + i33 * n
