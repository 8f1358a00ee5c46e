"""What the vehicle's MAVLink messages mean, decoded once: the service (``supervision``,
``preflight``, ``pose``, ``rates``) and the log tools (``tools/identify``) read them through this
module. Pure: pymavlink's definitions only, no socket, no clock, no asyncio.

- names and ids: :func:`msg_id`, :func:`msg_name`;
- HEARTBEAT: :class:`Heartbeat` (armed = ``MAV_MODE_FLAG_SAFETY_ARMED`` in ``base_mode``, the
  custom mode, active = armed in MANUAL, the only state the service commands in);
- char[] fields (:func:`text_field`) and STATUSTEXT severities (:func:`severity_level`);
- GLOBAL_POSITION_INT's heading (:func:`heading_rad`, ``HDG_UNKNOWN``);
- the vehicle's stamps (``time_boot_ms``, TIMESYNC's ``tc1``): :func:`stamp_gap` (the uint32
  wrap) and :func:`discontinuity`, the rule that tells a **reboot** from a **clock step**
  (docs/mavlink.md): a stamp more than ``CLOCK_STEP_MS`` behind the stream's newest one, or
  that much further on than our clock went since that one arrived, is a discontinuity; a
  reboot when it goes back to a time the vehicle can have counted since the stream fell silent
  (a rebooted vehicle stops talking before it counts from 0 again: at most the silence +
  ``REBOOT_SLACK_MS``), else a clock step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import MODE_MANUAL
from auvftc.service.codes import Code

CLOCK_STEP_MS = 1000  # a stream's stamp this far back (beyond reordering), or on (beyond jitter): a discontinuity
REBOOT_SLACK_MS = 1000  # a rebooted vehicle's first stamp is at most its stream's silence + this (link jitter)
BOOT_WRAP_MS = 2**32  # time_boot_ms is uint32 (wraps after 49.7 days)
WRAP_NEAR_MS = 60_000  # a stamp this close below the wrap followed by one this close above it: the wrap
HDG_UNKNOWN = 65535  # GLOBAL_POSITION_INT.hdg when the vehicle does not know its heading


def msg_id(name: str) -> int:
    """``HEARTBEAT`` -> 0."""
    return int(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"))


def msg_name(msg_id: int) -> str:
    """0 -> ``HEARTBEAT`` (the number as text when the dialect does not know it)."""
    entry = mavlink.mavlink_map.get(msg_id)
    return entry.msgname if entry is not None else str(msg_id)


@dataclass(frozen=True)
class Heartbeat:
    """What a HEARTBEAT says of the vehicle's state."""

    armed: bool
    custom_mode: int

    @property
    def manual(self) -> bool:
        return self.custom_mode == MODE_MANUAL

    @property
    def active(self) -> bool:
        """Armed in MANUAL: the state the service commands in."""
        return self.armed and self.manual


def heartbeat(m: Any) -> Heartbeat:
    """A HEARTBEAT message's armed bit and custom mode."""
    return Heartbeat(bool(int(m.base_mode) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED), int(m.custom_mode))


def severity_level(severity: int) -> str:
    """MAV_SEVERITY -> log level name."""
    if severity <= mavlink.MAV_SEVERITY_ERROR:
        return "error"
    return "warning" if severity == mavlink.MAV_SEVERITY_WARNING else "info"


def text_field(value: Any) -> str:
    """A MAVLink char[] field as str (pymavlink gives str or bytes, NUL padded)."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return str(value).split("\x00", 1)[0]


def heading_rad(hdg: int) -> float | None:
    """GLOBAL_POSITION_INT.hdg [cdeg] in radians (None: unknown)."""
    return None if hdg == HDG_UNKNOWN else math.radians(hdg / 100.0)


def stamp_gap(newest_ms: int, ms: int, wraps: bool = True) -> int:
    """How far a stream's stamp ``ms`` is past its newest one [ms]; ``wraps``: a uint32
    ``time_boot_ms``, whose 49.7-day wrap is not a step back."""
    gap = ms - newest_ms
    if wraps and newest_ms > BOOT_WRAP_MS - WRAP_NEAR_MS and ms < WRAP_NEAR_MS:
        gap += BOOT_WRAP_MS
    return gap


def discontinuity(gap_ms: float, ms: float, ours_ms: float) -> Code | None:
    """A stamp ``ms`` that is ``gap_ms`` past its stream's newest one, ``ours_ms`` after that one
    arrived on our clock: None (the stream goes on; a stamp up to ``CLOCK_STEP_MS`` behind is
    reordering), ``Code.VEHICLE_REBOOT`` or ``Code.CLOCK_STEP`` (module docstring)."""
    if -CLOCK_STEP_MS <= gap_ms <= ours_ms + CLOCK_STEP_MS:
        return None
    if gap_ms < 0 and ms <= ours_ms + REBOOT_SLACK_MS:
        return Code.VEHICLE_REBOOT
    return Code.CLOCK_STEP
