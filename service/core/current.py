"""The water current, estimated in the earth frame (``controller.current``; docs/control_law.md,
"The water current"), on floats.

A current V_c is constant in the earth frame; the vehicle's damping acts on the relative velocity
nu_r = nu - J^T V_c (Fossen 2011, sec. 10.3), so its force turns in the body frame as the heading
does, and no function of nu (the NN's input) represents it. The estimate V_hat (north, east [m/s])
enters the model of both the observer (6) and the law (22) through that relative velocity:

    f_c(nu_hat) = f0(nu_hat - J^T V_hat) - f0(nu_hat),     f0(nu) = -M^-1 (C(nu) + D(nu)) nu (the model)

(with ``controller.nominal_model`` f0(nu_hat - J^T V_hat) replaces f0(nu_hat) outright), and it is
the integral of the innovation of an observer of its own, (6) on the nominal model with the current
and without the NN (so that what the NN learns from the tracking error, which biases f_hat, is not
taken for a current; the NN learns the rest):

    eta_c_dot = J nu_c + K1 eta_tilde_c,   nu_c_dot = f0(nu_c - J^T V_hat) + M^-1 tau_applied + K2 J^T eta_tilde_c
    V_hat_dot = (g / T) N <eta_tilde_c,xy>,   N = K1 + J S^-1 K2 J^T,   |V_hat| <= V_max (radial projection)

(eta_tilde_c = eta - eta_c, in the earth frame already): the disturbance-observer form of an
extended state observer with a constant earth-frame disturbance (Chen, Yang, Guo & Li 2016,
"Disturbance-observer-based control and related methods", IEEE TIE 63(2); Fossen 2011, sec.
11.3.4, the integral action of the passive observer for slowly varying earth-fixed disturbances).
A current error dV = V_c - V_hat leaves a steady innovation in the direction it pushes, N^-1 dV, with
S = -df0/d(u_r, v_r) the model's sensitivity of the surge/sway acceleration to the velocity through
the water (:meth:`CurrentEstimator.normalised`): scaled by N, the integral closes dV with the time
constant T = ``time_s`` on any vehicle (a fixed gain k_c = ``gain``, ``time_s: null``, closes it
with K2 / (k_c S) for large K2 / S: six times slower on the paper's lightly damped vessel than on the
BlueROV2). The integral steps on each new
position fix only, on the innovation at the fixes averaged over ``filter_s`` (<.>: integrated raw,
the fix noise made the estimate wander). g is the robust law's awareness (adaptation.py): 0 on a
tick whose surge or sway saturated (``saturation: freeze``), and a dead zone on that average
against the average the fix noise alone leaves (:func:`innovation_floor`) x ``dead_zone``,
rising to 1 at twice it, and never below ``dead_zone_share`` (a hard dead zone stalls the estimate
where the floor is in current units, N x floor: ~0.1 m/s on the paper's vessel, 0.02-0.04 on the
BlueROV2; inside it a slow integral, time constant T / share, closes the rest while the noise's
wander stays small). A fix whose innovation no current within the bound could leave (metres: a
pose fault) is not learnt from: its observer restarts on it (:meth:`CurrentEstimator._jump`,
``jump_gate``).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from auvftc.service.core.adaptation import dead_zone, held_noise, spectrum_rms
from auvftc.service.core.frames import ZERO3, Vec3, vec3
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import ObserverGains, innovation, observer_step

if TYPE_CHECKING:
    from auvftc.service.core.current_vertical import VerticalEstimate
    from auvftc.service.core.interfaces import LawSections


SECANT_MPS = 0.1  # the half width of the normalisation's secant [m/s]


@functools.lru_cache(maxsize=256)  # the same sensors every run of a campaign worker
def innovation_floor(sigma: float, fix_rate: float, k1: float, k2: float, filter_s: float) -> float:
    """The 1-sigma of one axis of the observer's innovation averaged over ``filter_s`` (a first-order
    filter) when white fix noise (sigma, held over 1 / fix_rate) is all there is: the noise's
    spectrum 2 sigma^2 / f sinc^2 through the innovation's transfer s^2 / (s^2 + K1 s + K2) (the
    observer's kinematic part) and the filter 1 / (1 + T s), integrated numerically up to the fix
    rate's Nyquist frequency."""
    if sigma <= 0.0:
        return 0.0
    w, spec = held_noise(sigma, fix_rate)
    s = 1j * w
    inn = np.abs(s * s / (s * s + k1 * s + k2)) ** 2
    filt = 1.0 / (1.0 + (filter_s * w) ** 2)
    return spectrum_rms(w, spec * inn * filt)


