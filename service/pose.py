"""Pose in (docs/mavlink.md): MAVLink position/attitude messages -> validated ``PoseSample`` in NED.

Position comes from ``GLOBAL_POSITION_INT`` (lat/lon around the NED origin: configured, or
the first good fix) or, with ``link.position_source: local``, from ``LOCAL_POSITION_NED``.
Yaw comes from the latest fresh ``ATTITUDE``; ``GLOBAL_POSITION_INT.hdg`` is the fallback.
One sample is produced per accepted position message; an ATTITUDE arriving after it updates
its yaw (the pose is the newest fix with the newest yaw).

Validity checks, each reject counted by reason in :attr:`PoseDecoder.rejects`:

``non_finite``    a NaN/inf field
``no_fix``        GLOBAL_POSITION_INT with lat = lon = 0 (autopilot has no position yet)
``bad_latlon``    latitude/longitude out of range
``no_yaw``        no fresh ATTITUDE and no valid ``hdg``
``stale``         vehicle timestamp (time_boot_ms) not newer than the last accepted one
                  (duplicated or reordered datagram)
``jump``          farther than ``failsafe.max_position_jump_m`` from the last accepted fix
``speed``         faster than ``failsafe.max_speed_mps`` since the last accepted fix

Plausibility is judged against the last accepted fix only while that fix is fresh
(``failsafe.pose_timeout_s`` on the service clock): after a dropout, or a vehicle reboot that
resets time_boot_ms, the next fix re-anchors the checks. Time ``t_ns`` is the service clock at
reception; the decoder itself reads no clock.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import Any

from auvftc.schema import Config
from auvftc.service.core.frames import geodetic_to_ned, wrap
from auvftc.service.messages import PoseSample

HDG_UNKNOWN = 65535


class PoseDecoder:
    """Stateful decoder: feed it vehicle messages, read :attr:`latest`."""

    def __init__(self, cfg: Config):
        self.source = cfg.link.position_source
        self.timeout_ns = round(cfg.failsafe.pose_timeout_s * 1e9)
        self.max_jump = cfg.failsafe.max_position_jump_m
        self.max_speed = cfg.failsafe.max_speed_mps
        lat0, lon0 = cfg.link.origin_lat_deg, cfg.link.origin_lon_deg
        self.origin: tuple[float, float] | None = None if lat0 is None else (lat0, lon0)
        self.latest: PoseSample | None = None
        self.rejects: Counter[str] = Counter()
        self.accepted = 0
        self._boot_ms: int | None = None  # vehicle time of the latest accepted fix
        self._yaw: tuple[float, int] | None = None  # (yaw [rad], t_ns received)

    def on_message(self, msg: Any, t_ns: int) -> PoseSample | None:
        """Handle one message from the vehicle; returns the new sample if one was accepted."""
        kind = msg.get_type()
        if kind == "ATTITUDE":
            self._on_attitude(msg, t_ns)
        elif kind == "GLOBAL_POSITION_INT" and self.source == "global":
            return self._on_global(msg, t_ns)
        elif kind == "LOCAL_POSITION_NED" and self.source == "local":
            return self._on_local(msg, t_ns)
        return None

    # ------------------------------------------------------------------ per message
    def _on_attitude(self, msg: Any, t_ns: int) -> None:
        """Remember the yaw; a fresh position fix takes it at once (newest yaw, same fix)."""
        if not math.isfinite(msg.yaw):
            self.rejects["non_finite"] += 1
            return
        self._yaw = (float(wrap(msg.yaw)), t_ns)
        if self.latest is not None and t_ns - self.latest.t_ns <= self.timeout_ns:
            self.latest = dataclasses.replace(self.latest, psi=self._yaw[0])

    def _on_global(self, msg: Any, t_ns: int) -> PoseSample | None:
        if msg.lat == 0 and msg.lon == 0:
            return self._reject("no_fix")
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return self._reject("bad_latlon")
        if self.origin is None:
            self.origin = (lat, lon)
        x, y = geodetic_to_ned(lat, lon, *self.origin)
        hdg = None if msg.hdg == HDG_UNKNOWN else math.radians(msg.hdg / 100.0)
        return self._accept(x, y, self._yaw_now(t_ns, hdg), msg.time_boot_ms, t_ns, "global")

    def _on_local(self, msg: Any, t_ns: int) -> PoseSample | None:
        return self._accept(float(msg.x), float(msg.y), self._yaw_now(t_ns, None),
                            msg.time_boot_ms, t_ns, "local")

    # ------------------------------------------------------------------ checks
    def _yaw_now(self, t_ns: int, fallback: float | None) -> float | None:
        if self._yaw is not None and t_ns - self._yaw[1] <= self.timeout_ns:
            return self._yaw[0]
        return None if fallback is None else float(wrap(fallback))

    def _reject(self, reason: str) -> None:
        self.rejects[reason] += 1
        return None

    def _accept(self, x: float, y: float, psi: float | None, boot_ms: int, t_ns: int,
                source: str) -> PoseSample | None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return self._reject("non_finite")
        if psi is None:
            return self._reject("no_yaw")
        last = self.latest
        if last is not None and t_ns - last.t_ns <= self.timeout_ns and self._boot_ms is not None:
            dt = (boot_ms - self._boot_ms) * 1e-3
            if dt <= 0:
                return self._reject("stale")
            dist = math.hypot(x - last.x, y - last.y)
            if dist > self.max_jump:
                return self._reject("jump")
            if dist / dt > self.max_speed:
                return self._reject("speed")
        self._boot_ms = boot_ms
        self.latest = PoseSample(t_ns=t_ns, x=x, y=y, psi=psi, source=source)
        self.accepted += 1
        return self.latest
