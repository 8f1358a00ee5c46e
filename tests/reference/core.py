"""The controller's equations as printed, in numpy (vectors (3,), matrices (3, 3), J = J(psi)).

    (6)        eta_hat_dot = J nu_hat + K1 eta_tilde
               nu_hat_dot  = f_hat + M^-1 tau + K2 J^T eta_tilde
    (14), (18) z1 = eta - X_d, z2 = nu_hat - X_2c, nu1 = z1 - xi1, nu2 = z2 - xi2
    (15)-(17)  e = phi1 - alpha1, X_2c = phi1, X_2c_dot = -r1 |e|^1/2 atan(kappa e) + phi2,
               phi1_dot = X_2c_dot, phi2_dot = -r2 atan(phi2 - X_2c_dot)
    (19)       xi1_dot = -C1 xi1 + J (X_2c - alpha1) + J xi2 - s1 sig(xi1)^r
    (20)       xi2_dot = -C2 xi2 - J^T xi1 - s2 sig(xi2)^r + M^-1 (tau_applied - tau)  (anti-windup)
               dsc (no compensation): xi1 = 0, xi2_dot = -C2 xi2 + M^-1 (tau_applied - tau)
    (21)       alpha1 = J^T (-k1 z1 + X_d_dot - s1 sig(nu1)^r)
    (22)       tau = M (-k2 z2 + X_2c_dot - J^T z1 - f_hat - s2 sig(nu2)^r)
    (32)       theta_dot = Gamma phi nu2^T - sigma theta
    robust     per column j: theta_j_dot = Proj(theta_j, Gamma phi d_j - sigma theta_j), d = nu2 x applied share x
               fix-rate share x dead zone; Proj the smooth projection onto ||theta_j|| <= bar_j (Lavretsky & Wise
               2013, Sec. 11.4), the Euler step then cut radially back to bar_j
    f_hat = theta^T phi(nu_hat) [- M^-1 (C(nu_hat) + D(nu_hat)) nu_hat with the nominal model],
    phi_i(x) = exp(-||x - mu_i||^2 / b^2)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from auvftc.service.core.frames import J, wrap
from auvftc.service.core.model import VesselModel

from . import plant


def sig(x: np.ndarray, a: float) -> np.ndarray:
    """sig(x)^a = sign(x) |x|^a, elementwise."""
    return np.sign(x) * np.abs(x) ** a


def rbf(centres: np.ndarray, width: float, x: np.ndarray) -> np.ndarray:
    return np.exp(-np.sum((centres - x) ** 2, axis=1) / width**2)


def virtual_control(psi, z1, xi1, eta_d_dot, k1, s1, r):
    return J(psi).T @ (-k1 * z1 + eta_d_dot - s1 * sig(z1 - xi1, r))


def filter_rate(phi1, phi2, alpha1, r1, kappa):
    e = phi1 - alpha1
    return -r1 * np.sqrt(np.abs(e)) * np.arctan(kappa * e) + phi2


def filter_derivatives(phi2, rate, r2):
    """(phi1_dot, phi2_dot)."""
    return rate, -r2 * np.arctan(phi2 - rate)


def observer_derivatives(psi, eta_tilde, nu_hat, f_hat, tau, Mm, K1, K2):
    """(eta_hat_dot, nu_hat_dot)."""
    Jm = J(psi)
    return Jm @ nu_hat + K1 * eta_tilde, f_hat + np.linalg.solve(Mm, tau) + K2 * (Jm.T @ eta_tilde)


def compensation_derivatives(psi, xi1, xi2, x2c, alpha1, C1, C2, s1, s2, r, windup):
    """(xi1_dot, xi2_dot)."""
    Jm = J(psi)
    d1 = -C1 * xi1 + Jm @ (x2c - alpha1) + Jm @ xi2 - s1 * sig(xi1, r)
    d2 = -C2 * xi2 - Jm.T @ xi1 - s2 * sig(xi2, r) + windup
    return d1, d2


def f_hat(theta, phi, model: VesselModel | None, nu_hat):
    out = theta.T @ phi
    if model is not None:
        out = out - np.linalg.solve(plant.M(model), (plant.C(model, nu_hat) + plant.D(model, nu_hat)) @ nu_hat)
    return out


def control_law(psi, z1, z2, nu2, x2c_dot, fh, k2, s2, r, Mm):
    return Mm @ (-k2 * z2 + x2c_dot - J(psi).T @ z1 - fh - s2 * sig(nu2, r))


def adaptive_law(theta, phi, nu2, gamma, sigma):
    """theta_hat_dot (N, 3)."""
    return gamma * np.outer(phi, nu2) - sigma * theta


# ---------------------------------------------------------------------- the robust law
def phi_norm_max(centres: np.ndarray, width: float, spacing: float) -> float:
    """max ||phi(x)|| over a grid of the centres' box at ``spacing`` (a lower bound of the sup)."""
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    axes = [np.arange(a, b + spacing / 2, spacing) for a, b in zip(lo, hi)]
    pts = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    return float(max(np.linalg.norm(rbf(centres, width, x)) for x in pts))


