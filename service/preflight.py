"""Start-up conversation with the vehicle: its HEARTBEAT, the GCS sysid check, stream requests,
mode and arm, the wait for a position it stands by; and the controller model announced.

Each step talks through a link (``command_ack``, ``wait_for``, ``send``: a
:class:`~auvftc.service.io.mavlink_link.MavlinkLink`) and reports through ``event(text,
level)``; a failure is a one-line :class:`~auvftc.errors.CommandError` (exit 1).

- GCS sysid: ArduSub takes MANUAL_CONTROL only from SYSID_MYGCS (4.7+: MAV_GCS_SYSID); the
  vehicle's value is read with PARAM_REQUEST_READ (``link.param_check_timeout_s``) and a
  mismatch is an error.
- Streams: ``link.stream_rates`` with MAV_CMD_SET_MESSAGE_INTERVAL (ACK checked). The readiness
  streams EKF_STATUS_REPORT and GPS_RAW_INT are requested at ``READINESS_RATE_HZ`` too: a
  vehicle that accepts the request is then waited for (its flags / fix decide readiness); one
  that refuses it is judged by what it sends anyway.
- MANUAL mode and arming: each attempt is a COMMAND_LONG sent up to ``link.command_tries``
  times until a COMMAND_ACK arrives, or a HEARTBEAT that shows the vehicle in MANUAL (armed):
  on a lossy link the vehicle may apply a command whose ACK is lost, and its HEARTBEAT then
  confirms it (logged as such). Neither: error at once, the link is the problem. A
  refusal (any MAV_RESULT but ACCEPTED and UNSUPPORTED) is retried with :class:`Backoff`
  until ``link.arm_timeout_s`` has passed since the first attempt; every attempt, its
  MAV_RESULT and the vehicle's latest warning (STATUSTEXT, e.g. "Arm: Battery 1 unhealthy")
  are logged. Then the vehicle's HEARTBEAT must confirm armed / MANUAL.
- Ready (:func:`wait_ready`): a valid pose the vehicle stands by (``supervision.Readiness``),
  within ``link.ready_timeout_s``; what is missing is shown after ``READY_QUIET_S`` and whenever
  it changes, and a readiness stream the vehicle accepted but does not send within
  ``READINESS_GRACE_S`` is not waited for (an ACK can be another client's: it does not name the
  message).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import GCS_PARAMS, MODE_MANUAL
from auvftc.errors import CommandError
from auvftc.schema import ActuationConfig, LinkConfig, ModelConfig
from auvftc.service.codes import Code
from auvftc.service.decode import heartbeat, msg_name, text_field
from auvftc.service.io.mavlink_link import CONFIRMED

READINESS_RATE_HZ = 2.0
READY_POLL_S = 0.05
DURATION_WAIT_MIN_S = 2.0  # two of the vehicle's 1 Hz HEARTBEATs: the shortest wait for one
READY_QUIET_S = 1.0  # show what start-up waits for once it takes this long
READINESS_GRACE_S = 5.0  # an accepted readiness stream that sends nothing this long is not waited for
READINESS_STREAMS = (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT)

Event = Callable[[str, str], None]


class Link(Protocol):
    async def command_ack(self, command: int, *params: float, timeout: float = 1.0, tries: int = 3,
                          confirm: Callable[[Any], bool] | None = None) -> int | None: ...

    async def wait_for(self, predicate: Callable[[Any], bool], timeout: float) -> Any: ...

    def send(self, msg: Any) -> None: ...


def result_name(result: int) -> str:
    """``MAV_RESULT 4 (FAILED)``."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    name = entry.name.removeprefix("MAV_RESULT_") if entry is not None else "unknown"
    return f"MAV_RESULT {result} ({name})"


@dataclass(frozen=True)
class Backoff:
    """Retry delays ``first * factor**k`` capped at ``cap``, while within ``timeout_s``."""

    timeout_s: float
    first_s: float = 0.5
    factor: float = 2.0
    cap_s: float = 4.0

    def delay(self, attempt: int, elapsed_s: float) -> float | None:
        """Wait before attempt ``attempt + 1`` (after ``attempt`` >= 1 refusals, ``elapsed_s``
        since the first); None = give up. The last delay is cut to end at the timeout."""
        left = self.timeout_s - elapsed_s
        if left <= 0:
            return None
        return min(self.first_s * self.factor ** (attempt - 1), self.cap_s, left)


def no_ack(lc: LinkConfig, command: str) -> str:
    return (f"no COMMAND_ACK for {command} after {lc.command_tries} "
            f"{'try' if lc.command_tries == 1 else 'tries'} ({lc.command_timeout_s:g} s each)")


