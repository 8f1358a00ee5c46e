"""Delay compensation (pure): the observer replayed over late pose samples, and the law acting
on the pose predicted to the instant its setpoint takes effect. Owned by ``tracking.TrackingPilot``.

A pose sample describes the vehicle at the instant it was *taken* (the vehicle's stamp on our
clock, less the estimate's own latency), earlier than the tick that first reads it. Each tick keeps
the observer state it started from, whether the position and the yaw were usable then, and the
wrench it sent. A sample taken at ``t_s`` belongs to the first tick at or after ``t_s``; when one
arrives, the observer (6) is replayed from that tick's stored state to now, every replayed tick
corrected by the sample that stood for the vehicle then and driven by the wrench in effect at the
vehicle then: the sample's own tick re-stepped on the predictor (as every sample one tick old is),
the ticks after it keeping what the controller's own observer propagated and taking the difference
the samples make (:meth:`PoseDelayLine._replay`), so a late sample changes the estimate by its own
correction, not by swapping the controller's model for the predictor's. A sample stands for the
vehicle from its own tick until its stream's usual gap has passed (the held-sample correction the
observer makes without delay); later ticks run on the prediction. So a late sample updates the
estimate at its own time, never as if it were fresh, and does not drag the estimate back to where
the vehicle was; an out-of-order one (older than the newest, :meth:`PoseDelayLine.late`) replays
from its own, older, tick and gives way from the ticks a newer sample owns.

The tick's law acts on the sample that stands for the vehicle now (none: the prediction), and
with a setpoint delay of ``lead`` ticks on the state predicted to ``now + lead`` through the
wrenches already sent, the sample moved on by that prediction (the reference is sampled there
too). Without a lead the controller's own observer step is the compensated one, and with fresh
samples the whole tick is the uncompensated tick.
"""

from __future__ import annotations

import math
from bisect import insort
from collections import deque
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from auvftc.service.core.frames import ZERO3, Vec3, wrap_float
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import ObserverGains, observer_step, partial_innovation

if TYPE_CHECKING:
    from auvftc.service.core.current import CurrentEstimator

Meas = tuple  # (x, y, psi), None for an axis not measured: its correction is zero
State = tuple[Vec3, Vec3, Vec3]  # (eta_hat, nu_hat, d_hat): pose, velocity, disturbance acceleration (NED)
Predict = Callable[[float, State, Meas, Vec3], State]  # (dt, state, meas, tau)
SAMPLES = 64  # samples kept per stream (a replay reaches back at most ``history_s``)
GAPS = 9  # the usual gap of a stream: the median of its last GAPS gaps


def model_predictor(model: VesselModel, gains: ObserverGains, substeps: int, max_speed: float,
                    max_rate: float = 2 * math.pi, current: CurrentEstimator | None = None) -> Predict:
    """The replay's and the prediction's observer step: (6) over dt (``substeps`` Euler steps)
    with f_hat + M^-1 tau = the nominal model's M^-1 (tau - C nu_r - D nu_r) (the ``model`` section)
    and the wrench in effect, nu_r the velocity through the water (nu_hat less the estimate's J^T
    V_hat, ``current``'s as it stands: :meth:`~current.CurrentEstimator.relative`; None: nu_hat),
    plus d_hat: what the model misses (a tether, the current's error), a constant
    acceleration in NED learnt from the innovation (d_hat_dot = K3 eta_tilde, K3 = K1 K2 / 10:
    the third-order error dynamics stay stable). ``meas`` (x, y, psi), None for an axis not
    measured. The model, not the adaptive NN: the NN is learnt to cancel tracking error in closed
    loop, not to predict. nu_hat is bounded by ``max_speed`` [m/s] and ``max_rate`` [rad/s]:
    explicit steps of the quadratic drag diverge at speeds no vehicle reaches."""
    accel = model.accel_function()
    k3 = tuple(0.1 * a * b for a, b in zip(gains.K1, gains.K2))

    def predict(dt: float, state: State, meas: Meas, tau: Vec3) -> State:
        h = dt / substeps
        eh, nh, d = state
        for _ in range(substeps):
            psi = eh[2] if meas[2] is None else meas[2]
            c, s = math.cos(psi), math.sin(psi)
            et = partial_innovation(meas, eh)
            u, v, r = nh if current is None else current.relative(c, s, nh)
            ax, ay, an = accel(u, v, r, tau[0], tau[1], tau[2])
            f = (ax + c * d[0] + s * d[1], ay - s * d[0] + c * d[1], an + d[2])  # + J^T d_hat
            eh, (u, v, r) = observer_step(h, c, s, eh, nh, et, f, ZERO3, gains)
            nh = (min(max(u, -max_speed), max_speed), min(max(v, -max_speed), max_speed),
                  min(max(r, -max_rate), max_rate))
            d = (d[0] + h * k3[0] * et[0], d[1] + h * k3[1] * et[1], d[2] + h * k3[2] * et[2])
        return eh, nh, d

    return predict


