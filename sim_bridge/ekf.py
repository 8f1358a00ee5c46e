"""The simulated autopilot's EKF start-up: origin, GPS, and what the position streams say meanwhile.

Times are wall seconds since the plant started (``sim.boot``; in both clock modes, like a real
vehicle's boot), evaluated when a message is *sent*:

====================== ========================= ========================= ====================
                       before ``ekf_origin_s``   until ``ekf_gps_s``       from ``ekf_gps_s``
====================== ========================= ========================= ====================
GLOBAL_POSITION_INT    lat = lon = 0             position + ``ekf_offset_m``  the sensor model
LOCAL_POSITION_NED     not sent                  position + ``ekf_offset_m``  the sensor model
GPS_RAW_INT            fix_type 1 (no fix), lat = lon = 0, 0 satellites         3D fix (3)
EKF_STATUS_REPORT      ATTITUDE | UNINITIALIZED  ATTITUDE | POS_HORIZ_REL |    + VELOCITY_HORIZ/VERT,
                                                 PRED_POS_HORIZ_REL |          POS_HORIZ_ABS,
                                                 CONST_POS_MODE                POS_VERT_ABS,
                                                                               PRED_POS_HORIZ_ABS
====================== ========================= ========================= ====================

STATUSTEXT "EKF3 IMU0 origin set" and "EKF3 IMU0 is using GPS" (INFO) when a phase starts after
boot (a phase at 0 s is there from the start: nothing to announce). The position offset is the
dead-reckoning error of an EKF without GPS; when GPS is used the position steps to the sensor
model (the truth plus ``sensors.gps`` noise/bias). The ground-truth stream is never affected.
EKF_STATUS_REPORT goes at ``sim.ekf_status_rate_hz`` (0 = off; SET_MESSAGE_INTERVAL on id 193).
This module only wraps the encoders of the sensor streams; the sensor model is ``sensors.py``'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.schema import BootConfig
from auvftc.sim_bridge.sensors import MessageStream, steps_for_rate

ORIGIN_TEXT = "EKF3 IMU0 origin set"
GPS_TEXT = "EKF3 IMU0 is using GPS"

FLAGS_UNINITIALIZED = mavlink.EKF_ATTITUDE | mavlink.EKF_UNINITIALIZED
FLAGS_NO_GPS = (mavlink.EKF_ATTITUDE | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_REL
                | mavlink.EKF_CONST_POS_MODE)
FLAGS_GPS = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
             | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS
             | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)
# EKF_STATUS_REPORT variances (innovation test ratios, < 1 = passing) per phase:
# velocity, horizontal position, vertical position, compass
VARIANCES = {"uninitialized": (0.0, 0.0, 0.0, 0.0), "no_gps": (0.5, 0.8, 0.1, 0.05),
             "gps": (0.05, 0.05, 0.05, 0.05)}


class EkfPhases:
    """Which phase the EKF is in and how that changes the position streams.

    The phase follows the boot time given to :meth:`update` (the bridge calls it once per tick, so
    every message of a tick agrees); before the first update the vehicle counts as long booted.
    """

    def __init__(self, boot: BootConfig):
        self.boot = boot
        self.t = math.inf  # boot time of the last update [s]
        self.offset = np.array(boot.ekf_offset_m, dtype=float)
        self._announced = {"origin": boot.ekf_origin_s <= 0, "gps": boot.ekf_gps_s <= 0}

    def update(self, boot_time: float) -> list[str]:
        """Move to ``boot_time`` [s]; returns the STATUSTEXTs of the phases entered (each once)."""
        self.t = boot_time
        return self.announcements()

    @property
    def origin_set(self) -> bool:
        return self.t >= self.boot.ekf_origin_s

    @property
    def using_gps(self) -> bool:
        return self.t >= self.boot.ekf_gps_s

    @property
    def phase(self) -> str:
        """``uninitialized`` (no origin), ``no_gps`` (origin, dead reckoning) or ``gps``."""
        if self.using_gps and self.origin_set:
            return "gps"
        return "no_gps" if self.origin_set else "uninitialized"

    def flags(self) -> int:
        """EKF_STATUS_REPORT.flags of the current phase."""
        return {"uninitialized": FLAGS_UNINITIALIZED, "no_gps": FLAGS_NO_GPS, "gps": FLAGS_GPS}[self.phase]

    def announcements(self) -> list[str]:
        """STATUSTEXTs of the phases entered since the last call (each once)."""
        out = []
        if not self._announced["origin"] and self.origin_set:
            self._announced["origin"] = True
            out.append(ORIGIN_TEXT)
        if not self._announced["gps"] and self.using_gps and self.origin_set:
            self._announced["gps"] = True
            out.append(GPS_TEXT)
        return out

    # ------------------------------------------------------------------ streams
    def wrap(self, streams: list[MessageStream]) -> None:
        """Make the position streams say what this EKF knows (module docstring), in place.

        A wrapped encoder returns None for a message the vehicle would not send.
        """
        wrappers = {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global,
                    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local,
                    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: self._raw}
        for s in streams:
            if s.msg_id in wrappers:
                s.encode = wrappers[s.msg_id](s.encode)

    def _shifted(self, p: tuple) -> tuple:
        """The payload (north, east, ...) with the dead-reckoning offset while GPS is not used."""
        if self.phase == "gps" or not self.offset.any():
            return p
        return (p[0] + float(self.offset[0]), p[1] + float(self.offset[1]), *p[2:])

    def _global(self, encode: Callable) -> Callable:
        def wrapped(p: tuple, n: int) -> mavlink.MAVLink_message:
            msg = encode(self._shifted(p), n)
            if not self.origin_set:
                msg.lat = msg.lon = 0
            return msg
        return wrapped

    def _local(self, encode: Callable) -> Callable:
        def wrapped(p: tuple, n: int) -> mavlink.MAVLink_message | None:
            return encode(self._shifted(p), n) if self.origin_set else None
        return wrapped

    def _raw(self, encode: Callable) -> Callable:
        def wrapped(p: tuple, n: int) -> mavlink.MAVLink_message:
            msg = encode(p, n)
            if self.phase != "gps":
                msg.fix_type = mavlink.GPS_FIX_TYPE_NO_FIX
                msg.lat = msg.lon = 0
                msg.satellites_visible = 0
                msg.eph = msg.epv = 65535
            return msg
        return wrapped

    def status_stream(self, rate_hz: float, h: float) -> MessageStream:
        """EKF_STATUS_REPORT at ``rate_hz`` (0 = off until SET_MESSAGE_INTERVAL), flags of the phase."""
        def encode(_p: object, _n: int) -> mavlink.MAVLink_message:
            vel, pos, vert, compass = VARIANCES[self.phase]
            return mavlink.MAVLink_ekf_status_report_message(self.flags(), vel, pos, vert, compass, 0.0, 0.0)

        return MessageStream(mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, steps_for_rate(rate_hz, h), 0,
                             lambda _x, _r: None, encode, np.random.default_rng(0))
