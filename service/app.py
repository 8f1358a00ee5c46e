"""`auvftc run`: the companion service, composition root (SPEC §5, §6).

``auvftc run --config FILE [--duration S] [--log-dir DIR] [--lockstep] [--connection URL]``

Data flow, one way: link -> decode (pose) -> ``ControlLoop.tick`` (failsafe, Autopilot,
saturation) -> MANUAL_CONTROL -> link; the recorder listens at each step.

Start-up: open the link and send HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER,
MAV_AUTOPILOT_INVALID, ``link.source_system``/``source_component``); wait for the vehicle's
HEARTBEAT (``link.heartbeat_wait_s``, else exit 1 with a one-line reason); preflight: say
from which sysid MANUAL_CONTROL goes out and compare with the vehicle's SYSID_MYGCS /
MAV_GCS_SYSID when it answers PARAM_REQUEST_READ (a mismatch is an error); request stream
rates with MAV_CMD_SET_MESSAGE_INTERVAL (ACK checked; achieved rates measured every
``link.rate_check_s`` and re-requested when below 80 %); optionally MANUAL mode and arm
(``link.set_manual_on_start``, ``link.arm_on_start``, confirmed by HEARTBEAT); wait for the
first valid pose; systemd READY=1; then track.

``--lockstep``: the service clock is a ``ManualClock`` set from the vehicle's SYSTEM_TIME
(sim time, the SITL plant's step marker), so the loop ticks once per plant step and
``--duration`` is sim time; a repeated marker (our setpoint was lost) re-sends the last one.
Heartbeat loss is judged on wall time in both modes.

Vehicle reboot: a stream's ``time_boot_ms`` going back by more than 1 s marks the vehicle
disarmed and in no mode (event "vehicle reboot detected"): neutral until its HEARTBEAT reports
armed in MANUAL again (the service never re-arms by itself); stream rates are re-requested.

Command authority: a MANUAL_CONTROL for our vehicle from any other source is a conflict,
reported (log + STATUSTEXT, once per source); ``failsafe.conflict_action: stop`` also stops
commanding (hold, nothing sent to the vehicle, no neutral and no disarm) until operator resume.

Signing (``link.signing_key_file``, ``service/io/signing.py``): key checked at start (a
group/world-readable key is a one-line error, exit 2), outgoing frames signed, the timestamp
persisted in ``link.signing_state_dir`` (or next to the key) and refreshed with the HEARTBEAT;
unsigned, wrongly signed and replayed frames rejected and counted (stats ``link.signing``).

Signals: SIGTERM/SIGINT -> neutral setpoint, STOPPING=1, log finished, exit 0 (a second
SIGINT exits at once, code 130); SIGUSR1 = operator stop (neutral, hold), SIGUSR2 = operator
resume (also leaves a latched failsafe stop). The simulator's ground truth (DEBUG_FLOAT_ARRAY
"SIM_STATE") is recorded to ``/truth`` and never used for control.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import signal
import sys
import time
from collections import Counter
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc.contract import GCS_PARAMS, MODE_MANUAL, TRUTH_NAME, manual_control
from auvftc.errors import CommandError
from auvftc.schema import Config, ModelConfig
from auvftc.service.clock import ManualClock, MonotonicClock
from auvftc.service.core.autopilot import Autopilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.io import topics
from auvftc.service.io.mavlink_link import MavlinkLink, Message
from auvftc.service.io.recorder import Recorder, RecorderError
from auvftc.service.io.sdnotify import SdNotifier
from auvftc.service.io.signing import open_signing
from auvftc.service.loop import NEUTRAL, ControlLoop, VehicleStatus
from auvftc.service.pose import PoseDecoder

HEARTBEAT_S = 1.0
SHUTDOWN_S = 2.0
GIL_SWITCH_S = 0.0005
RATE_SHORTFALL = 0.8
REBOOT_BACK_MS = 1000  # a vehicle time_boot_ms this far behind the last one of its stream = reboot
BOOT_WRAP_MS = 2**32  # time_boot_ms is uint32 (wraps after 49.7 days)
CONFLICT_QUIET_S = 2.0  # a MANUAL_CONTROL source silent this long, seen again = a new conflict
SEVERITY = {"info": mavlink.MAV_SEVERITY_INFO, "warning": mavlink.MAV_SEVERITY_WARNING,
            "error": mavlink.MAV_SEVERITY_ERROR}


class Service:
    """One run of the companion service: build, start up, track, shut down."""

    def __init__(self, cfg: Config, *, lockstep: bool = False, duration_s: float | None = None,
                 quiet: bool = False, pilot: Any = None, run_name: str = "run"):
        """``pilot``: what computes each tick (default: the ``Autopilot`` of the config);
        ``auvftc calibrate`` passes its manoeuvre plan."""
        # the recorder's writer thread holds the GIL while encoding: hand it back quickly so
        # the loop wakes on time (the default 5 ms switch interval shows up as lateness)
        sys.setswitchinterval(GIL_SWITCH_S)
        self.cfg = cfg
        self.lockstep = lockstep
        self.duration_s = duration_s
        self.quiet = quiet
        self.clock: ManualClock | MonotonicClock = ManualClock() if lockstep else MonotonicClock()
        lc = cfg.link
        # before the recorder: a bad key file is a one-line error (exit 2) with no log left behind
        self.signing = None if not lc.signing_key_file else open_signing(
            lc.signing_key_file, state_dir=lc.signing_state_dir)
        unix_offset = None if lockstep else time.time_ns() - time.monotonic_ns()
        self.recorder_stats: dict[str, Any] = {"files": []}
        try:
            self.recorder = Recorder(cfg.recorder, cfg, run_name=run_name, unix_offset_ns=unix_offset,
                                     on_error=self._recorder_error)
        except RecorderError as exc:
            raise CommandError(str(exc)) from None
        self.link = MavlinkLink(lc.connection, source_system=lc.source_system,
                                source_component=lc.source_component,
                                vehicle_system=lc.vehicle_system,
                                vehicle_component=lc.vehicle_component,
                                clock_ns=self.clock.now_ns, signing=self.signing,
                                on_raw=self.recorder.write_raw)
        self.link.handlers.append(self._on_vehicle)
        self.link.on_foreign = self._on_foreign
        self.pose = PoseDecoder(cfg)
        self.vehicle = VehicleStatus()
        self.failsafe = Failsafe(cfg)
        self.notifier = SdNotifier()
        wd = self.notifier.watchdog_interval_s()
        self._watchdog_s = None if wd is None else wd / 2
        self._next_watchdog = 0.0
        self.operator_stop = False
        self._tracking_since: float | None = None  # wall time the control loop started
        self.loop = ControlLoop(cfg, self.clock, pilot or Autopilot(cfg, stick=True), self.failsafe,
                                pose=lambda: self.pose.latest, vehicle=self.vehicle,
                                send=self._send_setpoint, recorder=self.recorder, event=self.event,
                                on_healthy=self._pet_watchdog,
                                operator_stop=lambda: self.operator_stop)
        self.conflicts = 0
        self.conflict_sources: dict[str, float] = {}  # "sysid/compid" -> time.monotonic() last seen
        self.conflict_stop = False  # conflict_action "stop" fired: no MANUAL_CONTROL until resume
        self.setpoints_suppressed = 0
        self.reboots = 0
        self._boot_ms: dict[int, int] = {}  # msg id -> last time_boot_ms of that stream
        self._rerequest: asyncio.Task[None] | None = None
        self.requested: dict[int, float] = {
            getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): rate
            for name, rate in config_mod.to_dict(lc.stream_rates).items() if rate > 0}
        self.counts: Counter[int] = Counter()
        self.achieved: dict[str, float] = {}
        self._first_pose = asyncio.Event()
        self._stop = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._sigints = 0

    # ------------------------------------------------------------------ events
    def _recorder_error(self, msg: str) -> None:
        """A logging failure is reported; the controller keeps flying (issue 7)."""
        self._stderr(msg if msg.startswith("recorder") else f"recorder: {msg}")

    def _stderr(self, text: str) -> None:
        if not self.quiet:
            print(f"auvftc run: {text}", file=sys.stderr, flush=True)

    def event(self, text: str, level: str = "info", statustext: bool = True) -> None:
        """An operator-visible event: stderr, ``/log`` and (optionally) STATUSTEXT."""
        self._stderr(text)
        self.recorder.write("/log", self.clock.now_ns(), topics.log_message(self.clock.now_ns(), text, level))
        if statustext:
            self.link.send(mavlink.MAVLink_statustext_message(
                SEVERITY.get(level, mavlink.MAV_SEVERITY_INFO), f"auvftc: {text}"[:50].encode()))

    # ------------------------------------------------------------------ input
    def _on_vehicle(self, m: Message, t_ns: int) -> None:
        kind = m.get_type()
        self.counts[m.get_msgId()] += 1
        boot_ms = getattr(m, "time_boot_ms", None)
        if boot_ms is not None:
            self._check_reboot(m.get_msgId(), int(boot_ms))
        if kind == "HEARTBEAT":
            self.vehicle.heartbeat_t = time.monotonic()
            self.vehicle.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.vehicle.custom_mode = m.custom_mode
        elif kind == "SYSTEM_TIME" and self.lockstep:
            self._marker(m.time_boot_ms * 1_000_000)
        elif kind == "DEBUG_FLOAT_ARRAY" and _text(m.name) == TRUTH_NAME:
            t_log = m.time_usec * 1000 if self.lockstep else t_ns
            self.recorder.write("/truth", t_log, topics.truth_message(m.time_usec / 1e6, m.data[0:3], m.data[3:6]))
        elif kind == "STATUSTEXT":
            self.recorder.write("/log", t_ns, topics.log_message(t_ns, _text(m.text), "info", name="vehicle"))
        elif kind == "GLOBAL_POSITION_INT":
            self.recorder.write("/location", t_ns, topics.location_message(t_ns, m.lat, m.lon, m.alt))
        if self.pose.on_message(m, t_ns) is not None and not self._first_pose.is_set():
            self._first_pose.set()

    def _check_reboot(self, msg_id: int, boot_ms: int) -> None:
        """A stream's time_boot_ms going back by more than REBOOT_BACK_MS: the vehicle rebooted.

        Per message id (streams have their own sensor latency), not across a uint32 wrap. The
        vehicle is taken as disarmed and in no mode until its next HEARTBEAT says otherwise, so
        the failsafe holds neutral (it requires armed + MANUAL) from this frame on.
        """
        last = self._boot_ms.get(msg_id)
        self._boot_ms[msg_id] = boot_ms
        if last is None or last - boot_ms <= REBOOT_BACK_MS:
            return
        if last > BOOT_WRAP_MS - 60_000 and boot_ms < 60_000:
            return  # the 49.7-day wrap, not a reboot
        self._boot_ms = {msg_id: boot_ms}
        self.reboots += 1
        was = "armed" if self.vehicle.armed else "disarmed"
        self.vehicle.armed = False
        self.vehicle.custom_mode = None
        self.event(f"vehicle reboot detected ({mavlink.mavlink_map[msg_id].msgname} time_boot_ms "
                   f"{last} -> {boot_ms}; was {was}): neutral until armed in MANUAL", "warning")
        # a rebooted autopilot forgot the stream rates: ask again (one request at a time)
        if self.requested and self._first_pose.is_set() and (self._rerequest is None or self._rerequest.done()):
            with contextlib.suppress(RuntimeError):  # no running event loop (handler used directly)
                self._rerequest = asyncio.get_running_loop().create_task(self._request_rates())
                self._tasks.append(self._rerequest)

    def _marker(self, t_ns: int) -> None:
        """Lockstep step marker: advance the clock; a repeat means our setpoint was lost."""
        assert isinstance(self.clock, ManualClock)
        if t_ns > self.clock.now_ns():
            self.clock.set(t_ns)
        elif t_ns == self.clock.now_ns() and self.loop.last_setpoint_t_ns == t_ns:
            self.loop.resend()

    def _on_foreign(self, m: Message) -> None:
        """Another system talking: a MANUAL_CONTROL for our vehicle is a conflict (issue 7).

        Reported (log + STATUSTEXT) the first time each source is seen and again when it comes
        back after CONFLICT_QUIET_S; with ``failsafe.conflict_action: stop`` the service also
        stops commanding: hold (controller frozen) and no MANUAL_CONTROL at all, so it does not
        fight the other pilot, until an operator resume (SIGUSR2).
        """
        if m.get_type() != "MANUAL_CONTROL" or m.target != self.cfg.link.vehicle_system:
            return
        self.conflicts += 1
        src = f"{m.get_srcSystem()}/{m.get_srcComponent()}"
        now = time.monotonic()
        last = self.conflict_sources.get(src)
        self.conflict_sources[src] = now
        if last is not None and now - last < CONFLICT_QUIET_S:
            return
        stop = self.cfg.failsafe.conflict_action == "stop"
        self.event(f"MANUAL_CONTROL also from {src}" + ("; stopping" if stop else ""), "warning")
        if stop:
            self.conflict_stop = True
            self.operator_stop = True

    def _send_setpoint(self, msg: Message) -> None:
        """The loop's output (MANUAL_CONTROL, the failsafe's disarm): all withheld while a
        conflict stopped us (never disarm a vehicle another pilot is flying)."""
        if self.conflict_stop:
            self.setpoints_suppressed += 1
            return
        self.link.send(msg)

    # ------------------------------------------------------------------ start-up
    async def _heartbeats(self) -> None:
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
        lc = self.cfg.link
        hb = await self.link.wait_for(lambda m: m.get_type() == "HEARTBEAT", lc.heartbeat_wait_s)
        if hb is None:
            raise CommandError(f"no HEARTBEAT from vehicle {lc.vehicle_system}/{lc.vehicle_component} "
                               f"on {lc.connection} within {lc.heartbeat_wait_s:g} s", exit_code=1)
        self.event(f"vehicle {lc.vehicle_system}/{lc.vehicle_component} type {hb.type} autopilot "
                   f"{hb.autopilot} mode {hb.custom_mode}{' armed' if self.vehicle.armed else ''}",
                   statustext=False)

    async def _check_gcs_sysid(self) -> None:
        """ArduSub takes MANUAL_CONTROL only from SYSID_MYGCS (4.7+: MAV_GCS_SYSID)."""
        lc = self.cfg.link
        me = lc.source_system
        self.event(f"MANUAL_CONTROL goes from sysid {me} to target {lc.vehicle_system}; "
                   f"the vehicle must have SYSID_MYGCS/MAV_GCS_SYSID = {me}", statustext=False)
        if lc.param_check_timeout_s <= 0:
            return
        waiter = asyncio.ensure_future(self.link.wait_for(
            lambda m: m.get_type() == "PARAM_VALUE" and _text(m.param_id) in GCS_PARAMS,
            lc.param_check_timeout_s))
        for name in GCS_PARAMS:
            self.link.send(mavlink.MAVLink_param_request_read_message(
                lc.vehicle_system, lc.vehicle_component, name.encode(), -1))
        pv = await waiter
        if pv is None:
            self.event(f"preflight: vehicle did not report {' / '.join(GCS_PARAMS)}; sysid {me} not verified",
                       "warning", statustext=False)
        elif round(pv.param_value) != me:
            raise CommandError(f"vehicle {_text(pv.param_id)} = {round(pv.param_value)} but MANUAL_CONTROL "
                               f"is sent from sysid {me}: set link.source_system or the vehicle parameter")
        else:
            self.event(f"preflight: vehicle {_text(pv.param_id)} = {me}: OK", statustext=False)

    async def _request_rates(self, only: list[int] | None = None) -> None:
        timeout = self.cfg.link.command_timeout_s
        for msg_id, rate in self.requested.items():
            if only is not None and msg_id not in only:
                continue
            result = await self.link.command_ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate,
                                                 timeout=timeout, tries=self.cfg.link.command_tries)
            name = mavlink.mavlink_map[msg_id].msgname
            if result != mavlink.MAV_RESULT_ACCEPTED:
                self.event(f"{name} at {rate:g} Hz: " + (
                    self._no_ack("MAV_CMD_SET_MESSAGE_INTERVAL") if result is None else f"result {result}"),
                           "warning", statustext=False)

    async def _monitor_rates(self) -> None:
        """Measure achieved stream rates on the service clock; re-request what falls short."""
        window_ns = round(self.cfg.link.rate_check_s * 1e9)
        t_next = self.clock.now_ns()
        self.counts.clear()
        while True:
            t_next += window_ns
            await self.clock.sleep_until(t_next)
            counts, self.counts = self.counts, Counter()
            short = []
            for msg_id, rate in self.requested.items():
                got = counts[msg_id] / (window_ns / 1e9)
                name = mavlink.mavlink_map[msg_id].msgname
                if name not in self.achieved or got < RATE_SHORTFALL * rate:
                    self._stderr(f"{name}: {got:.1f} Hz (requested {rate:g} Hz)")
                self.achieved[name] = got
                if got < RATE_SHORTFALL * rate:
                    short.append(msg_id)
            if short:
                await self._request_rates(short)

    def _no_ack(self, command: str) -> str:
        lc = self.cfg.link
        return (f"no COMMAND_ACK for {command} after {lc.command_tries} "
                f"{'try' if lc.command_tries == 1 else 'tries'} ({lc.command_timeout_s:g} s each)")

    async def _mode_and_arm(self) -> None:
        lc = self.cfg.link
        timeout, tries = lc.command_timeout_s, lc.command_tries
        if lc.set_manual_on_start:
            result = await self.link.command_ack(mavlink.MAV_CMD_DO_SET_MODE,
                                                 mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_MANUAL,
                                                 timeout=timeout, tries=tries)
            if result is None:
                raise CommandError(f"MANUAL mode: {self._no_ack('MAV_CMD_DO_SET_MODE')}", exit_code=1)
            if result != mavlink.MAV_RESULT_ACCEPTED:
                raise CommandError(f"vehicle refused MANUAL mode (MAV_RESULT {result})", exit_code=1)
        if lc.arm_on_start:
            result = await self.link.command_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=timeout,
                                                 tries=tries)
            if result is None:
                raise CommandError(f"arming: {self._no_ack('MAV_CMD_COMPONENT_ARM_DISARM')}", exit_code=1)
            if result != mavlink.MAV_RESULT_ACCEPTED:
                raise CommandError(f"vehicle refused to arm (MAV_RESULT {result})", exit_code=1)
        if lc.set_manual_on_start or lc.arm_on_start:
            # a lossy link may drop a few beats: wait as long as the commands may have taken
            wait_s = max(lc.heartbeat_timeout_s, min(lc.heartbeat_wait_s, tries * timeout))
            hb = await self.link.wait_for(
                lambda m: m.get_type() == "HEARTBEAT"
                and (not lc.arm_on_start or m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                and (not lc.set_manual_on_start or m.custom_mode == MODE_MANUAL), wait_s)
            if hb is None:
                raise CommandError(f"vehicle HEARTBEAT does not confirm armed/MANUAL within {wait_s:g} s",
                                   exit_code=1)
            self.event("vehicle armed in MANUAL" if lc.arm_on_start else "vehicle in MANUAL")

    def _say_model(self) -> None:
        """Which model the observer, the law and the anti-windup use (and the actuator map)."""
        m, act = self.cfg.model, self.cfg.actuation
        text = (f"controller model: m11 {m.m11:g} kg, m22 {m.m22:g} kg, m33 {m.m33:g} kg m^2, "
                f"damping X {m.Xu:g}+{m.Xuu:g}|u|, Y {m.Yv:g}+{m.Yvv:g}|v|, N {m.Nr:g}+{m.Nrr:g}|r|; "
                f"actuation {act.map}" + ("" if act.map == "linear" else
                                          f" (gain {act.thrusters.gain:g}, {act.thrusters.curve.kind})"))
        self.event(text, statustext=False)
        if m == ModelConfig():
            self.event("the controller model is the built-in paper vessel (25.8 kg), not your vehicle: "
                       "set the model section or pass --model FILE (auvftc calibrate / identify)",
                       "warning", statustext=False)

    async def _start(self) -> None:
        lc = self.cfg.link
        self._say_model()
        await self.link.open()
        self._spawn(self._heartbeats())
        await self._wait_vehicle()
        await self._check_gcs_sysid()
        await self._request_rates()
        await self._mode_and_arm()
        try:
            await asyncio.wait_for(self._first_pose.wait(), lc.heartbeat_wait_s)
        except asyncio.TimeoutError:
            raise CommandError(f"no valid pose from the vehicle within {lc.heartbeat_wait_s:g} s "
                               f"(rejected: {dict(self.pose.rejects) or 'none'})", exit_code=1) from None
        if self.pose.origin is not None:
            self.event(f"NED origin {self.pose.origin[0]:.7f}, {self.pose.origin[1]:.7f}", statustext=False)
        self.notifier.notify("READY=1")
        self.event(f"tracking at {self.cfg.controller.rate_hz:g} Hz ({'lockstep' if self.lockstep else 'realtime'})")
        self._spawn(self._monitor_rates())

    def _spawn(self, coro: Any) -> None:
        self._tasks.append(asyncio.create_task(coro))

    def _pet_watchdog(self) -> None:
        if self._watchdog_s is not None and time.monotonic() >= self._next_watchdog:
            self.notifier.notify("WATCHDOG=1")
            self._next_watchdog = time.monotonic() + self._watchdog_s

    # ------------------------------------------------------------------ run
    def _signals(self, install: bool) -> None:
        loop = asyncio.get_running_loop()
        handlers = {signal.SIGTERM: self._stop.set, signal.SIGINT: self._sigint,
                    signal.SIGUSR1: lambda: self._operator(True), signal.SIGUSR2: lambda: self._operator(False)}
        for sig, handler in handlers.items():
            if install:
                loop.add_signal_handler(sig, handler)
            else:
                loop.remove_signal_handler(sig)

    def _sigint(self) -> None:
        self._sigints += 1
        if self._sigints > 1:
            os._exit(130)
        self._stop.set()

    def _operator(self, stop: bool) -> None:
        self.operator_stop = stop
        if not stop:
            self.conflict_stop = False
            self.failsafe.reset()
        self.event("operator stop" if stop else "operator resume", "warning" if stop else "info")

    async def _main(self) -> None:
        await self._start()
        self._tracking_since = time.monotonic()
        await self.loop.run(self.duration_s)

    async def run(self) -> dict[str, Any]:
        """Start up, track until the duration ends or a signal; returns the run's stats."""
        self._signals(True)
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
            await self._shutdown()
            self._signals(False)
        return self.stats()

    async def _shutdown(self) -> None:
        """Neutral setpoint, STOPPING=1, tasks cancelled, log finished: within SHUTDOWN_S."""
        self.notifier.notify("STOPPING=1")
        if self.loop.last_setpoint is not None and not self.conflict_stop:
            self.link.send(manual_control(NEUTRAL, self.cfg.link.vehicle_system))
        with contextlib.suppress(Exception):
            self.event("stopping: neutral sent")
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await asyncio.sleep(0)
        self.link.close()
        if self.signing is not None:
            self.signing.close()  # persist the final timestamp
        self.recorder_stats = self.recorder.close(timeout=SHUTDOWN_S * 0.75)

    def stats(self) -> dict[str, Any]:
        files = self.recorder_stats["files"]
        return {"event": "stopped", "log": files[-1] if files else None, "ticks": self.loop.ticks,
                "missed_deadlines": self.loop.missed,
                "failsafe_transitions": len(self.failsafe.transitions),
                "failsafe_state": self.failsafe.state,
                "pose": {"accepted": self.pose.accepted, "rejects": dict(self.pose.rejects)},
                "link": self.link.stats(), "conflicts": self.conflicts,
                "conflict_sources": sorted(self.conflict_sources), "setpoints_suppressed": self.setpoints_suppressed,
                "reboots": self.reboots, "rates_hz": self.achieved,
                "tracking_wall_s": None if self._tracking_since is None else time.monotonic() - self._tracking_since,
                "recorder": self.recorder_stats}