def accel_box_ok(Mm: np.ndarray, f_max: np.ndarray, limits: np.ndarray) -> bool:
    """Every corner of the box |f_j| <= f_max_j gives |M f| within the limits."""
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3, indexing="ij")).reshape(3, -1).T * f_max
    return bool(np.all(np.abs(corners @ Mm.T) <= limits * (1 + 1e-12)))


def projection(theta: np.ndarray, y: np.ndarray, bar: float, eps: float) -> np.ndarray:
    """Proj(theta, y) onto ||theta|| <= bar: y, less its outward part scaled by f(theta) in [0, 1]
    on the shell bar^2 / (1 + eps) <= ||theta||^2 <= bar^2."""
    f = ((1 + eps) * theta @ theta - bar**2) / (eps * bar**2)
    grad = 2 * (1 + eps) * theta / (eps * bar**2)  # of f
    if f > 0 and y @ grad > 0:
        return y - np.outer(grad, grad) @ y / (grad @ grad) * f
    return y


def robust_step(theta, phi, drive, gamma, sigma, bars, eps, h) -> np.ndarray:
    """One explicit Euler step of the projected law per column, then the cut back to the bound."""
    out = theta.copy()
    for j in range(theta.shape[1]):
        y = gamma * phi * drive[j] - sigma * theta[:, j]
        col = theta[:, j] + h * projection(theta[:, j], y, bars[j], eps)
        n = np.linalg.norm(col)
        out[:, j] = col * bars[j] / n if n > bars[j] else col
    return out


def applied_share(tau_cmd, tau_applied, mode: str, limits) -> np.ndarray:
    """Per axis, what of the command the actuators applied: scale clip(tau_a / tau_c, 0, 1) (1 for a
    command within 1e-6 of a limit of 0), freeze 1 within 1 % of the limit else 0, off 1."""
    if mode == "off":
        return np.ones(3)
    if mode == "freeze":
        return (np.abs(tau_applied - tau_cmd) <= 0.01 * limits).astype(float)
    small = np.abs(tau_cmd) <= 1e-6 * limits
    return np.where(small, 1.0, np.clip(tau_applied / np.where(small, 1.0, tau_cmd), 0.0, 1.0))


def observer_noise(sigma, rate, K1, K2) -> float:
    """The 1-sigma error of eta_hat from white fix noise held over 1 / rate: the integral of
    |(K1 s + K2) / (s^2 + K1 s + K2)|^2 over the fix noise's density sigma^2 / rate, computed
    numerically (at most the fix's own sigma)."""
    W = 2000.0
    w = np.linspace(-W, W, 400001)
    s = 1j * w
    H2 = np.abs((K1 * s + K2) / (s * s + K1 * s + K2)) ** 2
    integral = float(((H2[1:] + H2[:-1]) / 2 * np.diff(w)).sum()) + 2 * K1**2 / W  # + the tails ~ K1^2 / w^2
    var = sigma**2 / rate * integral / (2 * np.pi)
    return float(min(sigma, np.sqrt(var)))


def dead_zone(error, floor) -> float:
    return 1.0 if floor <= 0 else float(np.clip(abs(error) / floor - 1.0, 0.0, 1.0))


def robust_drive(nu2, z1, applied, rate, floor_xy, gate=1.0) -> np.ndarray:
    """The drive: nu2 x the applied and fix-rate shares, surge and sway x the horizontal dead zone and the
    gate on the averaged drive."""
    g = np.array([dead_zone(np.hypot(z1[0], z1[1]), floor_xy) * gate] * 2 + [1.0])
    return nu2 * applied * rate * g


@dataclass(frozen=True)
class Robust:
    bars: np.ndarray
    eps: float
    sigma: float
    saturation: str
    limits: np.ndarray
    rate: np.ndarray  # fix-rate (x sign) share per axis
    floor_xy: float
    gate_floor: float = 0.0  # the gate on the horizontal drive averaged over gate_s, from zero at the start
    gate_s: float = 1.0


@dataclass(frozen=True)
class Gains:
    k1: np.ndarray
    k2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    r: float
    r1: np.ndarray
    r2: np.ndarray
    kappa: float
    K1: np.ndarray
    K2: np.ndarray
    gamma: float
    sigma: float
    centres: np.ndarray
    width: float
    model: VesselModel
    nominal: bool
    use_estimate: bool
    substeps: int
    compensation: bool
    adapt: bool
    anti_windup: bool
    robust: Robust | None = None


