"""The SITL plant: vehicle + sensors + simulated ArduSub + UDP endpoint, on one clock.

``auvftc sim`` (``cli.py``) runs a :class:`SimBridge`. The pieces, each in its own module:
``endpoint.py`` (UDP, peers, impairments, framing, signing), ``ardusub.py`` (arming, modes, pilot
input, failsafes, parameters, commands), ``ekf.py`` (the EKF's start-up phases), ``sensors.py``
(sensor streams and their scheduler), ``vehicle.py`` (the plant, RK4). This module composes them
and owns the clock.

Streams, each on the sim clock: the sensor streams (``sensors.py``, with the EKF phases of
``ekf.py``), EKF_STATUS_REPORT (``sim.ekf_status_rate_hz``), SYSTEM_TIME, and the ground truth:
DEBUG_FLOAT_ARRAY (common dialect, id 350) named "SIM_STATE", array_id 0, time_usec = sim time
[µs], data[0:len(TRUTH_FIELDS)] = TRUTH_FIELDS (float32, SI units, the *true* state, psi
continuous/unwrapped, tau_* applied by the thrusters after lag and limits, tau_cmd_* the gated
command, d_* the disturbance force, vc_* the current [m/s]; ``dof: 4``: TRUTH_FIELDS_4DOF, the
same followed by z, w (depth, heave velocity: down positive), tau_z, tau_cmd_z). At ``sim.truth_rate_hz`` (settable
with SET_MESSAGE_INTERVAL on id 350). A service ignores it; tools record it. Wall-time events
(HEARTBEAT + counters at 1 Hz, the GCS failsafe, the EKF's STATUSTEXTs, lockstep re-sends) run
on the housekeeping tick (~1 ms).

Clock modes:

- ``realtime``: sim time follows the wall clock from start; every tick the plant is advanced
  (RK4 at plant.rate_hz) to the current wall time, in segments that end exactly at each
  message's due step and at the pilot-input hold's expiry. SYSTEM_TIME at
  ``sensors.system_time_rate_hz``.
- ``lockstep`` — the protocol:

  1. At start (t = 0) the sim emits the t = 0 sample of every stream followed by
     SYSTEM_TIME(time_boot_ms = 0), the "step done" marker. Heartbeats run on wall time.
  2. Every pilot input received (MANUAL_CONTROL or RC_CHANNELS_OVERRIDE, accepted *or*
     rejected: it means "the controller has answered this step") applies its setpoint (or not,
     see ``ardusub.py``), advances the plant by exactly ``sim.lockstep_step_s``, emits every
     message due up to the new sim time and then SYSTEM_TIME(time_boot_ms = new sim time) as
     the marker, in one datagram (``Endpoint.batch``; per frame with an output impairment).
  3. While no pilot input arrives, the messages of the last step (ending with its marker, same
     timestamps) are re-sent every ``sim.lockstep_resend_s`` of wall time (a fixed grid from the
     step, before the first step the heartbeat's), so a controller can start late and a lost
     marker is recovered. A controller therefore runs one tick per *new*
     marker time and re-sends its last setpoint on a repeated marker.
  4. A MANUAL_CONTROL may say which step it answers: ``aux6`` = ``contract.lockstep_tag`` of
     the marker's time_boot_ms (``enabled_extensions`` stays 0, so an autopilot ignores it). A
     tagged setpoint for any other step than the current one is a late duplicate (its answer
     and a re-sent marker crossed): dropped and counted (``stale_setpoints``), so a step is
     never taken twice. Untagged input (a ground station) advances as in 2.

  Paced (``speed``, ``auvftc sim --speed F``: ``pacing.py``), step 2 waits for its wall time.
  The SYSTEM_TIME stream interval is ignored in lockstep (one marker per step). Same seed and
  same inputs give bit-identical ground truth. ``time_unix_usec`` is 0 in lockstep. The boot
  phases (``sim.boot``) and the GCS failsafe stay on wall time, as on a real vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import TRUTH_NAME, lockstep_tag
from auvftc.schema import Config
from auvftc.sim_bridge.ardusub import COUNTER_NAMES, ArduSub
from auvftc.sim_bridge.ekf import EkfPhases
from auvftc.sim_bridge.endpoint import Endpoint
from auvftc.sim_bridge.pacing import Pacer
from auvftc.sim_bridge.sensor_faults import LinkFaults
from auvftc.sim_bridge.sensors import MessageStream, StreamSet, sensor_streams, steps_for_rate
from auvftc.sim_bridge.vehicle import SimulatedVehicle

__all__ = ["COUNTER_NAMES", "SimBridge"]

TICK_S = 0.001  # housekeeping / realtime advance period [s]
HEARTBEAT_S = 1.0  # [s] wall
PILOT_INPUT = ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE")  # each one ends a lockstep step


class SimBridge:
    """The simulated autopilot: plant + sensors + MAVLink endpoint on one asyncio loop.

    In-process use::

        sim = SimBridge(cfg)            # cfg.sim.mode / port as configured (port 0 = any)
        host, port = await sim.start()
        ...                             # talk to it over UDP
        await sim.stop(); sim.stats()
    """

    def __init__(self, cfg: Config, clock: Callable[[], float] = time.monotonic, speed: float | None = None):
        """``speed``: lockstep paced to that many sim seconds per wall second (``pacing.py``;
        None: as fast as the controller answers)."""
        self.cfg = cfg
        sc = cfg.sim
        self.clock = clock
        self.lockstep = sc.mode == "lockstep"
        self.pacer = Pacer(speed) if speed is not None and self.lockstep else None
        self._pending: asyncio.TimerHandle | None = None  # a paced step waiting for its wall time
        self.vehicle = SimulatedVehicle(cfg)
        self.h = self.vehicle.h
        self.n = 0  # sim time in plant steps
        self.step_n = max(1, round(sc.lockstep_step_s / self.h))
        self.lockstep_steps = 0
        self.stale_setpoints = 0  # lockstep: tagged answers to a step already taken
        self._t0: float | None = None  # wall clock at start (boot)
        self.endpoint = Endpoint(sc, self._on_message, clock)
        self.link = LinkFaults(cfg.sensors.faults, self.h, cfg.sensors.seed)  # sensors.faults of stream link
        self.ekf = EkfPhases(sc.boot)
        sensors = sensor_streams(cfg, self.h)
        self.ekf.wrap(sensors)
        self.streams = StreamSet(self.h, [*sensors, self.ekf.status_stream(sc.ekf_status_rate_hz, self.h),
                                          *self._own_streams()])
        self.ardusub = ArduSub(cfg, self._send, self.streams, lambda: self.n, self.boot_time,
                               flush=lambda: self._advance_to(self.n))
        self._task: asyncio.Task[None] | None = None
        self._last_step: list[mavlink.MAVLink_message] = []
        self._next_heartbeat = 0.0
        self._next_resend = 0.0

    def boot_time(self) -> float:
        """Wall seconds since the plant started (boot); before :meth:`start`, long booted."""
        return math.inf if self._t0 is None else self.clock() - self._t0

    # ------------------------------------------------------------------ streams
    def _own_streams(self) -> list[MessageStream]:
        """SYSTEM_TIME and the ground-truth DEBUG_FLOAT_ARRAY stream."""
        sc, h = self.cfg.sim, self.h
        rng = np.random.default_rng(0)  # these samplers draw no noise

        def truth_sample(x: np.ndarray, _rng: np.random.Generator) -> list[float]:
            v = self.vehicle
            tau = self.ardusub.tau()
            out = [*x[:6], *v.tau_actual[:3], *tau[:3], *v.dist.force(v.t), *v.dist.current_ned(v.t)]
            return out if v.dof == 3 else out + [*x[6:], v.tau_actual[3], tau[3]]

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

    def _system_time(self, n: int) -> mavlink.MAVLink_message:
        unix_us = 0 if self.lockstep else int(time.time() * 1e6)
        return mavlink.MAVLink_system_time_message(unix_us, round(n * self.h * 1e3) % 2**32)

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> tuple[str, int]:
        """Bind ``sim.bind:sim.port`` and start the clock; returns the bound address."""
        await self.endpoint.open()
        self._t0 = self._next_heartbeat = self._next_resend = self.clock()
        self.ekf.update(0.0)
        with self.endpoint.batch():
            self._advance_to(0)
            if self.lockstep:
                self._finish_step()
            self._next_resend = self._t0 + self.cfg.sim.lockstep_resend_s  # on the heartbeat's grid
        self._task = asyncio.create_task(self._tick_loop())
        return self.address

    @property
    def address(self) -> tuple[str, int]:
        return self.endpoint.address

    async def stop(self) -> None:
        """Stop the clock and close the socket."""
        if self._pending is not None:
            self._pending.cancel()
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self.endpoint.close()

    def counters(self) -> dict[str, int]:
        """Every counter (:data:`COUNTER_NAMES`), the endpoint's brought up to date."""
        c = self.ardusub.counters
        c["bad_frames"] = self.endpoint.bad_frames
        c["bad_signature"] = self.endpoint.signature_rejects
        return dict(c)

    def stats(self) -> dict[str, Any]:
        """Counters and state as JSON-able data (printed by ``auvftc sim --json`` at exit)."""
        ap = self.ardusub.stats()
        ep = self.endpoint.stats()
        return {
            "mode": self.cfg.sim.mode, "sim_time_s": self.n * self.h, "plant_steps": self.n,
            "lockstep_steps": self.lockstep_steps, "stale_setpoints": self.stale_setpoints,
            "armed": ap["armed"], "custom_mode": ap["custom_mode"],
            "pilot_failsafe": ap["pilot_failsafe"], "gcs_failsafe": ap["gcs_failsafe"],
            "ekf": self.ekf.phase, "frames_in": ep["frames_in"], "frames_out": ep["frames_out"],
            "manual_control": self.counters(), "params": ap["params"], "peers": ep["peers"],
            "impair_in": ep["impair_in"], "impair_out": ep["impair_out"], "signing": ep["signing"],
            "link_faults": {"lost": self.link.lost, "lost_in": self.link.lost_in, "delayed": self.link.delayed},
        }

    # ------------------------------------------------------------------ plant and clock
    def _advance_to(self, n_target: int) -> None:
        """Advance the plant to step n_target, emitting each message at its due step (sent
        together at the end: ``Endpoint.batch``)."""
        with self.endpoint.batch():
            self._advance(n_target)

    def _advance(self, n_target: int) -> None:
        ap, link = self.ardusub, self.link
        while True:
            ap.check_pilot_timeout(self.n)
            sent = link.release(self.n)  # held up by a link latency fault: they go first
            for m in sent:
                self.endpoint.send(m)
            sent += [m for m in self.streams.poll(self.n, self.vehicle.x) if m is not None and self._send(m)]
            if self.lockstep:
                self._last_step.extend(sent)
            if self.n >= n_target:
                return
            nxt = n_target
            for due in (self.streams.next_step(), ap.deadline(), link.next_release()):
                if due is not None:
                    nxt = min(nxt, due)
            nxt = max(nxt, self.n + 1)
            self.vehicle.step((nxt - self.n) * self.h, ap.tau())
            self.n = nxt

    def _finish_step(self) -> None:
        """Lockstep: send the step-done marker and remember the step for re-sending."""
        marker = self._system_time(self.n)
        self._send(marker)
        self._last_step.append(marker)
        self._next_resend = self.clock() + self.cfg.sim.lockstep_resend_s

    def _step(self) -> None:
        """Lockstep: the controller answered; step now or, paced, when the step is due (one at a
        time: an answer that arrives while the step waits changes the setpoint, not the count)."""
        if self.pacer is None:
            self._lockstep_step()
            return
        if self._pending is not None:
            return
        delay = self.pacer.delay((self.n + self.step_n) * self.h, self.clock())
        if delay <= 0:
            self._lockstep_step()
            return
        self._next_resend = math.inf  # the answer came: no re-sent marker while the step waits
        self._pending = asyncio.get_running_loop().call_later(delay, self._paced_step)

    def _paced_step(self) -> None:
        self._pending = None
        self._lockstep_step()

    def _lockstep_step(self) -> None:
        self._last_step = []
        self.lockstep_steps += 1
        with self.endpoint.batch():  # the step's messages and its marker: one datagram
            self._advance_to(self.n + self.step_n)
            self._finish_step()

    async def _tick_loop(self) -> None:
        assert self._t0 is not None
        while True:
            now = self.clock()
            for text in self.ekf.update(now - self._t0):  # announced before the messages they explain
                self.ardusub.statustext(mavlink.MAV_SEVERITY_INFO, text)
            self.ardusub.wall_tick()
            if not self.lockstep:
                self._advance_to(math.floor((now - self._t0) / self.h))
            elif now >= self._next_resend:
                with self.endpoint.batch():
                    for m in self._last_step:  # (through the link faults once already)
                        self.endpoint.send(m)
                while self._next_resend <= now:  # a fixed grid from the last step: no drift
                    self._next_resend += self.cfg.sim.lockstep_resend_s
            if now >= self._next_heartbeat:
                self.endpoint.refresh_signing()
                self.counters()
                self.ardusub.heartbeat()
                self._next_heartbeat = max(self._next_heartbeat + HEARTBEAT_S, now)
            self.endpoint.drain(now)
            await asyncio.sleep(TICK_S)

    # ------------------------------------------------------------------ messages
    def _send(self, msg: mavlink.MAVLink_message) -> bool:
        """One message to the service, through the link faults (False: dropped or held up)."""
        if self.link and not self.link.send(msg, self.n):
            return False
        self.endpoint.send(msg)
        return True

    def _on_message(self, m: mavlink.MAVLink_message) -> None:
        if self.lockstep and m.get_type() == "MANUAL_CONTROL":
            tag = getattr(m, "aux6", 0) or 0
            if tag and tag != lockstep_tag(round(self.n * self.h * 1e3)):
                self.stale_setpoints += 1
                return
        if self.link and self.link.receive_lost(m.get_msgId(), self.n):
            if self.lockstep and m.get_type() in PILOT_INPUT:
                self._step()  # lost on the way: the step ends on the last input
            return
        if self.ardusub.handle(m) and self.lockstep:
            self._step()

