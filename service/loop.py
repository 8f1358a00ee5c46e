"""The control loop: the I/O shell around the control step, at a fixed rate on absolute deadlines
from an injected clock (docs/mavlink.md).

One tick: the latest pose, the gate's freshness and the vehicle's link status read ->
:class:`~auvftc.service.step.ControlStep` (every decision: staleness and coasting, relocation,
failsafe, the pilot's tick, the stick; ``service/step.py``) -> MANUAL_CONTROL -> send -> record
(``/relocation``, ``/failsafe``, ``/setpoint``, the tick, ``/loop``) and events. What the shell
adds to the step's inputs: the dating of samples by their vehicle stamps (:meth:`ControlLoop._taken`:
the clock estimate, a clock step the estimate has not caught yet taken as the median age; the
out-of-order fixes the decoder queued, ``PoseGate.late``, drained and dated every tick), the
heartbeat's age on the wall clock, the vehicle's velocity report.
:meth:`ControlLoop.tick` does exactly one tick and touches no socket and no clock
other than the injected one, so a test drives it with a ``ManualClock`` and a list as ``send``.
:meth:`ControlLoop.run` schedules ticks at ``t0 + k / controller.rate_hz``; a tick that starts
a whole period or more late skips the deadlines it missed (counted, never bunched up). With
``controller.schedule: pose`` (realtime, not lockstep) the schedule is phase-locked to the pose
stream: a tick runs as soon as a fresh pair (a position fix and a yaw, both newer than the last
tick's) has arrived within ``PHASE_WINDOW`` of a period before its deadline, else at the
deadline; each pose-started tick moves the following deadlines by at most ``PHASE_STEP`` of a
period towards half a window after the pair's arrival (the phase error taken modulo a period: a
pair that came just after a deadline moves the schedule later), so the arrivals fall inside the window and
the tick acts on a pose a compute time old instead of up to a period. The control step keeps its
fixed dt: locked, ticks are a period apart give or take the pose stream's jitter (within a
window), and a pose-started tick's time (its reference, its record) is its trigger.

Setpoints: the stick (x, y, r) the step decided (the pilot's, solved through the ``actuation``
map, ``service/core/thrusters.py``; or neutral x = y = r = 0), z = 500 (neutral heave), target =
the vehicle sysid (``auvftc.contract.manual_control``); sent when the failsafe says so, and in
lockstep always (the plant steps on an answer).
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import MODE_MANUAL, lockstep_tag, manual_control
from auvftc.schema import Config
from auvftc.service.clock import Clock
from auvftc.service.codes import Code
from auvftc.service.core import current
from auvftc.service.core.interfaces import Pilot
from auvftc.service.core.tracking import TickOutput
from auvftc.service.failsafe import Decision, Failsafe, Transition
from auvftc.service.io import topics
from auvftc.service.messages import PoseSample
from auvftc.service.step import NEUTRAL, ControlStep, LateFix, Link, PoseTiming, Relocation

PHASE_WINDOW = 0.25  # pose schedule: a fresh pose starts the tick at most this part of a period early
PHASE_STEP = 0.1  # and moves the schedule by at most this part of a period per tick
AGE_JUMP_NS = 250_000_000  # a pose age this far off its stream's median is a clock step, not a delay


class Sink(Protocol):
    """What the loop needs of the recorder."""

    def write(self, topic: str, t_ns: int, payload: dict[str, Any]) -> None: ...

    def write_tick(self, tick: Any, t_ns: int, limits: Any = None) -> None: ...


class PoseGate(Protocol):
    """What the loop reads of the pose decoder (``pose.PoseDecoder``): the step's ``PoseTiming`` and late fixes."""

    gating: tuple[int, int] | None  # (first, newest) service ns of the fixes being rejected
    yaw: tuple[float, int] | None  # the newest accepted yaw, its service ns
    yaw_boot_ms: int | None  # that yaw's vehicle stamp
    fix_interval: Any  # ``pose.Interval``: ``late_ns``
    yaw_interval: Any
    late: Any  # a deque of out-of-order ``pose.LateSample``s (older than the newest), drained every tick


