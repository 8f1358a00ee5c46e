"""The companion service (``auvftc run``, ``auvftc/commands/run.py``): the composition root.

This module only wires the pieces; each is a pure state machine or a small async routine with
its own tests: ``pose.PoseDecoder`` (fixes -> NED pose), ``vehicle.VehicleMonitor`` (HEARTBEAT,
reboot, STATUSTEXT, EKF/GPS readiness, origin resets), ``origin.FrameAnchor`` (hold and
re-anchor across an origin reset), ``authority.CommandAuthority`` (other MANUAL_CONTROL
sources), ``rates.RateMonitor`` (stream rates), ``preflight`` (sysid check, stream requests,
mode/arm with retries), ``failsafe.Failsafe`` and ``loop.ControlLoop``.

Data flow, one way: link -> decode (pose) -> ``ControlLoop.tick`` (the control step,
``step.ControlStep``: staleness, failsafe, the pilot's tick) -> MANUAL_CONTROL -> link; the
recorder listens at each step.

Inputs first: the connection URL, the signing key, the log directory and the config are all
checked when the :class:`Service` is built, before anything is opened (a bad one is a one-line
error, exit 2, no log file left behind). ``run()`` then acquires the resources in order
(signing state, link, recorder) on one ``contextlib.AsyncExitStack`` and releases them in
reverse.

Start-up: send HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID,
``link.source_system``/``source_component``); wait for the vehicle's HEARTBEAT
(``link.heartbeat_wait_s``, else exit 1 with a one-line reason); preflight (``preflight``
module): the GCS sysid check, stream rates with MAV_CMD_SET_MESSAGE_INTERVAL (achieved rates
measured every ``link.rate_check_s``, re-requested below 80 %), EKF_STATUS_REPORT and
GPS_RAW_INT requested at 2 Hz; optionally MANUAL mode and arming (``link.set_manual_on_start``,
``link.arm_on_start``), a refusal retried with backoff within ``link.arm_timeout_s``, every
attempt and its MAV_RESULT logged, confirmed by HEARTBEAT. Every vehicle STATUSTEXT is logged;
WARNING or worse also goes to stderr (every one during start-up, each distinct text once after).

Ready: systemd READY=1 and "tracking" wait for a valid pose the vehicle stands by: EKF_STATUS_REPORT
flags with EKF_POS_HORIZ_ABS and without EKF_UNINITIALIZED (if the vehicle sends it, or accepted
its request and sends it within 5 s), GPS_RAW_INT fix_type >= 3 (likewise), within ``link.ready_timeout_s`` (else exit
1 with one line listing what is missing). With the NED origin taken from the first fix, that
fix is the first one after the vehicle stands by its position. In ``--lockstep`` a neutral
setpoint answers each step marker while waiting, so the plant's time moves on.

Origin reset (after ready): GPS_GLOBAL_ORIGIN or HOME_POSITION moving, the EKF flags losing
EKF_POS_HORIZ_ABS -> per ``link.origin_reset_action``:
``hold`` (no pose to the loop: failsafe neutral, controller frozen; when the position is good
again the NED frame is re-anchored on the next fix, see ``origin``) or ``stop`` (also nothing
sent to the vehicle until operator resume, then re-anchored the same way). Logged on ``/log``
and stderr. A hold longer than ``failsafe.stop_timeout_s`` ends in the failsafe's stop action.

``--lockstep``: the service clock is a ``ManualClock`` set from the vehicle's SYSTEM_TIME
(sim time, the SITL plant's step marker), so the loop ticks once per plant step and
``--duration`` is sim time; a repeated marker (our setpoint was lost) re-sends the last one.
Heartbeat loss is judged on wall time in both modes.

Vehicle reboot: a stream's ``time_boot_ms`` going back by more than 1 s to a time the vehicle can
have counted since the stream fell silent marks the vehicle disarmed and in no mode (event
"vehicle reboot detected"): neutral until its HEARTBEAT reports armed in MANUAL again (the
service never re-arms by itself); stream rates are re-requested. A step either way while the
stream keeps arriving is a clock step (event "vehicle clock step"): the stream's stamps are
re-based and control goes on (``vehicle.VehicleMonitor``).

Command authority: a MANUAL_CONTROL for our vehicle from any other source is a conflict,
reported (log + STATUSTEXT, once per source); ``failsafe.conflict_action: stop`` also stops
commanding (hold, nothing sent to the vehicle, no neutral and no disarm) until operator resume.

Signing (``link.signing_key_file``, ``service/io/signing.py``): key checked before anything is
opened (a group/world-readable key is a one-line error, exit 2), outgoing frames signed, the
timestamp persisted in ``link.signing_state_dir`` (or next to the key) and refreshed with the
HEARTBEAT; unsigned, wrongly signed and replayed frames rejected and counted (stats
``link.signing``).

Signals: SIGTERM/SIGINT -> graceful stop within ``SHUTDOWN_S``: neutral setpoint (if we were
commanding), STOPPING=1, tasks cancelled, log finished, exit 0. A second SIGINT shortens the
deadline to ``SECOND_SIGNAL_S`` but still sends neutral and finishes the log; only a stop that
overruns its deadline is cut short (one line on stderr, exit 1; the log stays recoverable with
``auvftc log recover``). SIGUSR1 = operator stop (neutral, hold), SIGUSR2 = operator resume
(also leaves a latched failsafe stop, a conflict stop or an origin-reset stop). The simulator's
ground truth (DEBUG_FLOAT_ARRAY "SIM_STATE") is recorded to ``/truth`` and never used for control.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc.contract import TRUTH_NAME, lockstep_tag, manual_control
from auvftc.errors import CommandError
from auvftc.schema import Config, ModelConfig
from auvftc.service import preflight
from auvftc.service.authority import CommandAuthority
from auvftc.service.clock import ManualClock, MonotonicClock
from auvftc.service.core.autopilot import Autopilot
from auvftc.service.core.interfaces import Pilot
from auvftc.service.core.velocity import POSITION_MSGS, VelocityReports
from auvftc.service.failsafe import Failsafe
from auvftc.service.gcwatch import GcWatch
from auvftc.service.inputs import check_inputs
from auvftc.service.io import topics
from auvftc.service.io.mavlink_link import MavlinkLink, Message, parse_connection
from auvftc.service.io.recorder import Recorder, RecorderError
from auvftc.service.io.sdnotify import SdNotifier
from auvftc.service.io.signing import open_signing
from auvftc.service.loop import ControlLoop, ms_quantiles
from auvftc.service.origin import FrameAnchor
from auvftc.service.pose import GATE_REASONS, PoseDecoder
from auvftc.service.rates import RateMonitor, requested_rates
from auvftc.service.step import NEUTRAL
from auvftc.service.timesync import StepEvent, VehicleClock
from auvftc.service.vehicle import CLOCK_STEP, REBOOT, RESET, STATUSTEXT, VehicleMonitor, text_field

HEARTBEAT_S = 1.0
STAMPED = ("GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED")  # time_boot_ms: the vehicle's clock
SHUTDOWN_S = 8.0  # the whole graceful stop: neutral, STOPPING=1, tasks, log finished (systemd: TimeoutStopSec=15s)
SECOND_SIGNAL_S = 2.0  # a second SIGINT: what is left of the stop, at most
READY_POLL_S = 0.05
DURATION_WAIT_MIN_S = 2.0  # two of the vehicle's 1 Hz HEARTBEATs: the shortest wait for one
READY_QUIET_S = 1.0  # show what start-up waits for once it takes this long
READINESS_GRACE_S = 5.0  # an accepted readiness stream that sends nothing this long is not waited for
SEVERITY = {"info": mavlink.MAV_SEVERITY_INFO, "warning": mavlink.MAV_SEVERITY_WARNING,
            "error": mavlink.MAV_SEVERITY_ERROR}


class ShutdownDeadline:
    """Bounds the graceful stop: a thread that ends the process if the stop overruns.

    :meth:`start` arms it (``SHUTDOWN_S``), :meth:`shorten` moves it closer (second signal),
    :meth:`done` disarms it. Only a stop that passes its deadline is cut short (``os._exit``).
    """

    def __init__(self, budget_s: float = SHUTDOWN_S, on_overrun: Any = None):
        self.budget_s = budget_s
        self.deadline: float | None = None
        self._cut: float | None = None
        self._done = threading.Event()
        self._changed = threading.Event()
        self._on_overrun = on_overrun or self._overrun
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None:
            return
        self.deadline = time.monotonic() + self.budget_s
        if self._cut is not None:
            self.deadline = min(self.deadline, self._cut)
        self._thread = threading.Thread(target=self._watch, name="shutdown-deadline", daemon=True)
        self._thread.start()

    def shorten(self, left_s: float) -> None:
        cut = time.monotonic() + left_s
        self._cut = cut if self._cut is None else min(self._cut, cut)
        if self.deadline is not None:
            self.deadline = min(self.deadline, cut)
            self._changed.set()

    def left_s(self) -> float:
        """Seconds left (the whole budget before :meth:`start`)."""
        if self.deadline is None:
            return self.budget_s if self._cut is None else min(self.budget_s, self._cut - time.monotonic())
        return self.deadline - time.monotonic()

    def done(self) -> None:
        self._done.set()
        self._changed.set()

    def _watch(self) -> None:
        while not self._done.is_set():
            left = self.left_s()
            if left <= 0:
                self._on_overrun()
                return
            self._changed.wait(left)
            self._changed.clear()

    def _overrun(self) -> None:
        print(f"auvftc run: stop did not finish within its deadline ({self.budget_s:g} s): exiting now",
              file=sys.stderr, flush=True)
        os._exit(1)


class Service:
    """One run of the companion service: validate, build, start up, track, shut down."""

    def __init__(self, cfg: Config, *, lockstep: bool = False, duration_s: float | None = None,
                 quiet: bool = False, pilot: Pilot | None = None, run_name: str = "run",
                 taps: Sequence[Callable[[str, int, bytes], None]] = ()):
        """Checks every input and builds the pure pieces; opens nothing (see :meth:`run`).

        ``pilot``: what computes each tick (default: the ``Autopilot`` of the config);
        ``auvftc calibrate`` passes its manoeuvre plan. ``taps``: more listeners of every
        recorded message (``Recorder.add_tap``; the live view)."""
        self.cfg = cfg
        self.taps = list(taps)
        lc = cfg.link
        # inputs first: a bad one is a one-line error (exit 2) before any file or socket exists
        self.endpoint = parse_connection(lc.connection)
        check_inputs(cfg)  # the signing key, the log directory (auvftc run --check-config: the same)
        self.lockstep = lockstep
        self.duration_s = duration_s
        self.quiet = quiet
        self.run_name = run_name
        self.clock: ManualClock | MonotonicClock = ManualClock() if lockstep else MonotonicClock()
        # resources, opened by run()
        self.signing: Any = None
        self.link: MavlinkLink | None = None
        self.recorder: Recorder | None = None
        self.recorder_stats: dict[str, Any] = {"files": []}
        # pure pieces
        self.pose = PoseDecoder(cfg)
        self.monitor = VehicleMonitor()
        self.vehicle = self.monitor.status
        self.vehicle.heartbeat_grace_s = cfg.link.heartbeat_grace_s
        self.anchor = FrameAnchor(lc.origin_reset_action, shift=lc.origin_lat_deg is None)
        self.authority = CommandAuthority(lc.vehicle_system, cfg.failsafe.conflict_action)
        self.rates = RateMonitor(requested_rates(config_mod.to_dict(lc.stream_rates)))
        self.vclock = VehicleClock()
        self._ts1_sent: collections.deque[int] = collections.deque(maxlen=8)  # our open TIMESYNC requests
        self._pose_age_ns: collections.deque[float] = collections.deque(maxlen=100_000)
        self.failsafe = Failsafe(cfg)
        self.velocity = VelocityReports(cfg)  # the vehicle's own velocity (observer.velocity_source)
        self.notifier = SdNotifier()
        wd = self.notifier.watchdog_interval_s()
        self._watchdog_s = None if wd is None else wd / 2
        self._next_watchdog = 0.0
        self.operator_stop = False
        self.setpoints_suppressed = 0
        self._tracking_since: float | None = None  # wall time the control loop started
        self._ready = False
        self._origin_ok = True  # the NED origin (configured, or the first fix) is one the vehicle stood by
        self._idle_stepping = False  # lockstep: answer step markers with neutral while waiting
        self.loop = ControlLoop(cfg, self.clock, pilot or Autopilot(cfg, stick=True), self.failsafe,
                                pose=lambda: self.anchor.pose(self.pose.latest), vehicle=self.vehicle,
                                send=self._send_setpoint, recorder=None, event=self.event,
                                on_healthy=self._pet_watchdog, operator_stop=lambda: self.operator_stop,
                                lockstep=lockstep, gate=self.pose, sample_time=self.vclock.sample_time_ns,
                                velocity=None if cfg.observer.velocity_source == "observer" else self.velocity.latest)
        self._rerequest: asyncio.Task[None] | None = None
        self._stop: asyncio.Event | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._sigints = 0
        self.deadline = ShutdownDeadline()
        self.gc = GcWatch()

    # compatibility views of the pieces' state
    @property
    def conflicts(self) -> int:
        return self.authority.conflicts

    @property
    def conflict_stop(self) -> bool:
        return self.authority.stopped

    @property
    def reboots(self) -> int:
        return self.monitor.reboots

    # ------------------------------------------------------------------ events
    def _recorder_error(self, msg: str) -> None:
        """A logging failure is reported; the controller keeps flying."""
        self._stderr(msg if msg.startswith("recorder") else f"recorder: {msg}")

    def _stderr(self, text: str) -> None:
        if not self.quiet:
            print(f"auvftc run: {text}", file=sys.stderr, flush=True)

    def _log(self, t_ns: int, text: str, level: str, name: str = "auvftc") -> None:
        if self.recorder is not None:
            self.recorder.write("/log", t_ns, topics.log_message(t_ns, text, level, name=name))

    def event(self, text: str, level: str = "info", statustext: bool = True) -> None:
        """An operator-visible event: stderr, ``/log`` and (optionally) STATUSTEXT."""
        self._stderr(text)
        self._log(self.clock.now_ns(), text, level)
        if statustext and self.link is not None:
            self.link.send(mavlink.MAVLink_statustext_message(
                SEVERITY.get(level, mavlink.MAV_SEVERITY_INFO), f"auvftc: {text}"[:50].encode()))

    def _note(self, text: str, level: str = "info") -> None:
        """A start-up step's report: stderr and ``/log``, no STATUSTEXT."""
        self.event(text, level, statustext=False)

    # ------------------------------------------------------------------ input
    def _on_vehicle(self, m: Message, t_ns: int) -> None:
        kind = m.get_type()
        self.rates.count(m.get_msgId())
        for note in self.monitor.on_message(m, time.monotonic(), t_ns):  # (re-bases a stepped stamp in m)
            if note.kind == STATUSTEXT:
                self._log(t_ns, note.text, note.level, name="vehicle")
                if note.screen:
                    self._stderr(f"vehicle: {note.text}")
            elif note.kind == REBOOT:
                self.event(note.text, note.level)
                self._rerequest_streams()
            elif note.kind == CLOCK_STEP:
                self.event(note.text, note.level, statustext=False)
            elif note.kind == RESET:
                self._origin_reset(note.text)
        if kind in STAMPED:
            self._clock_step(self.vclock.on_stamp(m.time_boot_ms, t_ns))
        if kind == "SYSTEM_TIME" and self.lockstep:
            self._marker(m.time_boot_ms * 1_000_000)
        elif kind == "TIMESYNC":
            self._on_timesync(m, t_ns)
        elif kind == "DEBUG_FLOAT_ARRAY" and text_field(m.name) == TRUTH_NAME:
            t_log = m.time_usec * 1000 if self.lockstep else t_ns
            if self.recorder is not None:
                self.recorder.write("/truth", t_log, topics.truth_message(m.time_usec / 1e6, m.data[0:3], m.data[3:6]))
        elif kind == "GLOBAL_POSITION_INT" and self.recorder is not None:
            self.recorder.write("/location", t_ns, topics.location_message(t_ns, m.lat, m.lon, m.alt))
        if kind in self.velocity.kinds:
            self.velocity.on_message(m, t_ns)
        position = kind == POSITION_MSGS[self.pose.source]
        if position:
            self._on_position(m, t_ns)
        else:
            self.pose.on_message(m, t_ns)
            self._pose_notes()
        if position or kind == "ATTITUDE":
            self.loop.pose_arrived()

    def _on_position(self, m: Message, t_ns: int) -> None:
        """A position fix: decoder (its gate notes logged), then the frame anchor."""
        if not self._ready and self.cfg.link.origin_lat_deg is None:
            # the NED origin is the first fix the vehicle stands by: none is kept before
            if not self.monitor.position_ok:
                self.pose.origin, self._origin_ok = None, False
            elif not self._origin_ok:
                self.pose.origin, self._origin_ok = None, True
                self.pose.reanchor()
        before = dict(self.pose.rejects)
        sample = self.pose.on_message(m, t_ns)
        self._pose_notes()
        if sample is not None:
            age = self.vclock.age_ns(m.time_boot_ms, t_ns)
            if age is not None:
                self._pose_age_ns.append(age)
        if sample is None:
            reason = next((r for r, n in self.pose.rejects.items() if n != before.get(r, 0)), None)
            if self.anchor.state != "ok" and reason in GATE_REASONS:
                self.pose.reanchor()  # waiting to re-anchor: take the vehicle's new position as it is
            return
        if self.anchor.state != "ok":
            text = self.anchor.on_fix(sample, self.monitor.position_ok)
            if text is not None:
                self.monitor.clear_reset()
                self.event(text, "info")
                self._record_origin("re-anchor")

    def _record_origin(self, reason: str) -> None:
        """``/origin``: what the logged positions are relative to (lets a log be scored against
        the simulator's truth, which is in the plant's own frame)."""
        if self.recorder is not None and self.pose.origin is not None:
            self.recorder.write("/origin", self.clock.now_ns(),
                                topics.origin_message(*self.pose.origin, self.anchor.offset, reason))

    def _on_timesync(self, m: Message, t_ns: int) -> None:
        """A TIMESYNC: the vehicle's answer to one of our requests (its clock), or its own request
        (answered with ours, as a ground station does)."""
        if m.tc1 == 0:
            if self.link is not None:
                self.link.send(mavlink.MAVLink_timesync_message(self.clock.now_ns(), m.ts1))
            return
        if m.ts1 not in self._ts1_sent:
            self.vclock.ignored += 1
            return
        self._clock_step(self.vclock.on_timesync(m.tc1, m.ts1, t_ns))
        est = self.vclock.estimate
        if est is not None and est.source == "timesync" and self.cfg.observer.setpoint_delay_s is None \
                and not self.lockstep:  # (lockstep: the plant waits for the setpoint, no delay)
            self.loop.ap.set_setpoint_delay(est.uncertainty_ns / 1e9)  # half the best round trip
        if est is not None and self.recorder is not None:
            self.recorder.write("/vehicle_time", t_ns, topics.vehicle_time_message(est, t_ns - m.ts1))

    def _clock_step(self, step: StepEvent | None) -> None:
        if step is not None:
            self.event(f"vehicle clock stepped {step.step_ns / 1e6:+.1f} ms against ours ({step.source}): "
                       f"offset estimate restarted", "warning", statustext=False)

    async def _timesync_requests(self, rate_hz: float) -> None:
        """TIMESYNC(tc1 = 0, ts1 = our clock) at ``rate_hz``: ArduPilot answers with its boot time."""
        assert self.link is not None
        while True:
            ts1 = self.clock.now_ns()
            self._ts1_sent.append(ts1)
            self.link.send(mavlink.MAVLink_timesync_message(0, ts1))
            await asyncio.sleep(1.0 / rate_hz)

    def _pose_notes(self) -> None:
        """The pose gate's events (an outlier episode, its end, a relocation): logged, on stderr."""
        for text in self.pose.notes:
            self.event(text, "warning" if "relocation" in text else "info", statustext="relocation" in text)
        self.pose.notes.clear()

    def _origin_reset(self, reason: str) -> None:
        text = self.anchor.on_reset(reason, self.pose.latest)
        self.pose.reanchor()  # the decoder's plausibility checks start again on the new frame
        self.event(text, "warning")

    def _marker(self, t_ns: int) -> None:
        """Lockstep step marker: advance the clock; a repeat means our setpoint was lost."""
        assert isinstance(self.clock, ManualClock)
        neutral = manual_control(NEUTRAL, self.cfg.link.vehicle_system, lockstep_tag(t_ns // 1_000_000))
        if t_ns > self.clock.now_ns():
            self.clock.set(t_ns)
            if self._idle_stepping:
                self._send_setpoint(neutral)
        elif t_ns == self.clock.now_ns() and self._idle_stepping:
            self._send_setpoint(neutral)  # the last one was lost
        elif t_ns == self.clock.now_ns() and self.loop.last_setpoint_t_ns == t_ns:
            self.loop.resend()

    def _on_foreign(self, m: Message) -> None:
        """Another system talking: a MANUAL_CONTROL for our vehicle is a conflict."""
        if m.get_type() != "MANUAL_CONTROL":
            return
        conflict = self.authority.on_manual_control(m.get_srcSystem(), m.get_srcComponent(), m.target,
                                                    time.monotonic())
        if conflict is not None:
            self.event(conflict.text, "warning")
            if conflict.stop:
                self.operator_stop = True

    def _send_setpoint(self, msg: Message) -> None:
        """The loop's output (MANUAL_CONTROL, the failsafe's disarm): all withheld while a
        conflict or an origin-reset stop is in force (never disarm a vehicle another pilot is flying)."""
        if self.authority.stopped or self.anchor.stopped or self.link is None:
            self.setpoints_suppressed += 1
            return
        self.link.send(msg)

    # ------------------------------------------------------------------ start-up
    async def _heartbeats(self) -> None:
        assert self.link is not None
        states = {"tracking": mavlink.MAV_STATE_ACTIVE, "hold": mavlink.MAV_STATE_CRITICAL,
                  "stopped": mavlink.MAV_STATE_EMERGENCY}
        while True:
            dec = self.loop.last_decision
            state = states.get(dec.state if dec else "", mavlink.MAV_STATE_STANDBY)
            self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, state, 3))
            if self.signing is not None:
                self.signing.refresh()  # timestamp up to the wall clock, reservation persisted
            await asyncio.sleep(HEARTBEAT_S)

    async def _wait_vehicle(self) -> None:
        """The vehicle's first HEARTBEAT, within ``link.heartbeat_wait_s`` (a ``--duration`` run
        waits no longer than its duration, but at least ``DURATION_WAIT_MIN_S``)."""
        assert self.link is not None
        lc = self.cfg.link
        wait_s = lc.heartbeat_wait_s
        if self.duration_s is not None:
            wait_s = min(wait_s, max(self.duration_s, DURATION_WAIT_MIN_S))
        hb = await self.link.wait_for(lambda m: m.get_type() == "HEARTBEAT", wait_s)
        if hb is None:
            raise CommandError(f"no HEARTBEAT from vehicle {lc.vehicle_system}/{lc.vehicle_component} "
                               f"on {lc.connection} within {wait_s:g} s", exit_code=1)
        self._note(f"vehicle {lc.vehicle_system}/{lc.vehicle_component} type {hb.type} autopilot "
                   f"{hb.autopilot} mode {hb.custom_mode}{' armed' if self.vehicle.armed else ''}")

    async def _request_streams(self) -> None:
        assert self.link is not None
        lc = self.cfg.link
        await preflight.request_streams(self.link, self.rates.requested, lc, self._note)
        expect_ekf, expect_gps = await preflight.request_readiness(self.link, lc, self._note)
        self.monitor.readiness.expect_ekf = self.monitor.readiness.expect_ekf or expect_ekf
        self.monitor.readiness.expect_gps = self.monitor.readiness.expect_gps or expect_gps

    def _rerequest_streams(self) -> None:
        """A rebooted autopilot forgot the stream rates: ask again (one request at a time)."""
        if not self._ready or (self._rerequest is not None and not self._rerequest.done()):
            return
        with contextlib.suppress(RuntimeError):  # no running event loop (handler used directly)
            self._rerequest = asyncio.get_running_loop().create_task(self._request_streams())
            self._tasks.append(self._rerequest)

    async def _monitor_rates(self) -> None:
        """Measure achieved stream rates on the service clock; re-request what falls short."""
        assert self.link is not None
        window_s = self.cfg.link.rate_check_s
        t_next = self.clock.now_ns()
        self.rates.reset()
        while True:
            t_next += round(window_s * 1e9)
            await self.clock.sleep_until(t_next)
            check = self.rates.check(window_s)
            for line in check.lines:
                self._stderr(line)
            if check.short:
                await preflight.request_streams(self.link, {i: self.rates.requested[i] for i in check.short},
                                                self.cfg.link, self._note)

    async def _wait_ready(self) -> None:
        """A valid pose the vehicle stands by (EKF / GPS flags), within ``link.ready_timeout_s``;
        what is missing is shown after ``READY_QUIET_S`` and whenever it changes."""
        lc = self.cfg.link
        t0 = time.monotonic()
        said: list[str] | None = None
        self._idle_stepping = self.lockstep
        try:
            while True:
                self._drop_silent_expectations(time.monotonic() - t0)
                missing = self.monitor.missing()
                if self.pose.accepted == 0 or (not missing and (self.pose.latest is None or not self._origin_ok)):
                    missing.append(f"no valid pose (rejected: {dict(self.pose.rejects) or 'none'})")
                if not missing:
                    return
                waited = time.monotonic() - t0
                if waited >= lc.ready_timeout_s:
                    raise CommandError(f"vehicle position not ready within {lc.ready_timeout_s:g} s: "
                                       + ", ".join(missing), exit_code=1)
                brief = [m.split(" (")[0] for m in missing]
                if waited >= READY_QUIET_S and brief != said:
                    self._note("waiting for the vehicle's position: " + ", ".join(missing))
                    said = brief
                await asyncio.sleep(READY_POLL_S)
        finally:
            self._idle_stepping = False

    def _drop_silent_expectations(self, waited_s: float) -> None:
        """A readiness stream the vehicle accepted but does not send within ``READINESS_GRACE_S``
        is not waited for (an ACK can be another client's: it does not name the message)."""
        r = self.monitor.readiness
        if waited_s < READINESS_GRACE_S:
            return
        for attr, value, name in (("expect_ekf", r.ekf_flags, "EKF_STATUS_REPORT"),
                                  ("expect_gps", r.gps_fix, "GPS_RAW_INT")):
            if getattr(r, attr) and value is None:
                setattr(r, attr, False)
                self._note(f"vehicle accepted {name} but sends none within {READINESS_GRACE_S:g} s: "
                           "not waiting for it", "warning")

    def _say_model(self) -> None:
        """Which model the observer, the law and the anti-windup use (and the actuator map)."""
        m, act = self.cfg.model, self.cfg.actuation
        text = (f"controller model: m11 {m.m11:g} kg, m22 {m.m22:g} kg, m33 {m.m33:g} kg m^2, "
                f"damping X {m.Xu:g}+{m.Xuu:g}|u|, Y {m.Yv:g}+{m.Yvv:g}|v|, N {m.Nr:g}+{m.Nrr:g}|r|; "
                f"actuation {act.map}" + ("" if act.map == "linear" else
                                          f" (gain {act.thrusters.gain:g}, {act.thrusters.curve.kind})"))
        self._note(text)
        if m == ModelConfig():
            self._note("the controller model is the built-in paper vessel (25.8 kg), not your vehicle: "
                       "set the model section or pass --model FILE (auvftc calibrate / identify)", "warning")

    async def _start(self) -> None:
        assert self.link is not None
        lc = self.cfg.link
        self._say_model()
        self._spawn(self._heartbeats())
        if lc.timesync_rate_hz > 0:
            self._spawn(self._timesync_requests(lc.timesync_rate_hz))
        await self._wait_vehicle()
        await preflight.check_gcs_sysid(self.link, lc, self._note)
        await self._request_streams()
        await preflight.mode_and_arm(self.link, lc, self._note, vehicle_says=self.monitor.warning_since)
        await self._wait_ready()
        if self.pose.origin is not None:
            self._note(f"NED origin {self.pose.origin[0]:.7f}, {self.pose.origin[1]:.7f}")
            self._record_origin("start")
        self._ready = True
        self.monitor.mark_started()
        self.notifier.notify("READY=1")
        self._spawn(self._monitor_rates())

    def _spawn(self, coro: Any) -> None:
        self._tasks.append(asyncio.create_task(coro))

    def _pet_watchdog(self) -> None:
        if self._watchdog_s is not None and time.monotonic() >= self._next_watchdog:
            self.notifier.notify("WATCHDOG=1")
            self._next_watchdog = time.monotonic() + self._watchdog_s

    # ------------------------------------------------------------------ signals
    def _signals(self, install: bool) -> None:
        loop = asyncio.get_running_loop()
        handlers = {signal.SIGTERM: self._request_stop, signal.SIGINT: self._sigint,
                    signal.SIGUSR1: lambda: self._operator(True), signal.SIGUSR2: lambda: self._operator(False)}
        for sig, handler in handlers.items():
            if install:
                loop.add_signal_handler(sig, handler)
            else:
                loop.remove_signal_handler(sig)

    def stop(self) -> None:
        """End the run as SIGTERM does (neutral, log finished): a pilot whose plan is over."""
        self._request_stop()

    def _request_stop(self) -> None:
        if self._stop is not None:
            self._stop.set()

    def _sigint(self) -> None:
        self._sigints += 1
        if self._sigints > 1:
            self.deadline.shorten(SECOND_SIGNAL_S)  # hurry, but still neutral + log finished
        self._request_stop()

    def _operator(self, stop: bool) -> None:
        self.operator_stop = stop
        if not stop:
            self.authority.resume()
            self.anchor.resume()
            self.failsafe.reset()
        self.event("operator stop" if stop else "operator resume", "warning" if stop else "info")

    # ------------------------------------------------------------------ run
    async def _open(self, stack: contextlib.AsyncExitStack) -> None:
        """Acquire the resources in order; each one's release goes on ``stack``."""
        cfg, lc = self.cfg, self.cfg.link
        if lc.signing_key_file:
            self.signing = open_signing(lc.signing_key_file, state_dir=lc.signing_state_dir)
            stack.callback(self.signing.close)  # persist the final timestamp
        link = MavlinkLink(lc.connection, source_system=lc.source_system, source_component=lc.source_component,
                           vehicle_system=lc.vehicle_system, vehicle_component=lc.vehicle_component,
                           clock_ns=self.clock.now_ns, signing=self.signing)
        link.handlers.append(self._on_vehicle)
        link.on_foreign = self._on_foreign
        await link.open()
        unix_offset = None if self.lockstep else time.time_ns() - time.monotonic_ns()
        try:
            self.recorder = Recorder(cfg.recorder, cfg, run_name=self.run_name, unix_offset_ns=unix_offset,
                                     on_error=self._recorder_error, wait_when_full=self.lockstep)
        except RecorderError as exc:
            link.close()
            raise CommandError(str(exc)) from None
        for tap in self.taps:
            self.recorder.add_tap(tap)
        stack.callback(self._close_recorder)
        self.link = link
        link.on_raw = self.recorder.write_raw  # no frame can arrive in between: no await since open()
        self.loop.recorder = self.recorder
        stack.callback(link.close)
        stack.push_async_callback(self._cancel_tasks)
        stack.callback(self._stop_commanding)

    def _stop_commanding(self) -> None:
        """First step of every stop: neutral (if we were commanding), STOPPING=1."""
        self.deadline.start()
        self.notifier.notify("STOPPING=1")
        commanding = self.loop.last_setpoint is not None
        if commanding:
            # the last setpoint from now on: a repeated lockstep marker resends neutral, not a command
            self.loop.last_setpoint = manual_control(NEUTRAL, self.cfg.link.vehicle_system)
            self._send_setpoint(self.loop.last_setpoint)
        with contextlib.suppress(Exception):
            self.event("stopping: neutral sent" if commanding else "stopping")

    async def _cancel_tasks(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await asyncio.sleep(0)

    def _close_recorder(self) -> None:
        assert self.recorder is not None
        self.recorder_stats = self.recorder.close(timeout=max(0.05, self.deadline.left_s() - 0.2))

    async def _main(self) -> None:
        await self._start()
        self.gc.freeze()  # start-up's objects out of the collector's way (service/gcwatch.py)
        self._tracking_since = time.monotonic()
        with self.gc:  # "tracking at" once the first tick has run (and is on /loop): control has begun
            await self.loop.run(self.duration_s, started=lambda: self.event(
                f"tracking at {self.cfg.controller.rate_hz:g} Hz ({'lockstep' if self.lockstep else 'realtime'})"))

    async def run(self) -> dict[str, Any]:
        """Start up, track until the duration ends or a signal; returns the run's stats."""
        self._stop = asyncio.Event()
        self._signals(True)
        try:
            async with contextlib.AsyncExitStack() as stack:
                await self._open(stack)
                main = asyncio.create_task(self._main())
                stop = asyncio.create_task(self._stop.wait())
                try:
                    await asyncio.wait({main, stop}, return_when=asyncio.FIRST_COMPLETED)
                    if main.done():
                        main.result()  # raises the start-up error, if any
                    else:
                        main.cancel()
                        with contextlib.suppress(asyncio.CancelledError):
                            await main
                finally:
                    stop.cancel()
        finally:
            self.deadline.done()
            self._signals(False)
        return self.stats()

    def stats(self) -> dict[str, Any]:
        files = self.recorder_stats["files"]
        return {"event": "stopped", "log": files[-1] if files else None, "ticks": self.loop.ticks,
                "missed_deadlines": self.loop.missed,
                "failsafe_transitions": len(self.failsafe.transitions),
                "failsafe_state": self.failsafe.state,
                "pose": {"accepted": self.pose.accepted, "rejects": dict(self.pose.rejects),
                         "out_of_order": self.pose.out_of_order,
                         "relocations": self.pose.relocations, "coasting_ticks": self.loop.coasting},
                "link": None if self.link is None else self.link.stats(), "conflicts": self.authority.conflicts,
                "conflict_sources": sorted(self.authority.sources), "setpoints_suppressed": self.setpoints_suppressed,
                "reboots": self.monitor.reboots, "rates_hz": self.rates.achieved,
                "statustexts": self.monitor.statustexts, "origin_resets": self.monitor.resets,
                "reanchors": self.anchor.reanchors,
                "vehicle_time": self._vehicle_time_stats(),
                "delay_compensation": self.loop.ap.delay_stats(), "schedule": self.loop.latency_stats(),
                "velocity": self._velocity_stats(), "gc": self.gc.stats(),
                "tracking_wall_s": None if self._tracking_since is None else time.monotonic() - self._tracking_since,
                "recorder": self.recorder_stats}

    def _velocity_stats(self) -> dict[str, Any]:
        """Which velocity the controller used (``observer.velocity_source``): tracking ticks per
        source (a stale or missing report falls back to the observer), the reports' checks."""
        return {"source": self.cfg.observer.velocity_source, "ticks": dict(self.loop.ap.velocity_ticks),
                "accepted": self.velocity.accepted, "rejects": dict(self.velocity.rejects)}

    def _vehicle_time_stats(self) -> dict[str, Any]:
        """The vehicle clock estimate and the ages of the accepted position fixes [ms]."""
        est, vc = self.vclock.estimate, self.vclock
        return {"source": None if est is None else est.source,
                "offset_ms": None if est is None else est.offset_ns / 1e6,
                "uncertainty_ms": None if est is None else est.uncertainty_ns / 1e6,
                "drift_ppm": None if est is None else est.drift_ppm,
                "timesync_replies": vc.replies, "ignored": vc.ignored, "steps": vc.steps,
                "stream_steps": self.monitor.clock_steps,
                "pose_age_ms": ms_quantiles(self._pose_age_ns)}
