"""The SITL plant as a MAVLink 2 / UDP endpoint that behaves like an ArduSub autopilot.

``auvftc sim [--mode realtime|lockstep] [--port N] [--duration S]`` binds ``sim.bind:sim.port``
(only that address), learns peers from the datagrams it receives (every peer that has sent
us a frame gets every frame we send, like a MAVLink UDP server) and speaks MAVLink 2
(dialect ardupilotmega) as ``sim.system_id``/``sim.component_id``.

Autopilot side of SPEC §5:

- HEARTBEAT at 1 Hz wall time: MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, base_mode
  CUSTOM_MODE_ENABLED | MANUAL_INPUT_ENABLED (| SAFETY_ARMED), custom_mode in ArduSub
  numbering (0 STABILIZE, 1 ACRO, 2 ALT_HOLD, 3 AUTO, 4 GUIDED, 7 CIRCLE, 9 SURFACE,
  16 POSHOLD, 19 MANUAL, 20 MOTOR_DETECT, 21 SURFTRAK; boot mode ``sim.initial_mode``).
  With it, the counters below as NAMED_VALUE_INT.
- COMMAND_LONG/COMMAND_INT to us (target sysid ours or 0): MAV_CMD_COMPONENT_ARM_DISARM,
  MAV_CMD_DO_SET_MODE (param2 = custom mode), MAV_CMD_SET_MESSAGE_INTERVAL (param1 msg id,
  param2 interval µs: -1 off, 0 default), MAV_CMD_GET_MESSAGE_INTERVAL (answers
  MESSAGE_INTERVAL), anything else MAV_RESULT_UNSUPPORTED; each answered with COMMAND_ACK.
  SET_MODE (message 11) is answered with COMMAND_ACK(command=11) as ArduPilot does.
- MANUAL_CONTROL is accepted only from ``sim.gcs_sysid`` with ``target == sim.system_id``;
  tau = the plant's actuator map of the stick [x, y, r] (``plant.thrusters``, else ``actuation``; z ignored: 3-DOF),
  applied only when armed, in MANUAL (19) and not in pilot failsafe; tau is held until the
  next accepted setpoint (ZOH). An accepted setpoint when disarmed/not in MANUAL counts as
  rejected for that reason and commands zero.
- Pilot-input failsafe (ArduSub FS_PILOT_INPUT = neutral): armed and no accepted
  MANUAL_CONTROL for ``sim.pilot_timeout_s`` of sim time → tau = 0, STATUSTEXT, counted;
  cleared by the next accepted setpoint.
- Sensor streams (``sensors.py``), SYSTEM_TIME, and the ground truth stream (below), each on
  the sim clock. MAVLink 2 signing when ``sim.signing_key_file`` is set
  (``service/io/signing.py``: key file checked, outgoing signed, timestamp persisted in
  ``sim.signing_state_dir`` or next to the key as ``KEYNAME.sim.timestamp``; incoming frames
  with a wrong signature or a replayed timestamp always rejected, unsigned ones too when
  ``sim.require_signing``; counted by reason in ``--json`` stats ``signing`` and as REJ_SIGN).

Counters, visible as NAMED_VALUE_INT at 1 Hz (name: meaning) and in ``--json`` stats at exit:
MC_OK accepted setpoints, REJ_SYSID wrong source sysid, REJ_TARGET wrong target, REJ_DISARM
disarmed, REJ_MODE not in MANUAL, FS_PILOT pilot failsafes, BAD_FRAME undecodable datagrams
or frames, REJ_SIGN unsigned/badly signed/replayed frames. The first rejection of each kind is also
reported once as STATUSTEXT.

Ground truth: DEBUG_FLOAT_ARRAY (common dialect, id 350) named "SIM_STATE", array_id 0,
time_usec = sim time [µs], data[0:len(TRUTH_FIELDS)] = TRUTH_FIELDS (float32, SI units, psi
continuous/unwrapped, tau_* applied by the thrusters after lag and limits, tau_cmd_* the
gated command, d_* the disturbance force, vc_* the current [m/s]). At ``sim.truth_rate_hz``
(settable with SET_MESSAGE_INTERVAL on id 350). A service ignores it; tools record it.

Clock modes:

- ``realtime``: sim time follows the wall clock from start; every asyncio tick (~1 ms) the
  plant is advanced (RK4 at plant.rate_hz) to the current wall time, in segments that end
  exactly at each message's due step. SYSTEM_TIME at ``sensors.system_time_rate_hz``.
- ``lockstep`` — the protocol:

  1. At start (t = 0) the sim emits the t = 0 sample of every stream followed by
     SYSTEM_TIME(time_boot_ms = 0), the "step done" marker. Heartbeats run on wall time.
  2. Every MANUAL_CONTROL received (accepted *or* rejected: it means "the controller has
     answered this step") applies its setpoint (or not, see above), advances the plant by
     exactly ``sim.lockstep_step_s``, emits every message due up to the new sim time and then
     SYSTEM_TIME(time_boot_ms = new sim time) as the marker.
  3. While no MANUAL_CONTROL arrives, the messages of the last step (ending with its
     marker, same timestamps) are re-sent every ``sim.lockstep_resend_s`` of wall time, so a
     controller can start late and a lost marker is recovered. A controller therefore runs
     one tick per *new* marker time and re-sends its last setpoint on a repeated marker.

  The SYSTEM_TIME stream interval is ignored in lockstep (one marker per step). Same seed and
  same inputs give bit-identical ground truth. ``time_unix_usec`` is 0 in lockstep.

Output: one line on stderr saying where it listens (``auvftc sim: listening on udp HOST:PORT
(...)``; :func:`wait_listening` reads it from a child process), and at exit a summary line on
stdout, or with ``--json`` one JSON object with :meth:`SimBridge.stats` (SIGINT/SIGTERM → exit 0).
``frames_out`` counts frames packed (sent to every peer, or to none before the first peer).

Impairments (``sim.impair_in``/``impair_out``, ``impair.py``) act on datagrams per peer, on
wall time in both modes (in lockstep they slow the loop but do not change what the plant
sees; latency in sim time is ``sensors.*.latency_s``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import re
import select
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import IO, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.contract import ARDUSUB_MODES, MODE_MANUAL, STICK_MAX, TRUTH_NAME
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.thrusters import plant_actuator
from auvftc.service.io.signing import Signing, open_signing
from auvftc.sim_bridge.impair import DelayLine
from auvftc.sim_bridge.sensors import MessageStream, StreamSet, sensor_streams, steps_for_rate
from auvftc.sim_bridge.vehicle import SimulatedVehicle

COUNTER_NAMES = {  # stats key -> NAMED_VALUE_INT name (<= 10 chars)
    "accepted": "MC_OK", "wrong_sysid": "REJ_SYSID", "wrong_target": "REJ_TARGET",
    "disarmed": "REJ_DISARM", "not_manual": "REJ_MODE", "pilot_failsafes": "FS_PILOT",
    "bad_frames": "BAD_FRAME", "bad_signature": "REJ_SIGN",
}
TICK_S = 0.001  # housekeeping / realtime advance period [s]
HEARTBEAT_S = 1.0  # [s] wall
MAX_PEERS = 16


class _Writer:
    """File-like sink for pymavlink's ``MAVLink.send``: hands each packed frame on."""

    def __init__(self, sink: Callable[[bytes], None]):
        self.write = sink


