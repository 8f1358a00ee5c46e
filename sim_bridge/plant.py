"""The simulated AUV (eq. (1)) as a pure x_dot on floats.

State x = [x, y, psi, u, v, r] (NED position, heading; body velocities). The dynamics are
:class:`auvftc.service.core.model.VesselModel` with the true ``plant`` parameters. The ocean
current enters through the relative velocity nu_r = nu - J(psi)^T [Vc_n, Vc_e, 0]: Coriolis
and damping act on nu_r, which for an irrotational, constant current is Fossen's
relative-velocity model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from auvftc.schema import PlantConfig
from auvftc.service.core.model import VesselModel


def plant_model(cfg: PlantConfig) -> VesselModel:
    """True plant parameters: the vessel keys scaled by the perturbation factors."""
    return VesselModel.from_config(cfg, cfg.mass_factor, cfg.damping_factor)


def derivative(p: VesselModel) -> Callable[..., tuple[float, float, float, float, float, float]]:
    """x_dot of eq. (1) for the model p, eta_dot = J nu, M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r =
    tau + d, as a closure on plain floats (the simulator's hot path: no small-array overhead):
    ``xdot(psi, u, v, r, fx, fy, fn, vc_n, vc_e)``.

    (fx, fy, fn) = tau + d [N, N, N m], (vc_n, vc_e) the current in NED [m/s]; returns
    (x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot). x and y do not enter the dynamics.
    """
    accel = p.accel_function()
    cos, sin = math.cos, math.sin

    def xdot(psi: float, u: float, v: float, r: float, fx: float, fy: float, fn: float,
             vc_n: float, vc_e: float) -> tuple[float, float, float, float, float, float]:
        c, s = cos(psi), sin(psi)
        # relative velocity: the current in body axes subtracted
        du, dv, dr = accel(u - (c * vc_n + s * vc_e), v - (-s * vc_n + c * vc_e), r, fx, fy, fn)
        return c * u - s * v, s * u + c * v, r, du, dv, dr

    return xdot