async def check_gcs_sysid(link: Link, lc: LinkConfig, event: Event) -> None:
    """Say from which sysid MANUAL_CONTROL goes out; compare with the vehicle's GCS sysid."""
    me = lc.source_system
    event(f"MANUAL_CONTROL goes from sysid {me} to target {lc.vehicle_system}; "
          f"the vehicle must have SYSID_MYGCS/MAV_GCS_SYSID = {me}", "info")
    if lc.param_check_timeout_s <= 0:
        return
    waiter = asyncio.ensure_future(link.wait_for(
        lambda m: m.get_type() == "PARAM_VALUE" and text_field(m.param_id) in GCS_PARAMS, lc.param_check_timeout_s))
    for name in GCS_PARAMS:
        link.send(mavlink.MAVLink_param_request_read_message(lc.vehicle_system, lc.vehicle_component,
                                                             name.encode(), -1))
    pv = await waiter
    if pv is None:
        event(f"preflight: vehicle did not report {' / '.join(GCS_PARAMS)}; sysid {me} not verified", "warning")
    elif round(pv.param_value) != me:
        raise CommandError(f"vehicle {text_field(pv.param_id)} = {round(pv.param_value)} but MANUAL_CONTROL "
                           f"is sent from sysid {me}: set link.source_system or the vehicle parameter")
    else:
        event(f"preflight: vehicle {text_field(pv.param_id)} = {me}: OK", "info")


async def request_streams(link: Link, rates: dict[int, float], lc: LinkConfig, event: Event,
                          level: str = "warning") -> dict[int, int | None]:
    """MAV_CMD_SET_MESSAGE_INTERVAL for each stream; the MAV_RESULT of each (None: no ACK)."""
    results: dict[int, int | None] = {}
    for msg_id, rate in rates.items():
        result = await link.command_ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate,
                                        timeout=lc.command_timeout_s, tries=lc.command_tries)
        results[msg_id] = result
        if result != mavlink.MAV_RESULT_ACCEPTED:
            why = no_ack(lc, "MAV_CMD_SET_MESSAGE_INTERVAL") if result is None else result_name(result)
            event(f"{msg_name(msg_id)} at {rate:g} Hz: {why}", level)
    return results


async def request_readiness(link: Link, lc: LinkConfig, event: Event) -> tuple[bool, bool]:
    """Ask for EKF_STATUS_REPORT and GPS_RAW_INT; (expect EKF report, expect GPS report)."""
    results = await request_streams(link, dict.fromkeys(READINESS_STREAMS, READINESS_RATE_HZ), lc, event, "info")
    ok = [results[i] == mavlink.MAV_RESULT_ACCEPTED for i in READINESS_STREAMS]
    return ok[0], ok[1]


async def command_until_accepted(link: Link, lc: LinkConfig, event: Event, what: str, command: int,
                                 *params: float, vehicle_says: Callable[[float], str | None] = lambda t: None,
                                 now: Callable[[], float] = time.monotonic,
                                 confirmed: Callable[[Any], bool] | None = None) -> int:
    """Send ``command`` until the vehicle accepts it, retrying refusals with :class:`Backoff`
    within ``link.arm_timeout_s``; the number of attempts. ``vehicle_says(since)``: the
    vehicle's latest warning text received since ``since`` (``now()`` time). ``confirmed``: a
    vehicle message (its HEARTBEAT) that shows the command took effect counts as its ACK."""
    backoff = Backoff(lc.arm_timeout_s)
    cmd_name = mavlink.enums["MAV_CMD"][command].name
    t0 = now()
    attempt = 0
    while True:
        attempt += 1
        t_try = now()
        result = await link.command_ack(command, *params, timeout=lc.command_timeout_s, tries=lc.command_tries,
                                        confirm=confirmed)
        if result is None:
            raise CommandError(f"{what}: {no_ack(lc, cmd_name)}", exit_code=1)
        if result == CONFIRMED:
            event(f"{what}: attempt {attempt} confirmed by the vehicle's HEARTBEAT, no COMMAND_ACK received "
                  "(a lossy link)", "warning")
            return attempt
        says = vehicle_says(t_try)
        reason = f"; vehicle: {says}" if says else ""
        if result == mavlink.MAV_RESULT_ACCEPTED:
            event(f"{what}: attempt {attempt} {result_name(result)}", "info")
            return attempt
        elapsed = now() - t0
        delay = None if result == mavlink.MAV_RESULT_UNSUPPORTED else backoff.delay(attempt, elapsed)
        if delay is None:
            raise CommandError(f"{what}: vehicle refused {attempt} "
                               f"{'attempt' if attempt == 1 else 'attempts'} in {elapsed:.1f} s, last "
                               f"{result_name(result)}{reason}", exit_code=1)
        event(f"{what}: attempt {attempt} {result_name(result)}{reason}; retrying in {delay:.1f} s", "warning")
        await asyncio.sleep(delay)


