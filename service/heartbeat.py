"""Our HEARTBEAT to the vehicle, at ``HEARTBEAT_S`` for the whole run: MAV_TYPE_ONBOARD_CONTROLLER,
MAV_AUTOPILOT_INVALID, ``system_status`` from the failsafe state (standby before the first tick);
the signing timestamp is refreshed with it (up to the wall clock, the reservation persisted)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.service.events import Sender

HEARTBEAT_S = 1.0
MAV_STATES = {"tracking": mavlink.MAV_STATE_ACTIVE, "hold": mavlink.MAV_STATE_CRITICAL,
              "stopped": mavlink.MAV_STATE_EMERGENCY}  # system_status per failsafe state


async def heartbeats(link: Sender, state: Callable[[], str | None], signing: Any = None) -> None:
    """Until cancelled; ``state``: the failsafe's state (None: no tick yet)."""
    while True:
        link.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            MAV_STATES.get(state() or "", mavlink.MAV_STATE_STANDBY), 3))
        if signing is not None:
            signing.refresh()
        await asyncio.sleep(HEARTBEAT_S)