class _Tick:
    __slots__ = ("t", "state", "pos_ok", "yaw_ok", "tau", "meas")

    def __init__(self, t: float, state: State, pos_ok: bool, yaw_ok: bool, meas: Meas):
        self.t, self.state, self.pos_ok, self.yaw_ok, self.tau, self.meas = t, state, pos_ok, yaw_ok, ZERO3, meas


def _moved(kept: tuple, new: tuple, old: tuple) -> tuple:
    """``kept`` moved by what the replay changed (new - old); exactly ``new`` where kept is old."""
    return tuple(n if k == o else k + (n - o) for k, n, o in zip(kept, new, old))


class Plan(NamedTuple):
    """What one tick acts on."""

    eta: np.ndarray  # the pose the law uses (at now + lead)
    now: np.ndarray | None  # the pose at now, with a lead (None: eta)
    eh: Vec3  # the observer state the law uses (at now + lead)
    nh: Vec3
    psi: float  # eta's yaw


class PoseDelayLine:
    """What the pose samples' and the setpoints' delays do to a tick, undone: tick history,
    sample history, the replay of late samples and the lead (module docstring)."""

    def __init__(self, dt: float, history_s: float, lead_ticks: int = 0, model: bool = False):
        """``model``: the predictor is the observer on every tick (``observer.model: nominal``),
        not only over late samples and the lead."""
        self.dt = dt
        self.model = model
        self._eps = 1e-3 * dt  # float noise in the instants
        self._keep = max(2, math.ceil(history_s / dt))
        self.lead = lead_ticks
        self.ticks: deque[_Tick] = deque(maxlen=self._keep + lead_ticks + 1)
        self.pos: list[tuple[float, float, float]] = []  # (taken, x, y), oldest first
        self.yaw: list[tuple[float, float]] = []  # (taken, psi)
        self._hold = [math.inf, math.inf]  # how long a sample stands for the vehicle: its stream's usual gap
        self._added = [0, 0]  # samples added per stream
        self._seen: tuple[float | None, float | None] = (None, None)  # the latest taken times read
        self._meas: Meas = (None, None, None)  # the current tick's
        self._d: Vec3 = ZERO3  # d_hat now (``model_predictor``)
        self._before: Vec3 = ZERO3  # the wrench in effect before the history began
        self._kept = 0  # ticks appended since the history began
        self.replays = 0  # samples that caused a replay
        self.replayed = 0  # ticks replayed in all
        self.too_old = 0  # samples taken before the history began (applied from its oldest tick)
        self._from: int | None = None  # the oldest tick an out-of-order sample (:meth:`late`) replays from

    def reset(self, sent: Vec3 = ZERO3) -> None:
        """Forget the history (start, hold, relocation: the stored states no longer apply);
        ``sent``: the wrench in effect until the next one arrives (neutral after a start or hold)."""
        self._before, self._kept = sent, 0
        self.ticks.clear()
        self.pos.clear()
        self.yaw.clear()
        self._seen = (None, None)
        self._d = ZERO3
        self._hold = [math.inf, math.inf]
        self._added = [0, 0]
        self._from = None

    def late(self, taken: float, value: tuple[float, ...], yaw: bool = False) -> None:
        """An out-of-order sample (taken before the newest one), a position (x, y) or a yaw (psi,):
        kept in time order, and the next :meth:`plan` replays the observer from the tick it
        belongs to."""
        if not self.ticks:
            return
        self._add(int(yaw), self.yaw if yaw else self.pos, (taken, *value))
        k = self._owner(taken, count=True)
        self._from = k if self._from is None else min(self._from, k)

    def set_lead(self, lead_ticks: int) -> None:
        """The setpoint delay in ticks (it may be measured while running)."""
        if lead_ticks != self.lead:
            self.lead = lead_ticks
            self.ticks = deque(self.ticks, maxlen=self._keep + lead_ticks + 1)

    # ------------------------------------------------------------------ per tick
    def plan(self, t: float, eta: Sequence[float], taken: tuple[float, float], pos_ok: bool, yaw_ok: bool,
             eh: Vec3, nh: Vec3, predict: Predict) -> Plan:
        """The tick at ``t`` reads ``eta`` (position taken at ``taken[0]``, yaw at ``taken[1]``; floats);
        ``pos_ok``/``yaw_ok``: usable (not coasting); (eh, nh): the observer's state now."""
        ticks, n = self.ticks, len(self.ticks)
        start = n if self._from is None else self._from
        self._from = None
        x, y, psi = eta
        # a sample taken after the last tick replays nothing (:meth:`_owner`'s first test, without the call)
        last, eps = ticks[-1].t if n else -math.inf, self._eps
        if pos_ok and taken[0] != self._seen[0]:
            self._add(0, self.pos, (taken[0], x, y))
            if last >= taken[0] - eps:
                start = min(start, self._owner(taken[0], count=True))
        if yaw_ok and taken[1] != self._seen[1]:
            self._add(1, self.yaw, (taken[1], psi))
            if last >= taken[1] - eps:
                start = min(start, self._owner(taken[1], count=True))
        self._seen = taken
        replayed = n - start
        if replayed:
            self.replays += 1
            self.replayed += replayed
            eh, nh, self._d = self._replay(start, (eh, nh, self._d), predict)
        ps = self._newest(self.pos, t, self._hold[0]) if pos_ok else None
        ys = self._newest(self.yaw, t, self._hold[1]) if yaw_ok else None
        self._meas = (None if ps is None else ps[1], None if ps is None else ps[2], None if ys is None else ys[1])
        st = (eh, nh, self._d)
        for j in range(n, n + self.lead):  # to when this tick's setpoint takes effect: the wrenches already sent
            st = predict(self.dt, st, (None, None, None), self._tau(j))
        el, vl = st[0], st[1]
        # the sample that stands for the vehicle now, moved on by the lead; without one the prediction
        if not self.lead:  # el is eh: the sample as it is
            lx, ly = (el[0], el[1]) if ps is None else (ps[1], ps[2])
            lpsi = el[2] if ys is None else ys[1]
        else:
            lx, ly = (el[0], el[1]) if ps is None else (ps[1] + (el[0] - eh[0]), ps[2] + (el[1] - eh[1]))
            lpsi = el[2] if ys is None else wrap_float(ys[1] + (el[2] - eh[2]))
        now = None
        if self.lead:
            now = np.array([eh[0] if ps is None else ps[1], eh[1] if ps is None else ps[2],
                            eh[2] if ys is None else ys[1]])
        ticks.append(_Tick(t, (eh, nh, self._d), pos_ok, yaw_ok, self._meas))
        self._kept += 1
        return Plan(np.array((lx, ly, lpsi)), now, el, vl, lpsi)

    def commit(self, tau: Vec3, predict: Predict) -> tuple[Vec3, Vec3] | None:
        """The current tick sent ``tau``: the observer state for the next tick, or None without a
        lead (and ``model`` off): then the controller's own step (on the pose :meth:`plan` gave)
        is that step."""
        rec = self.ticks[-1]
        rec.tau = tau
        if not self.lead and not self.model:
            return None
        eh, nh, self._d = predict(self.dt, rec.state, self._meas, self._tau(len(self.ticks) - 1))
        return eh, nh

    def _replay(self, start: int, now: State, predict: Predict) -> State:
        """The stored ticks after ``start``, and the state ``now``, corrected by the samples as they
        now stand: the first tick whose measurement changed re-stepped on the predictor from its
        stored state (as a sample one tick old always is); on each later tick, the predictor's step
        on the measurement as it is now from the corrected state, less its step on the one the tick
        had from the state it had, added to the state kept next. So the controller's own
        propagation stays (its model: the NN's f_hat and the current's term) and a late sample adds
        only its own correction; where the kept states are the predictor's own (``model``, a lead)
        this is the predictor run again, to the last bit."""
        ticks, n, dt = self.ticks, len(self.ticks), self.dt
        had = got = ticks[start].state  # the state tick j had, and the one it gets
        for j in range(start, n):
            rec = ticks[j]
            kept = ticks[j + 1].state if j + 1 < n else now
            meas = self._at(rec.t, rec.pos_ok, rec.yaw_ok)
            if meas == rec.meas and got is had:  # nothing changed so far
                had = got = kept
                continue
            tau = self._tau(j)
            if got is had:  # the first tick changed: the step a sample on time gets
                had, got = kept, predict(dt, got, meas, tau)
            else:
                new, old = predict(dt, got, meas, tau), predict(dt, had, rec.meas, tau)
                had, got = kept, tuple(_moved(k, a, b) for k, a, b in zip(kept, new, old))
            rec.meas = meas
            if j + 1 < n:
                ticks[j + 1].state = got
        return got

    # ------------------------------------------------------------------ lookups
    def _owner(self, taken: float, count: bool = False) -> int:
        """Index of the stored tick a sample taken at ``taken`` belongs to: the first one at or
        after it (len(ticks): none, the current tick)."""
        ticks, lim = self.ticks, taken - self._eps
        k = len(ticks)
        while k > 0 and ticks[k - 1].t >= lim:
            k -= 1
        if count and k == 0 and ticks and ticks[0].t > lim + self.dt:
            self.too_old += 1
        return k

    def _tau(self, j: int) -> Vec3:
        """The wrench in effect at the vehicle during tick j: the one sent ``lead`` ticks before
        (before the history: ``_before``, or the oldest kept once ticks have been dropped)."""
        i = j - self.lead
        if i >= 0:
            return self.ticks[i].tau
        return self._before if self._kept <= len(self.ticks) or not self.ticks else self.ticks[0].tau

    def _add(self, i: int, samples: list, sample: tuple) -> None:
        """Keep a sample in time order; its stream's usual gap: the median of the newest ones'
        (refreshed every ``GAPS`` samples, and while there are few)."""
        if not samples or sample[0] > samples[-1][0]:
            samples.append(sample)  # the usual case: the newest
        else:
            insort(samples, sample)
        if len(samples) > 2 * SAMPLES:
            del samples[:-SAMPLES]
        self._added[i] += 1
        if self._added[i] % GAPS and self._added[i] > 2 * GAPS:
            return
        recent = samples[-GAPS - 1:]
        if len(recent) >= 3:
            gaps = sorted([b[0] - a[0] for a, b in zip(recent, recent[1:])])
            self._hold[i] = gaps[len(gaps) // 2]

    def _newest(self, samples: list, t: float, hold: float) -> tuple | None:
        """The sample that stands for the vehicle at a tick at t: the newest one taken at or
        before t, while its stream's usual gap has not passed since."""
        eps = self._eps
        for s in reversed(samples):
            if s[0] - eps <= t:
                return s if t < s[0] + hold - eps else None
        return None

    def _at(self, t: float, pos_ok: bool, yaw_ok: bool) -> Meas:
        """The measurement a stored tick at t uses in a replay."""
        p = self._newest(self.pos, t, self._hold[0]) if pos_ok else None
        y = self._newest(self.yaw, t, self._hold[1]) if yaw_ok else None
        return (None if p is None else p[1], None if p is None else p[2], None if y is None else y[1])