def _text(value: Any) -> str:
    """A MAVLink char[] field as str (pymavlink gives str or bytes, NUL padded)."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return value.rstrip("\x00")


# ---------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds (sim seconds with --lockstep; default: until signalled)")
    p.add_argument("--log-dir", metavar="DIR", help="override recorder.directory")
    p.add_argument("--lockstep", action="store_true",
                   help="tick on the vehicle's SYSTEM_TIME (SITL lockstep plant)")
    p.add_argument("--connection", metavar="URL", help="override link.connection")
    p.add_argument("--model", action="append", metavar="FILE",
                   help="merge a model file (the output of auvftc identify / calibrate) over the config: its "
                        "model and actuation sections win; repeatable")


def resolve(args: argparse.Namespace) -> Config:
    from auvftc.config import load_config

    cfg = load_config(args)
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration must be > 0, got {args.duration:g}")
    changes: dict[str, Any] = {}
    if args.log_dir:
        changes["recorder.directory"] = args.log_dir
    if args.connection:
        changes["link.connection"] = args.connection
    cfg = config_mod.replace(cfg, **changes) if changes else cfg
    if args.lockstep and abs(cfg.sim.lockstep_step_s * cfg.controller.rate_hz - 1.0) > 1e-9:
        raise CommandError(f"--lockstep needs sim.lockstep_step_s = 1 / controller.rate_hz "
                           f"({1 / cfg.controller.rate_hz:g} s), got {cfg.sim.lockstep_step_s:g} s")
    return cfg


def main(args: argparse.Namespace) -> int:
    cfg = resolve(args)

    async def go() -> dict[str, Any]:
        return await Service(cfg, lockstep=args.lockstep, duration_s=args.duration).run()

    stats = asyncio.run(go())
    if args.json:
        print(json.dumps(stats), flush=True)
    else:
        print(f"auvftc run: stopped after {stats['ticks']} ticks, {stats['missed_deadlines']} missed deadlines, "
              f"{stats['failsafe_transitions']} failsafe transitions; log {stats['log']}", flush=True)
    return 0
