"""The paper's 3-DOF AUV (Section 4, eq. (1)) as a pure f(t, x, u, params) -> x_dot.

State x = [x, y, psi, u, v, r] (NED position, heading; body velocities). The ocean current
enters through the relative velocity nu_r = nu - J(psi)^T [Vc_n, Vc_e, 0]: Coriolis and
damping act on nu_r, which for an irrotational, constant current is Fossen's
relative-velocity model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvftc.service.config import PlantConfig


@dataclass(frozen=True)
class PlantParams:
    m11: float
    m22: float
    m33: float
    Xu: float
    Yv: float
    Nr: float
    Xuu: float
    Yvv: float
    Nrr: float

    @classmethod
    def from_config(cls, cfg: PlantConfig) -> PlantParams:
        """True plant parameters: nominal values scaled by the perturbation factors."""
        mf, df = cfg.mass_factor, cfg.damping_factor
        return cls(
            cfg.m11 * mf, cfg.m22 * mf, cfg.m33 * mf,
            cfg.Xu * df, cfg.Yv * df, cfg.Nr * df, cfg.Xuu * df, cfg.Yvv * df, cfg.Nrr * df,
        )

    @property
    def M(self) -> np.ndarray:
        return np.diag([self.m11, self.m22, self.m33])


def f(t: float, x: np.ndarray, tau: np.ndarray, d: np.ndarray, current_ned: np.ndarray,
      p: PlantParams) -> np.ndarray:
    """x_dot of eq. (1): eta_dot = J nu, M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + d."""
    return np.array(xdot(x[2], x[3], x[4], x[5], tau[0] + d[0], tau[1] + d[1], tau[2] + d[2],
                         current_ned[0], current_ned[1], p))


def xdot(psi: float, u: float, v: float, r: float, fx: float, fy: float, fn: float,
         vc_n: float, vc_e: float, p: PlantParams) -> tuple[float, float, float, float, float, float]:
    """Eq. (1) on plain floats (the simulator's hot path: no small-array overhead).

    (fx, fy, fn) = tau + d [N, N, N m], (vc_n, vc_e) the current in NED [m/s]; returns
    (x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot). x and y do not enter the dynamics.
    """
    c, s = math.cos(psi), math.sin(psi)
    # current in body axes; relative velocity
    uc = c * vc_n + s * vc_e
    vc = -s * vc_n + c * vc_e
    ur, vr = u - uc, v - vc
    # C(nu_r) nu_r with C as printed in Section 4
    cx = -p.m22 * vr * r
    cy = p.m11 * ur * r
    cn = p.m22 * vr * ur - p.m11 * ur * vr
    dx = (p.Xu + p.Xuu * abs(ur)) * ur
    dy = (p.Yv + p.Yvv * abs(vr)) * vr
    dn = (p.Nr + p.Nrr * abs(r)) * r
    return (
        c * u - s * v,
        s * u + c * v,
        r,
        (fx - cx - dx) / p.m11,
        (fy - cy - dy) / p.m22,
        (fn - cn - dn) / p.m33,
    )