async def mode_and_arm(link: Link, lc: LinkConfig, event: Event,
                       vehicle_says: Callable[[float], str | None] = lambda t: None) -> None:
    """MANUAL mode and arming as configured, then wait for the HEARTBEAT that confirms them."""
    if lc.set_manual_on_start:
        await command_until_accepted(link, lc, event, "MANUAL mode", mavlink.MAV_CMD_DO_SET_MODE,
                                     mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_MANUAL, vehicle_says=vehicle_says,
                                     confirmed=lambda m: m.get_type() == "HEARTBEAT" and heartbeat(m).manual)
    if lc.arm_on_start:
        await command_until_accepted(link, lc, event, "arming", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                     vehicle_says=vehicle_says,
                                     confirmed=lambda m: m.get_type() == "HEARTBEAT" and heartbeat(m).armed)
    if lc.set_manual_on_start or lc.arm_on_start:
        # a lossy link may drop a few beats: wait as long as the commands may have taken
        wait_s = max(lc.heartbeat_timeout_s, min(lc.heartbeat_wait_s, lc.command_tries * lc.command_timeout_s))
        hb = await link.wait_for(
            lambda m: m.get_type() == "HEARTBEAT"
            and (not lc.arm_on_start or heartbeat(m).armed)
            and (not lc.set_manual_on_start or heartbeat(m).manual), wait_s)
        if hb is None:
            raise CommandError(f"vehicle HEARTBEAT does not confirm armed/MANUAL within {wait_s:g} s", exit_code=1)
        event("vehicle armed in MANUAL" if lc.arm_on_start else "vehicle in MANUAL", "info")


async def wait_vehicle(link: Link, lc: LinkConfig, event: Event, duration_s: float | None = None) -> None:
    """The vehicle's first HEARTBEAT within ``link.heartbeat_wait_s`` (else exit 1); a run of
    ``duration_s`` waits no longer than its duration, but at least ``DURATION_WAIT_MIN_S``."""
    wait_s = lc.heartbeat_wait_s
    if duration_s is not None:
        wait_s = min(wait_s, max(duration_s, DURATION_WAIT_MIN_S))
    hb = await link.wait_for(lambda m: m.get_type() == "HEARTBEAT", wait_s)
    if hb is None:
        raise CommandError(f"no HEARTBEAT from vehicle {lc.vehicle_system}/{lc.vehicle_component} "
                           f"on {lc.connection} within {wait_s:g} s", exit_code=1)
    event(f"vehicle {lc.vehicle_system}/{lc.vehicle_component} type {hb.type} autopilot "
          f"{hb.autopilot} mode {hb.custom_mode}{' armed' if heartbeat(hb).armed else ''}", "info")


class Ready(Protocol):
    """What :func:`wait_ready` reads: the vehicle's readiness and the pose decoder's verdicts."""

    def missing(self) -> list[str]: ...  # supervision.VehicleMonitor.missing

    readiness: Any  # supervision.Readiness


async def wait_ready(lc: LinkConfig, monitor: Ready, pose: Any, origin_ok: Callable[[], bool],
                     event: Event) -> None:
    """A valid pose (``pose``: a ``pose.PoseDecoder``) the vehicle stands by, with the NED origin one
    it stood by (``origin_ok``), within ``link.ready_timeout_s`` (module docstring)."""
    t0 = time.monotonic()
    said: list[str] | None = None
    while True:
        _drop_silent_expectations(monitor.readiness, time.monotonic() - t0, event)
        missing = monitor.missing()
        if pose.accepted == 0 or (not missing and (pose.latest is None or not origin_ok())):
            missing.append(f"no valid pose (rejected: {dict(pose.rejects) or 'none'})")
        if not missing:
            return
        waited = time.monotonic() - t0
        if waited >= lc.ready_timeout_s:
            raise CommandError(f"vehicle position not ready within {lc.ready_timeout_s:g} s: "
                               + ", ".join(missing), exit_code=1)
        brief = [m.split(" (")[0] for m in missing]
        if waited >= READY_QUIET_S and brief != said:
            event("waiting for the vehicle's position: " + ", ".join(missing), "info")
            said = brief
        await asyncio.sleep(READY_POLL_S)


def _drop_silent_expectations(r: Any, waited_s: float, event: Event) -> None:
    """A readiness stream the vehicle accepted but does not send within ``READINESS_GRACE_S``."""
    if waited_s < READINESS_GRACE_S:
        return
    for attr, value, name in (("expect_ekf", r.ekf_flags, "EKF_STATUS_REPORT"),
                              ("expect_gps", r.gps_fix, "GPS_RAW_INT")):
        if getattr(r, attr) and value is None:
            setattr(r, attr, False)
            event(f"vehicle accepted {name} but sends none within {READINESS_GRACE_S:g} s: "
                  "not waiting for it", "warning")


def say_model(m: ModelConfig, act: ActuationConfig, note: Callable[[Code, str, str], None]) -> None:
    """Which model the observer, the law and the anti-windup use (and the actuator map); a
    warning when it is the built-in paper vessel."""
    text = (f"controller model: m11 {m.m11:g} kg, m22 {m.m22:g} kg, m33 {m.m33:g} kg m^2, "
            f"damping X {m.Xu:g}+{m.Xuu:g}|u|, Y {m.Yv:g}+{m.Yvv:g}|v|, N {m.Nr:g}+{m.Nrr:g}|r|; "
            f"actuation {act.map}" + ("" if act.map == "linear" else
                                      f" (gain {act.thrusters.gain:g}, {act.thrusters.curve.kind})"))
    note(Code.STARTUP, text, "info")
    if m == ModelConfig():
        note(Code.DEFAULT_MODEL, "the controller model is the built-in paper vessel (25.8 kg), not your vehicle: "
             "set the model section or pass --model FILE (auvftc calibrate / identify)", "warning")