@dataclass(frozen=True)
class State:
    eta_hat: np.ndarray
    nu_hat: np.ndarray
    phi1: np.ndarray
    phi2: np.ndarray
    xi1: np.ndarray
    xi2: np.ndarray
    theta: np.ndarray


@dataclass(frozen=True)
class Law:
    psi: float
    eta_tilde: np.ndarray
    z1: np.ndarray
    alpha1: np.ndarray
    x2c: np.ndarray
    x2c_dot: np.ndarray
    z2: np.ndarray
    nu2: np.ndarray
    phi: np.ndarray
    f_hat: np.ndarray
    tau: np.ndarray


def law(g: Gains, st: State, eta, eta_d, eta_d_dot) -> Law:
    """One evaluation of (14), (18), (21), (16), (22) from the state."""
    pose = st.eta_hat if g.use_estimate else eta
    z1 = pose - eta_d
    z1[2] = wrap(z1[2])
    psi = pose[2]
    alpha1 = virtual_control(psi, z1, st.xi1, eta_d_dot, g.k1, g.s1, g.r)
    x2c, x2c_dot = st.phi1, filter_rate(st.phi1, st.phi2, alpha1, g.r1, g.kappa)
    z2 = st.nu_hat - x2c
    nu2 = z2 - st.xi2
    phi = rbf(g.centres, g.width, st.nu_hat)
    fh = f_hat(st.theta, phi, g.model if g.nominal else None, st.nu_hat)
    tau = control_law(psi, z1, z2, nu2, x2c_dot, fh, g.k2, g.s2, g.r, plant.M(g.model))
    eta_tilde = eta - st.eta_hat
    eta_tilde[2] = wrap(eta_tilde[2])
    return Law(psi, eta_tilde, z1, alpha1, x2c, x2c_dot, z2, nu2, phi, fh, tau)


def tick(g: Gains, st: State, eta, eta_d, eta_d_dot, dt: float, saturate) -> tuple[Law, np.ndarray, State]:
    """One control tick: the law, tau_applied = saturate(tau), then ``substeps`` explicit Euler
    steps of (6), (15)-(17), (19)-(20), (32) with tau_applied held. Returns (first law,
    tau_applied, new state)."""
    first = law(g, st, eta, eta_d, eta_d_dot)
    tau_a = saturate(first.tau)
    Mm = plant.M(g.model)
    windup = np.linalg.solve(Mm, tau_a - first.tau) if g.anti_windup else np.zeros(3)
    h = dt / g.substeps
    lw = first
    if g.robust is not None:  # one tick after the start: the average is a share dt / gate_s of this nu2
        avg = min(dt / g.robust.gate_s, 1.0) * first.nu2[:2]
        gate = dead_zone(np.hypot(*avg), g.robust.gate_floor)
    for k in range(g.substeps):
        if k:
            lw = law(g, st, eta, eta_d, eta_d_dot)
        d_phi1, d_phi2 = filter_derivatives(st.phi2, lw.x2c_dot, g.r2)
        d_eh, d_nh = observer_derivatives(lw.psi, lw.eta_tilde, st.nu_hat, lw.f_hat, tau_a, Mm, g.K1, g.K2)
        new = dict(phi1=st.phi1 + h * d_phi1, phi2=st.phi2 + h * d_phi2, eta_hat=st.eta_hat + h * d_eh,
                   nu_hat=st.nu_hat + h * d_nh)
        if g.compensation:
            d1, d2 = compensation_derivatives(lw.psi, st.xi1, st.xi2, lw.x2c, lw.alpha1, g.C1, g.C2, g.s1, g.s2,
                                              g.r, windup)
            new.update(xi1=st.xi1 + h * d1, xi2=st.xi2 + h * d2)
        elif g.anti_windup:  # dsc: xi2 with only the anti-windup input of (20)
            new.update(xi2=st.xi2 + h * (-g.C2 * st.xi2 + windup))
        if g.adapt and g.robust is not None:
            rb = g.robust
            drive = robust_drive(lw.nu2, lw.z1, applied_share(first.tau, tau_a, rb.saturation, rb.limits), rb.rate,
                                 rb.floor_xy, gate)
            new["theta"] = robust_step(st.theta, lw.phi, drive, g.gamma, rb.sigma, rb.bars, rb.eps, h)
        elif g.adapt:
            new["theta"] = st.theta + h * adaptive_law(st.theta, lw.phi, lw.nu2, g.gamma, g.sigma)
        st = replace(st, **new)
    return first, tau_a, st
