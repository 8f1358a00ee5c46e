"""Pose in (docs/mavlink.md): MAVLink position/attitude messages -> validated ``PoseSample`` in NED.

Position comes from ``GLOBAL_POSITION_INT`` (lat/lon around the NED origin: configured, or
the first good fix) or, with ``link.position_source: local``, from ``LOCAL_POSITION_NED``.
Yaw comes from the latest fresh ``ATTITUDE``; ``GLOBAL_POSITION_INT.hdg`` is the fallback.
With ``dof: 4`` the sample's depth ``z`` [m, down] is the position message's own:
``LOCAL_POSITION_NED.z``, or ``-GLOBAL_POSITION_INT.relative_alt`` / 1000 (a non-finite one: none,
and a pose without depth is a stale pose to the control step).
One sample is produced per accepted position message; an ATTITUDE arriving after it updates
its yaw (the pose is the newest fix with the newest yaw).

Validity checks, each reject counted by reason in :attr:`PoseDecoder.rejects`:

``non_finite``    a NaN/inf field
``no_fix``        GLOBAL_POSITION_INT with lat = lon = 0 (autopilot has no position yet)
``bad_latlon``    latitude/longitude out of range
``no_yaw``        no fresh ATTITUDE and no valid ``hdg``
``stale``         vehicle timestamp (time_boot_ms) not newer than the last accepted one: a repeat
                  of a stamp already accepted (duplicated datagram), or (without
                  ``observer.delay_compensation``) any older fix or ATTITUDE; with it, one older
                  than ``observer.history_s`` before the newest (a fix: or than the track's last
                  re-anchoring)
``frozen``        the same position as the last ``FROZEN_REPEATS`` fixes, bit for bit, with new time
                  stamps, while the track says the vehicle moves (> ``FROZEN_SPEED``): a source that
                  repeats its last value (noise makes two real fixes of a moving vehicle differ);
                  the controller coasts as on any rejected fix, and is never relocated by it

The gate (``pose_gate``: :class:`~auvftc.service.pose_gate.Gate`, one for the position, one for
the yaw, and :class:`~auvftc.service.pose_gate.GyroHeading` on the rate gyro) compares each fix
with a tracker's prediction; its rejects:

``jump``          farther than ``failsafe.max_position_jump_m`` from the prediction
``speed``         faster than ``failsafe.max_speed_mps`` from the last accepted fix, beyond the noise
                  (two fixes 1 ms apart differ by their noise, not by a speed)
``innovation``    off the position prediction by more than the allowance
``yaw_innovation`` an ATTITUDE yaw off the heading its own ``yawspeed`` integrated since the last
                  accepted yaw (``failsafe.yaw_gyro``: the integrated heading is the yaw
                  meanwhile), or with ``failsafe.gate_yaw`` alone off the constant-rate yaw
                  prediction by more than its allowance (the previous yaw is kept)

Fixes the gate rejects that agree with each other long enough are a relocation (``pose_gate``):
the newest is accepted, ``PoseSample.epoch`` counts up (the loop re-anchors the controller
without a transient) and a note is logged; agreeing fixes after a silence are taken as they are.
While fixes are rejected :attr:`PoseDecoder.gating` says since when (the loop coasts
on the observer's prediction, ``failsafe.coast_s``).

**Out of order** (counted in :attr:`PoseDecoder.out_of_order`, not a reject): a position fix
older than the newest accepted one but within ``observer.history_s`` of it, stamped after the
track's last re-anchoring and not a repeat, is judged against the track predicted back to its
stamp (the allowance of that |dt|; off it: an ``innovation`` reject, the gate's state untouched)
and queued in :attr:`PoseDecoder.late` (a :class:`LateSample`) for the delay line
(``core/delay.py``: the observer is replayed from the tick it belongs to); it changes neither
:attr:`PoseDecoder.latest` nor the track. An ATTITUDE likewise (with ``failsafe.gate_yaw``
judged against the yaw track, ``yaw_innovation``).

The gate re-anchors (takes the next valid fix as it is) when the last accepted fix is older
than ``failsafe.pose_timeout_s`` on the service clock *and* the vehicle clock did not move on
(a reboot reset time_boot_ms), and when the caller calls :meth:`PoseDecoder.reanchor` (origin
reset). Time ``t_ns`` is the service clock at reception; the decoder itself reads no clock.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque
from typing import Any

from auvftc.schema import Config
from auvftc.service.codes import Code, Note
from auvftc.service.core.frames import geodetic_to_ned, wrap
from auvftc.service.decode import heading_rad
from auvftc.service.messages import PoseSample
from auvftc.service.pose_gate import RECENT, Gate, GyroHeading

MS = 1_000_000  # ns
GATE_REASONS = ("jump", "speed", "innovation")  # position rejects by the gate (the others: invalid fixes)
LATE_MAX = 16  # out-of-order fixes queued for the loop at most (it drains them every tick)


@dataclasses.dataclass(frozen=True)
class LateSample:
    """An out-of-order sample for the delay line: a position (x, y) or, ``yaw``, a heading (psi,)
    [m, rad], its stamp, when it arrived [ns, service clock], the relocation epoch it belongs to."""

    yaw: bool
    value: tuple[float, ...]
    boot_ms: int
    t_ns: int
    epoch: int


class Interval:
    """The usual interval of a stream (a slow average of its gaps on the vehicle's clock: a
    burst of delayed frames does not shorten it) and when its newest sample is late on the
    service clock: ``LATE`` intervals old (within 50 ms .. the pose timeout)."""

    LATE = 2.5

    def __init__(self, timeout_ns: int):
        self.timeout_ns = timeout_ns
        self.mean_ns: float | None = None

    def add(self, gap_ns: int) -> None:
        if 0 < gap_ns <= self.timeout_ns:  # a silence is not the usual interval
            self.mean_ns = gap_ns if self.mean_ns is None else 0.9 * self.mean_ns + 0.1 * gap_ns

    @property
    def late_ns(self) -> int:
        if self.mean_ns is None:
            return self.timeout_ns
        return round(min(max(self.LATE * self.mean_ns, 50e6), self.timeout_ns))


FROZEN_REPEATS = 2  # identical positions in a row that may pass before they are rejected as frozen
FROZEN_SPEED = 0.05  # [m/s]: slower than this, a repeated position is a vehicle at rest


def thrust_accel(cfg: Config) -> float:
    """The largest horizontal acceleration the thrusters can give the vehicle [m/s^2]: the
    surge / sway limits (``actuation.limits``) over the model's inertia (``model.m11``, ``m22``)."""
    lim, m = cfg.actuation.limits, cfg.model
    return max(lim[0] / m.m11, lim[1] / m.m22)