@dataclass
class VehicleStatus:
    """The vehicle as its HEARTBEAT last described it (updated by the app)."""

    heartbeat_t: float | None = None  # time.monotonic() of the last HEARTBEAT (wall: lockstep-proof)
    armed: bool = False
    custom_mode: int | None = None
    message_t: float | None = None  # time.monotonic() of the last message of any kind from the vehicle
    heartbeat_grace_s: float = 0.0  # ``link.heartbeat_grace_s``

    def heartbeat_age_s(self, now: float) -> float | None:
        """The link's age as the failsafe judges it: since the last HEARTBEAT, or since the last
        message of any kind while the HEARTBEAT is at most ``heartbeat_grace_s`` old (a lossy link
        drops heartbeats too, and the pose still arrives)."""
        if self.heartbeat_t is None:
            return None
        age = now - self.heartbeat_t
        if self.message_t is not None and age <= self.heartbeat_grace_s:
            return min(age, now - self.message_t)
        return age


class ControlLoop:
    """Owns the tick; every collaborator is injected.

    :param pose: returns the latest valid pose (None before the first).
    :param send: sends one MAVLink message to the vehicle.
    :param event: ``(code, text, level)`` for a failsafe transition and a re-anchoring (the app
        logs it and sends STATUSTEXT, ``events.EventLog``); the transition itself is recorded on
        ``/failsafe`` here.
    :param on_healthy: called after every tick that started on time (systemd watchdog).
    :param operator_stop: returns True while the operator requests a stop.
    """

    def __init__(self, cfg: Config, clock: Clock, pilot: Pilot, failsafe: Failsafe, *,
                 pose: Callable[[], PoseSample | None], vehicle: VehicleStatus,
                 send: Callable[[Any], None], recorder: Sink | None = None,
                 event: Callable[[Code, str, str], None] | None = None,
                 on_healthy: Callable[[], None] | None = None,
                 operator_stop: Callable[[], bool] = lambda: False,
                 wall: Callable[[], float] = time.monotonic, lockstep: bool = False,
                 gate: PoseGate | None = None, sample_time: Callable[[int], float | None] | None = None,
                 velocity: Callable[[int], tuple[float, float, float] | None] | None = None):
        self.cfg = cfg
        self.clock = clock
        self.pilot = pilot
        self.failsafe = failsafe
        self.step = ControlStep(cfg, pilot, failsafe)
        self.pose = pose
        self.vehicle = vehicle
        self.send = send
        self.recorder = recorder
        self.event = event
        self.on_healthy = on_healthy
        self.operator_stop = operator_stop
        self.wall = wall
        self.lockstep = lockstep  # tag each setpoint with the step it answers (contract.lockstep_tag)
        self.gate = gate  # the pose decoder's gate state (coasting); None: the pose is taken as it comes
        self.sample_time = sample_time  # vehicle time_boot_ms -> our ns (timesync.VehicleClock); None: as received
        self.velocity = velocity  # our ns -> the vehicle's fresh velocity report (velocity.VelocityReports.latest)
        self.velocity_used: str | None = None  # the velocity the last tracking tick's law used
        obs = cfg.observer
        self.latency_ns = (round(obs.position_latency_s * 1e9), round(obs.yaw_latency_s * 1e9))
        self._stamp: list[int | None] = [None, None]  # the latest position / yaw stamp dated
        self._ages: tuple[deque[float], deque[float]] = (deque(maxlen=15), deque(maxlen=15))  # [ns]
        self._dated = [0.0, 0.0]  # the instant [ns] of that stamp
        self.period_ns = round(1e9 / cfg.controller.rate_hz)
        act = cfg.actuation
        self.limits = (np.array(act.limits if cfg.dof == 3 else (*act.limits, act.limit_z)) if act.saturation
                       else None)
        self.target = cfg.link.vehicle_system
        self.ticks = 0
        self.missed = 0
        self.last_setpoint: Any = None
        self.last_setpoint_t_ns: int | None = None
        self.last_decision: Decision | None = None
        self.phased = cfg.controller.schedule == "pose" and not lockstep
        self.pose_ticks = 0  # ticks a fresh pose started (controller.schedule: pose)
        self.pose_latency_ns: deque[int] = deque(maxlen=LATENCY_TICKS)  # position fix received -> setpoint sent
        self._consumed: tuple[Any, Any] | None = None  # the (position, yaw) stamps the last tick read
        self._fresh_ns: int | None = None  # when the newest pair completed (None: no fresh pair)
        self._wake: asyncio.Event | None = None
        self._started: Callable[[], None] | None = None  # run's "after the first tick" call
        self._path_next_ns = 0  # when /reference_path is next written
        self.current_reported = (0.0, 0.0)  # the current estimate of the last /log line about it
        self.force_reported = 0.0  # and its vertical component's heave force (dof 4)
        self.holding_heading = False  # the last tick was a hold keeping the heading (failsafe.hold_heading)

    def _record_path(self, t: float, now: int) -> None:
        """``/reference_path`` (the mission around now, for Foxglove's 3D panel) once a second."""
        points = self.pilot.reference_path(t, *PATH_WINDOW)  # (empty: a calibration pilot's)
        if points and self.recorder is not None:
            self.recorder.write("/reference_path", now, topics.reference_path_message(now, points))
        self._path_next_ns = now + PATH_PERIOD_NS

    # ------------------------------------------------------------------ one tick
    def tick(self, t_sched_ns: int, missed: int = 0, trigger: str = "deadline") -> TickOutput | None:
        """Run one control period scheduled (or, ``trigger`` "pose", started by a pose) at
        ``t_sched_ns``; returns the pilot's output."""
        perf0 = time.perf_counter_ns()
        now = self.clock.now_ns()
        pose = self.pose()
        if pose is not None:
            self._consumed, self._fresh_ns = _stamps(pose), None
        v, g = self.vehicle, self.gate
        late: tuple[LateFix, ...] = ()
        if g is not None and g.late:  # drained every tick; dated here (the step has no clock estimate)
            late = tuple(LateFix(self._late_taken(fix, now), fix.value, fix.yaw, fix.epoch) for fix in g.late)
            g.late.clear()
        timing = None if g is None else PoseTiming(g.fix_interval.late_ns, g.yaw_interval.late_ns, g.yaw, g.gating)
        yaw = None if pose is None or g is None else g.yaw
        res = self.step(
            t_sched_ns / 1e9, now, pose,
            Link(v.heartbeat_age_s(self.wall()), v.armed, v.custom_mode == MODE_MANUAL, self.operator_stop()),
            timing=timing, late=late,
            taken=None if pose is None else (
                lambda gate_yaw: self._taken(pose, yaw, now, g.yaw_boot_ms if gate_yaw else None)),
            velocity=None if self.velocity is None else self.velocity(now))
        dec, out, stick = res.decision, res.out, res.stick
        if res.relocation is not None:
            self._relocated(now, res.relocation)
        if dec.transition is not None:
            self._transition(dec.transition)
        if res.heading != self.holding_heading:
            self._heading_note(dec, res.heading)
        if out is not None and self.velocity is not None and dec.track and out.velocity != self.velocity_used:
            self._velocity_note(now, out.velocity)
        if out is not None and out.current is not None and dec.track:
            self._current_note(out.current)
        if dec.send or self.lockstep:  # lockstep: the plant steps on an answer, so a stop answers neutral
            tag = lockstep_tag(now // 1_000_000) if self.lockstep else 0
            self.last_setpoint = manual_control(stick, self.target, tag)
            self.last_setpoint_t_ns = now
            self.send(self.last_setpoint)
            if pose is not None and not self.lockstep:
                self.pose_latency_ns.append(self.clock.now_ns() - pose.t_ns)
            if self.recorder is not None:
                self.recorder.write("/setpoint", now, topics.setpoint_message(
                    now / 1e9, self.last_setpoint, dec.track and stick is not NEUTRAL))
        if dec.disarm:
            self.send(disarm_command(self.cfg))
        if self.recorder is not None and out is not None:
            self.recorder.write_tick(out, now, self.limits)
        compute_us = (time.perf_counter_ns() - perf0) / 1e3
        lateness_ms = (now - t_sched_ns) / 1e6
        if self.recorder is not None:
            self.recorder.write("/loop", now, topics.loop_message(
                self.ticks, t_sched_ns, lateness_ms, compute_us, missed, trigger))
            if out is not None and now >= self._path_next_ns:  # (after the tick's timing: not in compute_us)
                self._record_path(t_sched_ns / 1e9, now)
        self.ticks += 1
        self.pose_ticks += trigger == "pose"
        self.missed += missed
        self.last_decision = dec
        if self.on_healthy is not None and missed == 0 and now - t_sched_ns < self.period_ns:
            self.on_healthy()
        return out

    @property
    def coasting(self) -> int:
        """Ticks run on the prediction."""
        return self.step.coasting

    def _relocated(self, now: int, r: Relocation) -> None:
        """``/relocation`` and the event of a re-anchoring the step made."""
        step = r.jump
        if self.recorder is not None:
            self.recorder.write("/relocation", now, topics.relocation_message(step, r.offset, r.shift))
        if self.event is not None:
            self.event(Code.PILOT_RELOCATED, f"controller re-anchored on the relocated pose: step {step[0]:+.2f}, "
                       f"{step[1]:+.2f} m, {np.degrees(step[2]):+.1f} deg"
                       + ("; reference moved with it" if r.shift else "; absolute frame kept"), "warning")

    def _late_taken(self, fix: Any, now: int) -> float | None:
        """When an out-of-order fix was taken [s], less its stream's estimate latency (None: no instant)."""
        t = self._stamp_time(fix.boot_ms, fix.t_ns, now)
        return None if t is None else (t - self.latency_ns[fix.yaw]) / 1e9

    def _taken(self, pose: PoseSample, yaw: tuple[float, int] | None, now: int | None = None,
               yaw_ms: int | None = None) -> tuple[float, float]:
        """When the position and the yaw were taken [s, our clock]: the vehicle's stamps through
        the clock estimate (never after they arrived), less the configured estimate latencies.
        ``yaw_ms``: the stamp of the gate's newest yaw, when the tick uses that yaw instead of the
        pose's (coasting through a position dropout: the pose's yaw stamp stops with its fix, and a
        yaw dated by it would be ignored by the delay line as already seen).
        Dated once per stamp: an age more than ``AGE_JUMP_NS`` off its stream's median (a vehicle
        clock step the estimate has not caught yet) is taken as the median. Lockstep: our clock is
        the plant's, so the stamp is the instant, bounded by ``now`` (the step's messages arrive
        before the clock moves on to it)."""
        yaw_recv = pose.t_ns if yaw is None else max(yaw[1], pose.t_ns)
        out = []
        for i, (ms, recv, lat) in enumerate(((pose.boot_ms, pose.t_ns, self.latency_ns[0]),
                                              (pose.yaw_boot_ms if yaw_ms is None else yaw_ms, yaw_recv,
                                               self.latency_ns[1]))):
            if ms is None:
                out.append((recv - lat) / 1e9)
                continue
            if ms != self._stamp[i]:
                if self.lockstep and now is not None:
                    recv = now
                t = self._stamp_time(ms, recv, now)
                age = 0.0 if t is None else recv - t
                ages = self._ages[i]
                ages.append(age)
                median = sorted(ages)[len(ages) // 2]
                if len(ages) >= 5 and abs(age - median) > AGE_JUMP_NS:
                    age = median
                self._stamp[i], self._dated[i] = ms, recv - age
            out.append((self._dated[i] - lat) / 1e9)
        return out[0], out[1]

    def _velocity_note(self, now: int, used: str) -> None:
        """``/log``: the velocity the law uses changed (observer.velocity_source vehicle or blend:
        the report in use, or none fresh and nu_hat instead)."""
        if self.recorder is not None:
            text = (f"velocity: the vehicle's report in use ({used})" if used != "observer" else
                    "velocity: no fresh vehicle report, the observer's nu_hat in use")
            self.recorder.write("/log", now, topics.log_message(now, text, "info" if used != "observer" else "warning",
                                                                code=Code.VELOCITY_SOURCE))
        self.velocity_used = used

    def _current_note(self, est: tuple[float, ...]) -> None:
        """``/log`` (and stderr): the current estimate moved by more than ``controller.current.report_*``
        since the last line (code current)."""
        cc = self.cfg.controller.current
        force = est[4] if len(est) > 3 else 0.0  # dof 4: the vertical component's heave force
        if self.event is not None and (current.moved(self.current_reported, est[:2], cc.report_speed_mps,
                                                     cc.report_direction_deg)
                                       or abs(force - self.force_reported) > cc.report_force_n):
            self.current_reported, self.force_reported = (est[0], est[1]), force
            self.event(Code.CURRENT, current.describe(*est), "info")

    def _stamp_time(self, ms: int, recv: int, now: int | None) -> float | None:
        """When a sample stamped ``ms`` (received at ``recv``) was taken on our clock, never after
        it arrived: the stamp through the clock estimate (None: no estimate yet); lockstep: the
        stamp, bounded by ``now``."""
        if self.lockstep:
            return float(min(ms * 1_000_000, recv if now is None else now))
        t = None if self.sample_time is None else self.sample_time(ms)
        return None if t is None else min(t, float(recv))

    def _heading_note(self, dec: Decision, heading: bool) -> None:
        """``/log`` (and stderr, STATUSTEXT): a hold began or stopped keeping the heading."""
        self.holding_heading = heading
        if self.event is None:
            return
        why = ",".join(dec.reasons) or Code.CLEAR.value
        text = ("hold: keeping the heading on the mission's, surge and sway neutral (position lost, yaw fresh)"
                if heading else f"hold: heading no longer kept ({dec.state}: {why})")
        self.event(Code.HOLD_HEADING, text, "warning" if heading else "info")

    def _transition(self, tr: Transition) -> None:
        if self.recorder is not None:
            self.recorder.write("/failsafe", tr.t_ns, topics.failsafe_message(
                tr.from_state, tr.to_state, tr.reason, tr.codes))
        if self.event is not None:
            level = "info" if tr.to_state == "tracking" else "warning"
            self.event(Code.FAILSAFE, f"failsafe {tr.from_state} -> {tr.to_state}: {tr.reason}", level)

    def resend(self) -> None:
        """Send the last setpoint again (lockstep: the plant repeated its step marker)."""
        if self.last_setpoint is not None:
            self.send(self.last_setpoint)

    def pose_arrived(self) -> None:
        """The app's call after each position or attitude message: wakes a pose-phased schedule
        once a fresh pair is complete."""
        if self._wake is not None and self._fresh_ns is None:
            pose = self.pose()
            if pose is not None and _fresh(_stamps(pose), self._consumed):
                self._fresh_ns = self.clock.now_ns()
                self._wake.set()

    def latency_stats(self) -> dict[str, Any]:
        """Position fix received -> setpoint sent [ms] over the last ticks, and the ticks a pose started."""
        return {"schedule": "pose" if self.phased else "fixed", "pose_ticks": self.pose_ticks,
                "pose_to_setpoint_ms": ms_quantiles(self.pose_latency_ns)}

    # ------------------------------------------------------------------ schedule
    async def run(self, duration_s: float | None = None, started: Callable[[], None] | None = None) -> None:
        """Tick on absolute deadlines until ``duration_s`` of clock time (or cancelled);
        ``started`` is called once, after the first tick (control has begun)."""
        self._started = started
        if self.phased:
            await self._run_phased(duration_s)
            return
        start = self.clock.now_ns()
        end = None if duration_s is None else start + round(duration_s * 1e9)
        k = 0
        while True:
            deadline = start + k * self.period_ns
            if end is not None and deadline >= end:
                return
            await self.clock.sleep_until(deadline)
            late = self.clock.now_ns() - deadline
            skipped = late // self.period_ns if late >= self.period_ns else 0
            k += skipped
            if end is not None and start + k * self.period_ns >= end:
                return
            self.tick(start + k * self.period_ns, skipped)
            self._first_done()
            k += 1
            await asyncio.sleep(0)  # let I/O in between ticks even when running late

    async def _run_phased(self, duration_s: float | None) -> None:
        """The pose-phased schedule (module docstring): deadlines a period apart, each moved
        towards the pose stream's phase; a fresh pair within the window starts the tick."""
        period = self.period_ns
        window, step = round(PHASE_WINDOW * period), round(PHASE_STEP * period)
        self._wake = wake = asyncio.Event()
        start = deadline = self.clock.now_ns()
        end = None if duration_s is None else start + round(duration_s * 1e9)
        try:
            while end is None or deadline < end:
                await self.clock.sleep_until(deadline - window)
                if self._fresh_ns is None and self.clock.now_ns() < deadline:
                    wake.clear()
                    await self._wait(deadline, wake)
                now = self.clock.now_ns()
                arrived = self._fresh_ns
                if arrived is not None and now < deadline:
                    self.tick(max(arrived, deadline - window), 0, "pose")
                else:
                    late = now - deadline
                    skipped = late // period if late >= period else 0
                    deadline += skipped * period
                    if end is not None and deadline >= end:
                        return
                    self.tick(deadline, skipped, "deadline")
                self._first_done()
                if arrived is not None:  # towards the arrivals falling half a window before a deadline
                    err = (arrived + window // 2 - deadline + period // 2) % period - period // 2
                    deadline += min(max(err, -step), step)
                deadline += period
                await asyncio.sleep(0)
        finally:
            self._wake = None

    def _first_done(self) -> None:
        if self._started is not None:
            started, self._started = self._started, None
            started()

    async def _wait(self, deadline: int, wake: asyncio.Event) -> None:
        """Until the clock reaches ``deadline`` or ``wake`` is set (the injected clock: a test's
        ManualClock works as the deployment's)."""
        sleeper = asyncio.ensure_future(self.clock.sleep_until(deadline))
        waiter = asyncio.ensure_future(wake.wait())
        try:
            await asyncio.wait((sleeper, waiter), return_when=asyncio.FIRST_COMPLETED)
        finally:
            sleeper.cancel()
            waiter.cancel()


LATENCY_TICKS = 4096  # ticks of pose -> setpoint latency kept for the stats
PATH_PERIOD_NS = 1_000_000_000  # /reference_path once a second (a late viewer has it within 1 s)
PATH_WINDOW = (30.0, 60.0, 1.0)  # its span: seconds back, seconds ahead, spacing


def ms_quantiles(values_ns: Any) -> dict[str, Any]:
    """{"p50", "p99" [ms, None without values], "n"} of a collection of durations [ns]."""
    v = sorted(values_ns)
    pct = (lambda q: round(v[min(len(v) - 1, int(q * len(v)))] / 1e6, 3)) if v else (lambda q: None)
    return {"p50": pct(0.5), "p99": pct(0.99), "n": len(v)}


def _stamps(pose: PoseSample) -> tuple[Any, Any]:
    """The pair's identity: the position's and the yaw's vehicle stamps (receive times without)."""
    return (pose.t_ns if pose.boot_ms is None else pose.boot_ms,
            pose.t_ns if pose.yaw_boot_ms is None else pose.yaw_boot_ms)


def _fresh(stamps: tuple[Any, Any], consumed: tuple[Any, Any] | None) -> bool:
    """Both the position and the yaw are newer than the ones the last tick read."""
    return consumed is None or (stamps[0] != consumed[0] and stamps[1] != consumed[1])


def disarm_command(cfg: Config) -> mavlink.MAVLink_command_long_message:
    """MAV_CMD_COMPONENT_ARM_DISARM(0) to the vehicle."""
    return mavlink.MAVLink_command_long_message(
        cfg.link.vehicle_system, cfg.link.vehicle_component,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
