"""The pilot that flies the calibration plan in place of the TrackingPilot (``auvftc calibrate``).

Limits (:class:`ManoeuvrePilot`): a step or zig-zag side ends early (the plan goes on with the next
segment) when the horizontal speed or the yaw rate estimated from successive poses (least-squares
slopes over the last ``SPEED_WINDOW_S`` / ``YAW_WINDOW_S``, ``estimators``) passes ``max_speed_mps`` /
``max_yaw_rate_dps`` (on the segment's own axis only while its stick drives that velocity further);
farther than ``radius_m`` from the start pose the stick goes neutral and the whole plan stops. Any
hold (a failsafe, an operator stop) or relocation after the plan started ends the plan.

Heave (4-DOF: the pose's depth z, eta = (x, y, psi, z), its rate estimated likewise): a step or
zig-zag side ends (``end`` depth) when the depth where the vehicle would stop, braking at full
opposite z stick from now, passes the band's edge it drives toward (``max_depth_m`` down,
``min_depth_m`` up; :meth:`ManoeuvrePilot.stop_depth`: the model's mz and buoyancy, the
thrusters' full heave force, the estimate's lag), and so do a dive (toward the band's middle:
down, or up when it starts below it) and the ascent (at ``min_depth_m``); then it brakes (full
opposite z stick until the vertical speed is below ``BRAKE_STOP_MPS`` or reverses, at most
``BRAKE_MAX_S``) before the next segment. Any heave segment, rests and the drift too, ends when
the depth is outside the band and its stick's heave force with the buoyancy (the model's) does
not push it back (a step in the dead band of a buoyant vehicle that drifts up out of it). A heave
segment without a depth in the pose stops the plan. Vertical speed above ``max_speed_mps`` ends a
heave step like the horizontal speed ends the others.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvftc.schema import Config
from auvftc.service.calibration.estimators import SPEED_WINDOW_S, RateEstimator
from auvftc.service.calibration.plan import AXES, Z_NEUTRAL, Segment, plan_length_s
from auvftc.service.core.frames import wrap
from auvftc.service.core.interfaces import Pilot
from auvftc.service.core.thrusters import actuator
from auvftc.service.core.tracking import TickOutput

BRAKE_STOP_MPS = 0.05  # a brake ends once the vertical speed is below this [m/s] ...
BRAKE_MAX_S = 3.0  # ... or after this long [s]


@dataclass
class SegmentResult:
    """How one segment was flown: start (plan time), how long, why it ended."""

    index: int
    t_start_s: float
    flown_s: float = 0.0
    end: str = ""  # time | speed | yaw_rate | radius | depth | no_depth | failsafe | interrupted
    peak_speed_mps: float = 0.0
    peak_yaw_rate_dps: float = 0.0
    heave: bool = False  # a heave segment: its depth range and brake too
    depth_m: tuple[float, float] | None = None  # (shallowest, deepest) flown
    brake_s: float = 0.0  # braking after a depth end

    def row(self) -> dict[str, Any]:
        row = {"index": self.index, "t_start_s": round(self.t_start_s, 6), "flown_s": round(self.flown_s, 6),
               "end": self.end, "peak_speed_mps": round(self.peak_speed_mps, 4),
               "peak_yaw_rate_dps": round(self.peak_yaw_rate_dps, 3)}
        if self.heave:
            row["depth_m"] = None if self.depth_m is None else [round(v, 4) for v in self.depth_m]
            row["brake_s"] = round(self.brake_s, 6)
        return row


@dataclass
class PilotState:
    stop_reason: str | None = None  # completed | radius | failsafe (None while flying or never started)
    stop_text: str = ""
    stop_t: float | None = None  # pilot time of the stop [s]
    results: list[SegmentResult] = field(default_factory=list)


class ManoeuvrePilot(Pilot):
    """Flies a plan in place of the service's TrackingPilot (the same
    :class:`~auvftc.service.core.interfaces.Pilot`): ``tick(t, eta, hold) -> TickOutput``.

    Pure: no I/O, time from the caller. ``on_event(text, level, statustext)`` reports segment
    starts, early ends and the stop; ``on_finish()`` is called once when the plan is over (the
    service then stops: neutral, log finished). ``limits=False`` flies every segment its full
    time with no radius stop (the dry run's worst case). It follows no reference and has no
    observer, delay line or velocity source: no offset, and late fixes and a setpoint delay do
    not apply.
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
        self.dof = cfg.dof
        self.actuator = actuator(cfg.actuation, cfg.dof)
        self.neutral: tuple[int, ...] = (0, 0, 0) if cfg.dof == 3 else (0, 0, 0, Z_NEUTRAL)
        self.depth_band = (c.min_depth_m, c.max_depth_m)
        if cfg.dof == 4:  # what a brake at full opposite z stick can do (the model, the map)
            self._heave = (float(cfg.model.mz), float(cfg.model.buoyancy_n), float(self.actuator.full[3]))
        self.lookahead_s = 0.5 * SPEED_WINDOW_S + 1.0 / cfg.controller.rate_hz  # the rate estimate's lag
        self._brake: tuple[tuple[int, ...], float, float] | None = None  # (stick, start, direction) braking
        self._z: float | None = None  # the newest depth
        self._dive_up = False  # the current dive goes up (it began below the band's middle)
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
        self.depth_range: tuple[float, float] | None = None  # (shallowest, deepest) since the start
        self._tau: dict[tuple[int, ...], np.ndarray] = {}  # wrench per stick (read-only arrays)
        self.offset = np.zeros(3)  # no reference for relocations to move
        self.velocity_ticks: Counter[str] = Counter()  # (no velocity source)
        self.holds_heading = False  # every hold neutral: the manoeuvres fly on measured poses only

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
        self.state.results.append(SegmentResult(s.index, t - self.t0, heave=s.axis == "heave"))
        if s.kind == "dive":
            self._dive_up = self._z is not None and self._z > 0.5 * sum(self.depth_band)
        self._event(f"calibrate: segment {s.index + 1}/{len(self.plan)}: {s.axis} {s.kind} "
                    f"{s.level:+.2f} stick {s.stick} up to {s.duration_s:g} s")

    def _end_segment(self, t: float, reason: str) -> None:
        res = self.state.results[-1]
        res.flown_s, res.end = t - self._seg_t0, reason
        if reason in ("speed", "yaw_rate"):
            s = self.plan[self.i]
            what = (f"speed {res.peak_speed_mps:.2f} m/s > {self.max_speed:g} m/s" if reason == "speed"
                    else f"yaw rate {res.peak_yaw_rate_dps:.1f} deg/s > {math.degrees(self.max_rate):g} deg/s")
            if s.axis == "heave" and reason == "speed":
                what = f"vertical speed > {self.max_speed:g} m/s"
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
    def relocate(self, step: Any, shift: bool) -> None:
        """The pose gate accepted a relocation: the logged manoeuvre would mix two frames; stop."""
        if not self.finished:
            self._finish(self._last_t, "relocated", f"calibrate: stopped, the position relocated by "
                         f"{step[0]:+.2f}, {step[1]:+.2f} m (pose gate)")

    def late_fix(self, taken: float, value: tuple[float, ...], yaw: bool = False) -> None:
        """Not used: the rates are estimated from the poses in the order the ticks see them."""

    def set_setpoint_delay(self, seconds: float) -> None:
        """Not used: the manoeuvres are open loop."""

    def delay_stats(self) -> None:
        """No delay line."""
        return None

    def current_stats(self) -> None:
        """No current estimate."""
        return None

    def reference_path(self, t: float, before_s: float, after_s: float, step_s: float) -> list[tuple[float, float]]:
        """No path: the manoeuvres are open loop."""
        return []

    def tick(self, t: float, eta: Sequence[float], hold: bool = False, *, coast: bool = False,
             coast_yaw: bool = False, measured: bool = True, taken: tuple[float, float] | None = None,
             velocity: tuple[float, float, float] | None = None, heading: bool = False) -> TickOutput:
        """One control period at time t [s] with the measured eta = [x, y, psi] (4-DOF: [x, y, psi,
        z], z the depth). ``coast`` (the step has no fresh fix it trusts) is a hold here: an
        identification manoeuvre flies only on measured poses. ``coast_yaw``, ``measured``,
        ``taken``, ``velocity`` and ``heading`` do not apply (the velocity is estimated from the poses
        themselves; every hold is neutral)."""
        hold = hold or coast
        eta = np.array(eta, dtype=float)
        z = float(eta[3]) if len(eta) > 3 else None
        finite = bool(np.isfinite(eta).all())
        eta = eta[:3]
        self._last_t = t
        if not self.started and finite and not hold:
            self._start(t, eta)
        stick = self.neutral
        u = v = r = w = 0.0
        if finite and self.started:
            self.est.add(t - self.t0, float(eta[0]), float(eta[1]), float(eta[2]), z)
            vn, ve = self.est.ned_velocity()
            r = self.est.yaw_rate()
            w = self.est.heave_rate() if z is not None else 0.0
            c, s = math.cos(eta[2]), math.sin(eta[2])
            u, v = c * vn + s * ve, -s * vn + c * ve
            if not self.finished:
                if hold:
                    self._finish(t, "failsafe", "calibrate: stopped: the service held neutral (failsafe or "
                                                "operator stop); the plan ends here")
                else:
                    self._advance(t, eta, (u, v, r, w), z)
            seg = self.current
            if seg is not None and not hold:
                stick = self._stick(seg) if self._brake is None else self._brake[0]
        tau = self._tau.get(stick)
        if tau is None:
            tau = self._tau[stick] = self.actuator.wrench(stick)[:3]  # (the recorded wrench: x, y, yaw)
            tau.setflags(write=False)
        return self._output(t, eta, stick, tau, (u, v, r), hold, finite)

    def _advance(self, t: float, eta: np.ndarray, nu: tuple[float, float, float, float], z: float | None) -> None:
        dist = math.hypot(eta[0] - self.origin[0], eta[1] - self.origin[1])
        self.max_distance_m = max(self.max_distance_m, dist)
        speed, rate = math.hypot(nu[0], nu[1]), abs(nu[2])
        res = self.state.results[-1]
        res.peak_speed_mps = max(res.peak_speed_mps, speed, abs(nu[3]) if res.heave else 0.0)
        res.peak_yaw_rate_dps = max(res.peak_yaw_rate_dps, math.degrees(rate))
        self._z = z
        if z is not None:
            lo, hi = self.depth_range or (z, z)
            self.depth_range = (min(lo, z), max(hi, z))
            if res.heave:
                lo, hi = res.depth_m or (z, z)
                res.depth_m = (min(lo, z), max(hi, z))
        if self.limits and dist > self.radius:
            s = self.plan[self.i]
            self._finish(t, "radius", f"calibrate: stopped: {dist:.2f} m from the start, beyond radius_m "
                                      f"{self.radius:g} m (segment {s.index + 1}, {s.axis} {s.kind} "
                                      f"{s.level:+.2f}); neutral")
            return
        while not self.finished:
            if self._brake is not None:
                if not self._braked(t, nu[3]):
                    return
                res.brake_s, self._brake = t - self._brake[1], None
                self._next(t)
                continue
            seg = self.plan[self.i]
            reason = None
            if seg.axis == "heave" and z is None:
                self._finish(t, "no_depth", f"calibrate: stopped: no depth in the pose for segment {seg.index + 1} "
                                            "(heave needs dof 4 and a depth measurement); neutral")
                return
            if t - self._seg_t0 >= seg.duration_s - self.eps:
                reason = "time"
            elif seg.axis == "heave" and t > self._seg_t0:
                reason = self._depth_limit(seg, z, nu[3])
            if reason is None and self.limits and seg.limited and t > self._seg_t0:
                reason = self._over_limit(seg, nu, speed, rate)
            if reason is None:
                return
            self._end_segment(t, reason)
            res = self.state.results[-1]
            if reason == "depth" and seg.limited and abs(nu[3]) > BRAKE_STOP_MPS:
                up = nu[3] > 0  # moving down: brake up (z stick 1000), and the reverse
                self._brake = (self.neutral[:3] + (2 * Z_NEUTRAL if up else 0,), t, 1.0 if up else -1.0)
                continue
            self._next(t)

    def _next(self, t: float) -> None:
        self.i += 1
        if self.i >= len(self.plan):
            self._finish(t, "completed", f"calibrate: plan complete ({len(self.plan)} segments)")
            return
        self._begin(t)

    def _braked(self, t: float, w: float) -> bool:
        """The brake's end: slow enough, reversed, or long enough."""
        _, t0, direction = self._brake
        return direction * w < BRAKE_STOP_MPS or t - t0 >= BRAKE_MAX_S - self.eps

    def stop_depth(self, z: float, w: float) -> float:
        """Where the vehicle at depth z moving at w [m/s, down] stops when it brakes at full opposite
        z stick now: the estimate's lag, then at most mz w^2 / (2 F) with F the full heave force,
        helped (moving down) or opposed (up) by the buoyancy (drag helps: not counted); +-inf when
        F cannot stop it."""
        mz, b, full = self._heave
        z_now = z + w * self.lookahead_s
        force = full + b if w > 0 else full - b
        if w == 0.0:
            return z_now
        if force <= 0.0:
            return math.copysign(math.inf, w)
        return z_now + math.copysign(mz * w * w / (2.0 * force), w)

    def _stick(self, seg: Segment) -> tuple[int, ...]:
        """The segment's stick (a dive that began below the band's middle: up)."""
        if seg.kind == "dive" and self._dive_up:
            return (*seg.stick[:3], 2 * Z_NEUTRAL - seg.stick[3])
        return seg.stick

    def _depth_limit(self, seg: Segment, z: float, w: float) -> str | None:
        """A heave segment's depth end (module docstring)."""
        lo, hi = self.depth_band
        push = self.actuator.wrench(self._stick(seg))[3] - self._heave[1]  # heave force + buoyancy (down +)
        if (z < lo and push <= 0.0) or (z > hi and push >= 0.0):
            return "depth"
        if seg.kind in ("rest", "drift"):
            return None
        stop = self.stop_depth(z, w)
        if seg.kind == "dive":
            mid = 0.5 * (lo + hi)
            return "depth" if (stop <= mid if self._dive_up else stop >= mid) else None
        if seg.kind == "ascend":
            return "depth" if stop <= lo else None
        if seg.level > 0:  # up
            return "depth" if stop <= lo else None
        return "depth" if seg.level < 0 and stop >= hi else None

    def _over_limit(self, seg: Segment, nu: tuple[float, float, float, float], speed: float,
                    rate: float) -> str | None:
        """Which limit ends ``seg`` now: its own axis's only while the stick drives that velocity
        further (a zig-zag side that is still braking the previous side's motion goes on); the
        other limit always. Heave: its vertical speed (down positive; + level = up) while driving,
        the horizontal speed and yaw rate always."""
        k = AXES.index(seg.axis)
        if k == 3:
            driving = -seg.level * nu[3] > 0
            return ("speed" if (abs(nu[3]) > self.max_speed and driving) or speed > self.max_speed
                    else "yaw_rate" if rate > self.max_rate else None)
        driving = seg.level * nu[k] > 0
        if k < 2:
            return "speed" if speed > self.max_speed and driving else "yaw_rate" if rate > self.max_rate else None
        return "yaw_rate" if rate > self.max_rate and driving else "speed" if speed > self.max_speed else None

    def _output(self, t: float, eta: np.ndarray, stick: tuple[int, ...], tau: np.ndarray,
                nu: tuple[float, float, float], hold: bool, finite: bool) -> TickOutput:
        zero = np.zeros(3)
        e = eta - self.origin
        e[2] = wrap(float(e[2])) if finite else e[2]
        return TickOutput(
            t=t, eta=eta, eta_d=self.origin.copy(), eta_d_dot=zero, e=e, eta_hat=eta.copy(),
            nu_hat=np.array(nu), alpha1=zero, x2c=zero, x2c_dot=zero, xi1=zero, xi2=zero, z1=e.copy(),
            z2=zero, tau_cmd=tau, tau=tau, saturated=False, theta_norm=0.0, hold=hold, finite=finite,
            controller="calibrate", stick=np.array(stick, dtype=float))
