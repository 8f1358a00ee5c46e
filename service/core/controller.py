"""Observer-based adaptive NN finite-time controller, and its DSC variant.

Per tick, from the measured eta, the reference (X_d, X_d_dot) and the internal state:

    z1 = eta - X_d (yaw wrapped)                           (14)
    nu1 = z1 - xi1                                          (18)
    alpha1 = J^T (-k1 z1 + X_d_dot - s1 sig(nu1)^r)         (21)
    X_2c, X_2c_dot = command filter(alpha1)                 (15)-(17)
    z2 = nu_hat - X_2c,  nu2 = z2 - xi2                     (14), (18)
    tau = M (-k2 z2 + X_2c_dot - J^T z1 - theta^T phi(nu_hat) - s2 sig(nu2)^r)   (22)

and the states advance by explicit Euler steps:

    xi1_dot = -C1 xi1 + J (X_2c - alpha1) + J xi2 - s1 sig(xi1)^r          (19)
    xi2_dot = -C2 xi2 - J^T xi1 - s2 sig(xi2)^r [+ M^-1 (tau_applied - tau)] (20) + anti-windup
    theta_dot = Gamma phi nu2^T - sigma theta                              (32)
    observer (6); command filter (15)-(17).

``controller.nn_law`` picks the signal that drives (32): ``tracking`` nu2 (the paper),
``observer`` a share (``nn_observer_weight``) of the velocity-level innovation the observer (6)
injects, K2 J^T eta_tilde (what f_hat misses: theta then learns f(nu) instead of cancelling
tracking error, so nu_hat stays an estimate; the whole of it makes the observer-NN loop
unstable), ``composite`` their sum.

``compensation=False`` with s1 = s2 = 0 gives the `dsc` baseline (command-filtered
backstepping without compensation or fractional terms, same observer and NN; its xi2 keeps
only the anti-windup input of (20), :func:`windup_step`).

Implementation (docs/performance.md): every gain is diagonal and J(psi) is a planar rotation,
so each piece is a function on plain Python floats (3-vectors as tuples, J v as
``c v_x - s v_y, s v_x + c v_y, v_psi``): numpy's per-call overhead on 3-vectors costs ~10x the
arithmetic. Only the RBF activations phi (N values) and theta (N x 3) stay numpy. The pieces:
:func:`virtual_control` (21), :func:`control_law` (22), :func:`compensation_step` (19)-(20),
``command_filter.filter_rate`` / ``filter_step`` (15)-(17), ``observer.observer_step`` (6),
``observer.NNWeights`` (32). tests/reference holds a numpy transcription of each equation and
tests/unit/test_core_equivalence.py checks one step of each against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from auvftc.service.core.adaptation import RobustLaw
from auvftc.service.core.command_filter import CommandFilter, FilterGains, filter_rate, filter_step
from auvftc.service.core.current import CurrentEstimator, drifts
from auvftc.service.core.frames import ZERO3, Vec3, vec3, wrap_float
from auvftc.service.core.heave import HeaveAxis
from auvftc.service.core.hold import hold_energy, hold_step, through_water
from auvftc.service.core.interfaces import LawSections
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import NNObserver, NNWeights, ObserverGains, innovation, observer_step
from auvftc.service.core.rbf import RBF
from auvftc.service.core.trajectory import RefSample


@dataclass(slots=True)
class ControlTerms:
    """What one tick computed before saturation, for the tracking pilot and the log: 3-vectors as
    three floats (the tracking pilot makes the arrays of its :class:`TickOutput` from them); in
    4-DOF four floats, heave last."""

    z1: Vec3
    z2: Vec3
    alpha1: Vec3
    x2c: Vec3
    x2c_dot: Vec3
    tau_cmd: Vec3
    law: Any = None  # the controller's own record of the same tick (PaperController: LawTerms)
    heave: Any = None  # 4-DOF: the heave axis's record (heave.HeaveTerms)


class LawGains(NamedTuple):
    """Gains of (21), (22): per channel k1, k2, s1, s2; the fractional power r."""

    k1: Vec3
    k2: Vec3
    s1: Vec3
    s2: Vec3
    r: float
    fractional: bool  # any s1, s2 nonzero (else the sig terms are skipped: they are 0)


class CompensationGains(NamedTuple):
    """Gains of (19), (20)."""

    C1: Vec3
    C2: Vec3
    s1: Vec3
    s2: Vec3
    r: float
    fractional: bool


class LawTerms(NamedTuple):
    """Every term of one evaluation of the law (floats; phi(nu_hat) is kept by the NNWeights)."""

    c: float  # cos psi, sin psi of the heading the law uses
    s: float
    eta_tilde: Vec3  # eta - eta_hat, yaw wrapped (the observer's innovation)
    z1: Vec3
    alpha1: Vec3
    x2c: Vec3
    x2c_dot: Vec3
    z2: Vec3
    nu2: Vec3
    f_hat: Vec3
    tau: Vec3


def nominal_model(cfg: LawSections) -> VesselModel:
    """The controller's model (the ``model`` section): M_hat is its inertia, not the paper's
    scalar m; with ``controller.nominal_model`` its damping and Coriolis terms too."""
    return VesselModel.from_config(cfg.model)


def _f3(v: Any) -> Vec3:
    """A per-channel gain (scalar or 3-vector) as three floats."""
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,))
    return float(a[0]), float(a[1]), float(a[2])


# ---------------------------------------------------------------------- the pieces, on floats
def virtual_control(c: float, s: float, z1: Vec3, xi1: Vec3, eta_d_dot: Vec3, g: LawGains) -> Vec3:
    """(21): alpha1 = J^T v, v = -k1 z1 + X_d_dot - s1 sig(nu1)^r, nu1 = z1 - xi1 (18)."""
    k1x, k1y, k1n = g.k1
    z1x, z1y, z1n = z1
    dx, dy, dn = eta_d_dot
    vx, vy, vn = -k1x * z1x + dx, -k1y * z1y + dy, -k1n * z1n + dn
    if g.fractional:
        r, copysign = g.r, math.copysign
        s1x, s1y, s1n = g.s1
        n1x, n1y, n1n = z1x - xi1[0], z1y - xi1[1], z1n - xi1[2]
        vx -= s1x * copysign(abs(n1x) ** r, n1x)
        vy -= s1y * copysign(abs(n1y) ** r, n1y)
        vn -= s1n * copysign(abs(n1n) ** r, n1n)
    return c * vx + s * vy, -s * vx + c * vy, vn


def control_law(c: float, s: float, z1: Vec3, z2: Vec3, nu2: Vec3, x2c_dot: Vec3, f_hat: Vec3, g: LawGains,
                model: VesselModel) -> Vec3:
    """(22): tau = M (-k2 z2 + X_2c_dot - J^T z1 - f_hat - s2 sig(nu2)^r)."""
    k2x, k2y, k2n = g.k2
    z1x, z1y, z1n = z1
    fx, fy, fn = f_hat
    tx = -k2x * z2[0] + x2c_dot[0] - (c * z1x + s * z1y) - fx
    ty = -k2y * z2[1] + x2c_dot[1] - (-s * z1x + c * z1y) - fy
    tn = -k2n * z2[2] + x2c_dot[2] - z1n - fn
    if g.fractional:
        r, copysign = g.r, math.copysign
        s2x, s2y, s2n = g.s2
        n2x, n2y, n2n = nu2
        tx -= s2x * copysign(abs(n2x) ** r, n2x)
        ty -= s2y * copysign(abs(n2y) ** r, n2y)
        tn -= s2n * copysign(abs(n2n) ** r, n2n)
    return model.times_M(tx, ty, tn)


def compensation_step(h: float, c: float, s: float, xi1: Vec3, xi2: Vec3, x2c: Vec3, alpha1: Vec3,
                      g: CompensationGains, windup: Vec3 = ZERO3) -> tuple[Vec3, Vec3]:
    """One explicit Euler step of (19), (20): the new (xi1, xi2).

    (19): xi1_dot = -C1 xi1 + J (X_2c - alpha1) + J xi2 - s1 sig(xi1)^r
    (20): xi2_dot = -C2 xi2 - J^T xi1 - s2 sig(xi2)^r + windup, windup = M^-1 (tau_applied - tau)
    """
    C1x, C1y, C1n = g.C1
    C2x, C2y, C2n = g.C2
    q1x, q1y, q1n = xi1
    q2x, q2y, q2n = xi2
    ex, ey = x2c[0] - alpha1[0], x2c[1] - alpha1[1]
    d1x = -C1x * q1x + (c * ex - s * ey) + (c * q2x - s * q2y)
    d1y = -C1y * q1y + (s * ex + c * ey) + (s * q2x + c * q2y)
    d1n = -C1n * q1n + (x2c[2] - alpha1[2]) + q2n
    d2x = -C2x * q2x - (c * q1x + s * q1y)
    d2y = -C2y * q2y - (-s * q1x + c * q1y)
    d2n = -C2n * q2n - q1n
    if g.fractional:
        r, copysign = g.r, math.copysign
        s1x, s1y, s1n = g.s1
        s2x, s2y, s2n = g.s2
        d1x -= s1x * copysign(abs(q1x) ** r, q1x)
        d1y -= s1y * copysign(abs(q1y) ** r, q1y)
        d1n -= s1n * copysign(abs(q1n) ** r, q1n)
        d2x -= s2x * copysign(abs(q2x) ** r, q2x)
        d2y -= s2y * copysign(abs(q2y) ** r, q2y)
        d2n -= s2n * copysign(abs(q2n) ** r, q2n)
    wx, wy, wn = windup
    return ((q1x + h * d1x, q1y + h * d1y, q1n + h * d1n),
            (q2x + h * (d2x + wx), q2y + h * (d2y + wy), q2n + h * (d2n + wn)))


def windup_step(h: float, xi2: Vec3, C2: Vec3, windup: Vec3) -> Vec3:
    """One explicit Euler step of (20) without compensation or fractional terms (the `dsc`):
    xi2_dot = -C2 xi2 + M^-1 (tau_applied - tau)."""
    return (xi2[0] + h * (-C2[0] * xi2[0] + windup[0]), xi2[1] + h * (-C2[1] * xi2[1] + windup[1]),
            xi2[2] + h * (-C2[2] * xi2[2] + windup[2]))


def _adapt_signal(kind: str, law: LawTerms, w: Vec3) -> Vec3:
    """What drives (32) for ``nn_law`` observer / composite: w K2 J^T eta_tilde (the observer's
    correction of nu_hat in (6), ``w`` = nn_observer_weight x K2), plus nu2 for composite."""
    c, s = law.c, law.s
    ex, ey, en = law.eta_tilde
    o = (w[0] * (c * ex + s * ey), w[1] * (-s * ex + c * ey), w[2] * en)
    if kind == "observer":
        return o
    n = law.nu2
    return o[0] + n[0], o[1] + n[1], o[2] + n[2]


# ---------------------------------------------------------------------- the controller
class PaperController:
    """The paper's method (or, with compensation=False and s = 0, the DSC baseline).

    The gains are attributes (numpy, settable after construction, as :class:`DSCController`
    does); their float records are made from them at :meth:`start`.
    """

    name = "paper"

    def __init__(self, cfg: LawSections, *, compensation: bool = True, fractional: bool = True):
        c, o = cfg.controller, cfg.observer
        self.model = nominal_model(cfg)
        self.nominal = c.nominal_model
        self._nominal_accel = self.model.accel_function()
        self.M = np.array([self.model.m11, self.model.m22, self.model.m33])  # diag(M_hat)
        self.k1, self.k2 = np.array(c.k1), np.array(c.k2)
        self.C1, self.C2 = np.array(c.C1), np.array(c.C2)
        self.s1 = np.array(c.s1) if fractional else np.zeros(3)
        self.s2 = np.array(c.s2) if fractional else np.zeros(3)
        self.r = c.r
        self.gamma, self.sigma = c.gamma, c.sigma
        self.adapt = c.adapt
        self.nn_law = c.nn_law
        self._nn_w = tuple(c.nn_observer_weight * k for k in _f3(o.K2))
        self.use_estimate = c.feedback == "observer"
        self.substeps = c.substeps
        self.compensation = compensation
        self.anti_windup = cfg.actuation.saturation and cfg.actuation.anti_windup
        self.rbf = RBF.grid(o.rbf.u_grid, o.rbf.v_grid, o.rbf.r_grid, o.rbf.width)
        self.observer = NNObserver(ObserverGains(_f3(o.K1), _f3(o.K2)))
        self.filter = CommandFilter(FilterGains(_f3(c.filter_r1), _f3(c.filter_r2), float(c.filter_kappa)))
        # theta_hat and phi(nu_hat) of the current sub-step; adaptation robust: projected (adaptation.py)
        self.robust = RobustLaw(cfg, self.model, self.rbf) if c.adaptation == "robust" else None
        self.nn = NNWeights(self.rbf) if self.robust is None else self.robust.weights(self.rbf)
        self.current = CurrentEstimator.from_config(cfg, self.model)  # controller.current (current.py)
        self.drift, self.predict_drift = drifts(cfg, self.current)  # the hold's and the delay line's, or None
        # dof 4: the heave row of the block-diagonal law (heave.py); None in 3-DOF
        self.heave = HeaveAxis(cfg, self.current, compensation=compensation, fractional=fractional) \
            if cfg.dof == 4 else None
        self.q1: Vec3 = ZERO3  # xi1, xi2 as floats
        self.q2: Vec3 = ZERO3
        self.law_gains: LawGains | None = None  # made at start() from the gain attributes
        self.comp_gains: CompensationGains | None = None
        self._last_law: LawTerms | None = None  # the latest _law result (its phi is in self.nn)
        self._hold_e: float | None = None  # nu_hat's energy when the current hold began

    @property
    def xi1(self) -> np.ndarray:
        return np.array(self.q1 if self.heave is None else (*self.q1, self.heave.q1))

    @xi1.setter
    def xi1(self, value) -> None:
        self.q1 = vec3(value)

    @property
    def xi2(self) -> np.ndarray:
        return np.array(self.q2 if self.heave is None else (*self.q2, self.heave.q2))

    @xi2.setter
    def xi2(self, value) -> None:
        self.q2 = vec3(value)

    @property
    def theta(self) -> np.ndarray:
        """theta_hat (N, 3): a view of the current weights."""
        return self.nn.theta

    @theta.setter
    def theta(self, value: np.ndarray) -> None:
        self.nn.theta = value

    @property
    def theta_norm(self) -> float:
        """||theta_hat||_F (4-DOF: of blockdiag(theta_h, theta_w))."""
        if self.heave is None:
            return self.nn.norm()
        return math.sqrt(self.nn.norm() ** 2 + self.heave.nn.norm2())

    def _make_gains(self) -> None:
        s1, s2 = _f3(self.s1), _f3(self.s2)
        fractional = any(s1) or any(s2)
        self.law_gains = LawGains(_f3(self.k1), _f3(self.k2), s1, s2, float(self.r), fractional)
        self.comp_gains = CompensationGains(_f3(self.C1), _f3(self.C2), s1, s2, float(self.r), fractional)
        if self.robust is not None:
            self.robust.set_gains(float(self.gamma), _f3(self.k1), _f3(self.k2))

    # ------------------------------------------------------------------ per tick
    def start(self, eta: np.ndarray, ref: RefSample) -> None:
        """Start-up: eta_hat = eta, nu_hat = 0, phi1 = alpha1(0), phi2 = xi = theta = 0."""
        self._make_gains()  # gains may have been set after construction (DSCController)
        if self.heave is not None:
            self.heave.start(float(eta[3]), float(ref.eta[3]), float(ref.eta_dot[3]))
            eta = eta[:3]
        self.observer.reset(eta)
        self.q1 = self.q2 = ZERO3
        self.theta = np.zeros_like(self.theta)
        x, y, psi = vec3(eta)
        (xd, yd, psid, *_), eta_d_dot = ref.eta.tolist(), ref.eta_dot.tolist()[:3]
        z1 = (x - xd, y - yd, wrap_float(psi - psid))
        self.filter.reset(virtual_control(math.cos(psi), math.sin(psi), z1, ZERO3, eta_d_dot, self.law_gains))

    def resume(self, eta: np.ndarray, ref: RefSample) -> None:
        """After a failsafe hold: eta_hat = eta, filter and compensation restarted; the learnt
        weights and nu_hat (propagated through the hold by :meth:`observe`) are kept."""
        theta, nu = self.theta.copy(), self.observer.nh
        hv = self.heave
        kept = None if hv is None else (hv.nn.theta, hv.wh)
        self._hold_e = None
        if self.current is not None:  # its estimate kept, its observer restarted
            self.current.restart()
        self.start(eta, ref)
        self.theta = theta
        self.observer.nh = nu
        if kept is not None:
            hv.set_theta(kept[0])
            hv.wh = kept[1]

    def observe(self, dt: float, eta: Any, moment: float = 0.0) -> None:
        """A hold tick: only the observer (6) advances, with the hold's wrench applied (tau = 0,
        or the heading hold's yaw ``moment``) and f_hat = the nominal model's -M^-1 (C + D) nu_hat
        (the ``model`` section; on the velocity through the water with ``current.hold_drift``:
        ``hold.hold_step``), not the NN: theta_hat is learnt in closed loop and does not
        extrapolate to a vehicle left alone. eta None: no measurement (eta_tilde = 0, dead
        reckoning); an axis None: that axis not measured."""
        obs = self.observer
        self._hold_e = hold_energy(self._hold_e, self.model, through_water(self.drift, obs.eh[2], obs.nh), moment, dt)
        if self.heave is not None:
            self.heave.observe(dt, self.heave.substeps, None if eta is None or eta[3] is None else float(eta[3]))
        obs.eh, obs.nh = hold_step(dt, self.substeps, obs, self.model, eta, self._hold_e, moment, self.drift)

    def _f_hat(self, nh: Vec3, c: float, s: float) -> Vec3:
        """f_hat = theta^T phi(nu_hat) (+ the nominal model's -M^-1 (C + D) nu_hat) (+ the current's
        term, current.py: the nominal model of the relative velocity); phi kept in self.nn."""
        fx, fy, fn = self.nn.evaluate(nh)
        cur = self.current
        if self.nominal:  # the NN learns only the rest
            rel = nh if cur is None else cur.relative(c, s, nh)
            ax0, ay0, an0 = self._nominal_accel(rel[0], rel[1], rel[2], 0.0, 0.0, 0.0)
            return fx + ax0, fy + ay0, fn + an0
        if cur is not None:
            ax0, ay0, an0 = cur.accel(c, s, nh)
            return fx + ax0, fy + ay0, fn + an0
        return fx, fy, fn

    def compute(self, eta: np.ndarray, ref: RefSample) -> ControlTerms:
        """tau_cmd of (22) and the intermediate signals, from the current state.

        With ``feedback: observer`` the tracking error z1 uses the observer's eta_hat instead
        of the raw measurement: a model-based input filter for noisy GPS (not in the paper).
        """
        if self.law_gains is None:
            self._make_gains()
        o, f = self.observer, self.filter
        if self.heave is None:
            law = self._law(vec3(eta), ref.eta.tolist(), ref.eta_dot.tolist(), o.eh, o.nh, f.p1, f.p2, self.q1,
                            self.q2)
            return ControlTerms(law.z1, law.z2, law.alpha1, law.x2c, law.x2c_dot, law.tau, law)
        (x, y, psi, z), d, dd = eta.tolist(), ref.eta.tolist(), ref.eta_dot.tolist()
        law = self._law((x, y, psi), d[:3], dd[:3], o.eh, o.nh, f.p1, f.p2, self.q1, self.q2)
        hv = self.heave.law(z, d[3], dd[3])
        return ControlTerms((*law.z1, hv.z1), (*law.z2, hv.z2), (*law.alpha1, hv.alpha1), (*law.x2c, hv.x2c),
                            (*law.x2c_dot, hv.x2c_dot), (*law.tau, hv.tau), law, hv)

    def advance(self, dt: float, eta: np.ndarray, ref: RefSample, terms: ControlTerms,
                tau_applied: np.ndarray) -> None:
        """Advance all states by dt (explicit Euler, ``substeps`` steps) with tau held.

        The first sub-step uses the law of ``terms`` (the tau_cmd the caller saturated); in 4-DOF
        the heave axis advances beside it (its own sub-steps: the axes do not couple)."""
        ref_eta, ref_dot = ref.eta.tolist(), ref.eta_dot.tolist()
        if self.heave is not None:
            e = eta.tolist() if isinstance(eta, np.ndarray) else list(eta)
            ta = tau_applied.tolist() if isinstance(tau_applied, np.ndarray) else list(tau_applied)
            z_d, z_d_dot = ref_eta.pop(), ref_dot.pop()
            hl = terms.heave if terms.heave is not None else self.heave.law(e[3], z_d, z_d_dot)
            self.heave.advance(dt, float(e[3]), z_d, z_d_dot, hl, float(ta[3]), self.adapt)
            eta, tau_applied = e[:3], ta[:3]
        h = dt / self.substeps
        model, nn, obs, filt = self.model, self.nn, self.observer, self.filter
        og, fg, cg, comp = obs.gains, filt.gains, self.comp_gains, self.compensation
        tau_a = vec3(tau_applied)
        eta_l = vec3(eta)
        eh, nh, p1, p2, q1, q2 = obs.eh, obs.nh, filt.p1, filt.p2, self.q1, self.q2
        law = terms.law
        if law is None or law is not self._last_law:  # phi(nu_hat) in self.nn must be this law's
            law = self._law(eta_l, ref_eta, ref_dot, eh, nh, p1, p2, q1, q2)
        aw = self.anti_windup and not comp  # the dsc's own anti-windup state (below)
        if self.anti_windup:
            tc = law.tau
            windup = model.solve_M(tau_a[0] - tc[0], tau_a[1] - tc[1], tau_a[2] - tc[2])
        else:
            windup = ZERO3
        m_tau = model.solve_M(*tau_a)  # M^-1 tau_applied, held over the sub-steps
        robust = self.robust
        h_gamma, decay = h * self.gamma, 1.0 - h * (self.sigma if robust is None else robust.sigma)
        applied = robust.applied(law.tau, tau_a) if robust is not None and self.adapt else None
        cur = self.current
        if cur is not None:  # the current's integral of the innovation, at this tick's (current.py)
            cur.update(dt, eta_l, nh, tau_a, cur.learning(law.tau, tau_a), m_tau)
        adapt, r2, tracking = self.adapt, fg.r2, self.nn_law == "tracking"
        for k in range(self.substeps):
            if k:
                law = self._law(eta_l, ref_eta, ref_dot, eh, nh, p1, p2, q1, q2)
            c, s = law.c, law.s
            p1, p2 = filter_step(h, p1, p2, law.x2c_dot, r2)  # (15), (17)
            eh, nh = observer_step(h, c, s, eh, nh, law.eta_tilde, law.f_hat, m_tau, og)  # (6)
            if comp:  # (19), (20)
                q1, q2 = compensation_step(h, c, s, q1, q2, law.x2c, law.alpha1, cg, windup)
            elif aw:  # dsc: xi2 with only the anti-windup input of (20), xi2_dot = -C2 xi2 + windup
                q2 = windup_step(h, q2, cg.C2, windup)
            if adapt:  # (32), with phi = phi(nu_hat) of this sub-step (held by self.nn)
                drive = law.nu2 if tracking else _adapt_signal(self.nn_law, law, self._nn_w)
                if robust is not None:  # x the applied, fix-rate and dead-zone shares and the gate
                    if not k:
                        robust.average(dt, drive)
                    drive = robust.drive(drive, law.z1, applied)
                nn.step(drive, h_gamma, decay)
        obs.eh, obs.nh, filt.p1, filt.p2 = eh, nh, p1, p2
        if comp or aw:
            self.q1, self.q2 = q1, q2

    # ------------------------------------------------------------------ the law on floats
    def _law(self, eta: Vec3, eta_d: Vec3, eta_d_dot: Vec3, eh: Vec3, nh: Vec3, p1: Vec3, p2: Vec3,
             xi1: Vec3, xi2: Vec3) -> LawTerms:
        """Every term of one evaluation of the law from the states (eta_hat, nu_hat, phi1, phi2,
        xi1, xi2); phi(nu_hat) is kept in self.nn."""
        g = self.law_gains
        x, y, psi = eh if self.use_estimate else eta
        c, s = math.cos(psi), math.sin(psi)
        z1 = (x - eta_d[0], y - eta_d[1], wrap_float(psi - eta_d[2]))  # (14)
        alpha1 = virtual_control(c, s, z1, xi1, eta_d_dot, g)  # (21)
        rate = filter_rate(p1, p2, alpha1, self.filter.gains)  # (16): X_2c = phi1
        nhx, nhy, nhn = nh
        z2 = (nhx - p1[0], nhy - p1[1], nhn - p1[2])  # (14)
        nu2 = (z2[0] - xi2[0], z2[1] - xi2[1], z2[2] - xi2[2])  # (18)
        f_hat = self._f_hat(nh, c, s)
        tau = control_law(c, s, z1, z2, nu2, rate, f_hat, g, self.model)  # (22)
        eta_tilde = innovation(eta, eh)
        self._last_law = law = LawTerms(c, s, eta_tilde, z1, alpha1, p1, rate, z2, nu2, f_hat, tau)
        return law


class DSCController(PaperController):
    """Baseline `dsc`: command-filtered backstepping, no compensation, no fractional terms.

    Anti-windup (with ``actuation.saturation`` and ``actuation.anti_windup``, as the paper
    controller): xi2 is kept with only the anti-windup input of (20),
    xi2_dot = -C2 xi2 + M^-1 (tau_applied - tau), xi1 = 0. nu2 = z2 - xi2 (18) then drives the
    NN adaptation (32), so the part of z2 the saturation causes is not learnt as model error;
    without s2 the law (22) itself does not use nu2. Without anti-windup xi2 stays 0.
    """

    name = "dsc"

    def __init__(self, cfg: LawSections):
        super().__init__(cfg, compensation=False, fractional=False)
        own = cfg.controller.dsc
        if own.k1 is not None:
            self.k1 = np.array(own.k1)
        if own.k2 is not None:
            self.k2 = np.array(own.k2)
