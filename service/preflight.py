"""Start-up conversation with the vehicle: GCS sysid check, stream requests, mode and arm.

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
  times until a COMMAND_ACK arrives (no ACK at all: error at once, the link is the problem). A
  refusal (any MAV_RESULT but ACCEPTED and UNSUPPORTED) is retried with :class:`Backoff`
  until ``link.arm_timeout_s`` has passed since the first attempt; every attempt, its
  MAV_RESULT and the vehicle's latest warning (STATUSTEXT, e.g. "Arm: Battery 1 unhealthy")
  are logged. Then the vehicle's HEARTBEAT must confirm armed / MANUAL.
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
from auvftc.schema import LinkConfig
from auvftc.service.rates import msg_name
from auvftc.service.vehicle import text_field

READINESS_RATE_HZ = 2.0
READINESS_STREAMS = (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT)

Event = Callable[[str, str], None]


class Link(Protocol):
    async def command_ack(self, command: int, *params: float, timeout: float = 1.0,
                          tries: int = 3) -> int | None: ...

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
                                 now: Callable[[], float] = time.monotonic) -> int:
    """Send ``command`` until the vehicle accepts it, retrying refusals with :class:`Backoff`
    within ``link.arm_timeout_s``; the number of attempts. ``vehicle_says(since)``: the
    vehicle's latest warning text received since ``since`` (``now()`` time)."""
    backoff = Backoff(lc.arm_timeout_s)
    cmd_name = mavlink.enums["MAV_CMD"][command].name
    t0 = now()
    attempt = 0
    while True:
        attempt += 1
        t_try = now()
        result = await link.command_ack(command, *params, timeout=lc.command_timeout_s, tries=lc.command_tries)
        if result is None:
            raise CommandError(f"{what}: {no_ack(lc, cmd_name)}", exit_code=1)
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
                                     mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_MANUAL, vehicle_says=vehicle_says)
    if lc.arm_on_start:
        await command_until_accepted(link, lc, event, "arming", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                                     vehicle_says=vehicle_says)
    if lc.set_manual_on_start or lc.arm_on_start:
        # a lossy link may drop a few beats: wait as long as the commands may have taken
        wait_s = max(lc.heartbeat_timeout_s, min(lc.heartbeat_wait_s, lc.command_tries * lc.command_timeout_s))
        hb = await link.wait_for(
            lambda m: m.get_type() == "HEARTBEAT"
            and (not lc.arm_on_start or m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            and (not lc.set_manual_on_start or m.custom_mode == MODE_MANUAL), wait_s)
        if hb is None:
            raise CommandError(f"vehicle HEARTBEAT does not confirm armed/MANUAL within {wait_s:g} s", exit_code=1)
        event("vehicle armed in MANUAL" if lc.arm_on_start else "vehicle in MANUAL", "info")