class PoseDecoder:
    """Stateful decoder: feed it vehicle messages, read :attr:`latest`."""

    def __init__(self, cfg: Config):
        fs = cfg.failsafe
        self.source = cfg.link.position_source
        self.depth = cfg.dof == 4
        self.timeout_ns = round(fs.pose_timeout_s * 1e9)
        self.max_jump = fs.max_position_jump_m
        self.max_speed = fs.max_speed_mps
        lat0, lon0 = cfg.link.origin_lat_deg, cfg.link.origin_lon_deg
        self.origin: tuple[float, float] | None = None if lat0 is None else (lat0, lon0)
        self.latest: PoseSample | None = None
        self.rejects: Counter[str] = Counter()
        self.accepted = 0
        self.relocations = 0
        self.notes: list[Note] = []  # operator-facing gate events, drained by the caller
        self.gate_yaw = fs.gate_yaw
        reloc_ms = round(fs.relocation_s * 1e3)
        timeout_ms = round(fs.pose_timeout_s * 1e3)
        self.pos_gate = Gate(2, fs.position_noise_m, fs.max_accel_mps2, fs.gate_sigma, reloc_ms,
                             fs.relocation_samples, timeout_ms, fs.max_speed_mps, reach=thrust_accel(cfg))
        self.yaw_gate = Gate(1, math.radians(fs.yaw_noise_deg), math.radians(fs.max_yaw_accel_dps2),
                             fs.gate_sigma, reloc_ms, fs.relocation_samples, timeout_ms, 4 * math.pi, angular=True)
        self.gyro = GyroHeading(math.radians(fs.yaw_noise_deg), math.radians(fs.gyro_drift_dps), fs.gate_sigma,
                                round(fs.yaw_relocation_s * 1e3), fs.relocation_samples) if fs.yaw_gyro else None
        self._gyro_rejected = 0  # yaws the gyro gate rejected in the current episode
        self._boot_ms: int | None = None  # vehicle time of the latest accepted fix
        obs = cfg.observer
        self.history_ms = round(obs.history_s * 1e3) if obs.delay_compensation else 0  # 0: no late fix
        self.late: deque[LateSample] = deque(maxlen=LATE_MAX)  # out-of-order samples, drained by the loop
        self.out_of_order = 0
        self._recent: deque[int] = deque(maxlen=RECENT)  # stamps of the accepted fixes
        self._recent_yaw: deque[int] = deque(maxlen=RECENT)  # and yaws
        self._since_ms: int | None = None  # the track's last re-anchoring (vehicle ms): no late fix before it
        self.fix_interval = Interval(self.timeout_ns)  # of the accepted fixes and yaws, service clock
        self.yaw_interval = Interval(self.timeout_ns)
        self._yaw: tuple[float, int] | None = None  # (yaw [rad], t_ns received)
        self._yaw_ms: int | None = None  # vehicle time of that yaw
        self._gating: tuple[int, int] | None = None  # service ns: (first, newest) fix rejected in a row
        self._gated = 0  # fixes rejected in the current episode
        self._jump: tuple[float, float, float] = (0.0, 0.0, 0.0)  # of the last relocation (x, y, psi)
        self._raw: tuple[float, float] | None = None  # the last position received, and how often in a row
        self._repeats = 0

    @property
    def gating(self) -> tuple[int, int] | None:
        """(first, newest) service time [ns] of the position/yaw fixes rejected by the gate in a
        row; None while the newest ones were accepted."""
        return self._gating

    @property
    def yaw(self) -> tuple[float, int] | None:
        """The newest accepted yaw [rad] and its reception time [ns] (None before the first)."""
        return self._yaw

    @property
    def yaw_boot_ms(self) -> int | None:
        """The vehicle time stamp (time_boot_ms) of :attr:`yaw` (None before the first): the
        loop dates a coasting tick's yaw by it (the pose's own stamp freezes with its fix)."""
        return self._yaw_ms

    def reanchor(self) -> None:
        """Take the next valid fix as it is (the caller's frame changed: origin reset)."""
        self.latest = None
        self.late.clear()
        self.pos_gate.reset()
        self.yaw_gate.reset()
        self._end_gating(None)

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
        """Remember the yaw (gated); a fresh position fix takes it at once (newest yaw, same fix)."""
        if not math.isfinite(msg.yaw):
            self.rejects["non_finite"] += 1
            return
        yaw, ms = float(wrap(msg.yaw)), int(msg.time_boot_ms)
        g = self.yaw_gate
        gyro = self.gyro
        if gyro is not None and not math.isfinite(msg.yawspeed):
            gyro.reset()  # no rate: the yaw as without the gyro gate
            gyro = None
        if self._yaw is not None and self._yaw_ms is not None and ms <= self._yaw_ms:
            if t_ns - self._yaw[1] <= self.timeout_ns:
                self._older_yaw(yaw, ms, t_ns)  # keep the newer yaw
                return
            g.reset()  # the vehicle clock went back after a silence: a reboot
            if gyro is not None:
                gyro.reset()
        if gyro is not None:
            verdict, off = gyro.judge(yaw, float(msg.yawspeed), ms)
            if verdict == "reject":
                self.rejects["yaw_innovation"] += 1
                if self._gyro_rejected == 0:
                    self.notes.append(Note(Code.POSE_GATED, f"pose gate: yaw {math.degrees(off):+.1f} deg off the "
                                           f"heading the gyro integrated (gate {math.degrees(gyro.allowance(ms)):.1f} "
                                           "deg): rejected, the heading goes on on the gyro"))
                self._gyro_rejected += 1
                if gyro.lost:
                    return  # the fixes find no yaw: the pose goes stale, the failsafe holds
                yaw = gyro.est
            elif verdict == "relocate":
                self._gyro_rejected = 0
                self._relocated(t_ns, f"yaw {math.degrees(gyro.jump):+.1f} deg", (0.0, 0.0, gyro.jump))
            elif self._gyro_rejected:
                self.notes.append(Note(Code.POSE_GATE_CLEAR, f"pose gate: the yaw agrees with the gyro's heading "
                                       f"again ({self._gyro_rejected} rejected)"))
                self._gyro_rejected = 0
            g.accept([yaw], ms)  # (the constant-rate track stays current for a vehicle whose rate stops)
        elif self.gate_yaw and (off := g.innovation([yaw], ms))[0] > off[1]:  # (error, allowance)
            self.rejects["yaw_innovation"] += 1
            if not g.reject([yaw], ms):
                err, allow = off
                self._gate_note(t_ns, f"yaw {math.degrees(err):.1f} deg off the prediction "
                                      f"(gate {math.degrees(allow):.1f} deg)")
                return
            self._relocated(t_ns, None if g.jump is None else f"yaw {math.degrees(g.jump[0]):+.1f} deg",
                            (0.0, 0.0, 0.0 if g.jump is None else g.jump[0]))
        else:
            g.accept([yaw], ms)
            if self.pos_gate.rejected_since is None:
                self._end_gating(t_ns)
        if self._yaw_ms is not None:
            self.yaw_interval.add((ms - self._yaw_ms) * MS)
        self._yaw, self._yaw_ms = (yaw, t_ns), ms
        self._recent_yaw.append(ms)
        if self.latest is not None and t_ns - self.latest.t_ns <= self.timeout_ns:
            self.latest = dataclasses.replace(self.latest, psi=yaw, epoch=self.relocations, jump=self._jump,
                                              yaw_boot_ms=ms)

    def _on_global(self, msg: Any, t_ns: int) -> PoseSample | None:
        if msg.lat == 0 and msg.lon == 0:
            return self._reject("no_fix")
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return self._reject("bad_latlon")
        if self.origin is None:
            self.origin = (lat, lon)
        x, y = geodetic_to_ned(lat, lon, *self.origin)
        hdg = heading_rad(msg.hdg)
        z = -msg.relative_alt * 1e-3 if self.depth else None
        return self._accept(x, y, self._yaw_now(t_ns, hdg, msg.time_boot_ms), msg.time_boot_ms, t_ns, "global", z)

    def _on_local(self, msg: Any, t_ns: int) -> PoseSample | None:
        return self._accept(float(msg.x), float(msg.y), self._yaw_now(t_ns, None, msg.time_boot_ms),
                            msg.time_boot_ms, t_ns, "local", float(msg.z) if self.depth else None)

    # ------------------------------------------------------------------ checks
    def _yaw_now(self, t_ns: int, fallback: float | None, boot_ms: int) -> tuple[float, int | None] | None:
        """(yaw, its time_boot_ms) for a fix: the newest ATTITUDE's, else the fix's own heading
        (none while the gyro gate has lost the heading: the fix's is the same source)."""
        if self.gyro is not None and self.gyro.lost:
            return None
        if self._yaw is not None and (t_ns - self._yaw[1] <= self.timeout_ns or self.yaw_gate.rejected_since
                                      is not None):
            return self._yaw[0], self._yaw_ms  # while yaws are being rejected: the last accepted one (the loop coasts)
        return None if fallback is None else (float(wrap(fallback)), boot_ms)

    def _reject(self, reason: str) -> None:
        self.rejects[reason] += 1
        return None

    def _accept(self, x: float, y: float, yaw: tuple[float, int | None] | None, boot_ms: int, t_ns: int,
                source: str, z: float | None = None) -> PoseSample | None:
        if not (math.isfinite(x) and math.isfinite(y)):
            return self._reject("non_finite")
        if yaw is None:
            return self._reject("no_yaw")
        psi, yaw_ms = yaw
        g = self.pos_gate
        last = self.latest
        if last is not None and self._boot_ms is not None and boot_ms <= self._boot_ms \
                and t_ns - last.t_ns <= self.timeout_ns:
            return self._older(x, y, boot_ms, t_ns)
        self._repeats = self._repeats + 1 if (x, y) == self._raw else 0
        self._raw = (x, y)
        if (self._repeats >= FROZEN_REPEATS and g.track is not None and math.hypot(*g.track.v) > FROZEN_SPEED
                and (self._boot_ms is None or boot_ms > self._boot_ms)):
            self.rejects["frozen"] += 1
            self._gate_note(t_ns, f"position frozen at {x:.2f}, {y:.2f} m ({self._repeats + 1} identical fixes)")
            return None
        if last is None or self._boot_ms is not None and boot_ms <= self._boot_ms:
            g.reset()  # (the vehicle clock went back after a silence: a reboot, take the fix as it is)
        if g.track is None:
            self._since_ms = boot_ms
        err, allow = g.innovation([x, y], boot_ms, reach=True)
        if err > allow:
            dt = (boot_ms - self._boot_ms) * 1e-3 if self._boot_ms is not None else math.inf
            dist = math.hypot(x - g.track.p[0], y - g.track.p[1]) if g.track is not None else 0.0
            reason = ("jump" if err > self.max_jump else
                      "speed" if (dist - g.base) / max(dt, 1e-3) > self.max_speed else "innovation")
            self.rejects[reason] += 1
            if not g.reject([x, y], boot_ms):
                self._gate_note(t_ns, f"position {err:.2f} m off the prediction (gate {allow:.2f} m, {reason})")
                return None
            self._relocated(t_ns, None if g.jump is None else f"position {g.jump[0]:+.2f}, {g.jump[1]:+.2f} m",
                            (0.0, 0.0, 0.0) if g.jump is None else (g.jump[0], g.jump[1], 0.0))
            self._since_ms = boot_ms
        else:
            g.accept([x, y], boot_ms)
            if self.yaw_gate.rejected_since is None:
                self._end_gating(t_ns)
        if self._boot_ms is not None:
            self.fix_interval.add((boot_ms - self._boot_ms) * MS)
        self._boot_ms = boot_ms
        self._recent.append(boot_ms)
        self.latest = PoseSample(t_ns=t_ns, x=x, y=y, psi=psi, source=source, epoch=self.relocations,
                                 jump=self._jump, boot_ms=boot_ms,
                                 yaw_boot_ms=yaw_ms, z=z if z is None or math.isfinite(z) else None)
        self.accepted += 1
        return self.latest

    def _older(self, x: float, y: float, boot_ms: int, t_ns: int) -> None:
        """A fix not newer than the newest accepted one, the stream alive: a duplicate (``stale``)
        or an out-of-order fix for the delay line (module docstring). Never the new ``latest``."""
        if (boot_ms in self._recent or boot_ms < self._boot_ms - self.history_ms or self.pos_gate.track is None
                or self._since_ms is None or boot_ms <= self._since_ms):
            return self._reject("stale")
        err, allow = self.pos_gate.innovation([x, y], boot_ms)
        if err > allow:
            return self._reject("innovation")
        self._late(False, (x, y), boot_ms, t_ns, self._recent)
        return None

    def _older_yaw(self, yaw: float, ms: int, t_ns: int) -> None:
        """An ATTITUDE not newer than the newest accepted one: ``stale`` or out of order (as
        :meth:`_older`; gated against the yaw track predicted back with ``failsafe.gate_yaw``)."""
        err, allow = self.yaw_gate.innovation([yaw], ms)
        gyro = self.gyro if self.gyro is not None and self.gyro.est is not None else None
        if ms in self._recent_yaw or ms < self._yaw_ms - self.history_ms:
            self.rejects["stale"] += 1
        elif gyro is not None and not gyro.agrees(yaw, ms) or gyro is None and self.gate_yaw and err > allow:
            self.rejects["yaw_innovation"] += 1
        else:
            self._late(True, (yaw,), ms, t_ns, self._recent_yaw)

    def _late(self, yaw: bool, value: tuple[float, ...], ms: int, t_ns: int, recent: deque[int]) -> None:
        recent.append(ms)
        self.out_of_order += 1
        self.late.append(LateSample(yaw, value, ms, t_ns, self.relocations))

    # ------------------------------------------------------------------ gate episodes
    def _gate_note(self, t_ns: int, what: str) -> None:
        self._gated += 1
        if self._gating is None:
            self._gating = (t_ns, t_ns)
            self.notes.append(Note(Code.POSE_GATED, f"pose gate: {what}: rejected, coasting on the prediction"))
        else:
            self._gating = (self._gating[0], t_ns)

    def _end_gating(self, t_ns: int | None) -> None:
        if self._gating is not None and t_ns is not None:
            self.notes.append(Note(Code.POSE_GATE_CLEAR, f"pose gate: fixes agree with the prediction again after "
                                   f"{(t_ns - self._gating[0]) / 1e9:.2f} s ({self._gated} rejected)"))
        self._gating, self._gated = None, 0

    def _relocated(self, t_ns: int, what: str | None, jump: tuple[float, float, float]) -> None:
        """A relocation (``what``: its jump, for the note), or with ``what`` None the fixes after a
        silence agreeing somewhere else than predicted: taken as they are, no relocation epoch."""
        rs = self.pos_gate.relocation_ms / 1e3
        rule = f"consistent for >= {rs:g} s and {self.pos_gate.relocation_samples} fixes"
        if what is None:
            self.notes.append(Note(Code.POSE_REACQUIRED,
                                   f"pose re-acquired after a silence off the prediction ({rule})"))
        else:
            self.relocations += 1
            self._jump = jump
            self.notes.append(Note(Code.RELOCATION, f"pose relocation accepted: {what} off the prediction, {rule}",
                                   "warning"))
        other = self.yaw_gate if self.pos_gate.rejected_since is None else self.pos_gate
        self._gating = None if other.rejected_since is None else self._gating
        self._gated = 0 if self._gating is None else self._gated
