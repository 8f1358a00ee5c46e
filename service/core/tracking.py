"""One control tick, pure: measured pose -> observer/controller -> saturation -> TickOutput.

The same object runs inside `auvftc simulate` (with the plant in process) and inside the
service's asyncio loop (with MAVLink around it), so both produce identical control for
identical inputs. Failsafe *decisions* are the caller's; here ``hold=True`` means: neutral
output, no NN adaptation, no integrator growth, and the observer (6) dead-reckons through the
hold with the neutral wrench actually applied (``measured=True``: corrected by the pose as
usual), so that the resume starts from the propagated nu_hat, not from nu_hat = 0.
The resume after a hold rejoins the mission (:meth:`TrackingPilot._start_rejoin`): the reference
the controller tracks starts at the pose the vehicle resumed at and converges to the mission's
on a smooth (quintic) ramp no faster than ``failsafe.rejoin_speed_mps`` / ``rejoin_rate_dps``
on top of the mission's own motion, but over ``rejoin_max_s`` at most (faster from farther off),
so the error the hold left is not attacked at full saturation (through the hydrodynamic coupling
that knocks the heading), and with no NN adaptation while it runs; the record (``eta_d``,
``e``) stays the mission's.
``coast=True`` (no fix to trust: the pose gate rejects them, or a position dropout): the
controller runs on the observer's prediction (eta = eta_hat, with the measured yaw if
``coast_yaw``; no NN adaptation). :meth:`TrackingPilot.relocate`
re-anchors after a relocation the pose gate accepted. A non-finite value anywhere in the
computation yields neutral output and leaves the state untouched. With ``taken`` (the instants
the measurement describes) and ``observer.delay_compensation``, a late sample corrects the observer
at its own time and the law acts on the pose predicted to when the setpoint takes effect
(:mod:`delay`). ``velocity`` (the vehicle's own report, NED vn, ve and the yaw rate) replaces or
blends into nu_hat before the law (``observer.velocity_source``; :meth:`TrackingPilot._use_velocity`).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

import numpy as np

from auvftc.service.core.baselines import PIDController
from auvftc.service.core.controller import DSCController, PaperController, nominal_model
from auvftc.service.core.delay import PoseDelayLine, model_predictor
from auvftc.service.core.frames import ZERO3, Vec3, wrap_float
from auvftc.service.core.hold import HeadingHold
from auvftc.service.core.interfaces import Controller, LawSections, Pilot, PilotSections
from auvftc.service.core.record import TickBrief, TickOutput
from auvftc.service.core.thrusters import actuator
from auvftc.service.core.trajectory import Reference, make_reference

# the controller registry: ``controller.kind`` (schema.py's Literal, checked against it by a test),
# the --controller choices, campaign suites and the tests read it; the first is the default
CONTROLLERS: dict[str, Callable[[LawSections], Controller]] = {
    "paper": PaperController, "dsc": DSCController, "pid": PIDController}
KINDS: tuple[str, ...] = tuple(CONTROLLERS)
NEUTRAL_STICK = {3: (0.0, 0.0, 0.0), 4: (0.0, 0.0, 0.0, 500.0)}  # MANUAL_CONTROL x, y, r (, z: 500 neutral)
RAMP_PEAK = 1.875  # the largest slope of the quintic ramp 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]


def make_controller(cfg: LawSections, kind: str | None = None) -> Controller:
    return CONTROLLERS[kind or cfg.controller.kind](cfg)


class TrackingPilot(Pilot):
    """Owns the reference, the controller (with its observer) and the saturation: the tracking
    :class:`~auvftc.service.core.interfaces.Pilot`."""

    def __init__(self, cfg: PilotSections, kind: str | None = None, *, stick: bool = False, record: bool = True):
        """``stick``: the actuator is a MANUAL_CONTROL stick turned into force by the
        ``actuation`` map (integer -1000..1000); each tick solves for the stick and the observer
        and anti-windup see the wrench that stick really produces, not the request. ``record``
        False: each tick returns a :class:`TickBrief` (the offline loop without a log), not the
        full :class:`TickOutput`."""
        self.cfg = cfg
        self.record = record
        self.ctrl = make_controller(cfg, kind)
        self.dt = 1.0 / cfg.controller.rate_hz
        self.dof = cfg.dof
        act = cfg.actuation
        limits = act.limits if cfg.dof == 3 else (*act.limits, act.limit_z)
        self.limits = np.array(limits) if act.saturation else None
        self.actuator = actuator(act, cfg.dof) if stick else None
        self._limits = None if self.limits is None else [float(v) for v in self.limits]
        self._tolerance = None if self.actuator is None else (0.01 * self.actuator.full).tolist()
        self.reference: Reference | None = None
        self.t0: float | None = None
        self.offset = np.zeros(3)  # added to the reference by relocations (the mission frame moved)
        self._shifted = False  # offset's x or y is nonzero
        self._held = False
        self._sent: Vec3 = ZERO3  # the wrench the last tracking tick sent (X, Y, N)
        fs = cfg.failsafe
        self._rejoin_limits = (fs.rejoin_speed_mps, math.radians(fs.rejoin_rate_dps))
        self._rejoin_max_m = fs.rejoin_max_m
        self._rejoin_max_s = fs.rejoin_max_s
        self._rejoin: tuple[float, np.ndarray, np.ndarray] | None = None  # (start, durations, offsets) per axis
        self._rejoin_end = 0.0  # when the longest of its axes ends
        obs = cfg.observer
        self._vsource, self._vblend = obs.velocity_source, obs.velocity_blend
        self._vused = "observer"  # this tick's
        self.velocity_ticks: Counter[str] = Counter()  # tracking ticks per velocity used (vehicle/blend configured)
        self._nominal = obs.model == "nominal"
        self._dated = obs.delay_compensation  # samples have their own instants (else: taken as fresh)
        self.delay = PoseDelayLine(self.dt, obs.history_s, self._lead_ticks(obs.setpoint_delay_s or 0.0),
                               model=self._nominal) if obs.delay_compensation or self._nominal else None
        self.predict = model_predictor(nominal_model(cfg), self.ctrl.observer.gains, cfg.controller.substeps,
                                       cfg.failsafe.max_speed_mps, current=self.ctrl.predict_drift)
        self.heading_hold = HeadingHold(nominal_model(cfg), fs.hold_heading_wn)
        self.holds_heading = True

    def _lead_ticks(self, seconds: float) -> int:
        return max(0, round(seconds / self.dt))

    def set_setpoint_delay(self, seconds: float) -> None:
        """The measured delay from a setpoint sent to its effect (``observer.setpoint_delay_s`` null)."""
        if self.delay is not None:
            self.delay.set_lead(self._lead_ticks(seconds))

    @property
    def started(self) -> bool:
        return self.reference is not None

    def start(self, t: float, eta: np.ndarray) -> None:
        """Anchor the reference (relative trajectories start at eta) and initialise states; with
        ``controller.start_ramp`` the reference starts at eta and joins the mission on the rejoin
        ramp (:meth:`_start_rejoin`), learning paused while it runs."""
        self.t0 = t
        self.offset = np.zeros(3)
        self._shifted = False
        self._rejoin = None
        self.reference = make_reference(self.cfg.trajectory, eta, self.dof)
        if self.cfg.controller.start_ramp:  # a far start joins the mission as a resume does
            self._start_rejoin(t, np.asarray(eta, dtype=float))
        self.ctrl.start(np.asarray(eta, dtype=float), self._reference(t))
        if self.delay is not None:
            self.delay.reset()

    def relocate(self, step: np.ndarray, shift: bool) -> None:
        """The pose gate accepted a relocation by ``step`` = [dx, dy, dpsi] (the fixes against the
        prediction): the observer's pose moves by it (nu_hat, filter, compensation and weights
        kept; what dead reckoning got wrong meanwhile the observer corrects as usual; the current
        estimate's own observer restarts on the new pose, its estimate kept: left in the old frame its
        innovation would be the jump, learnt as a current). ``shift``:
        the reference moves by the same step in x, y, so the tracking error is continuous (a
        relative mission frame: no transient); otherwise the frame is absolute and the
        controller steers to the reference from the new pose. The heading is never shifted: the
        thrust directions depend on it."""
        obs = self.ctrl.observer
        step = np.asarray(step, dtype=float)
        obs.eta_hat = obs.eta_hat + step  # eta_hat's yaw stays continuous
        if shift:
            self.offset = self.offset + np.array([step[0], step[1], 0.0])
            self._shifted = bool(self.offset[0] or self.offset[1])
        if self.delay is not None:  # the stored states are in the old frame; the last wrench is still in effect
            self.delay.reset(self.delay.ticks[-1].tau if self.delay.ticks else ZERO3)
        if self.ctrl.current is not None:  # its own observer is in the old frame too: restarted, V_hat kept
            self.ctrl.current.restart()

    def delay_stats(self) -> dict[str, float | int] | None:
        """What the delay line did: the lead [ms], the late samples that replayed the observer
        and the ticks replayed, the samples older than its history (None: no delay line)."""
        line = self.delay
        if line is None:
            return None
        return {"lead_ms": round(line.lead * self.dt * 1e3, 3), "replays": line.replays,
                "ticks_replayed": line.replayed, "too_old": line.too_old}

    def current_stats(self) -> dict[str, int] | None:
        """What the current estimate did: the fixes it took for a pose fault and did not learn from
        (``controller.current.jump_gate``); None: no estimate."""
        cur = self.ctrl.current
        return None if cur is None else {"jumps_not_learnt": cur.jumps}

    def late_fix(self, taken: float, value: tuple[float, ...], yaw: bool = False) -> None:
        """An out-of-order sample taken at ``taken`` [s], a position (x, y) or a yaw (psi,): the
        next tracking tick replays the observer from its own instant (:meth:`delay.PoseDelayLine.late`;
        without delay compensation, or before the start, it is not used)."""
        if self.delay is not None and self._dated and self.started:
            self.delay.late(taken, value, yaw)

    def reference_path(self, t: float, before_s: float, after_s: float, step_s: float) -> list[tuple[float, float]]:
        """The mission's path (x_d, y_d), moved by relocations, from ``t - before_s`` (not before
        the start) to ``t + after_s`` every ``step_s`` [s]; empty before the start. For display
        (``/reference_path``): the reference the controller tracks is unchanged."""
        if self.reference is None or self.t0 is None:
            return []
        t_rel = t - self.t0
        n0 = -min(round(before_s / step_s), int(t_rel // step_s))
        ts = [t_rel + k * step_s for k in range(n0, round(after_s / step_s) + 1)]
        dx, dy = float(self.offset[0]), float(self.offset[1])
        return [(x + dx, y + dy) for x, y in self.reference.positions(ts)]

    def _reference(self, t: float, rejoin: bool = True):
        """The reference at t: the mission's (moved by relocations), and with ``rejoin`` the
        rejoin ramp after a resume added."""
        ref = self.reference.sample(t - self.t0)
        if self._shifted:
            off = self.offset if self.dof == 3 else np.append(self.offset, 0.0)  # (no relocation moves the depth)
            ref = ref._replace(eta=ref.eta + off)
        if rejoin and self._rejoin is not None:
            t0, duration, off = self._rejoin  # per axis; an axis not ramped has offset 0 (and duration 1)
            s = np.clip((t - t0) / duration, 0.0, 1.0)
            g = 1.0 - s**3 * (10.0 - 15.0 * s + 6.0 * s * s)  # 1 -> 0, zero slope and curvature at both ends
            gd = -30.0 * s * s * (1.0 - s) ** 2 / duration
            gdd = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (duration * duration)
            ref = ref._replace(eta=ref.eta + g * off, eta_dot=ref.eta_dot + gd * off, eta_ddot=ref.eta_ddot + gdd * off)
        return ref

    def _start_rejoin(self, t: float, eta: np.ndarray) -> None:
        """Resuming at ``eta`` after a hold: the reference starts there and ramps to the mission's,
        the position over the time that keeps its extra speed within ``rejoin_speed_mps`` (the
        ramp's largest slope is RAMP_PEAK x offset / duration), the heading within
        ``rejoin_rate_dps``, each over ``rejoin_max_s`` at most (faster from farther off); an axis
        whose limit is 0 is not ramped, and a vehicle farther than ``rejoin_max_m`` from the
        mission resumes on it at once."""
        self._rejoin = None
        if not all(map(math.isfinite, eta.tolist())):
            return
        ref = self._reference(t, rejoin=False)
        e = eta - ref.eta
        e[2] = wrap_float(float(e[2]))
        dist = math.hypot(e[0], e[1])
        if dist > self._rejoin_max_m:
            return
        off, duration = np.zeros(self.dof), np.ones(self.dof)
        axes_ = ((slice(0, 2), dist, self._rejoin_limits[0]), (slice(2, 3), abs(e[2]), self._rejoin_limits[1]))
        if self.dof == 4:  # the depth at the position's speed limit
            axes_ += ((slice(3, 4), abs(e[3]), self._rejoin_limits[0]),)
        for axes, size, limit in axes_:
            if limit > 0 and size > 0:
                off[axes], duration[axes] = e[axes], min(RAMP_PEAK * size / limit, self._rejoin_max_s)
        if off.any():
            self._rejoin = (t, duration, off)
            self._rejoin_end = t + duration.max()

    def _use_velocity(self, psi: float, velocity: tuple[float, float, float] | None) -> None:
        """``observer.velocity_source``: vehicle = nu_hat := the report (NED vn, ve rotated by psi
        into the body frame; r as it is), blend = nu_hat := w report + (1 - w) nu_hat with w =
        ``velocity_blend`` (a complementary filter: each tick the observer's prediction carries the
        fast part, the report pulls the slow part with gain w); the observer goes on from there.
        No report (or a stale one): nu_hat as it is."""
        if self._vsource == "observer":
            return
        if velocity is None:
            self._vused = "observer"
        else:
            vn, ve, r = velocity
            c, s = math.cos(psi), math.sin(psi)
            meas = (c * vn + s * ve, -s * vn + c * ve, float(r))
            obs = self.ctrl.observer
            if self._vsource == "vehicle":
                obs.nh = meas
            else:
                w = self._vblend
                obs.nh = tuple(w * m + (1.0 - w) * h for m, h in zip(meas, obs.nh))
            self._vused = self._vsource
        self.velocity_ticks[self._vused] += 1

    def tick(self, t: float, eta: np.ndarray, hold: bool = False, *, coast: bool = False,
             coast_yaw: bool = False, measured: bool = True,
             taken: tuple[float, float] | None = None,
             velocity: tuple[float, float, float] | None = None, heading: bool = False) -> TickOutput:
        """One control period at time t (s) with measured eta = [x, y, psi].

        ``hold``: neutral, the observer propagated (with eta only if ``measured``); with
        ``heading`` (the failsafe's, ``failsafe.hold_heading``) the heading kept on the mission's
        by a yaw moment instead, eta's yaw measured (:meth:`_hold_heading`); ``coast``:
        control on the observer's prediction, eta is not used (``coast_yaw``: but its yaw is).
        ``taken``: the instants [s, t's clock] the position and the yaw were taken (delay
        compensation; None: as fresh). ``velocity``: the vehicle's report (vn, ve [m/s, NED], r
        [rad/s]), None: none fresh."""
        # eta's floats (an array below where one is needed)
        el = np.asarray(eta, dtype=float).tolist() if isinstance(eta, np.ndarray) else [float(v) for v in eta]
        self._vused = "observer"
        if not self.started:
            self.start(t, np.array(el))
        if self._rejoin is not None and t >= self._rejoin_end:
            self._rejoin = None
        finite = all(map(math.isfinite, el))
        cur = self.ctrl.current
        if cur is not None:  # the fix the current's estimate may learn from: measured, not coasting; its age
            cur.fix = (el[0], el[1]) if finite and measured and not coast else None
            cur.fix_age = 0.0 if taken is None else t - taken[0]  # (late: learnt at its own instant)
        if self.delay is not None and finite and not hold and (taken is not None or self._nominal):
            return self._compensated(t, el, taken if taken is not None and self._dated else (t, t), coast,
                                     coast_yaw, velocity)
        eta = np.array(el)
        ref = self._reference(t)
        if hold or not finite:
            self._held = True
            self._rejoin = None
            if self.delay is not None:
                self.delay.reset()
            if finite and heading:
                return self._hold_heading(t, eta, ref, measured, velocity)
            if finite:
                self.ctrl.observe(self.dt, eta if measured else None)
            return self._output(t, eta, eta.tolist(), ref, None, None, hold=True, finite=finite)
        if self._held:
            self._start_rejoin(t, eta)
            ref = self._reference(t)
            self.ctrl.resume(eta, ref)
            self._held = False
        if coast:
            psi = eta[2]
            eta = self._predicted()  # the prediction: no innovation
            if coast_yaw:
                eta[2] = psi
        self._use_velocity(float(eta[2]), velocity)
        adapt = self._pause_learning(coast)
        try:
            return self._control(t, eta, ref, self._record_ref(t))
        finally:
            if adapt:
                self.ctrl.adapt = True

    def _hold_heading(self, t: float, eta: np.ndarray, rec, measured: bool,
                      velocity: tuple[float, float, float] | None) -> TickOutput:
        """A hold keeping the heading (``heading``): the yaw moment of :class:`hold.HeadingHold` on the
        measured yaw and the yaw rate (the vehicle's report, else nu_hat's; the velocity through the
        water with the current estimate) towards the mission's heading, zero surge and sway (and
        heave), through the actuator map; the observer dead-reckons x, y with that wrench,
        corrected by the yaw."""
        obs, cur = self.ctrl.observer, self.ctrl.current
        nu = obs.nh if velocity is None else (obs.nh[0], obs.nh[1], velocity[2])
        if cur is not None:  # the Munk moment is the water's: the velocity through it
            nu = cur.relative(math.cos(eta[2]), math.sin(eta[2]), nu)
        mission = self._reference(t, rejoin=False)
        psi_d, r_d, r_d_dot = float(mission.eta[2]), float(mission.eta_dot[2]), float(mission.eta_ddot[2])
        n_cmd = self.heading_hold.moment(float(eta[2]), nu, psi_d, r_d, r_d_dot)
        n = n_cmd if self._limits is None else min(max(n_cmd, -self._limits[2]), self._limits[2])
        tau = [0.0] * self.dof
        tau[2] = n
        stick = None
        if self.actuator is not None:
            stick, produced = self.actuator.solve(tau)
            tau = produced.tolist()
        saturated = n != n_cmd or (self._tolerance is not None and abs(tau[2] - n) > self._tolerance[2])
        meas = eta if measured else (None, None, float(eta[2])) + ((None,) if self.dof == 4 else ())
        self.ctrl.observe(self.dt, meas, tau[2])
        return self._output(t, eta, eta.tolist(), rec, None, tau, hold=True, finite=True, saturated=saturated,
                            stick=stick)

    def _compensated(self, t: float, el: list[float], taken: tuple[float, float], coast: bool,
                     coast_yaw: bool, velocity: tuple[float, float, float] | None = None) -> TickOutput:
        """A tracking tick through the delay line: the observer replayed over the samples that
        arrived late, the law on the state predicted to when the setpoint takes effect (``el``: eta
        as floats)."""
        if self._held:
            eta = np.array(el)
            self._start_rejoin(t, eta)
            self.ctrl.resume(eta, self._reference(t))
            self._held = False
        ctrl, line = self.ctrl, self.delay
        obs = ctrl.observer
        # 4-DOF: the horizontal pose through the line; the depth as it comes (coasting: the prediction)
        depth = None if self.dof == 3 else (ctrl.heave.zh if coast else el[3])
        plan = line.plan(t, el if depth is None else el[:3], taken, not coast, not coast or coast_yaw, obs.eh,
                         obs.nh, self.predict)
        obs.eh, obs.nh = plan.eh, plan.nh
        self._use_velocity(plan.psi, velocity)
        adapt = self._pause_learning(coast)
        try:
            t_ref = t + line.lead * self.dt
            eta_l = plan.eta if depth is None else np.append(plan.eta, depth)
            out = self._control(t, eta_l, self._reference(t_ref), self._record_ref(t_ref))
        finally:
            if adapt:
                ctrl.adapt = True
        if out.finite:
            nxt = line.commit(self._sent, self.predict)
            if nxt is not None:
                obs.eh, obs.nh = nxt
        if plan.now is not None:  # the record is of now: the pose and the reference at t, not at t + lead
            ref = self._reference(t, rejoin=False)
            if not self.record:
                return out._replace(eta_d=ref.eta)
            now = plan.now if depth is None else np.append(plan.now, depth)
            e = now - ref.eta
            e[2] = wrap_float(float(e[2]))
            out.eta, out.eta_d, out.eta_d_dot, out.e = now, ref.eta, ref.eta_dot, e  # (this tick's own record)
        return out

    def _predicted(self) -> np.ndarray:
        """The observer's pose (4-DOF: with the heave axis's depth)."""
        c = self.ctrl
        return c.observer.eta_hat if c.heave is None else np.append(c.observer.eta_hat, c.heave.zh)

    def _pause_learning(self, coast: bool) -> bool:
        """No NN adaptation this tick when coasting (nothing measured to learn from) or while the
        rejoin ramp runs: a resume from far off is a transient the ramp shapes, saturated for
        seconds, whose errors are not the model error the NN is for (learnt, they wound theta up
        and biased the observer's velocity through f_hat for tens of seconds after a 10 s freeze).
        True: adaptation was on and is paused (the caller turns it back on)."""
        cur = self.ctrl.current
        if cur is not None:  # the current's estimate when coasting (it is not a flag the caller restores); on the
            # ramp it learns on the ticks within the thrust limits: paused through far_start's 8 s ramp it
            # restarted at its end and made a 0.6 m/s phantom, and 30 s after the start was 22 s of learning
            cur.paused = coast
        if (coast or self._rejoin is not None) and self.ctrl.adapt:
            self.ctrl.adapt = False
            return True
        return False

    def _record_ref(self, t: float):
        """The reference a tick records (the mission's; None: the one it tracks, no rejoin on)."""
        return None if self._rejoin is None else self._reference(t, rejoin=False)

    def _control(self, t: float, eta: np.ndarray, ref, rec=None) -> TickOutput:
        """The law on ``ref``; the record's eta_d and e against ``rec`` (None: ``ref``)."""
        eta_l = eta.tolist()
        rec = ref if rec is None else rec
        terms = self.ctrl.compute(eta, ref)
        tau_cmd = list(terms.tau_cmd)
        if not all(map(math.isfinite, tau_cmd)):
            return self._output(t, eta, eta_l, rec, terms, None, hold=False, finite=False)
        # saturation (elementwise clip to +-limits), then the stick that produces it, on floats
        lim = self._limits
        if lim is None:
            tau = tau_cmd
        elif len(tau_cmd) == 3:
            (t0, t1, t2), (l0, l1, l2) = tau_cmd, lim
            tau = [min(max(t0, -l0), l0), min(max(t1, -l1), l1), min(max(t2, -l2), l2)]
        else:
            tau = [min(max(v, -m), m) for v, m in zip(tau_cmd, lim)]
        saturated = tau != tau_cmd
        stick = None
        if self.actuator is not None:
            stick, produced = self.actuator.solve(tau)
            produced = produced.tolist()
            saturated = saturated or any(abs(p - v) > tol for p, v, tol in zip(produced, tau, self._tolerance))
            tau = produced
        out = self._output(t, eta, eta_l, rec, terms, tau, hold=False, finite=True, saturated=saturated, stick=stick)
        self._sent = (tau[0], tau[1], tau[2])  # (the delay line's record of the wrench sent)
        self.ctrl.advance(self.dt, eta, ref, terms, tau)
        return out

    def _output(self, t, eta, eta_l, ref, terms, tau, hold: bool, finite: bool, saturated: bool = False,
                stick: np.ndarray | None = None) -> TickOutput:
        """The tick's record; ``tau`` None: neutral output. Every 3-vector (4-DOF: 4-vector) is its own array
        (``record`` False: the :class:`TickBrief` of the same values)."""
        c = self.ctrl
        obs = c.observer
        a = np.array
        if not self.record:
            zero = ZERO3 if self.dof == 3 else (0.0, 0.0, 0.0, 0.0)
            return TickBrief(t, ref.eta, terms.tau_cmd if terms else zero, zero if tau is None else tau,
                             obs.nh if c.heave is None else (*obs.nh, c.heave.wh), saturated, hold, finite,
                             stick if stick is not None or self.actuator is None else a(NEUTRAL_STICK[self.dof]),
                             None if c.current is None else c.current.report())
        if self.dof == 3:
            x, y, psi = eta_l
            xd, yd, psid = ref.eta.tolist()
            e = (x - xd, y - yd, wrap_float(psi - psid))
            zero = ZERO3
            eta_hat, nu_hat = a(obs.eh), a(obs.nh)
        else:
            x, y, psi, z = eta_l
            xd, yd, psid, zd = ref.eta.tolist()
            e = (x - xd, y - yd, wrap_float(psi - psid), z - zd)
            zero = (0.0, 0.0, 0.0, 0.0)
            eta_hat, nu_hat = a((*obs.eh, c.heave.zh)), a((*obs.nh, c.heave.wh))
        return TickOutput(
            t=t, eta=eta, eta_d=ref.eta, eta_d_dot=ref.eta_dot, e=a(e),
            eta_hat=eta_hat, nu_hat=nu_hat,
            alpha1=a(terms.alpha1 if terms else zero), x2c=a(terms.x2c if terms else zero),
            x2c_dot=a(terms.x2c_dot if terms else zero),
            xi1=c.xi1, xi2=c.xi2,
            z1=a(terms.z1 if terms else e), z2=a(terms.z2 if terms else zero),
            tau_cmd=a(terms.tau_cmd if terms else zero), tau=a(zero if tau is None else tau),
            saturated=saturated,
            theta_norm=c.theta_norm, hold=hold, finite=finite, controller=c.name,
            stick=stick if stick is not None or self.actuator is None else a(NEUTRAL_STICK[self.dof]),
            velocity=self._vused, current=None if c.current is None else c.current.report(),
        )
