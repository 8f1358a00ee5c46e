"""The heave axis of the 4-DOF law (``dof: 4``), on floats.

With eta = (x, y, psi, z), nu = (u, v, r, w), tau = (X, Y, N, Z) (the plant's order: the horizontal
first, so ``eta[:3]`` is the 3-DOF pose) and J(psi) = blockdiag(R(psi), 1), every equation of the
paper's vector design is block diagonal: J's heave row is 1, the heave model

    mz w_dot + Zw w + Zww |w| w = Z - b        (NED z down, b = net buoyancy, + = floats up)

does not involve (u, v, r) (no pitch or roll), and the NN's basis is additive,
phi = [phi_h(u, v, r); phi_w(w)], theta = blockdiag(theta_h, theta_w). So the 4-DOF law is the
3-DOF law (controller.py) on (x, y, psi) and this one-dimensional law on z, the same equations
with J = 1 (docs/control_law.md, "4-DOF: depth"):

    z1 = z - z_d                                         (14)
    alpha1 = -k1 z1 + z_d_dot - s1 sig(z1 - xi1)^r        (21)
    X_2c, X_2c_dot = command filter(alpha1)              (15)-(17)
    z2 = w_hat - X_2c,  nu2 = z2 - xi2                   (14), (18)
    Z = mz (-k2 z2 + X_2c_dot - z1 - f_hat - s2 sig(nu2)^r)                 (22)
    xi1_dot = -C1 xi1 + (X_2c - alpha1) + xi2 - s1 sig(xi1)^r               (19)
    xi2_dot = -C2 xi2 - xi1 - s2 sig(xi2)^r + (Z_applied - Z) / mz           (20)
    z_hat_dot = w_hat + K1 z_tilde,  w_hat_dot = f_hat + Z_applied / mz + K2 z_tilde   (6)
    theta_w_dot = Gamma phi_w nu2 - sigma theta_w                          (32)

f_hat = theta_w^T phi_w(w_hat), with ``controller.nominal_model`` + the model's
-(Zw w + Zww |w| w + b) / mz, with the earth-frame estimate's vertical component
(``controller.current.vertical``, current_vertical.py) + d_hat / mz, the heave force the model
misses; phi_w = Gaussians on ``observer.rbf.w_grid`` (width ``rbf.width``) and, with
``rbf.w_bias`` and no vertical component, a constant 1: the weight that learns the buoyancy the
model misses (with the vertical component that force is d_hat's: one integrator per cause).
The robust law (adaptation.py) applies to theta_w as to a column of theta_h: the projection onto
||theta_w|| <= share (limit_z / mz) / max ||phi_w||, the applied share of Z, the fix-rate share of
the position stream (the depth comes with the position messages) and a dead zone on |z1| sized
by ``failsafe.depth_noise_m``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from auvftc.service.core.adaptation import applied_share, dead_zone, noise_floor, phi_max, project, rate_share
from auvftc.service.core.current_vertical import VerticalEstimate
from auvftc.service.core.rbf import RBF

if TYPE_CHECKING:
    from auvftc.service.core.current import CurrentEstimator
    from auvftc.service.core.interfaces import LawSections


class HeaveModel(NamedTuple):
    """The controller's heave model (the ``model`` section's mz, Zw, Zww, buoyancy_n)."""

    mz: float
    Zw: float
    Zww: float
    b: float

    @classmethod
    def from_config(cls, cfg: LawSections) -> HeaveModel:
        m = cfg.model
        return cls(float(m.mz), float(m.Zw), float(m.Zww), float(m.buoyancy_n))

    def accel(self, w: float, Z: float) -> float:
        """w_dot = (Z - Zw w - Zww |w| w - b) / mz (submerged)."""
        return (Z - self.Zw * w - self.Zww * abs(w) * w - self.b) / self.mz


class HeaveTerms(NamedTuple):
    """One evaluation of the heave law (floats)."""

    z_tilde: float  # z - z_hat (the observer's innovation)
    z1: float
    alpha1: float
    x2c: float
    x2c_dot: float
    z2: float
    nu2: float
    f_hat: float
    tau: float


def sig(x: float, r: float) -> float:
    """sig(x)^r = sign(x) |x|^r."""
    return math.copysign(abs(x) ** r, x)


class HeaveNN:
    """theta_w and phi_w(w_hat) as Python lists (a handful of entries: cheaper than numpy's calls)."""

    def __init__(self, centres: tuple[float, ...], width: float, bias: bool):
        self.centres = centres
        self.inv_b2 = 1.0 / (width * width)
        self.bias = bias
        self.size = len(centres) + int(bias)
        self.theta = [0.0] * self.size
        self.phi = [0.0] * self.size
        self.f = self.q = 0.0  # theta^T phi, phi^T phi of the last evaluate

    def evaluate(self, w: float) -> float:
        """phi = phi_w(w) (kept for :meth:`step`) and f = theta^T phi (kept, with phi^T phi)."""
        exp, k = math.exp, -self.inv_b2
        self.phi = phi = [exp(k * (w - c) * (w - c)) for c in self.centres]
        f = q = 0.0
        for t, p in zip(self.theta, phi):
            f += t * p
            q += p * p
        if self.bias:
            phi.append(1.0)
            f += self.theta[-1]
            q += 1.0
        self.f, self.q = f, q
        return f

    def step(self, a: float, b: float) -> None:
        """theta <- a theta + b phi (an Euler step of (32): a = 1 - h sigma, b = h Gamma drive)."""
        self.theta = [a * t + b * p for t, p in zip(self.theta, self.phi)]

    def norm2(self) -> float:
        return sum([t * t for t in self.theta])

    def max_phi(self) -> float:
        """sup ||phi_w|| (adaptation.phi_max of the Gaussians, with the bias's 1)."""
        g = phi_max(RBF(np.array(self.centres)[:, None], 1.0 / math.sqrt(self.inv_b2))) if self.centres else 0.0
        return math.sqrt(g * g + (1.0 if self.bias else 0.0))


class HeaveObserver:
    """The heave row of the observer (6): z_hat, w_hat and what a hold propagates them with; with
    the earth-frame current estimate on (``controller.current``, ``vertical``) its fourth
    component (current_vertical.py), made here and handed to ``current``."""

    def __init__(self, cfg: LawSections, current: CurrentEstimator | None = None):
        self.model = HeaveModel.from_config(cfg)
        self.K1, self.K2 = cfg.observer.K1_z, cfg.observer.K2_z
        self.max_speed = cfg.failsafe.max_speed_mps
        self.zh = self.wh = 0.0
        self.q1 = self.q2 = 0.0  # xi1, xi2 (0 for a law without them)
        self.current = current
        self.vertical = None
        if current is not None and cfg.controller.current.vertical:
            self.vertical = current.vertical = VerticalEstimate(cfg, self.model)

    @property
    def disturbance(self) -> float:
        """d_hat, the heave force the model misses [N, down] (0 without the vertical component)."""
        return 0.0 if self.vertical is None else self.vertical.force

    def estimate(self, dt: float, z: float, tau_cmd: float, applied: float) -> None:
        """The vertical component's tick (its observer on this tick's applied Z; learning unless
        the tracking pilot paused the estimate or Z saturated)."""
        v = self.vertical
        if v is not None:
            v.update(dt, z, self.wh, applied, v.learning(tau_cmd, applied, self.current.paused))

    def observe(self, dt: float, substeps: int, z: float | None) -> None:
        """A hold tick: (6) with Z = 0 and the nominal model (the vehicle left alone: a buoyant one
        rises) and d_hat; z None: dead reckoning."""
        h = dt / substeps
        zh, wh, m = self.zh, self.wh, self.model
        d = self.disturbance
        for _ in range(substeps):
            zt = 0.0 if z is None else z - zh
            zh, wh = zh + h * (wh + self.K1 * zt), wh + h * (m.accel(wh, d) + self.K2 * zt)
            wh = min(max(wh, -self.max_speed), self.max_speed)
        self.zh, self.wh = zh, wh


class HeavePID(HeaveObserver):
    """The `pid` baseline's heave: Z = mz (Kp e + Kd e_dot + Ki int e), e = z_d - z,
    e_dot = z_d_dot - (w_hat + K1 z_tilde) (the observer's depth rate, run with f_hat = 0), gains
    from ``controller.pid.wn_z``, ``zeta_z``; the integral (what holds the buoyancy) clamped to
    ``integral_limit_z`` and frozen while Z saturates (baselines.py's rule)."""

    def __init__(self, cfg: LawSections, full_z: float, current: CurrentEstimator | None = None):
        super().__init__(cfg, current)
        p, act = cfg.controller.pid, cfg.actuation
        self.kp = p.wn_z * p.wn_z
        self.kd = 2.0 * p.zeta_z * p.wn_z
        self.ki = p.integral_ratio * p.wn_z * self.kp
        mz = self.model.mz
        self.i_limit = p.integral_limit_z / (mz * self.ki) if self.ki > 0 else 0.0
        self.cmd_limit = min(act.limit_z, full_z) if act.saturation else full_z
        self.tolerance = 0.01 * full_z
        self.integral = 0.0

    def start(self, z: float) -> None:
        self.zh, self.wh, self.integral = z, 0.0, 0.0

    def resume(self, z: float) -> None:
        self.zh = z

    def compute(self, z: float, z_d: float, z_d_dot: float) -> tuple[float, float, float, float]:
        """(z1, -e_dot, Z, z_tilde)."""
        zt = z - self.zh
        e, e_dot = z_d - z, z_d_dot - (self.wh + self.K1 * zt)
        tau = self.model.mz * (self.kp * e + self.kd * e_dot + self.ki * self.integral) - self.disturbance
        return -e, -e_dot, tau, zt

    def advance(self, dt: float, z: float, z1: float, zt: float, tau_cmd: float, applied: float) -> None:
        self.estimate(dt, z, tau_cmd, applied)
        if abs(tau_cmd) <= self.cmd_limit and abs(applied - tau_cmd) <= self.tolerance:
            self.integral = min(max(self.integral - dt * z1, -self.i_limit), self.i_limit)
        self.zh, self.wh = self.zh + dt * (self.wh + self.K1 * zt), self.wh + dt * (applied / self.model.mz
                                                                                   + self.K2 * zt)


class HeaveAxis(HeaveObserver):
    """The heave law's state (observer z_hat, w_hat; filter phi1, phi2; compensation xi1, xi2;
    theta_w) and its gains; the module docstring's equations.

    ``compensation=False`` and ``fractional=False``: the `dsc` baseline's heave (xi2 keeps only the
    anti-windup input of (20)). The hot path (:meth:`_law`, :meth:`advance`) reads its gains from
    one tuple of floats made at construction (attribute lookups cost as much as the arithmetic)."""

    def __init__(self, cfg: LawSections, current: CurrentEstimator | None = None, *, compensation: bool = True,
                 fractional: bool = True):
        super().__init__(cfg, current)
        c, o = cfg.controller, cfg.observer
        k1, k2 = c.k1_z, c.k2_z
        if not compensation:
            k1 = c.dsc.k1_z if c.dsc.k1_z is not None else k1
            k2 = c.dsc.k2_z if c.dsc.k2_z is not None else k2
        s1, s2 = (c.s1_z, c.s2_z) if fractional else (0.0, 0.0)
        self.fractional = bool(s1 or s2)
        self.compensation = compensation
        self.anti_windup = cfg.actuation.saturation and cfg.actuation.anti_windup
        self.nn_law, self.nn_w = c.nn_law, c.nn_observer_weight * o.K2_z
        lo, hi, n = o.rbf.w_grid
        centres = tuple(np.linspace(lo, hi, int(n)).tolist()) if int(n) > 1 else ((lo + hi) / 2,)
        # one integrator per cause: with the vertical component the bias weight's constant force is its
        self.nn = HeaveNN(centres, o.rbf.width, o.rbf.w_bias and self.vertical is None)
        self.gamma, self.sigma = c.gamma, c.sigma
        self.robust: tuple | None = None
        m = self.model
        self._g = (float(k1), float(k2), float(s1), float(s2), float(c.r), float(c.filter_r1_z), float(c.filter_kappa),
                   self.fractional, c.feedback == "observer", c.nominal_model, m.mz, m.Zw, m.Zww, m.b)
        self._h = (float(c.C1_z), float(c.C2_z), float(c.filter_r2_z), float(self.K1), float(self.K2))
        if c.adaptation == "robust":
            rc, fs, rates = c.robust, cfg.failsafe, cfg.link.stream_rates
            limit = cfg.actuation.limit_z
            pos = rates.LOCAL_POSITION_NED if cfg.link.position_source == "local" else rates.GLOBAL_POSITION_INT
            pm = self.nn.max_phi()
            bar = rc.weight_share * (limit / m.mz) / pm
            rate = rate_share(c.gamma, pm, (k2,), (pos,), c.rate_hz)[0] if rc.rate_aware else 1.0
            floor = rc.dead_zone * noise_floor(fs.depth_noise_m, min(pos or c.rate_hz, c.rate_hz), self.K1, self.K2)
            eps = rc.projection_eps
            # (mode, 1 % of the limit, tiny, rate share, dead-zone floor, bar^2, projection's c, 1/eps)
            self.robust = (rc.saturation, 0.01 * limit, 1e-6 * limit, rate, floor, bar * bar,
                           (1.0 + eps) / (eps * bar * bar), 1.0 / eps)
            self.sigma = rc.sigma
        self._n2 = 0.0  # ||theta_w||^2, carried by the robust law's steps
        self.substeps = c.substeps if c.substeps_z is None else c.substeps_z
        self.p1 = self.p2 = 0.0

    # ------------------------------------------------------------------ per tick
    def start(self, z: float, z_d: float, z_d_dot: float) -> None:
        """z_hat = z, w_hat = 0, phi1 = alpha1(0), phi2 = xi = theta = 0."""
        self.zh, self.wh = z, 0.0
        self.q1 = self.q2 = 0.0
        self.nn.theta, self._n2 = [0.0] * self.nn.size, 0.0
        k1, _, s1, _, r, *_ = self._g
        z1 = z - z_d
        self.p1, self.p2 = -k1 * z1 + z_d_dot - (s1 * sig(z1, r) if self.fractional else 0.0), 0.0

    def law(self, z: float, z_d: float, z_d_dot: float) -> HeaveTerms:
        """Every term of the heave law from the current state."""
        return self._law(z, z_d, z_d_dot, self.zh, self.wh, self.p1, self.p2, self.q1, self.q2)

    def _law(self, z: float, z_d: float, z_d_dot: float, zh: float, wh: float, p1: float, p2: float,
             q1: float, q2: float) -> HeaveTerms:
        k1, k2, s1, s2, r, r1, kappa, fractional, estimate, nominal, mz, Zw, Zww, b = self._g
        z1 = (zh if estimate else z) - z_d  # (14)
        alpha1 = -k1 * z1 + z_d_dot  # (21)
        if fractional:
            n1 = z1 - q1
            alpha1 -= s1 * math.copysign(abs(n1) ** r, n1)
        e = p1 - alpha1
        rate = -r1 * math.sqrt(abs(e)) * math.atan(kappa * e) + p2  # (16)
        z2 = wh - p1
        nu2 = z2 - q2  # (18)
        f = self.nn.evaluate(wh)
        if nominal:
            f += (-Zw * wh - Zww * abs(wh) * wh - b) / mz
        if self.vertical is not None:
            f += self.vertical.force / mz
        v = -k2 * z2 + rate - z1 - f
        if fractional:
            v -= s2 * math.copysign(abs(nu2) ** r, nu2)
        return HeaveTerms(z - zh, z1, alpha1, p1, rate, z2, nu2, f, mz * v)  # (22)

    def advance(self, dt: float, z: float, z_d: float, z_d_dot: float, law: HeaveTerms, applied: float,
                adapt: bool) -> None:
        """All heave states by dt (``controller.substeps_z`` explicit Euler steps, Z_applied held);
        the first sub-step on ``law``; the vertical component's tick first."""
        self.estimate(dt, z, law.tau, applied)
        substeps = self.substeps
        h = dt / substeps
        mz, s1, s2, r, fractional = self._g[10], self._g[2], self._g[3], self._g[4], self._g[7]
        C1, C2, r2, K1, K2 = self._h
        windup = (applied - law.tau) / mz if self.anti_windup else 0.0
        m_tau = applied / mz
        robust = self.robust
        share = self._applied(law.tau, applied) if adapt and robust is not None else 1.0
        decay, h_gamma = 1.0 - h * self.sigma, h * self.gamma
        zh, wh, p1, p2, q1, q2 = self.zh, self.wh, self.p1, self.p2, self.q1, self.q2
        comp, aw, atan, copysign = self.compensation, self.anti_windup, math.atan, math.copysign
        for k in range(substeps):
            if k:
                law = self._law(z, z_d, z_d_dot, zh, wh, p1, p2, q1, q2)
            rate = law.x2c_dot
            p1, p2 = p1 + h * rate, p2 - h * r2 * atan(p2 - rate)  # (15), (17)
            zt = law.z_tilde
            zh, wh = zh + h * (wh + K1 * zt), wh + h * (law.f_hat + m_tau + K2 * zt)  # (6)
            if comp:  # (19), (20)
                d1 = -C1 * q1 + (law.x2c - law.alpha1) + q2
                d2 = -C2 * q2 - q1
                if fractional:
                    d1 -= s1 * copysign(abs(q1) ** r, q1)
                    d2 -= s2 * copysign(abs(q2) ** r, q2)
                q1, q2 = q1 + h * d1, q2 + h * (d2 + windup)
            elif aw:  # dsc: xi2_dot = -C2 xi2 + windup
                q2 = q2 + h * (-C2 * q2 + windup)
            if adapt:  # (32), phi = phi_w(w_hat) of this sub-step's law
                self._learn(law, share, decay, h_gamma)
        self.zh, self.wh, self.p1, self.p2, self.q1, self.q2 = zh, wh, p1, p2, q1, q2

    # ------------------------------------------------------------------ the adaptive law
    def _applied(self, tau_cmd: float, tau_applied: float) -> float:
        """The robust law's share of this tick's learning the saturation allows (``robust.saturation``)."""
        mode, tolerance, tiny = self.robust[:3]
        if mode == "scale":
            return applied_share((tau_cmd,), (tau_applied,), (tiny,))[0]
        if mode == "freeze":
            return 1.0 if abs(tau_applied - tau_cmd) <= tolerance else 0.0
        return 1.0

    def _learn(self, law: HeaveTerms, share: float, decay: float, h_gamma: float) -> None:
        """One Euler step of (32) (robust: projected) with the drive ``controller.nn_law`` picks, x
        the robust law's applied and fix-rate shares and its dead zone."""
        d = law.nu2 if self.nn_law == "tracking" else self.nn_w * law.z_tilde
        if self.nn_law == "composite":
            d += law.nu2
        nn, robust = self.nn, self.robust
        if robust is None:
            nn.step(decay, h_gamma * d)
            return
        _, _, _, rate, floor, bar2, c, inv_eps = robust
        d *= share * rate * dead_zone(law.z1, floor)
        a, b, self._n2 = project(decay, h_gamma * d, self._n2, nn.f, nn.q, bar2, c, inv_eps)
        nn.step(a, b)

    def set_theta(self, theta: list[float]) -> None:
        """theta_w (kept through a hold's resume)."""
        self.nn.theta = list(theta)
        self._n2 = self.nn.norm2()
