"""`auvftc calibrate`: fly the system-identification manoeuvres on a live vehicle, then identify it.

``auvftc calibrate --config F --out model.yaml [--dry-run] [--json] [--lockstep] [--connection URL]
[--log-dir DIR] [--mass KG]``

The plan comes from the ``calibrate`` section (:func:`build_plan`): neutral for ``rest_s``, then per
axis in ``axes`` order, for each level a step of +level and one of -level (stick = level * 1000 on
that axis only, the other axes neutral), each held up to ``step_s`` and followed by ``rest_s`` of
neutral (alternating signs bring the vehicle back toward the start), then ``zigzag_cycles`` cycles of
+/- ``zigzag_level`` for ``zigzag_half_period_s`` each, then a rest.

Limits (:class:`ManoeuvrePilot`): a step or zig-zag side ends early (the plan goes on with the next
segment) when the horizontal speed or the yaw rate estimated from successive poses (least-squares
slopes over the last ``SPEED_WINDOW_S`` / ``YAW_WINDOW_S``) passes ``max_speed_mps`` /
``max_yaw_rate_dps`` (on the segment's own axis only while its stick drives that velocity further);
farther than ``radius_m`` from the start pose the stick goes neutral and the whole plan stops.

It flies through the companion service (``auvftc run``'s ``Service``): the pilot replaces the
autopilot, so the link start-up (arming and MANUAL when ``link.arm_on_start`` /
``link.set_manual_on_start``, otherwise it waits for the operator), the failsafe (neutral on a stale
pose, a lost link, disarm), the signals (SIGINT/SIGTERM: neutral, log finished; SIGUSR1 operator
stop) and the MCAP log are the service's. Any failsafe hold or operator stop after the plan started
ends the plan. Then what was flown is identified (``auvftc.tools.identify``) and the model file
written, if at least one axis has enough data (:func:`missing_data` says what the others lack).

``--dry-run`` sends nothing: it prints the plan and the excursion simulated offline on the
config's ``model`` and ``actuation`` map (RK4 at 100 Hz, eq. (1)): the worst case (every segment
held its full time) and as the limits would fly it, each with ``COAST_S`` of neutral after the end.

Exit status: 0 plan completed and model written; 1 the plan stopped early or there was not enough
data (the log is kept and, where enough, identified); 2 bad input (nothing sent).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvftc.errors import CommandError
from auvftc.schema import CalibrateConfig, Config
from auvftc.service.core.autopilot import TickOutput
from auvftc.service.core.frames import wrap
from auvftc.service.core.model import VesselModel
from auvftc.service.core.thrusters import actuator

AXES = ("surge", "sway", "yaw")
STICK_MAX = 1000
SPEED_WINDOW_S = 0.5  # speed: least-squares slope of x, y over this much of the latest poses
YAW_WINDOW_S = 0.3  # yaw rate: the same over the unwrapped heading
SIM_STEP_S = 0.01  # dry run: RK4 step (100 Hz)
COAST_S = 5.0  # dry run: neutral simulated after the plan ends (the vehicle coasts on)
MIN_SEGMENTS = 2  # per axis, excitation segments (steps, zig-zag sides) needed for identification


# --------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class Segment:
    """One piece of the plan: a constant stick held up to ``duration_s``."""

    index: int
    axis: str  # surge | sway | yaw | "-" (the rests)
    kind: str  # step | zigzag | rest
    level: float  # signed fraction of full stick on ``axis``
    stick: tuple[int, int, int]
    duration_s: float

    @property
    def limited(self) -> bool:
        """The speed / yaw-rate limits end it early (the excitations, not the rests)."""
        return self.kind != "rest"

    def row(self) -> dict[str, Any]:
        return {"index": self.index, "axis": self.axis, "kind": self.kind, "level": self.level,
                "stick": list(self.stick), "duration_s": self.duration_s}


def build_plan(c: CalibrateConfig) -> list[Segment]:
    """The manoeuvres of the ``calibrate`` section, in flying order (module docstring)."""
    pieces: list[tuple[str, str, float, float]] = []  # (axis, kind, signed level, duration)

    def rest() -> None:
        if c.rest_s > 0:
            pieces.append(("-", "rest", 0.0, c.rest_s))

    rest()
    for axis in c.axes:
        for level in c.levels:
            for sign in (1.0, -1.0):
                pieces.append((axis, "step", sign * level, c.step_s))
                rest()
        if c.zigzag_cycles:
            for _ in range(c.zigzag_cycles):
                for sign in (1.0, -1.0):
                    pieces.append((axis, "zigzag", sign * c.zigzag_level, c.zigzag_half_period_s))
            rest()
    plan = []
    for i, (axis, kind, level, duration) in enumerate(pieces):
        stick = [0, 0, 0]
        if axis in AXES:
            stick[AXES.index(axis)] = max(-STICK_MAX, min(STICK_MAX, round(level * STICK_MAX)))
        plan.append(Segment(i, axis, kind, level, (stick[0], stick[1], stick[2]), duration))
    return plan


def plan_length_s(plan: list[Segment]) -> float:
    return sum(s.duration_s for s in plan)


# --------------------------------------------------------------------------- measuring
class SlidingSlope:
    """Least-squares slopes d(values)/dt over a trailing time window, from running sums.

    Times should be small (relative to a start: the sums hold t^2); the sums are rebuilt from the
    stored points every ``REBUILD`` additions so rounding cannot accumulate."""

    REBUILD = 1000

    def __init__(self, window_s: float, width: int):
        self.window_s = window_s
        self.width = width
        self._pts: deque[tuple[float, tuple[float, ...]]] = deque()
        self._added = 0
        self._reset()

    def _reset(self) -> None:
        self.n, self.st, self.stt = 0, 0.0, 0.0
        self.sv = [0.0] * self.width
        self.stv = [0.0] * self.width

    def _acc(self, t: float, vs: tuple[float, ...], sign: float) -> None:
        self.n += 1 if sign > 0 else -1
        self.st += sign * t
        self.stt += sign * t * t
        for k, v in enumerate(vs):
            self.sv[k] += sign * v
            self.stv[k] += sign * t * v

    def add(self, t: float, *vs: float) -> None:
        self._pts.append((t, vs))
        self._acc(t, vs, 1.0)
        while self._pts[0][0] < t - self.window_s - 1e-9:
            self._acc(*self._pts.popleft(), -1.0)
        self._added += 1
        if self._added % self.REBUILD == 0:
            self._reset()
            for p in self._pts:
                self._acc(*p, 1.0)

    def slopes(self) -> list[float]:
        """Zeros until the window holds two distinct times."""
        n = self.n
        den = n * self.stt - self.st * self.st if n >= 2 else 0.0
        if den <= 1e-12 * max(1.0, n * self.stt):
            return [0.0] * self.width
        return [(n * tv - self.st * v) / den for v, tv in zip(self.sv, self.stv)]


class RateEstimator:
    """Velocity from successive poses: least-squares slopes over trailing windows.

    Fed once per control tick with the latest pose (a fix repeated between GPS samples is a
    staircase; the slope over a window of several samples still measures its speed)."""

    def __init__(self, speed_window_s: float = SPEED_WINDOW_S, yaw_window_s: float = YAW_WINDOW_S):
        self._pos = SlidingSlope(speed_window_s, 2)
        self._yaw = SlidingSlope(yaw_window_s, 1)
        self._psi: float | None = None
        self._psi_u = 0.0

    def add(self, t: float, x: float, y: float, psi: float) -> None:
        """t relative to a start [s]; x, y [m]; psi [rad] (unwrapped here)."""
        self._psi_u = psi if self._psi is None else self._psi_u + wrap(psi - self._psi)
        self._psi = psi
        self._pos.add(t, x, y)
        self._yaw.add(t, self._psi_u)

    def ned_velocity(self) -> tuple[float, float]:
        """(north, east) speed [m/s]."""
        vn, ve = self._pos.slopes()
        return vn, ve

    def yaw_rate(self) -> float:
        """[rad/s]"""
        return self._yaw.slopes()[0]


# --------------------------------------------------------------------------- the pilot
@dataclass
class SegmentResult:
    """How one segment was flown: start (plan time), how long, why it ended."""

    index: int
    t_start_s: float
    flown_s: float = 0.0
    end: str = ""  # time | speed | yaw_rate | radius | failsafe | interrupted
    peak_speed_mps: float = 0.0
    peak_yaw_rate_dps: float = 0.0

    def row(self) -> dict[str, Any]:
        return {"index": self.index, "t_start_s": round(self.t_start_s, 6), "flown_s": round(self.flown_s, 6),
                "end": self.end, "peak_speed_mps": round(self.peak_speed_mps, 4),
                "peak_yaw_rate_dps": round(self.peak_yaw_rate_dps, 3)}


@dataclass
class PilotState:
    stop_reason: str | None = None  # completed | radius | failsafe (None while flying or never started)
    stop_text: str = ""
    stop_t: float | None = None  # pilot time of the stop [s]
    results: list[SegmentResult] = field(default_factory=list)


class ManoeuvrePilot:
    """Flies a plan in place of the service's Autopilot: ``tick(t, eta, hold) -> TickOutput``.

    Pure: no I/O, time from the caller. ``on_event(text, level, statustext)`` reports segment
    starts, early ends and the stop; ``on_finish()`` is called once when the plan is over (the
    service then stops: neutral, log finished). ``limits=False`` flies every segment its full
    time with no radius stop (the dry run's worst case).
    """

    def __init__(self, cfg: Config, plan: list[Segment], *, limits: bool = True,
                 on_event: Callable[[str, str, bool], None] | None = None,
                 on_finish: Callable[[], None] | None = None):
        c = cfg.calibrate
        self.plan = plan
        self.limits = limits
        self.max_speed = c.max_speed_mps
        self.max_rate = math.radians(c.max_yaw_rate_dps)
        self.radius = c.radius_m
        self.actuator = actuator(cfg.actuation)
        self.eps = 0.5 / cfg.controller.rate_hz  # half a tick: segment ends fall on ticks
        self.on_event = on_event
        self.on_finish = on_finish
        self.est = RateEstimator()
        self.state = PilotState()
        self.t0: float | None = None
        self.origin = np.zeros(3)
        self.i = 0  # current segment
        self._seg_t0 = 0.0
        self._last_t = 0.0
        self.max_distance_m = 0.0
        self._tau: dict[tuple[int, int, int], np.ndarray] = {}  # wrench per stick (read-only arrays)

    # -------------------------------------------------------------- state
    @property
    def started(self) -> bool:
        return self.t0 is not None

    @property
    def finished(self) -> bool:
        return self.state.stop_reason is not None

    @property
    def current(self) -> Segment | None:
        return None if self.finished or not self.started else self.plan[self.i]

    def _event(self, text: str, level: str = "info", statustext: bool = False) -> None:
        if self.on_event is not None:
            self.on_event(text, level, statustext)

    def _start(self, t: float, eta: np.ndarray) -> None:
        self.t0 = t
        self.origin = eta.copy()
        self._event(f"calibrate: plan of {len(self.plan)} segments, {plan_length_s(self.plan):g} s, from "
                    f"x {eta[0]:.2f} m, y {eta[1]:.2f} m, heading {math.degrees(eta[2]):.1f} deg",
                    statustext=True)
        if not self.plan:
            self._finish(t, "completed", "calibrate: empty plan")
            return
        self._begin(t)

    def _begin(self, t: float) -> None:
        s = self.plan[self.i]
        self._seg_t0 = t
        self.state.results.append(SegmentResult(s.index, t - self.t0))
        self._event(f"calibrate: segment {s.index + 1}/{len(self.plan)}: {s.axis} {s.kind} "
                    f"{s.level:+.2f} stick {s.stick} up to {s.duration_s:g} s")

    def _end_segment(self, t: float, reason: str) -> None:
        res = self.state.results[-1]
        res.flown_s, res.end = t - self._seg_t0, reason
        if reason in ("speed", "yaw_rate"):
            s = self.plan[self.i]
            what = (f"speed {res.peak_speed_mps:.2f} m/s > {self.max_speed:g} m/s" if reason == "speed"
                    else f"yaw rate {res.peak_yaw_rate_dps:.1f} deg/s > {math.degrees(self.max_rate):g} deg/s")
            self._event(f"calibrate: segment {s.index + 1} ({s.axis} {s.kind} {s.level:+.2f}) ended after "
                        f"{res.flown_s:.2f} s: {what}", "warning")

    def _finish(self, t: float, reason: str, text: str) -> None:
        if self.finished:
            return
        if self.state.results and not self.state.results[-1].end:
            self._end_segment(t, reason)
        self.state.stop_reason, self.state.stop_text, self.state.stop_t = reason, text, t
        self._event(text, "info" if reason == "completed" else "warning", statustext=True)
        if self.on_finish is not None:
            self.on_finish()

    def interrupted(self) -> None:
        """The run ended from outside (a signal, a lost service) before the plan did: the current
        segment ends at the last tick."""
        if self.started and not self.finished:
            res = self.state.results[-1] if self.state.results else None
            if res is not None and not res.end:
                res.flown_s, res.end = self._last_t - self._seg_t0, "interrupted"
            self.state.stop_reason, self.state.stop_t = "interrupted", self._last_t
            self.state.stop_text = "calibrate: interrupted before the plan was complete"

    # -------------------------------------------------------------- tick
    offset = np.zeros(3)  # the loop's view of a relocation's reference shift: none (no reference)

    def relocate(self, step: Any, shift: bool) -> None:
        """The pose gate accepted a relocation: the logged manoeuvre would mix two frames; stop."""
        if not self.finished:
            self._finish(self._last_t, "relocated", f"calibrate: stopped, the position relocated by "
                         f"{step[0]:+.2f}, {step[1]:+.2f} m (pose gate)")

    def tick(self, t: float, eta: Any, hold: bool = False, *, coast: bool = False, **_: Any) -> TickOutput:
        """One control period at time t [s] with the measured eta = [x, y, psi]. ``coast`` (the
        loop has no fresh fix it trusts) is a hold here: an identification manoeuvre flies only on
        measured poses; the loop's other arguments (``coast_yaw``, ``measured``, ``taken``) do not apply."""
        hold = hold or coast
        eta = np.array(eta, dtype=float)
        finite = bool(np.isfinite(eta).all())
        self._last_t = t
        if not self.started and finite and not hold:
            self._start(t, eta)
        stick = (0, 0, 0)
        u = v = r = 0.0
        if finite and self.started:
            self.est.add(t - self.t0, float(eta[0]), float(eta[1]), float(eta[2]))
            vn, ve = self.est.ned_velocity()
            r = self.est.yaw_rate()
            c, s = math.cos(eta[2]), math.sin(eta[2])
            u, v = c * vn + s * ve, -s * vn + c * ve
            if not self.finished:
                if hold:
                    self._finish(t, "failsafe", "calibrate: stopped: the service held neutral (failsafe or "
                                                "operator stop); the plan ends here")
                else:
                    self._advance(t, eta, (u, v, r))
            seg = self.current
            if seg is not None and not hold:
                stick = seg.stick
        tau = self._tau.get(stick)
        if tau is None:
            tau = self._tau[stick] = self.actuator.wrench(stick)
            tau.setflags(write=False)
        return self._output(t, eta, stick, tau, (u, v, r), hold, finite)

    def _advance(self, t: float, eta: np.ndarray, nu: tuple[float, float, float]) -> None:
        dist = math.hypot(eta[0] - self.origin[0], eta[1] - self.origin[1])
        self.max_distance_m = max(self.max_distance_m, dist)
        speed, rate = math.hypot(nu[0], nu[1]), abs(nu[2])
        res = self.state.results[-1]
        res.peak_speed_mps = max(res.peak_speed_mps, speed)
        res.peak_yaw_rate_dps = max(res.peak_yaw_rate_dps, math.degrees(rate))
        if self.limits and dist > self.radius:
            s = self.plan[self.i]
            self._finish(t, "radius", f"calibrate: stopped: {dist:.2f} m from the start, beyond radius_m "
                                      f"{self.radius:g} m (segment {s.index + 1}, {s.axis} {s.kind} "
                                      f"{s.level:+.2f}); neutral")
            return
        while not self.finished:
            seg = self.plan[self.i]
            reason = None
            if t - self._seg_t0 >= seg.duration_s - self.eps:
                reason = "time"
            elif self.limits and seg.limited and t > self._seg_t0:
                reason = self._over_limit(seg, nu, speed, rate)
            if reason is None:
                return
            self._end_segment(t, reason)
            self.i += 1
            if self.i >= len(self.plan):
                self._finish(t, "completed", f"calibrate: plan complete ({len(self.plan)} segments)")
                return
            self._begin(t)

    def _over_limit(self, seg: Segment, nu: tuple[float, float, float], speed: float, rate: float) -> str | None:
        """Which limit ends ``seg`` now: its own axis's only while the stick drives that velocity
        further (a zig-zag side that is still braking the previous side's motion goes on); the
        other limit always."""
        k = AXES.index(seg.axis)
        driving = seg.level * nu[k] > 0
        if k < 2:
            return "speed" if speed > self.max_speed and driving else "yaw_rate" if rate > self.max_rate else None
        return "yaw_rate" if rate > self.max_rate and driving else "speed" if speed > self.max_speed else None

    def _output(self, t: float, eta: np.ndarray, stick: tuple[int, int, int], tau: np.ndarray,
                nu: tuple[float, float, float], hold: bool, finite: bool) -> TickOutput:
        zero = np.zeros(3)
        e = eta - self.origin
        e[2] = wrap(float(e[2])) if finite else e[2]
        return TickOutput(
            t=t, eta=eta, eta_d=self.origin.copy(), eta_d_dot=zero, e=e, eta_hat=eta.copy(),
            nu_hat=np.array(nu), alpha1=zero, x2c=zero, x2c_dot=zero, xi1=zero, xi2=zero, z1=e.copy(),
            z2=zero, tau_cmd=tau, tau=tau, saturated=False, theta_norm=0.0, hold=hold, finite=finite,
            controller="calibrate", stick=np.array(stick, dtype=float))


# --------------------------------------------------------------------------- dry run
def simulate_plan(cfg: Config, plan: list[Segment], *, limits: bool) -> dict[str, Any]:
    """Fly ``plan`` offline on the config's ``model`` and ``actuation`` map (eq. (1), RK4 at 100 Hz,
    no current, no disturbance), the pilot ticking at ``controller.rate_hz`` on the exact pose.

    Returns the excursion (max distance from the start, top horizontal speed, top yaw rate; the
    plan and ``COAST_S`` of neutral after it), the flown duration, the stop reason and each
    segment's result.
    """
    accel = VesselModel.from_config(cfg.model).accel
    rate = cfg.controller.rate_hz
    n_sub = max(1, math.ceil(1.0 / rate / SIM_STEP_S - 1e-9))
    h = 1.0 / rate / n_sub
    pilot = ManoeuvrePilot(cfg, plan, limits=limits)
    cos, sin = math.cos, math.sin

    def f(p: float, u: float, v: float, r: float, X: float, Y: float, N: float) -> tuple[float, ...]:
        c, sn = cos(p), sin(p)
        du, dv, dr = accel(u, v, r, X, Y, N)
        return u * c - v * sn, u * sn + v * c, r, du, dv, dr

    x = y = p = u = v = r = 0.0
    max_d2 = max_s2 = max_r = 0.0
    max_ticks = round(plan_length_s(plan) * rate) + 2
    k = 0
    k_end: int | None = None  # the tick the plan ended; then COAST_S of neutral
    h2, h6 = 0.5 * h, h / 6.0
    while k <= max_ticks + round(COAST_S * rate):
        if k_end is None and (pilot.finished or k > max_ticks):
            k_end = k
        if k_end is not None and k >= k_end + round(COAST_S * rate):
            break
        X, Y, N = pilot.tick(k / rate, (x, y, p)).tau.tolist()
        for _ in range(n_sub):
            a = f(p, u, v, r, X, Y, N)
            b = f(p + h2 * a[2], u + h2 * a[3], v + h2 * a[4], r + h2 * a[5], X, Y, N)
            c = f(p + h2 * b[2], u + h2 * b[3], v + h2 * b[4], r + h2 * b[5], X, Y, N)
            d = f(p + h * c[2], u + h * c[3], v + h * c[4], r + h * c[5], X, Y, N)
            x += h6 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
            y += h6 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
            p += h6 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
            u += h6 * (a[3] + 2 * b[3] + 2 * c[3] + d[3])
            v += h6 * (a[4] + 2 * b[4] + 2 * c[4] + d[4])
            r += h6 * (a[5] + 2 * b[5] + 2 * c[5] + d[5])
            max_d2 = max(max_d2, x * x + y * y)
            max_s2 = max(max_s2, u * u + v * v)
            max_r = max(max_r, abs(r))
        k += 1
    return {"max_distance_m": math.sqrt(max_d2), "max_speed_mps": math.sqrt(max_s2),
            "max_yaw_rate_dps": math.degrees(max_r), "duration_s": (k if k_end is None else k_end) / rate,
            "stopped": pilot.state.stop_reason, "stop_text": pilot.state.stop_text,
            "segments": [res.row() for res in pilot.state.results]}


def dry_run(cfg: Config, plan: list[Segment]) -> dict[str, Any]:
    """The plan, its length, and the simulated excursion: worst case and with the limits."""
    worst = simulate_plan(cfg, plan, limits=False)
    limited = simulate_plan(cfg, plan, limits=True)
    m = cfg.model
    return {
        "dry_run": True, "plan": [s.row() for s in plan], "duration_s": plan_length_s(plan),
        "excursion": {k: worst[k] for k in ("max_distance_m", "max_speed_mps", "max_yaw_rate_dps")},
        "with_limits": limited,
        "limits": {"max_speed_mps": cfg.calibrate.max_speed_mps, "max_yaw_rate_dps": cfg.calibrate.max_yaw_rate_dps,
                   "radius_m": cfg.calibrate.radius_m},
        "simulated_on": {"model": {k: getattr(m, k) for k in ("m11", "m22", "m33", "Xu", "Yv", "Nr", "Xuu", "Yvv",
                                                               "Nrr")},
                         "actuation": cfg.actuation.map},
    }


def format_dry_run(d: dict[str, Any]) -> str:
    flown = {r["index"]: r for r in d["with_limits"]["segments"]}
    lines = [f"{'#':>3}  {'axis':<5}  {'kind':<6}  {'stick (x, y, r)':<18}  {'hold [s]':>8}  simulated"]
    for row in d["plan"]:
        st = "(" + ", ".join(str(v) for v in row["stick"]) + ")"
        r = flown.get(row["index"])
        sim = "not reached" if r is None else f"{r['flown_s']:.2f} s" + ("" if r["end"] == "time" else f" {r['end']}")
        lines.append(f"{row['index'] + 1:>3}  {row['axis']:<5}  {row['kind']:<6}  {st:<18}  "
                     f"{row['duration_s']:>8.2f}  {sim}")
    e, w, lim = d["excursion"], d["with_limits"], d["limits"]
    m = d["simulated_on"]["model"]
    lines += [
        f"plan: {len(d['plan'])} segments, {d['duration_s']:.1f} s",
        f"simulated on the model (m11 {m['m11']:g} kg, Xuu {m['Xuu']:g} kg/m, Nrr {m['Nrr']:g} kg m^2) and the "
        f"{d['simulated_on']['actuation']} actuation map:",
        f"  worst case (every segment held its full time, then {COAST_S:g} s coasting): "
        f"{e['max_distance_m']:.2f} m from the start, top speed "
        f"{e['max_speed_mps']:.2f} m/s, yaw rate {e['max_yaw_rate_dps']:.1f} deg/s",
        f"  with the limits ({lim['max_speed_mps']:g} m/s, {lim['max_yaw_rate_dps']:g} deg/s, radius "
        f"{lim['radius_m']:g} m): {w['max_distance_m']:.2f} m, {w['max_speed_mps']:.2f} m/s, "
        f"{w['max_yaw_rate_dps']:.1f} deg/s over {w['duration_s']:.1f} s"
        + ("" if w["stopped"] == "completed" else f"; STOPS EARLY: {w['stop_text']}"),
        "dry run: nothing was sent",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- flying
def missing_data(plan: list[Segment], results: list[SegmentResult], axes: tuple[str, ...]) -> dict[str, str]:
    """Per configured axis that cannot be identified: what is missing (identification needs
    ``MIN_SEGMENTS`` excitations and, in all, identify's ``MIN_ACTIVE_S`` of force per axis)."""
    from auvftc.tools.identify import MIN_ACTIVE_S

    by_index = {s.index: s for s in plan}
    out = {}
    for axis in axes:
        flown = [r for r in results if by_index[r.index].axis == axis and by_index[r.index].limited]
        total = sum(r.flown_s for r in flown)
        if len(flown) < MIN_SEGMENTS or total < MIN_ACTIVE_S - 1e-9:
            out[axis] = (f"{len(flown)} excitation segment{'s' * (len(flown) != 1)} flown for {total:.2f} s; "
                         f"identification needs {MIN_SEGMENTS} or more and {MIN_ACTIVE_S:g} s in all")
    return out


async def fly(cfg: Config, plan: list[Segment], lockstep: bool) -> tuple[dict[str, Any], ManoeuvrePilot]:
    """Fly the plan through the service; returns the service's stats and the pilot."""
    from auvftc.service.app import Service

    holder: dict[str, Any] = {}

    def event(text: str, level: str, statustext: bool) -> None:
        holder["service"].event(text, level, statustext=statustext)

    pilot = ManoeuvrePilot(cfg, plan, on_event=event, on_finish=lambda: holder["service"].stop())
    service = Service(cfg, lockstep=lockstep, duration_s=None, pilot=pilot, run_name="calibrate")
    holder["service"] = service
    stats = await service.run()
    pilot.interrupted()
    return stats, pilot


def hold_reason(log: str) -> str | None:
    """The failsafe conditions of the service's last hold transition, from the log's ``/failsafe``
    topic (what ended a plan on a hold: the plan stops at its first hold)."""
    from auvftc.tools.logs.logread import LogError, scan

    try:
        items = scan(log, topics={"/failsafe"}).payloads("/failsafe")
    except LogError:
        return None
    holds = [d.get("reason") for _, d in items if d.get("to") in ("hold", "stopped")]
    return holds[-1] if holds else None


def _identify(log: str, cfg: Config, mass_kg: float | None, out: Path) -> dict[str, Any]:
    from auvftc.tools.identify import identify_logs, write_model

    result = identify_logs([log], cfg, mass_kg)
    write_model(result, out)
    return result


def format_identify(result: dict[str, Any]) -> list[str]:
    """The identification summary: parameters with their uncertainty, fit quality, warnings."""
    from auvftc.tools.identify import header_lines

    return [f"  {line}" for line in header_lines(result)]


def check_out(out: str | None) -> Path:
    if not out:
        raise CommandError("--out FILE is required (where the identified model goes), or use --dry-run")
    p = Path(out)
    if p.is_dir():
        raise CommandError(f"--out {out}: is a directory")
    if not p.parent.is_dir():
        raise CommandError(f"--out {out}: directory {p.parent} does not exist")
    return p


def resolve(args: argparse.Namespace) -> Config:
    """The config with --log-dir / --connection applied (as ``auvftc run`` does, incl. its lockstep check)."""
    from auvftc.commands import run

    return run.resolve(argparse.Namespace(**{**vars(args), "duration": None}))


# --------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="FILE", help="where to write the identified model (YAML; merge it with "
                                                  "--model FILE into run/simulate)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan and its simulated excursion on the config's model; send nothing")
    p.add_argument("--lockstep", action="store_true", help="tick on the vehicle's SYSTEM_TIME (SITL lockstep plant)")
    p.add_argument("--connection", metavar="URL", help="override link.connection")
    p.add_argument("--log-dir", metavar="DIR", help="override recorder.directory")
    p.add_argument("--mass", type=float, metavar="KG", help="override calibrate.mass_kg (m11, fixes the force scale)")


def main(args: argparse.Namespace) -> int:
    cfg = resolve(args)
    if args.mass is not None and not (math.isfinite(args.mass) and args.mass > 0):
        raise CommandError(f"--mass: expected a number > 0, got {args.mass:g}")
    plan = build_plan(cfg.calibrate)
    if args.dry_run:
        d = dry_run(cfg, plan)
        print(json.dumps(d) if args.json else format_dry_run(d), flush=True)
        return 0
    out = check_out(args.out)
    lc = cfg.link
    print(f"auvftc calibrate: {len(plan)} segments, {plan_length_s(plan):g} s of manoeuvres, radius "
          f"{cfg.calibrate.radius_m:g} m; " + ("the service arms and selects MANUAL" if lc.arm_on_start
                                              and lc.set_manual_on_start else
                                              "waiting for the operator to arm in MANUAL")
          + "; Ctrl-C (SIGINT) or SIGUSR1 stops", file=sys.stderr, flush=True)
    stats, pilot = asyncio.run(fly(cfg, plan, args.lockstep))
    st = pilot.state
    log = stats.get("log")
    if st.stop_reason == "failsafe" and log and st.stop_t is not None:
        why = hold_reason(log)
        if why:
            st.stop_text = f"calibrate: stopped: the service held neutral ({why}); the plan ended there"
    summary: dict[str, Any] = {
        "completed": st.stop_reason == "completed", "stop_reason": st.stop_reason or "not_started",
        "stop_text": st.stop_text, "segments_planned": len(plan), "segments": [r.row() for r in st.results],
        "max_distance_m": pilot.max_distance_m, "log": log, "model": None, "identify": None, "missing": {},
        "service": {k: stats.get(k) for k in ("ticks", "missed_deadlines", "failsafe_transitions", "pose")},
    }
    lines = [f"auvftc calibrate: {len(st.results)} of {len(plan)} segments flown"
             + ("" if st.stop_reason == "completed"
                else f"; {st.stop_text.removeprefix('calibrate: ') or 'the plan never started'}"),
             f"  log {log}"]
    early = [r for r in st.results if r.end in ("speed", "yaw_rate")]
    if early:
        lines.append("  ended early on the limits: " + ", ".join(f"#{r.index + 1} {r.end} after {r.flown_s:.2f} s"
                                                                  for r in early))
    missing = missing_data(plan, st.results, cfg.calibrate.axes)
    summary["missing"] = missing
    ok = summary["completed"]
    if log is None:
        lines.append("  no log was written: nothing to identify")
        ok = False
    elif len(missing) == len(cfg.calibrate.axes):
        lines.append("  not enough data to identify: " + "; ".join(f"{a}: {t}" for a, t in missing.items()))
        ok = False
    else:
        for axis, text in missing.items():
            lines.append(f"  warning: {axis} not identifiable: {text}")
        try:
            result = _identify(log, cfg, args.mass, out)
        except CommandError as exc:
            lines.append(f"  identification failed: {exc}")
            summary["identify_error"] = str(exc)
            ok = False
        else:
            summary["identify"] = result
            summary["model"] = str(out)
            lines += format_identify(result)
            lines.append(f"  model {out}")
        ok = ok and not missing
    if args.json:
        print(json.dumps(summary, default=_json_default), flush=True)
    else:
        print("\n".join(lines), flush=True)
    return 0 if ok else 1


def _json_default(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)
