"""Eq. (1) in matrix form and the simulated vehicle's plant step, in numpy.

    M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + d,  eta_dot = J(psi) nu,
    nu_r = nu - J(psi)^T [Vc_n, Vc_e, 0]  (constant, irrotational current)
"""

from __future__ import annotations

import math

import numpy as np

from auvftc.service.core.frames import J
from auvftc.service.core.model import VesselModel

from .integrate import rk4_step


def M(p: VesselModel) -> np.ndarray:
    return np.array([[p.m11, 0.0, 0.0], [0.0, p.m22, p.m23], [0.0, p.m32, p.m33]])


def C(p: VesselModel, nu: np.ndarray) -> np.ndarray:
    """Coriolis/centripetal matrix (Fossen, with the symmetric part of the sway-yaw coupling)."""
    if not p.coriolis:
        return np.zeros((3, 3))
    u, v, r = nu
    a = p.m22 * v + 0.5 * (p.m23 + p.m32) * r
    return np.array([[0.0, 0.0, -a], [0.0, 0.0, p.m11 * u], [a, -p.m11 * u, 0.0]])


def D(p: VesselModel, nu: np.ndarray) -> np.ndarray:
    """Linear + quadratic damping with the sway-yaw cross terms."""
    u, v, r = np.abs(nu)
    return np.array([[p.Xu + p.Xuu * u, 0.0, 0.0], [0.0, p.Yv + p.Yvv * v, p.Yr], [0.0, p.Nv, p.Nr + p.Nrr * r]])


def nu_dot(p: VesselModel, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu)."""
    return np.linalg.solve(M(p), tau - C(p, nu) @ nu - D(p, nu) @ nu)


def f(t: float, x: np.ndarray, tau: np.ndarray, d: np.ndarray, current_ned: np.ndarray,
      p: VesselModel) -> np.ndarray:
    """x_dot of eq. (1) for x = [x, y, psi, u, v, r]."""
    Jm = J(x[2])
    nu = x[3:]
    nu_r = nu - Jm.T @ np.array([current_ned[0], current_ned[1], 0.0])
    return np.concatenate([Jm @ nu, nu_dot(p, nu_r, tau + d)])


def vehicle_step(p: VesselModel, x: np.ndarray, t: float, h: float, tau_cmd: np.ndarray,
                 tau_prev: np.ndarray, lag_s: float, limits: np.ndarray | None, amp: np.ndarray,
                 omega: float, w: np.ndarray, current_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One plant step of h: thrust limits, first-order thruster lag, then RK4 of f with the
    delivered tau held and d(t) = amp sin(omega t) + w. Returns (x, tau delivered)."""
    tc = tau_cmd if limits is None else np.clip(tau_cmd, -limits, limits)
    ta = tc if lag_s <= 0.0 else tau_prev + (tc - tau_prev) * (1.0 - math.exp(-h / lag_s))
    return rk4_step(lambda tt, xx: f(tt, xx, ta, amp * math.sin(omega * tt) + w, current_ned, p), t, x, h), ta


def heave_f(x: np.ndarray, tau_z: float, mz: float, Zw: float, Zww: float, buoyancy: float, height: float,
            current_d: float = 0.0) -> np.ndarray:
    """x_dot of the heave equation for x = [z, w] (NED, down positive):
    mz w_dot + Zw w_r + Zww |w_r| w_r = tau_z - b(z), w_r = w - current_d,
    b(z) = buoyancy when the vehicle's centre is at least height / 2 below the surface, else 0."""
    z, w = x
    wr = w - current_d
    b = buoyancy if z >= 0.5 * height else 0.0
    D = np.array([Zw + Zww * abs(wr)])
    return np.array([w, ((np.array([tau_z]) - D * wr - b) / mz)[0]])


def heave_step(x: np.ndarray, h: float, tau_cmd: float, tau_prev: float, lag_s: float, mz: float, Zw: float,
               Zww: float, buoyancy: float, height: float, floor: float) -> tuple[np.ndarray, float]:
    """One plant step of h in heave: the thruster lag, RK4 of :func:`heave_f` with the delivered
    force held, then the surface (z >= 0) and the floor (z <= floor - height / 2) stop the vehicle
    (the velocity into them set to 0). Returns ([z, w], tau_z delivered)."""
    ta = tau_cmd if lag_s <= 0.0 else tau_prev + (tau_cmd - tau_prev) * (1.0 - math.exp(-h / lag_s))
    x = rk4_step(lambda _t, xx: heave_f(xx, ta, mz, Zw, Zww, buoyancy, height), 0.0, np.asarray(x, float), h)
    deepest = floor - 0.5 * height
    if x[0] < 0.0:
        x = np.array([0.0, max(x[1], 0.0)])
    elif x[0] > deepest:
        x = np.array([deepest, min(x[1], 0.0)])
    return x, ta