@functools.lru_cache(maxsize=256)
def fix_innovation_noise(sigma: float, ticks: int, weight: int, substeps: int, dt: float, k1: float, k2: float,
                         filter_s: float) -> float:
    """The 1-sigma of one axis of the averaged innovation as :meth:`CurrentEstimator.update` forms it
    when white fix noise (sigma, a new fix every ``ticks`` control ticks) is all there is: the
    discrete loop itself (per axis the observer's position and velocity errors, corrected once a fix
    with ``weight`` over the fix tick's ``substeps`` Euler steps, free in between; the average's
    step min(ticks dt / filter_s, 1) on the innovation before the correction), its steady covariance
    by doubling. :func:`innovation_floor`'s continuous transfer is its limit for fixes much faster than
    the observer; with one fix a second (weight x K1 dt ~ 1: the observer jumps to each fix) it is 7 x
    too small."""
    if sigma <= 0.0:
        return 0.0
    h = dt / substeps

    def sub(w: float) -> np.ndarray:  # state (p, v, avg, z): p += h (v + K1 w (z - p)), v += h K2 w (z - p)
        return np.array([[1 - h * k1 * w, h, 0, h * k1 * w], [-h * k2 * w, 1, 0, h * k2 * w],
                         [0, 0, 1, 0], [0, 0, 0, 1]])

    a = min(ticks * dt / filter_s, 1.0) if filter_s > 0.0 else 1.0
    avg = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [-a, 0, 1 - a, a], [0, 0, 0, 1]], dtype=float)
    free = np.linalg.matrix_power(sub(0.0), substeps * (ticks - 1))
    step = free @ np.linalg.matrix_power(sub(weight), substeps) @ avg
    fresh = np.zeros((4, 4))  # a fix's noise: z replaced by a new draw, then the fix interval's loop
    fresh[:3, :3] = np.eye(3)
    q = np.zeros((4, 4))
    q[3, 3] = sigma * sigma
    A, P = step @ fresh, step @ q @ step.T  # P = sum_k A^k P0 A^kT, by doubling
    for _ in range(40):
        P, A = P + A @ P @ A.T, A @ A
    return math.sqrt(max(float(P[2, 2]), 0.0))


