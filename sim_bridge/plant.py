"""The simulated AUV (eq. (1)) as a pure x_dot on floats.

State x = [x, y, psi, u, v, r] (NED position, heading; body velocities). The dynamics are
:class:`auvftc.service.core.model.VesselModel` with the true ``plant`` parameters. The ocean
current enters through the relative velocity nu_r = nu - J(psi)^T [Vc_n, Vc_e, 0]: Coriolis
and damping act on nu_r, which for an irrotational, constant current is Fossen's
relative-velocity model.
"""

from __future__ import annotations

import math

from auvftc.schema import PlantConfig
from auvftc.service.core.model import VesselModel


def plant_model(cfg: PlantConfig) -> VesselModel:
    """True plant parameters: the vessel keys scaled by the perturbation factors."""
    return VesselModel.from_config(cfg, cfg.mass_factor, cfg.damping_factor)


def xdot(psi: float, u: float, v: float, r: float, fx: float, fy: float, fn: float,
         vc_n: float, vc_e: float, p: VesselModel) -> tuple[float, float, float, float, float, float]:
    """x_dot of eq. (1), eta_dot = J nu, M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + d, on plain
    floats (the simulator's hot path: no small-array overhead).

    (fx, fy, fn) = tau + d [N, N, N m], (vc_n, vc_e) the current in NED [m/s]; returns
    (x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot). x and y do not enter the dynamics.
    """
    c, s = math.cos(psi), math.sin(psi)
    # relative velocity: the current in body axes subtracted
    ur = u - (c * vc_n + s * vc_e)
    vr = v - (-s * vc_n + c * vc_e)
    du, dv, dr = p.accel(ur, vr, r, fx, fy, fn)
    return c * u - s * v, s * u + c * v, r, du, dv, dr
