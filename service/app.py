"""The companion service (``auvftc run``, ``auvftc/commands/run.py``): the composition root.

This module only wires the pieces; each is a pure state machine or a small async routine with
its own tests: ``pose.PoseDecoder`` (fixes -> NED pose) in ``position_input.PositionInput`` (the
NED origin, ``origin.FrameAnchor``: hold and re-anchor across an origin reset),
``supervision.VehicleMonitor`` (HEARTBEAT, reboot, STATUSTEXT, EKF/GPS readiness, origin resets;
the messages decoded by ``decode``), ``authority.CommandAuthority`` (other MANUAL_CONTROL sources),
``streams.Streams`` (requests, achieved rates), ``vehicle_time.VehicleTime`` (TIMESYNC, the
vehicle clock), ``preflight`` (HEARTBEAT, sysid check, mode/arm with retries, readiness, the
model), ``events.EventLog`` (stderr, ``/log`` with its ``codes.Code``, STATUSTEXT),
``signals`` (signals, the stop's deadline), ``failsafe.Failsafe`` and ``loop.ControlLoop``.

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
re-based and control goes on (``supervision.VehicleMonitor``; the rule in ``decode``).

Command authority: a MANUAL_CONTROL for our vehicle from any other source is a conflict,
reported (log + STATUSTEXT, once per source); ``failsafe.conflict_action: stop`` also stops
commanding (hold, nothing sent to the vehicle, no neutral and no disarm) until operator resume.

Signing (``link.signing_key_file``, ``service/io/signing.py``): key checked before anything is
opened (a group/world-readable key is a one-line error, exit 2), outgoing frames signed, the
timestamp persisted in ``link.signing_state_dir`` (or next to the key) and refreshed with the
HEARTBEAT; unsigned, wrongly signed and replayed frames rejected and counted (stats
``link.signing``).

Signals (``signals``): SIGTERM/SIGINT -> graceful stop within ``SHUTDOWN_S``: neutral setpoint (if we were
commanding), STOPPING=1, tasks cancelled, log finished, exit 0. A second SIGINT shortens the
deadline to ``SECOND_SIGNAL_S`` but still sends neutral and finishes the log; only a stop that
overruns its deadline is cut short (one line on stderr, exit 1; the log stays recoverable with
``auvftc log recover``). SIGUSR1 = operator stop (neutral, hold), SIGUSR2 = operator resume
(also leaves a latched failsafe stop, a conflict stop or an origin-reset stop). The simulator's
ground truth (DEBUG_FLOAT_ARRAY "SIM_STATE") is recorded to ``/truth`` and never used for control.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Coroutine, Sequence
from typing import Any

from auvftc import config as config_mod
from auvftc.contract import TRUTH_NAME, manual_control
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service import preflight
from auvftc.service.authority import CommandAuthority
from auvftc.service.clock import ManualClock, MonotonicClock
from auvftc.service.codes import Code
from auvftc.service.core.interfaces import Pilot
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.core.velocity import POSITION_MSGS, VelocityReports
from auvftc.service.decode import text_field
from auvftc.service.events import EventLog
from auvftc.service.failsafe import Failsafe
from auvftc.service.gcwatch import GcWatch
from auvftc.service.heartbeat import heartbeats
from auvftc.service.inputs import check_inputs
from auvftc.service.io import topics
from auvftc.service.io.mavlink_link import MavlinkLink, Message, parse_connection
from auvftc.service.io.recorder import Recorder, RecorderError
from auvftc.service.io.sdnotify import SdNotifier
from auvftc.service.io.signing import open_signing
from auvftc.service.lockstep import StepMarkers
from auvftc.service.loop import ControlLoop
from auvftc.service.origin import FrameAnchor
from auvftc.service.pose import PoseDecoder
from auvftc.service.position_input import PositionInput
from auvftc.service.run_stats import run_stats
from auvftc.service.signals import Operator, ShutdownDeadline
from auvftc.service.step import NEUTRAL
from auvftc.service.streams import Streams
from auvftc.service.supervision import CLOCK_STEP, REBOOT, RESET, STATUSTEXT, VehicleMonitor
from auvftc.service.vehicle_time import STAMPED, VehicleTime


class Service:
    """One run of the companion service: validate, build, start up, track, shut down."""

    def __init__(self, cfg: Config, *, lockstep: bool = False, duration_s: float | None = None,
                 quiet: bool = False, pilot: Pilot | None = None, run_name: str = "run",
                 taps: Sequence[Callable[[str, int, bytes], None]] = ()):
        """Checks every input and builds the pure pieces; opens nothing (see :meth:`run`).

        ``pilot``: what computes each tick (default: the ``TrackingPilot`` of the config);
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
        self.run_name = run_name
        self.clock: ManualClock | MonotonicClock = ManualClock() if lockstep else MonotonicClock()
        # resources, opened by run()
        self.signing: Any = None
        self.link: MavlinkLink | None = None
        self.recorder: Recorder | None = None
        self.recorder_stats: dict[str, Any] = {"files": []}
        # pure pieces
        self.events = EventLog(self.clock.now_ns, quiet)
        self.monitor = VehicleMonitor()
        self.vehicle = self.monitor.status
        self.vehicle.heartbeat_grace_s = lc.heartbeat_grace_s
        self.pose = PoseDecoder(cfg)
        self.anchor = FrameAnchor(lc.origin_reset_action, shift=lc.origin_lat_deg is None)
        self.positions = PositionInput(lc.origin_lat_deg is not None, self.pose, self.anchor, self.monitor,
                                       self.events, self.clock.now_ns)
        self.authority = CommandAuthority(lc.vehicle_system, cfg.failsafe.conflict_action)
        self.streams = Streams(lc, config_mod.to_dict(lc.stream_rates), self.clock, self.monitor.readiness,
                               self.events.startup, self.events.stderr)
        self.failsafe = Failsafe(cfg)
        self.velocity = VelocityReports(cfg)  # the vehicle's own velocity (observer.velocity_source)
        self.notifier = SdNotifier()
        self.setpoints_suppressed = 0
        self.tracking_since: float | None = None  # wall time the control loop started
        self.deadline = ShutdownDeadline()
        self.operator = Operator(self.deadline, self.events, self._resume)
        pilot = pilot or TrackingPilot(cfg, stick=True)
        self.time = VehicleTime(self.clock.now_ns, self.events, None if lockstep or cfg.observer.setpoint_delay_s
                                is not None else pilot.set_setpoint_delay)
        self.loop = ControlLoop(cfg, self.clock, pilot, self.failsafe, pose=self.positions.pose,
                                vehicle=self.vehicle, send=self._send_setpoint, recorder=None, event=self.events,
                                on_healthy=self.notifier.pet_watchdog, operator_stop=lambda: self.operator.stopped,
                                lockstep=lockstep, gate=self.pose, sample_time=self.time.vclock.sample_time_ns,
                                velocity=None if cfg.observer.velocity_source == "observer" else self.velocity.latest)
        self.markers = StepMarkers(self.clock, self.loop, lc.vehicle_system, self._send_setpoint) \
            if isinstance(self.clock, ManualClock) else None
        self._tasks: list[asyncio.Task[None]] = []
        self.gc = GcWatch()

    # ------------------------------------------------------------------ input
    def _on_vehicle(self, m: Message, t_ns: int) -> None:
        """Every message from the vehicle, to the pieces that read it."""
        kind = m.get_type()
        self.streams.rates.count(m.get_msgId())
        for note in self.monitor.on_message(m, time.monotonic(), t_ns):  # (re-bases a stepped stamp in m)
            if note.kind == STATUSTEXT:
                self.events.log(t_ns, note.kind, note.text, note.level, name="vehicle")
                if note.screen:
                    self.events.stderr(f"vehicle: {note.text}")
            elif note.kind in (REBOOT, CLOCK_STEP):
                self.events(note.kind, note.text, note.level, statustext=note.kind == REBOOT)
                if note.kind == REBOOT:
                    self.streams.rerequest(self._spawn)
            elif note.kind == RESET:
                self.positions.origin_reset(note.text)
        if kind in STAMPED:
            self.time.on_stamped(m, t_ns)
        if kind == "SYSTEM_TIME" and self.lockstep:
            self.markers(m.time_boot_ms * 1_000_000)
        elif kind == "TIMESYNC":
            self.time.on_timesync(m, t_ns)
        elif kind == "DEBUG_FLOAT_ARRAY" and text_field(m.name) == TRUTH_NAME and self.recorder is not None:
            t_log = m.time_usec * 1000 if self.lockstep else t_ns
            d = m.data  # 4-DOF: z, w at [17], [18] (contract.TRUTH_FIELDS_4DOF)
            eta, nu = (d[0:3], d[3:6]) if self.cfg.dof == 3 else ((*d[0:3], d[17]), (*d[3:6], d[18]))
            self.recorder.write("/truth", t_log, topics.truth_message(m.time_usec / 1e6, eta, nu))
        elif kind == "GLOBAL_POSITION_INT" and self.recorder is not None:
            self.recorder.write("/location", t_ns, topics.location_message(t_ns, m.lat, m.lon, m.alt))
        if kind in self.velocity.kinds:
            self.velocity.on_message(m, t_ns)
        position = kind == POSITION_MSGS[self.pose.source]
        if position:
            if self.positions.on_fix(m, t_ns) is not None:
                self.time.fix_accepted(m.time_boot_ms, t_ns)
        else:
            self.positions.on_message(m, t_ns)
        if position or kind == "ATTITUDE":
            self.loop.pose_arrived()

    def _on_foreign(self, m: Message) -> None:
        """Another system talking: a MANUAL_CONTROL for our vehicle is a conflict."""
        if m.get_type() != "MANUAL_CONTROL":
            return
        conflict = self.authority.on_manual_control(m.get_srcSystem(), m.get_srcComponent(), m.target,
                                                    time.monotonic())
        if conflict is not None:
            self.events(Code.COMMAND_CONFLICT, conflict.text, "warning")
            if conflict.stop:
                self.operator.stopped = True

    def _send_setpoint(self, msg: Message) -> None:
        """The loop's output (MANUAL_CONTROL, the failsafe's disarm): all withheld while a
        conflict or an origin-reset stop is in force (never disarm a vehicle another pilot is flying)."""
        if self.authority.stopped or self.anchor.stopped or self.link is None:
            self.setpoints_suppressed += 1
            return
        self.link.send(msg)

    def _resume(self) -> None:
        """Operator resume: every latched stop is left."""
        self.authority.resume()
        self.anchor.resume()
        self.failsafe.reset()

    # ------------------------------------------------------------------ start-up
    async def _start(self) -> None:
        assert self.link is not None
        lc, note = self.cfg.link, self.events.startup
        preflight.say_model(self.cfg.model, self.cfg.actuation, self.events.note)
        self._spawn(heartbeats(self.link, lambda: self.failsafe.state, self.signing))
        if lc.timesync_rate_hz > 0:
            self._spawn(self.time.requests(lc.timesync_rate_hz))
        await preflight.wait_vehicle(self.link, lc, note, self.duration_s)
        await preflight.check_gcs_sysid(self.link, lc, note)
        await self.streams.request()
        await preflight.mode_and_arm(self.link, lc, note, vehicle_says=self.monitor.warning_since)
        if self.markers is not None:
            self.markers.idle = True
        try:
            await preflight.wait_ready(lc, self.monitor, self.pose, lambda: self.positions.origin_ok, note)
        finally:
            if self.markers is not None:
                self.markers.idle = False
        if self.pose.origin is not None:
            note(f"NED origin {self.pose.origin[0]:.7f}, {self.pose.origin[1]:.7f}")
            self.positions.record_origin("start")
        self.positions.ready = self.streams.ready = True
        self.monitor.mark_started()
        self.notifier.notify("READY=1")
        self._spawn(self.streams.monitor())

    def _spawn(self, coro: Coroutine[Any, Any, None]) -> asyncio.Task[None]:
        task = asyncio.create_task(coro)
        self._tasks.append(task)
        return task

    def stop(self) -> None:
        """End the run as SIGTERM does (neutral, log finished): a pilot whose plan is over."""
        self.operator.request_stop()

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
                                     on_error=self.events.recorder_error, wait_when_full=self.lockstep)
        except RecorderError as exc:
            link.close()
            raise CommandError(str(exc)) from None
        for tap in self.taps:
            self.recorder.add_tap(tap)
        stack.callback(self._close_recorder)
        self.link = self.events.link = self.time.link = self.streams.link = link
        link.on_raw = self.recorder.write_raw  # no frame can arrive in between: no await since open()
        self.loop.recorder = self.events.recorder = self.time.recorder = self.positions.recorder = self.recorder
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
            self.events(Code.STOPPING, "stopping: neutral sent" if commanding else "stopping")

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
        self.tracking_since = time.monotonic()
        with self.gc:  # "tracking at" once the first tick has run (and is on /loop): control has begun
            await self.loop.run(self.duration_s, started=lambda: self.events(
                Code.TRACKING, f"tracking at {self.cfg.controller.rate_hz:g} Hz "
                f"({'lockstep' if self.lockstep else 'realtime'})"))

    async def run(self) -> dict[str, Any]:
        """Start up, track until the duration ends or a signal; returns the run's stats."""
        self.operator.install()
        try:
            async with contextlib.AsyncExitStack() as stack:
                await self._open(stack)
                main = asyncio.create_task(self._main())
                assert self.operator.stop_requested is not None
                stop = asyncio.create_task(self.operator.stop_requested.wait())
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
            self.operator.install(False)
        return self.stats()

    def stats(self) -> dict[str, Any]:
        """The run's stats (``run_stats``; ``auvftc run`` prints them as JSON)."""
        return run_stats(self)