class SimBridge(asyncio.DatagramProtocol):
    """The simulated autopilot: plant + sensors + MAVLink endpoint on one asyncio loop.

    In-process use::

        sim = SimBridge(cfg)            # cfg.sim.mode / port as configured (port 0 = any)
        host, port = await sim.start()
        ...                             # talk to it over UDP
        await sim.stop(); sim.stats()
    """

    def __init__(self, cfg: Config, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        sc = cfg.sim
        self.clock = clock
        self.lockstep = sc.mode == "lockstep"
        self.vehicle = SimulatedVehicle(cfg)
        self.h = self.vehicle.h
        self.n = 0  # sim time in plant steps
        self.step_n = max(1, round(sc.lockstep_step_s / self.h))
        self.timeout_n = max(1, round(sc.pilot_timeout_s / self.h))
        self.actuator = plant_actuator(cfg)  # stick -> the force the thrusters really give
        self.armed = False
        self.mode = sc.initial_mode
        self.failsafe = False
        self.last_pilot_n = 0
        self.tau_cmd = np.zeros(3)
        self.counters = dict.fromkeys(COUNTER_NAMES, 0)
        self.frames_in = 0
        self.frames_out = 0
        self.lockstep_steps = 0
        self._reported: set[str] = set()
        self.peers: dict[tuple[str, int], int] = {}  # peer -> datagrams received from it
        self.impair_in = DelayLine(sc.impair_in, [sc.seed, 0])
        self.impair_out = DelayLine(sc.impair_out, [sc.seed, 1])
        self.streams = StreamSet(self.h, sensor_streams(cfg, self.h) + self._own_streams())
        if sc.require_signing and not sc.signing_key_file:
            raise CommandError("sim.require_signing is set but sim.signing_key_file is not")
        # one Signing for what we send and every per-datagram parser (signing.py); its own
        # timestamp file (role "sim") so a service sharing the key file on this host keeps its own
        self.signing: Signing | None = None if not sc.signing_key_file else open_signing(
            sc.signing_key_file, state_dir=sc.signing_state_dir, allow_unsigned=not sc.require_signing,
            role="sim")
        self.tx = mavlink.MAVLink(_Writer(self._transmit), sc.system_id, sc.component_id)
        if self.signing is not None:
            self.signing.attach(self.tx)
        self.transport: asyncio.DatagramTransport | None = None
        self._task: asyncio.Task[None] | None = None
        self._last_step: list[mavlink.MAVLink_message] = []
        self._t0 = 0.0
        self._next_heartbeat = 0.0
        self._next_resend = 0.0

    # ------------------------------------------------------------------ streams
    def _own_streams(self) -> list[MessageStream]:
        """SYSTEM_TIME and the ground-truth DEBUG_FLOAT_ARRAY stream."""
        sc, h = self.cfg.sim, self.h
        rng = np.random.default_rng(0)  # these samplers draw no noise

        def truth_sample(x: np.ndarray, _rng: np.random.Generator) -> list[float]:
            v = self.vehicle
            return [*x, *v.tau_actual, *self._tau(), *v.dist.force(v.t),
                    *v.dist.current_ned(v.t)]

        def truth_encode(data: list[float], n: int) -> mavlink.MAVLink_message:
            return mavlink.MAVLink_debug_float_array_message(
                round(n * h * 1e6), TRUTH_NAME.encode(), 0, data + [0.0] * (58 - len(data)))

        time_steps = None if self.lockstep else steps_for_rate(self.cfg.sensors.system_time_rate_hz, h)
        return [
            MessageStream(mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, time_steps, 0,
                          lambda _x, _r: None, lambda _p, n: self._system_time(n), rng),
            MessageStream(mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, steps_for_rate(sc.truth_rate_hz, h), 0,
                          truth_sample, truth_encode, rng),
        ]

    def _ms(self, n: int | None = None) -> int:
        return round((self.n if n is None else n) * self.h * 1e3) % 2**32

    def _system_time(self, n: int) -> mavlink.MAVLink_message:
        unix_us = 0 if self.lockstep else int(time.time() * 1e6)
        return mavlink.MAVLink_system_time_message(unix_us, self._ms(n))

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> tuple[str, int]:
        """Bind ``sim.bind:sim.port`` and start the clock; returns the bound address."""
        loop = asyncio.get_running_loop()
        sc = self.cfg.sim
        try:
            self.transport, _ = await loop.create_datagram_endpoint(
                lambda: self, local_addr=(sc.bind, sc.port))
        except OSError as exc:
            raise CommandError(f"cannot bind udp {sc.bind}:{sc.port}: {exc.strerror or exc}") from None
        self._t0 = self._next_heartbeat = self._next_resend = self.clock()
        self._advance_to(0)
        if self.lockstep:
            self._finish_step()
        self._task = asyncio.create_task(self._tick_loop())
        return self.address

    @property
    def address(self) -> tuple[str, int]:
        assert self.transport is not None
        host, port = self.transport.get_extra_info("sockname")[:2]
        return host, port

    async def stop(self) -> None:
        """Stop the clock, flush what is due and close the socket."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        if self.transport is not None:
            self.transport.close()
        if self.signing is not None:
            self.signing.close()

    def stats(self) -> dict[str, Any]:
        """Counters and state as JSON-able data (printed by ``auvftc sim --json`` at exit)."""
        self._sync_sign_counter()
        return {
            "mode": self.cfg.sim.mode, "sim_time_s": self.n * self.h, "plant_steps": self.n,
            "lockstep_steps": self.lockstep_steps, "armed": self.armed, "custom_mode": self.mode,
            "pilot_failsafe": self.failsafe, "frames_in": self.frames_in,
            "frames_out": self.frames_out, "manual_control": dict(self.counters),
            "peers": {f"{h}:{p}": count for (h, p), count in self.peers.items()},
            "impair_in": asdict(self.impair_in.stats), "impair_out": asdict(self.impair_out.stats),
            "signing": None if self.signing is None else self.signing.stats(),
        }

    # ------------------------------------------------------------------ plant and clock
    def _advance_to(self, n_target: int) -> None:
        """Advance the plant to step n_target, emitting each message at its due step."""
        while True:
            self._check_failsafe()
            msgs = self.streams.poll(self.n, self.vehicle.x)
            for m in msgs:
                self._send(m)
            if self.lockstep:
                self._last_step.extend(msgs)
            if self.n >= n_target:
                return
            nxt = n_target
            due = self.streams.next_step()
            if due is not None:
                nxt = min(nxt, due)
            if self.armed and not self.failsafe:
                nxt = min(nxt, self.last_pilot_n + self.timeout_n)
            nxt = max(nxt, self.n + 1)
            self.vehicle.step((nxt - self.n) * self.h, self._tau())
            self.n = nxt

    def _tau(self) -> np.ndarray:
        ok = self.armed and self.mode == MODE_MANUAL and not self.failsafe
        return self.tau_cmd if ok else np.zeros(3)

    def _check_failsafe(self) -> None:
        if self.armed and not self.failsafe and self.n - self.last_pilot_n >= self.timeout_n:
            self.failsafe = True
            self.counters["pilot_failsafes"] += 1
            self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "Pilot input failsafe: neutral")

    def _finish_step(self) -> None:
        """Lockstep: send the step-done marker and remember the step for re-sending."""
        marker = self._system_time(self.n)
        self._send(marker)
        self._last_step.append(marker)
        self._next_resend = self.clock() + self.cfg.sim.lockstep_resend_s

    def _lockstep_step(self) -> None:
        self._last_step = []
        self.lockstep_steps += 1
        self._advance_to(self.n + self.step_n)
        self._finish_step()

    async def _tick_loop(self) -> None:
        while True:
            now = self.clock()
            if not self.lockstep:
                self._advance_to(math.floor((now - self._t0) / self.h))
            elif now >= self._next_resend:
                for m in self._last_step:
                    self._send(m)
                self._next_resend = now + self.cfg.sim.lockstep_resend_s
            if now >= self._next_heartbeat:
                if self.signing is not None:
                    self.signing.refresh()
                self._heartbeat()
                self._next_heartbeat = max(self._next_heartbeat + HEARTBEAT_S, now)
            self._drain(now)
            await asyncio.sleep(TICK_S)

    # ------------------------------------------------------------------ output
    def _heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        if self.failsafe:
            state = mavlink.MAV_STATE_CRITICAL
        self._send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base, self.mode, state, 3))
        self._sync_sign_counter()
        for key, name in COUNTER_NAMES.items():
            self._send(mavlink.MAVLink_named_value_int_message(self._ms(), name.encode(),
                                                               self.counters[key]))

    def _sync_sign_counter(self) -> None:
        """REJ_SIGN = frames the signing check rejected (unsigned, bad signature, replay)."""
        if self.signing is not None:
            self.counters["bad_signature"] = sum(self.signing.rejects.values())

    def _statustext(self, severity: int, text: str) -> None:
        self._send(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def _send(self, msg: mavlink.MAVLink_message) -> None:
        self.tx.send(msg)  # packs (and signs), then calls _transmit

    def _transmit(self, buf: bytes) -> None:
        now = self.clock()
        self.frames_out += 1
        for peer in self.peers:
            self.impair_out.push(now, (bytes(buf), peer))
        self._drain_out(now)

    def _drain_out(self, now: float) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        for buf, peer in self.impair_out.pop_due(now):
            self.transport.sendto(buf, peer)

    def _drain(self, now: float) -> None:
        for data, addr in self.impair_in.pop_due(now):
            self._handle_datagram(data, addr)
        self._drain_out(now)

    # ------------------------------------------------------------------ input
    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        now = self.clock()
        self.impair_in.push(now, (data, addr))
        self._drain(now)

    def error_received(self, exc: Exception) -> None:
        """ICMP errors (a peer went away): nothing to do, peers stay until restart."""

    def _handle_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if addr not in self.peers and len(self.peers) >= MAX_PEERS:
            self.peers.pop(next(iter(self.peers)))
        self.peers[addr] = self.peers.get(addr, 0) + 1
        rx = mavlink.MAVLink(None, self.cfg.sim.system_id, self.cfg.sim.component_id)
        rx.robust_parsing = True
        if self.signing is not None:
            self.signing.attach(rx)
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception:  # pymavlink raises various errors on malformed input: count, go on
            msgs = [mavlink.MAVLink_bad_data(bytearray(data), "unparseable")]
        if rx.buf_len() > 0:  # a frame cut short by the datagram's end
            self.counters["bad_frames"] += 1
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                if "signature" not in str(m.reason):
                    self.counters["bad_frames"] += 1
                continue
            self.frames_in += 1
            self._handle(m)

    def _handle(self, m: mavlink.MAVLink_message) -> None:
        kind = m.get_type()
        if kind == "MANUAL_CONTROL":
            self._manual_control(m)
        elif kind in ("COMMAND_LONG", "COMMAND_INT") and self._for_us(m.target_system,
                                                                       m.target_component):
            self._command(m)
        elif kind == "SET_MODE" and m.target_system == self.cfg.sim.system_id:
            ok = bool(m.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            result = self._set_mode(m.custom_mode) if ok else mavlink.MAV_RESULT_DENIED
            self._ack(m, mavlink.MAVLINK_MSG_ID_SET_MODE, result)

    def _for_us(self, system: int, component: int) -> bool:
        sc = self.cfg.sim
        return system in (0, sc.system_id) and component in (0, sc.component_id)

    def _reject(self, reason: str, text: str) -> None:
        self.counters[reason] += 1
        if reason not in self._reported:
            self._reported.add(reason)
            self._statustext(mavlink.MAV_SEVERITY_WARNING, text)

    def _manual_control(self, m: mavlink.MAVLink_message) -> None:
        sc = self.cfg.sim
        src = m.get_srcSystem()
        if src != sc.gcs_sysid:
            self._reject("wrong_sysid", f"MANUAL_CONTROL from sysid {src} ignored (GCS {sc.gcs_sysid})")
        elif m.target != sc.system_id:
            self._reject("wrong_target", f"MANUAL_CONTROL for target {m.target} ignored")
        else:
            self.last_pilot_n = self.n
            if self.failsafe:
                self.failsafe = False
                self._statustext(mavlink.MAV_SEVERITY_INFO, "Pilot input failsafe cleared")
            stick = np.clip(np.array([m.x, m.y, m.r], dtype=float), -STICK_MAX, STICK_MAX)
            if not self.armed:
                self.tau_cmd = np.zeros(3)
                self._reject("disarmed", "MANUAL_CONTROL ignored: disarmed")
            elif self.mode != MODE_MANUAL:
                self.tau_cmd = np.zeros(3)
                self._reject("not_manual", "MANUAL_CONTROL ignored: not in MANUAL")
            else:
                self.tau_cmd = self.actuator.wrench(stick)
                self.counters["accepted"] += 1
        if self.lockstep:
            self._lockstep_step()

    def _ack(self, m: mavlink.MAVLink_message, command: int, result: int) -> None:
        self._send(mavlink.MAVLink_command_ack_message(
            command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))

    def _set_mode(self, custom_mode: float) -> int:
        mode = int(custom_mode)
        if mode not in ARDUSUB_MODES:
            return mavlink.MAV_RESULT_DENIED
        if mode != self.mode:
            self.mode = mode
            self._statustext(mavlink.MAV_SEVERITY_INFO, f"Mode {ARDUSUB_MODES[mode]}")
        return mavlink.MAV_RESULT_ACCEPTED

    def _command(self, m: mavlink.MAVLink_message) -> None:
        cmd = m.command
        result = mavlink.MAV_RESULT_ACCEPTED
        params = (m.param1, m.param2, m.param3, m.param4, getattr(m, "param5", 0.0),
                  getattr(m, "param6", 0.0), getattr(m, "param7", getattr(m, "z", 0.0)))
        if not all(math.isfinite(p) for p in params):
            result = mavlink.MAV_RESULT_DENIED  # a NaN/Inf parameter is garbage, not a request
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = m.param1 == 1.0
            if arm and not self.armed:
                self.last_pilot_n = self.n
                self._statustext(mavlink.MAV_SEVERITY_INFO, "Armed")
            elif not arm and self.armed:
                self.failsafe = False
                self.tau_cmd = np.zeros(3)
                self._statustext(mavlink.MAV_SEVERITY_INFO, "Disarmed")
            self.armed = arm
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(m.param2)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = self.streams.set_interval_us(int(m.param1), m.param2, self.n)
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
            self._advance_to(self.n)  # a (re)started stream sends its first sample now
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            interval = self.streams.interval_us(int(m.param1))
            if interval is None:
                result = mavlink.MAV_RESULT_DENIED
            else:
                self._send(mavlink.MAVLink_message_interval_message(int(m.param1), interval))
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._ack(m, cmd, result)


# ---------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default=None,
                        help="clock mode (default: sim.mode)")
    parser.add_argument("--port", type=int, default=None, metavar="N",
                        help="UDP port to bind (default: sim.port; 0 = any free port)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds of wall time (default: until SIGINT/SIGTERM)")


async def serve(cfg: Config, duration: float | None = None,
                on_listening: Callable[[SimBridge], None] | None = None) -> dict[str, Any]:
    """Run a sim until SIGINT/SIGTERM or ``duration`` [s wall]; returns its stats."""
    sim = SimBridge(cfg)
    await sim.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        if on_listening is not None:
            on_listening(sim)
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stop.wait(), duration)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await sim.stop()
    return sim.stats()


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    if args.port is not None and not 0 <= args.port <= 65535:
        raise CommandError(f"--port: expected 0..65535, got {args.port}")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration: expected > 0, got {args.duration}")
    changes: dict[str, Any] = {}
    if args.mode is not None:
        changes["sim.mode"] = args.mode
    if args.port is not None:
        changes["sim.port"] = args.port
    cfg = replace(cfg, **changes)

    def listening(sim: SimBridge) -> None:
        host, port = sim.address
        sc = sim.cfg.sim
        print(f"auvftc sim: listening on udp {host}:{port} ({sc.mode}, sysid {sc.system_id}"
              f", GCS sysid {sc.gcs_sysid})", file=sys.stderr, flush=True)

    stats = asyncio.run(serve(cfg, args.duration, listening))
    if args.json:
        print(json.dumps(stats))
    else:
        mc = stats["manual_control"]
        print(f"auvftc sim: stopped at t = {stats['sim_time_s']:.3f} s; "
              + ", ".join(f"{k} {v}" for k, v in mc.items()))
    return 0


_LISTENING = re.compile(r"listening on udp (\S+):(\d+)")


def wait_listening(pipe: IO[str], timeout: float) -> int | None:
    """The port a child ``auvftc sim`` announces on its stderr ``pipe`` (None on exit/timeout)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([pipe], [], [], left)
        line = pipe.readline() if ready else ""
        if not line:
            return None
        m = _LISTENING.search(line)
        if m:
            return int(m.group(2))
    return None
