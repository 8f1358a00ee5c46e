"""The robust adaptive law (``controller.adaptation: robust``): (32) bounded, saturation-aware and
noise-aware, on floats (docs/control_law.md, "The robust adaptive law").

Per output axis j (column theta_j of theta_hat, N x 3), with the drive d = applied * rate * g * nu2:

    y_j = Gamma phi d_j - sigma theta_j                                   (32) with the drive d
    theta_j_dot = Proj(theta_j, y_j)                                      projection onto ||theta_j|| <= bar_j
    Proj(theta, y) = y - f(theta) (theta^T y / ||theta||^2) theta   if f(theta) > 0 and theta^T y > 0, else y
    f(theta) = ((1 + eps) ||theta||^2 - bar^2) / (eps bar^2)

(the smooth projection operator of Lavretsky & Gibson 2011 and Lavretsky & Wise 2013, ch. 11;
Ioannou & Sun 1996, ch. 8, for projection and dead zones), then the Euler step's overshoot is cut
radially back to bar_j. The bound: |theta_j^T phi| <= ||theta_j|| ||phi|| <= bar_j phi_max, so
with bar_j = share * f_max_j / phi_max the network's acceleration on axis j stays within f_max_j,
the largest acceleration whose force M_hat f fits the actuator limits (:func:`accel_limits`).

- applied (saturation): 0 on an axis whose applied wrench is off its command by more than 1 % of its
  limit, else 1 (``robust.saturation: freeze``; ``scale``: clip(tau_a / tau_c, 0, 1),
  :func:`applied_share`): nothing is learnt from the error the actuators could not act on.
- rate (fix rate): 1 while the adaptive loop is slow against the position (yaw) stream, 0 when it is
  not (:func:`rate_share`): between slow fixes the error is the observer's prediction, not a measurement;
  times the sign share (:func:`sign_share`): 0 on an axis where K1 / K2 > k1, on which (32)'s drive
  moves f_hat away from the model error and its learning runs to the bound.
- g (noise, surge and sway): a smooth dead zone on the horizontal position error, 0 within the error
  the fix noise alone leaves in eta_hat (:func:`noise_floor`), 1 beyond twice that (:func:`dead_zone`);
  or (``robust.noise: leakage``, and ``auto`` with ``controller.nominal_model``) (32)'s leakage sigma
  instead (the network then learns a small remainder, which leakage does not bias, while the dead zone
  left an along-track bias of its own width) and g the gate on the drive averaged over
  ``robust.drive_filter_s``: 0 while that average is within ``robust.drive_dead_zone`` x the one the fix
  noise alone leaves in it (:func:`drive_floor`), 1 beyond twice that: no learning from what noise
  alone explains, so a station hold with nothing to learn flies as learning off (docs/control_law.md).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from auvftc.service.core.frames import Vec3, vec3
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import NNWeights
from auvftc.service.core.rbf import RBF

if TYPE_CHECKING:
    from auvftc.service.core.interfaces import LawSections


def phi_max(rbf: RBF) -> float:
    """sup over x of ||phi(x)|| (the Gaussian sum ||phi||^2 peaks inside the centres' hull): a grid
    search on the centres' box at a quarter of the finest spacing, then mean-shift ascent from the
    best point (each step moves to the weighted mean of the centres, a local maximum's fixed point).
    Memoised per network (~20 ms: every run of a campaign worker builds the same one)."""
    c = rbf.centres
    return _phi_max(c.tobytes(), c.shape, rbf.inv_b2)


@functools.lru_cache(maxsize=64)
def _phi_max(centres: bytes, shape: tuple[int, ...], inv_b2: float) -> float:
    c = np.frombuffer(centres).reshape(shape)
    lo, hi = c.min(axis=0), c.max(axis=0)
    axes = []
    for k in range(c.shape[1]):
        vals = np.unique(c[:, k])
        step = np.diff(vals).min() / 4.0 if len(vals) > 1 else 1.0
        axes.append(np.arange(lo[k], hi[k] + step / 2, step))
    pts = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    inv = 2.0 * inv_b2  # ||phi||^2 = sum exp(-2 ||x - mu||^2 / b^2)
    d2 = ((pts[:, None, :] - c[None, :, :]) ** 2).sum(axis=2)
    s = np.exp(-inv * d2).sum(axis=1)
    x = pts[int(np.argmax(s))]
    for _ in range(200):
        w = np.exp(-inv * ((c - x) ** 2).sum(axis=1))
        nxt = w @ c / w.sum()
        if np.abs(nxt - x).max() < 1e-12:
            break
        x = nxt
    best = max(float(s.max()), float(np.exp(-inv * ((c - x) ** 2).sum(axis=1)).sum()))
    return math.sqrt(best)


def accel_limits(model: VesselModel, limits: Vec3) -> Vec3:
    """f_max: per axis the largest |f_j| such that every f with |f_j| <= f_max_j has |M_hat f| within
    the limits on every axis. Diagonal M_hat: limits / diag(M_hat). With the sway-yaw coupling
    m23, m32 the axes' shares shrink by the worst row's overshoot (|M_hat| f0 / limits, f0 = the
    diagonal's)."""
    M = np.array([[model.m11, 0.0, 0.0], [0.0, model.m22, model.m23], [0.0, model.m32, model.m33]])
    lim = np.asarray(limits, dtype=float)
    f0 = lim / np.diag(M)
    over = np.abs(M) @ f0 / lim  # >= 1, 1 on an uncoupled row
    f = np.array([f0[j] / over[M[:, j] != 0].max() for j in range(3)])
    return float(f[0]), float(f[1]), float(f[2])


def applied_share(tau_cmd: Vec3, tau_applied: Vec3, tiny: Vec3) -> Vec3:
    """w_j = clip(tau_a_j / tau_c_j, 0, 1): how much of axis j's command the actuators applied (1 for
    a command within ``tiny`` of zero: no saturation to speak of)."""
    out = []
    for c, a, t in zip(tau_cmd, tau_applied, tiny):
        out.append(1.0 if abs(c) <= t else min(max(a / c, 0.0), 1.0))
    return tuple(out)  # type: ignore[return-value]


def noise_floor(sigma: float, rate_hz: float, k1: float, k2: float) -> float:
    """The 1-sigma error white fix noise (sigma, held over its interval 1 / rate) leaves in the
    observer's estimate of that axis of the pose.

    A held fix is noise of one-sided density 2 sigma^2 / f at low frequency; the observer (6) passes
    it to eta_hat through (K1 s + K2) / (s^2 + K1 s + K2) (its kinematic part), whose noise bandwidth
    is (K1^2 + K2) / (4 K1) Hz: variance sigma^2 min(1, 2 B / f).
    """
    band = (k1 * k1 + k2) / (4.0 * k1)
    return sigma * math.sqrt(min(1.0, 2.0 * band / rate_hz)) if rate_hz > 0 else sigma


def rate_share(gamma: float, phi_max: float, k2: Vec3, fix_rates: Vec3, control_rate: float) -> Vec3:
    """Per axis, how much of the adaptation the fix rate supports: 1 while the adaptive loop's
    bandwidth w_a = Gamma phi_max^2 / k2 (theta integrates nu2 into f_hat at Gamma ||phi||^2, and
    the velocity loop turns an f_hat error into nu2 at 1 / k2) is at most half the fix rate
    (w_a T <= 0.5, T = 1 / fix rate: a sampled loop's rule of thumb), falling linearly to 0 at
    w_a T = 1. A rate of 0 (unknown) counts as the control rate."""
    out = []
    for k, f in zip(k2, fix_rates):
        T = 1.0 / (f if f > 0 else control_rate)
        out.append(min(max(2.0 - 2.0 * (gamma * phi_max * phi_max / k) * T, 0.0), 1.0))
    return tuple(out)  # type: ignore[return-value]


def held_noise(sigma: float, fix_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """The frequency grid w [rad/s] up to the fix rate's Nyquist frequency and the spectrum
    2 sigma^2 / f sinc^2 on it of white fix noise (sigma [m]) held over 1 / fix_rate (50 Hz if 0)."""
    f = fix_rate if fix_rate > 0 else 50.0
    w = np.linspace(1e-4, math.pi * f, 20000)
    return w, 2.0 * sigma * sigma / f * np.sinc(w / (2.0 * math.pi * f)) ** 2


def spectrum_rms(w: np.ndarray, y: np.ndarray) -> float:
    """The RMS of a signal with the (one-sided, rad/s) spectrum y on the grid w (trapezoids)."""
    return math.sqrt(float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(w))) / (2.0 * math.pi))


@functools.lru_cache(maxsize=256)  # the same sensors and gains every run of a campaign worker
def drive_floor(sigma: float, fix_rate: float, K1: float, K2: float, k1: float, k2: float, filter_s: float) -> float:
    """The 1-sigma of one axis of (32)'s drive nu2 averaged over ``filter_s`` (a first-order filter) when
    white fix noise (sigma, held over 1 / fix_rate) is all there is: the closed loop of the observer (6)
    (K1, K2) and the law (21), (22) (k1, k2) on a double integrator (the model exact and fed forward, the
    command filter and the finite-time terms left out), from the fix noise to z2 = nu_hat - alpha1, with
    the held noise's spectrum 2 sigma^2 / f sinc^2, integrated numerically up to the Nyquist frequency."""
    if sigma <= 0.0 or filter_s <= 0.0:
        return 0.0
    w, spec = held_noise(sigma, fix_rate)
    s = 1j * w
    # unknowns (eta_hat, nu_hat, x, u) against the noise n: eta_hat' = nu_hat + K1 (x + n - eta_hat),
    # nu_hat' = u + K2 (x + n - eta_hat), x'' = u, u = -z1 - k2 z2 + alpha1' with z1 = eta_hat, alpha1 = -k1 z1
    a = np.zeros((len(w), 4, 4), complex)
    a[:, 0, 0], a[:, 0, 1], a[:, 0, 2] = s + K1, -1.0, -K1
    a[:, 1, 0], a[:, 1, 1], a[:, 1, 2], a[:, 1, 3] = K2, s, -K2, -1.0
    a[:, 2, 2], a[:, 2, 3] = s * s, -1.0
    a[:, 3, 0], a[:, 3, 1], a[:, 3, 2], a[:, 3, 3] = 1.0 + k1 * k2 - k1 * K1, k1 + k2, k1 * K1, 1.0
    b = np.zeros((len(w), 4, 1), complex)
    b[:, 0, 0], b[:, 1, 0], b[:, 3, 0] = K1, K2, -k1 * K1
    x = np.linalg.solve(a, b)[..., 0]
    gain = np.abs(x[:, 1] + k1 * x[:, 0]) ** 2 / (1.0 + (filter_s * w) ** 2)
    return spectrum_rms(w, spec * gain)


def sign_share(K1: Vec3, K2: Vec3, k1: Vec3) -> Vec3:
    """Per axis, 1 where (32)'s drive learns a model error with the right sign, 0 where it does not.

    With the observer's f_hat in (6) and the law's cancelling it, nu_hat does not see an error
    delta = f_hat - f of the network directly, only through the innovation the observer needs to carry
    it (K2 eta_tilde = -delta in steady state); there the law settles at nu2 = delta (K1 / K2 - k1) /
    (1 + k1 k2) (the linear steady state of (6), (21), (22)), so (32) moves f_hat along nu2 away from f
    when K1 / K2 > k1: its learning feeds on its own error and runs to the projection's bound
    (docs/control_law.md, "CyberShip II at rest")."""
    return tuple(0.0 if a / b > g else 1.0 for a, b, g in zip(K1, K2, k1))  # type: ignore[return-value]


def dead_zone(error: float, floor: float) -> float:
    """g = 0 for |error| <= floor, rising linearly to 1 at 2 floor (continuous: no switching)."""
    if floor <= 0.0:
        return 1.0
    return min(max(abs(error) / floor - 1.0, 0.0), 1.0)


def project(a: float, b: float, n2: float, p: float, q: float, bar2: float, c: float, inv_eps: float
            ) -> tuple[float, float, float]:
    """One column's step theta <- a theta + b phi under the projection: (a, b) after the projection
    and the cut back to the bound, and the new ||theta||^2 (n2 = the old one, p = theta^T phi,
    q = phi^T phi; bar2 = bar^2, c = (1 + eps) / (eps bar^2), inv_eps = 1 / eps)."""
    if n2 * c > inv_eps:  # on the shell: f(theta) = c ||theta||^2 - 1/eps > 0
        ty = b * p - (1.0 - a) * n2  # theta^T (h y): outward if > 0
        if ty > 0.0:
            a -= (c * n2 - inv_eps) * ty / n2
    new = a * a * n2 + 2.0 * a * b * p + b * b * q
    if new > bar2:
        k = math.sqrt(bar2 / new)
        return a * k, b * k, bar2
    return a, b, new


class BoundedWeights(NNWeights):
    """theta_hat under the projection (module docstring): each Euler step of the robust law is, per
    column, theta_j <- a_j theta_j + b_j phi like (32)'s (so one (3 x 4) @ (4 x N) product as in
    :class:`NNWeights`), with a_j reduced by the projection and both scaled back at the bound. The
    squared column norms are carried along (from theta_j^T phi, which :meth:`evaluate` returns, and
    phi^T phi), so the step needs no norm of theta."""

    def __init__(self, rbf: RBF, bounds: Vec3, eps: float = 0.1):
        super().__init__(rbf)
        self.bounds = bounds
        self.eps = eps
        # f(theta) = c ||theta||^2 - 1/eps per axis, c = (1 + eps) / (eps bar^2)
        self._axes = tuple((b * b, (1.0 + eps) / (eps * b * b)) for b in bounds)
        self._inv_eps = 1.0 / eps
        self._t2 = [0.0, 0.0, 0.0]  # ||theta_j||^2
        self._p: list[float] = [0.0, 0.0, 0.0]  # theta_j^T phi of the last evaluate
        self._q = 0.0  # phi^T phi of the last evaluate

    @NNWeights.theta.setter
    def theta(self, value: np.ndarray) -> None:
        NNWeights.theta.fset(self, value)
        t = self._views[self._cur][0]
        self._t2 = np.einsum("ij,ij->i", t, t).tolist()

    def evaluate(self, nu_hat: tuple[float, float, float]) -> list[float]:
        """:meth:`NNWeights.evaluate`, and theta_j^T phi, phi^T phi kept for :meth:`step`."""
        theta_t, phi = self._views[self._cur]
        self._into(nu_hat, phi)
        self._p = out = theta_t.dot(phi).tolist()
        self._q = float(phi.dot(phi))
        return out

    def step(self, nu2: tuple[float, float, float], h_gamma: float, decay: float) -> None:
        """One Euler step of the projected law with drive ``nu2`` (already weighted), then the cut
        back to the bound; decay = 1 - h sigma."""
        B, t2, p, q, e = self._Bf, self._t2, self._p, self._q, self._inv_eps
        (b0, c0), (b1, c1), (b2, c2) = self._axes
        B[0], B[3], t2[0] = project(decay, h_gamma * nu2[0], t2[0], p[0], q, b0, c0, e)
        B[5], B[7], t2[1] = project(decay, h_gamma * nu2[1], t2[1], p[1], q, b1, c1, e)
        B[10], B[11], t2[2] = project(decay, h_gamma * nu2[2], t2[2], p[2], q, b2, c2, e)
        self._decay = math.nan  # the diagonal of _B is per step here (NNWeights.step resets it)
        nxt = 1 - self._cur
        self._B.dot(self._P[self._cur], out=self._views[nxt][0])
        self._cur = nxt

class RobustLaw:
    """What the robust law takes from the configuration, and its per-tick pieces (the controller
    calls :meth:`applied` once a tick and :meth:`drive` once a sub-step)."""

    def __init__(self, cfg: LawSections, model: VesselModel, rbf: RBF):
        c, rc, o = cfg.controller, cfg.controller.robust, cfg.observer
        limits = vec3(cfg.actuation.limits)
        self.phi_max = phi_max(rbf)
        self.bounds: Vec3 = tuple(rc.weight_share * f / self.phi_max  # type: ignore[assignment]
                                  for f in accel_limits(model, limits))
        # the noise defence (robust.noise): (32)'s leakage and no dead zone, or the dead zone
        self.leakage = rc.noise == "leakage" or (rc.noise == "auto" and c.nominal_model)
        self.eps, self.saturation, self.rate_aware = rc.projection_eps, rc.saturation, rc.rate_aware
        self.sigma = c.sigma if self.leakage else rc.sigma
        self.tiny: Vec3 = tuple(1e-6 * v for v in limits)  # type: ignore[assignment]
        self.tolerance: Vec3 = tuple(0.01 * v for v in limits)  # type: ignore[assignment]  # freeze: 1 % of the limit
        fs, rates = cfg.failsafe, cfg.link.stream_rates
        pos = rates.LOCAL_POSITION_NED if cfg.link.position_source == "local" else rates.GLOBAL_POSITION_INT
        self.fix_rates: Vec3 = (pos, pos, rates.ATTITUDE)
        self.control_rate = c.rate_hz
        K1, K2, rate = vec3(o.K1), vec3(o.K2), min(pos or c.rate_hz, c.rate_hz)
        # the horizontal position's [m]; none in yaw: it gave 0.03 deg of steady heading and doubled the
        # heading swing after a position dropout (docs/control_law.md)
        noise = math.hypot(noise_floor(fs.position_noise_m, rate, K1[0], K2[0]),
                           noise_floor(fs.position_noise_m, rate, K1[1], K2[1]))
        self.floor = 0.0 if self.leakage else rc.dead_zone * noise
        self.rate: Vec3 = (1.0, 1.0, 1.0)  # rate_share x sign_share, set by :meth:`set_gains`
        # the significance gate on the averaged drive (surge, sway): its filter, floor (set_gains) and state
        self._noise = (fs.position_noise_m, pos or c.rate_hz, K1, K2)
        self.tf = rc.drive_filter_s
        self._gate_k = rc.drive_dead_zone if self.leakage and c.nn_law == "tracking" else 0.0
        self.sign_aware = rc.sign_aware
        self.gate_floor = 0.0
        self._avg = (0.0, 0.0)
        self.gate = 1.0

    def set_gains(self, gamma: float, k1: Vec3, k2: Vec3) -> None:
        """The fix-rate and sign shares of the adaptation and the gate's floor for these gains (the
        controller's, at its start)."""
        sigma, f, K1, K2 = self._noise
        rate = rate_share(gamma, self.phi_max, k2, self.fix_rates, self.control_rate) if self.rate_aware \
            else (1.0, 1.0, 1.0)
        sign = sign_share(K1, K2, k1) if self.sign_aware else (1.0, 1.0, 1.0)
        self.rate = tuple(a * b for a, b in zip(rate, sign))  # type: ignore[assignment]
        axes = [drive_floor(sigma, f, K1[i], K2[i], k1[i], k2[i], self.tf) for i in (0, 1)]
        self.gate_floor = self._gate_k * math.hypot(*axes)
        self.reset()

    def reset(self) -> None:
        """The averaged drive starts again at zero (a start, a resume): the gate opens as it builds up."""
        self._avg = (0.0, 0.0)
        self.gate = dead_zone(0.0, self.gate_floor)

    def average(self, dt: float, drive: Vec3) -> None:
        """Once a tick: the horizontal drive averaged over ``robust.drive_filter_s`` and the gate g on it,
        0 while it is within the floor the fix noise alone leaves in it, 1 beyond twice that."""
        a = min(dt / self.tf, 1.0)
        x, y = self._avg
        x, y = x + a * (drive[0] - x), y + a * (drive[1] - y)
        self._avg = (x, y)
        self.gate = dead_zone(math.hypot(x, y), self.gate_floor)

    def weights(self, rbf: RBF) -> BoundedWeights:
        return BoundedWeights(rbf, self.bounds, self.eps)

    def applied(self, tau_cmd: Vec3, tau_applied: Vec3) -> Vec3:
        """Per axis, how much of this tick's learning the actuators allow (``robust.saturation``)."""
        if self.saturation == "scale":
            return applied_share(tau_cmd, tau_applied, self.tiny)
        if self.saturation == "freeze":
            (c0, c1, c2), (a0, a1, a2), (t0, t1, t2) = tau_cmd, tau_applied, self.tolerance
            return (1.0 if abs(a0 - c0) <= t0 else 0.0, 1.0 if abs(a1 - c1) <= t1 else 0.0,
                    1.0 if abs(a2 - c2) <= t2 else 0.0)
        return 1.0, 1.0, 1.0

    def drive(self, nu2: Vec3, z1: Vec3, applied: Vec3) -> Vec3:
        """(32)'s drive nu2 x, per axis, the applied share and the fix-rate share, and for surge and
        sway the noise dead zone of the horizontal position error."""
        g = dead_zone(math.hypot(z1[0], z1[1]), self.floor) * self.gate
        w = self.rate
        return nu2[0] * applied[0] * w[0] * g, nu2[1] * applied[1] * w[1] * g, nu2[2] * applied[2] * w[2]