class CurrentEstimator:
    """V_hat (``v``: north, east [m/s]) and its per-tick pieces: the controller adds :meth:`accel`
    (or uses :meth:`relative` in its nominal model) to f_hat and calls :meth:`update` once a tick;
    ``paused`` (the tracking pilot's: coasting) stops the updates; on a rejoin ramp it learns on the
    ticks within the thrust limits (``saturation: freeze``, :meth:`learning`)."""

    def __init__(self, cfg: LawSections, model: VesselModel):
        cc, o, fs = cfg.controller.current, cfg.observer, cfg.failsafe
        self.gain, self.bound, self.tf, self.time = cc.gain, cc.max_speed_mps, cc.filter_s, cc.time_s
        self.freeze = cc.saturation == "freeze"
        self._accel = model.accel_function()
        self.model = model
        self.gains = ObserverGains(vec3(o.K1), vec3(o.K2))
        self._k1 = max(o.K1[0], o.K1[1])  # (the catch-up's bound, :meth:`update`)
        self.substeps = cfg.controller.substeps
        self.eh: Vec3 | None = None  # its observer's state (None: starts at the next update)
        self.nh: Vec3 = ZERO3
        rates = cfg.link.stream_rates
        pos = rates.LOCAL_POSITION_NED if cfg.link.position_source == "local" else rates.GLOBAL_POSITION_INT
        K1, K2 = vec3(o.K1), vec3(o.K2)
        self.K1, self.K2 = K1[:2], K2[:2]  # the normalisation's (surge/north, sway/east)
        self._interval = 1.0 / pos if pos > 0 else 1.0  # the position stream's [s] (:meth:`_fix`)
        axis = max(innovation_floor(fs.position_noise_m, pos, K1[i], K2[i], self.tf) for i in (0, 1))
        self.floor = cc.dead_zone * math.sqrt(2.0) * axis  # of the horizontal norm
        # the raw innovation's noise (the same spectrum, unfiltered), for the jump gate (:meth:`_jump`)
        raw = max(innovation_floor(fs.position_noise_m, pos, K1[i], K2[i], 0.0) for i in (0, 1))
        raw = max(raw, self._loop_noise(fs.position_noise_m, pos, cfg.controller.rate_hz, 0.0))
        self.jump_noise = cc.jump_gate * math.sqrt(2.0) * raw
        self.jump_gate = cc.jump_gate
        self.jumps = 0  # fixes not learnt from: their innovation no current within the bound leaves
        self.share = cc.dead_zone_share
        self.tolerance = tuple(0.01 * v for v in vec3(cfg.actuation.limits))[:2]
        self.window = cc.uncertainty_s
        self.v: tuple[float, float] = (0.0, 0.0)
        self.paused = False
        # a pause ended (what its observer ran through while paused, a rejoin at the thrust limits,
        # a coast without fixes, is no current: learnt at the first fix after it, a start ramp's
        # 0.3 m innovation became a 0.9 m/s phantom)
        self._resume = False
        self._avg = (0.0, 0.0)  # the averaged innovation (north, east) [m]
        self._mean = (0.0, 0.0)  # V_hat's running mean and mean square deviation (the uncertainty)
        self._var = 0.0
        self._last_xy: tuple[float, float] | None = None  # the last position fix's
        self._since = 0.0  # time since it [s] (the integral's step)
        self._held = 0.0  # time its observer ran on it held [s]
        # its observer's state at the start of each recent tick, for a late fix (:meth:`_late`):
        # [eta_c, nu_c, cos psi, sin psi, psi, M^-1 tau_applied, learn]
        self._past: deque[list] = deque(maxlen=max(2, math.ceil(cfg.observer.history_s * cfg.controller.rate_hz)) + 1)
        self.too_old = 0  # late fixes older than that history (not used)
        # the measured (x, y) of this tick as the tracking pilot tells it, None when there is none to
        # trust (coasting, a late or replayed fix: the controller's eta is then a prediction); False:
        # not told, the controller's eta is the measurement
        self.fix: tuple[float, float] | None | bool = False
        self.fix_age = 0.0  # how long before this tick that fix was taken [s] (more than a tick: late)
        self.vertical: VerticalEstimate | None = None  # dof 4: the fourth component (its heave axis sets it)
        self.rate = self._noise_rate(cc.noise_wander_mps, fs.position_noise_m, pos, cfg.controller.rate_hz)
        if self.rate < 1.0:  # (the step cut: the time constant stretched, the fixed gain cut alike)
            self.gain = self.gain * self.rate
            if self.time is not None:
                self.time = self.time / self.rate

    def _loop_noise(self, sigma: float, fix_rate: float, rate_hz: float, filter_s: float, axis: int | None = None
                    ) -> float:
        """:func:`fix_innovation_noise` of this estimator's loop (``axis`` 0 / 1, None: the larger; ``filter_s``
        0: the raw innovation's)."""
        if sigma <= 0.0 or fix_rate <= 0.0:
            return 0.0
        dt, ticks = 1.0 / rate_hz, max(1, round(rate_hz / fix_rate))
        return max(fix_innovation_noise(sigma, ticks, min(ticks, self._cap(dt)), self.substeps, dt, self.K1[i],
                                        self.K2[i], filter_s) for i in ((0, 1) if axis is None else (axis,)))

    def _noise_rate(self, wander: float, sigma: float, fix_rate: float, rate_hz: float) -> float:
        """The share of the integral's step the fixes support: 1, or less where fix noise alone would make
        V_hat wander by more than ``wander`` [m/s, 1-sigma per axis]. The estimate's error closes as a
        first-order lag of time constant tau = T / (g rate) (g = ``dead_zone_share`` inside the dead
        zone, where the noise is); driven by the averaged innovation's noise in current units, N sigma_a
        (:func:`fix_innovation_noise`, N the normalisation at rest, correlated over ``filter_s``), it
        wanders by N sigma_a sqrt(filter_s / (tau + filter_s)). One 0.3 m fix a second on the paper's
        vessel: N sigma_a ~ 2 m/s, a rate of ~5e-4 (the fixes do not support an estimate); 10 Hz of
        0.05 m: 0.034 m/s, rate 1."""
        if wander <= 0.0 or sigma <= 0.0 or fix_rate <= 0.0:
            return 1.0
        noise = 0.0
        for i, (en, ee) in enumerate(((1.0, 0.0), (0.0, 1.0))):  # surge / sway at heading 0, at rest
            n = self.normalised(1.0, 0.0, ZERO3, en, ee)
            if n is None:
                return 1.0
            noise = max(noise, abs(n[i]) * self._loop_noise(sigma, fix_rate, rate_hz, self.tf, i))
        if not math.isfinite(noise):  # (an unstable loop: the gains, not the noise, are the matter)
            return 1.0
        q = (wander / noise) ** 2 if noise > 0.0 else 1.0
        if q >= 1.0:
            return 1.0
        tau = self.tf * (1.0 / q - 1.0)  # the lag that keeps the wander at ``wander``
        g = self.share if self.share > 0.0 else 1.0
        big_n = abs(self.normalised(1.0, 0.0, ZERO3, 1.0, 0.0)[0])
        t_c = self.time if self.time is not None else big_n / self.gain  # (a fixed gain: its time constant)
        return min(1.0, t_c / (g * tau))

    @classmethod
    def from_config(cls, cfg: LawSections, model: VesselModel) -> CurrentEstimator | None:
        return cls(cfg, model) if cfg.controller.current.enabled else None

    # ------------------------------------------------------------------ the model's current term
    def relative(self, c: float, s: float, nu: Vec3) -> Vec3:
        """nu - J(psi)^T [V_hat, 0]: the velocity through the water."""
        vn, ve = self.v
        return nu[0] - (c * vn + s * ve), nu[1] - (-s * vn + c * ve), nu[2]

    def accel(self, c: float, s: float, nu: Vec3) -> Vec3:
        """f_c = f0(nu - J^T V_hat) - f0(nu): what the current adds to the model's acceleration."""
        vn, ve = self.v
        if vn == 0.0 and ve == 0.0:
            return ZERO3
        u, v, r = nu  # (relative(), inlined: twice a control tick)
        f = self._accel
        ax, ay, an = f(u - (c * vn + s * ve), v - (-s * vn + c * ve), r, 0.0, 0.0, 0.0)
        bx, by, bn = f(u, v, r, 0.0, 0.0, 0.0)
        return ax - bx, ay - by, an - bn

    # ------------------------------------------------------------------ the estimate
    def learning(self, tau_cmd: Vec3, tau_applied: Vec3) -> bool:
        """This tick updates the estimate: not paused, and (``saturation: freeze``) surge and sway
        applied within 1 % of their limits of the command."""
        if self.paused:
            return False
        if not self.freeze:
            return True
        tx, ty = self.tolerance
        return abs(tau_applied[0] - tau_cmd[0]) <= tx and abs(tau_applied[1] - tau_cmd[1]) <= ty

    def restart(self) -> None:
        """Its observer starts again at the next update (after a hold); V_hat is kept."""
        self.eh = None
        if self.vertical is not None:
            self.vertical.restart()

    def update(self, dt: float, eta: Vec3, nu_hat: Vec3, tau_applied: Vec3, learn: bool,
               m_tau: Vec3 | None = None) -> None:
        """Once a control tick (dt) with the measured eta and the wrench applied over it (``m_tau``:
        M^-1 tau_applied, when the caller has it): its observer
        advanced (``substeps`` Euler steps; started at eta and the controller's nu_hat); on a new
        position fix (the measured x, y changed: between fixes the held one lags the prediction by
        the distance travelled, an along-track bias) one step of the averaged innovation and,
        ``learn``, of V_hat_dot = k_c g <eta_tilde_c> over the time since the last fix, from the
        tick's innovation; then the uncertainty's running statistics."""
        if self.paused:
            self._resume = True
        elif self._resume:  # the end of a pause: its observer restarts on this fix, the average afresh
            self._resume, self.eh, self._avg = False, None, (0.0, 0.0)
        if self.eh is None:
            self.eh, self.nh = eta, nu_hat
            self._past.clear()
        self._since += dt
        xy = (eta[0], eta[1]) if self.fix is False else self.fix
        fresh = xy is not None and xy != self._last_xy
        meas = eta if xy is None else (xy[0], xy[1], eta[2])
        c, s = math.cos(eta[2]), math.sin(eta[2])
        if m_tau is None:
            m_tau = self.model.solve_M(*tau_applied)
        self._past.append([self.eh, self.nh, c, s, eta[2], m_tau, learn])
        if fresh and self.fix is not False and self.fix_age > dt * (1.0 + 1e-3):
            fresh = False
            self._late(dt, xy, eta, nu_hat)
        eh, nh = self.eh, self.nh
        first = innovation(meas, eh)
        if fresh:
            self._last_xy = xy
            eh, first = self._take(meas, eh, first, learn, c, s, nh)
            self.eh = eh
        # the position corrects its observer at a new fix only, weighted by the ticks since the last
        # one (a held fix pulling it back every tick would leave it behind along the track), up to
        # K1 dt w = 1: after a longer gap (lost fixes) more overshoots the fix, and the kicks to nu
        # were learnt as a current (fault matrix loss50: a phantom of 1 m/s)
        w = min(round(self._held / dt) + 1, self._cap(dt)) if fresh else 0
        self._held = 0.0 if fresh else self._held + dt
        eh, nh = self._advance(dt, eh, nh, meas, first, c, s, m_tau, w)
        if all(map(math.isfinite, (*eh, *nh))):
            self.eh, self.nh = eh, nh
        else:
            self.eh = None
        self._stats(dt)

    def _cap(self, dt: float) -> int:
        """The largest correction weight of a fix: K1 dt w = 1 (:meth:`update`)."""
        return max(1, int(1.0 / (dt * self._k1)))

    def _advance(self, dt: float, eh: Vec3, nh: Vec3, meas: Vec3, first: Vec3, c: float, s: float, m_tau: Vec3,
                 w: int) -> tuple[Vec3, Vec3]:
        """Its observer over one tick (``substeps`` Euler steps) from (eh, nh): the position corrected
        by ``meas`` with weight ``w`` (``first``: the innovation at the start), the yaw by its own at
        every sub-step. The position's correction is one step at the fix's instant, the tick's start
        (``w`` x the sub-steps in the first): compared again at the later sub-steps, the fix lagged the
        advanced state by u h along the track, a bias turning with the path that the integral took for
        a current (vehicle_realistic's circle without sensor noise: +-0.02 m/s with the circle's
        period; 0.002 m/s now)."""
        h = dt / self.substeps
        vn, ve = self.v
        jn, je, f0, gains = c * vn + s * ve, -s * vn + c * ve, self._accel, self.gains  # J^T V_hat
        wk = w * self.substeps
        for k in range(self.substeps):
            ex, ey, epsi = first if k == 0 else innovation(meas, eh)
            f = f0(nh[0] - jn, nh[1] - je, nh[2], 0.0, 0.0, 0.0)  # f0(nu_c - J^T V_hat)
            eh, nh = observer_step(h, c, s, eh, nh, (wk * ex, wk * ey, epsi), f, m_tau, gains)
            wk = 0
        return eh, nh

    def _late(self, dt: float, xy: tuple[float, float], eta: Vec3, nu_hat: Vec3) -> None:
        """A new fix taken ``fix_age`` before this tick (a USBL's latency): its innovation is against its
        observer's state at the fix's own instant (the first stored tick at or after it), learnt there
        (:meth:`_fix`, with that tick's heading and ``learn``), and its observer replayed from there to
        now with that tick's correction (the wrenches and headings as they were, the new V_hat): compared
        with the state now, the fix lags by the motion since, and a 0.5 s old fix is never fresh. A fix
        older than the history is not used (``too_old``)."""
        self._last_xy = xy
        past = self._past
        j = int(self.fix_age / dt + 1e-3)  # ticks back: the tick at or after the fix's instant
        if j >= len(past):
            self.too_old += 1
            return
        eh, nh, c, s, psi, m_tau, learn = past[-1 - j]
        meas = (xy[0], xy[1], psi)
        first = innovation(meas, eh)
        eh, first = self._take(meas, eh, first, learn, c, s, nh)
        # the weight: the ticks since the last fix's instant (``_held`` counts them to the last tick)
        w = min(max(round(self._held / dt) + 1 - j, 1), self._cap(dt))
        for i in range(j, 0, -1):  # tick i back, stepped, is where tick i - 1 back starts
            if i < j:
                rec = past[-1 - i]
                c, s, psi, m_tau = rec[2], rec[3], rec[4], rec[5]
                meas = (xy[0], xy[1], psi)
                first = innovation(meas, eh)
            eh, nh = self._advance(dt, eh, nh, meas, first, c, s, m_tau, w)
            w = 0
            past[-i][0], past[-i][1] = eh, nh
        self._held = (j - 1) * dt  # (+ dt at the end of the tick: the ticks since the fix's instant)
        if all(map(math.isfinite, (*eh, *nh))):
            self.eh, self.nh = eh, nh
        else:  # its observer restarts on this tick's pose
            self.eh, self.nh = eta, nu_hat
            now = past[-1]
            now[0], now[1] = eta, nu_hat
            past.clear()
            past.append(now)

    def _fix(self, eta_tilde: Vec3, learn: bool, c: float, s: float, nu: Vec3) -> None:
        """A new fix with this innovation (heading cos, sin c, s; its observer's velocity ``nu``): the
        average and, ``learn``, the integral of the average."""
        # (at most the stream's interval: lost fixes are no evidence, and the one after them stepping the
        # integral over the whole gap learnt the observer's dead reckoning as a current, loss50: 0.4 m)
        h, self._since = min(self._since, self._interval), 0.0
        en, ee = eta_tilde[0], eta_tilde[1]
        a = min(h / self.tf, 1.0)
        an, ae = self._avg
        an, ae = an + a * (en - an), ae + a * (ee - ae)
        self._avg = (an, ae)
        g = max(dead_zone(math.hypot(an, ae), self.floor), self.share) if learn else 0.0
        if g == 0.0:
            return
        h = min(h, 1.0)  # (a fix after a long gap: not one long Euler step)
        if self.time is None:
            dn, de = self.gain * an, self.gain * ae
        else:
            step = self.normalised(c, s, nu, an, ae)
            if step is None:
                return
            dn, de = step[0] / self.time, step[1] / self.time
        vn, ve = self.v[0] + h * g * dn, self.v[1] + h * g * de
        speed = math.hypot(vn, ve)
        if speed > self.bound:
            vn, ve = vn * self.bound / speed, ve * self.bound / speed
        if math.isfinite(vn) and math.isfinite(ve):
            self.v = (vn, ve)

    def _take(self, meas: Vec3, eh: Vec3, first: Vec3, learn: bool, c: float, s: float, nu: Vec3
              ) -> tuple[Vec3, Vec3]:
        """A new fix (``meas``) against its observer's position ``eh`` (innovation ``first``): learnt
        (:meth:`_fix`), or a pose fault (:meth:`_jump`, outside a pause): counted, the observer's
        position restarted on the fix, the average afresh, nothing learnt. Returns the position and
        the innovation the observer goes on from."""
        if self.paused or not self._jump(first, c, s, nu):
            self._fix(first, learn, c, s, nu)
            return eh, first
        self.jumps += 1
        self._avg, self._since = (0.0, 0.0), 0.0
        eh = (meas[0], meas[1], eh[2])
        return eh, innovation(meas, eh)

    def _jump(self, eta_tilde: Vec3, c: float, s: float, nu: Vec3) -> bool:
        """The fix's innovation is more than a current could leave: |eta_tilde_xy| > 2 V_max / sigma_min(N)
        (V_hat and the truth both within the bound, a current error dV leaving N^-1 dV at most, the
        steady state of :meth:`normalised`; its transient does not overshoot it by much on the observer
        gains) + ``jump_gate`` x the innovation's 1-sigma from fix noise alone (of the horizontal norm).
        A jump of the fixes (a pose fault; offline no pose gate stops it) leaves metres, a current
        centimetres: learnt, a 3 m jump became a 0.5 m/s phantom. False with ``jump_gate`` 0, or when
        the model has no damping (N undefined)."""
        if self.jump_gate <= 0.0:
            return False
        e = math.hypot(eta_tilde[0], eta_tilde[1])
        if e <= self.jump_noise:  # (the common case, without N)
            return False
        col1, col2 = self.normalised(c, s, nu, 1.0, 0.0), self.normalised(c, s, nu, 0.0, 1.0)
        if col1 is None or col2 is None:
            return False
        (a, b), (p, q) = col1, col2  # N = [[a, p], [b, q]]
        fro, det = a * a + b * b + p * p + q * q, abs(a * q - b * p)
        smax = math.sqrt(0.5 * (fro + math.sqrt(max(fro * fro - 4.0 * det * det, 0.0))))
        if not smax > 0.0:
            return False
        return e > self.jump_noise + 2.0 * self.bound * smax / det if det > 0.0 else False

    def normalised(self, c: float, s: float, nu: Vec3, en: float, ee: float) -> tuple[float, float] | None:
        """The current error (north, east) [m/s] that leaves the steady innovation (en, ee) [m]:
        N e = (K1 + J S^-1 K2 J^T) e, S = -df0/d(u_r, v_r) the model's sensitivity of the surge/sway
        acceleration to the velocity through the water at the relative velocity of ``nu`` (a secant
        over +-SECANT_MPS: quadratic damping's slope at rest is 0). From (6) with a constant error:
        J^T e_dot = nu - nu_c - K1 J^T e = 0 and nu_dot - nu_c_dot = S J^T dV - S J^T K1 e - K2 J^T e
        = 0. None when S is singular (a model without damping: a current has no force in it)."""
        u, v, r = self.relative(c, s, nu)
        d, f = SECANT_MPS, self._accel
        (a1, b1, _), (a0, b0, _) = f(u + d, v, r, 0.0, 0.0, 0.0), f(u - d, v, r, 0.0, 0.0, 0.0)
        (a3, b3, _), (a2, b2, _) = f(u, v + d, r, 0.0, 0.0, 0.0), f(u, v - d, r, 0.0, 0.0, 0.0)
        s11, s21, s12, s22 = (a0 - a1) / (2 * d), (b0 - b1) / (2 * d), (a2 - a3) / (2 * d), (b2 - b3) / (2 * d)
        det = s11 * s22 - s12 * s21
        if not det > 1e-12:
            return None
        (k1n, k1e), (k2u, k2v) = self.K1, self.K2
        eu, ev = c * en + s * ee, -s * en + c * ee  # J^T e: the body axes
        wu, wv = k2u * eu, k2v * ev  # K2 J^T e
        bu, bv = (s22 * wu - s12 * wv) / det, (s11 * wv - s21 * wu) / det  # S^-1 K2 J^T e
        return k1n * en + c * bu - s * bv, k1e * ee + s * bu + c * bv

    def _stats(self, dt: float) -> None:
        """The uncertainty's running statistics, once a control tick."""
        a = min(dt / self.window, 1.0)
        mn, me = self._mean
        dn, de = self.v[0] - mn, self.v[1] - me
        self._mean = (mn + a * dn, me + a * de)
        self._var += a * ((1.0 - a) * (dn * dn + de * de) - self._var)

    @property
    def uncertainty(self) -> float:
        """The RMS wander of V_hat about its running mean over ``uncertainty_s`` [m/s]."""
        return math.sqrt(max(self._var, 0.0))

    def report(self) -> tuple[float, ...]:
        """(north, east, uncertainty) [m/s], for the tick's record (``/current``); with the vertical
        component also (down [m/s], its heave force and that force's uncertainty [N])."""
        if self.vertical is None:
            return self.v[0], self.v[1], self.uncertainty
        return (self.v[0], self.v[1], self.uncertainty, *self.vertical.report())


def drifts(cfg: LawSections, estimate: CurrentEstimator | None
           ) -> tuple[CurrentEstimator | None, CurrentEstimator | None]:
    """The estimate the failsafe hold dead-reckons with (``hold.hold_step``) and the one the delay
    line predicts with (``delay.model_predictor``): ``estimate`` where ``controller.current.hold_drift``
    / ``predict_drift`` say so, else None."""
    cc = cfg.controller.current
    return (estimate if cc.hold_drift else None), (estimate if cc.predict_drift else None)


def moved(last: tuple[float, float], now: tuple[float, float], speed_mps: float, direction_deg: float) -> bool:
    """The estimate ``now`` (north, east [m/s]) is worth a new line against the ``last`` reported: its
    speed changed by more than ``speed_mps``, or, while faster than that, its direction by more than
    ``direction_deg`` (``controller.current.report_*``)."""
    s0, s1 = math.hypot(*last), math.hypot(*now)
    if abs(s1 - s0) > speed_mps:
        return True
    if s1 <= speed_mps or s0 <= speed_mps:
        return False
    turn = math.degrees(math.atan2(last[0] * now[1] - last[1] * now[0], last[0] * now[0] + last[1] * now[1]))
    return abs(turn) > direction_deg


def describe(north: float, east: float, uncertainty: float, *vertical: float) -> str:
    """The estimate in words, for the operator's log line (dof 4: ``vertical`` = :meth:`report`'s
    down [m/s], heave force and its uncertainty [N])."""
    text = (f"current {math.hypot(north, east):.2f} m/s to {math.degrees(math.atan2(east, north)) % 360.0:.0f} deg "
            f"+-{uncertainty:.2f} m/s")
    if not vertical:
        return text
    down, force, unc = vertical
    return (text + f"; heave force {abs(force):.2f} N {'down' if force >= 0 else 'up'} +-{unc:.2f} N "
            f"(as a vertical current: {abs(down):.2f} m/s {'down' if down >= 0 else 'up'})")
