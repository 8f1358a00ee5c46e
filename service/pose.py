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
``stale``         vehicle timestamp (time_boot_ms) not newer than the last accepted one: a repeat
                  of a stamp already accepted (duplicated datagram), or (without
                  ``observer.delay_compensation``) any older fix or ATTITUDE; with it, one older
                  than ``observer.history_s`` before the newest (a fix: or than the track's last
                  re-anchoring)
``frozen``        the same position as the last ``FROZEN_REPEATS`` fixes, bit for bit, with new time
                  stamps, while the track says the vehicle moves (> ``FROZEN_SPEED``): a source that
                  repeats its last value (noise makes two real fixes of a moving vehicle differ);
                  the controller coasts as on any rejected fix, and is never relocated by it

The gate (:class:`Gate`, one for the position, one for the yaw): each fix is compared with the
prediction of an alpha-beta tracker of the accepted fixes (last accepted + velocity x dt, dt on
the vehicle's clock, the velocity extrapolated 3 s at most). Its allowance is ``gate_sigma`` x
sqrt(2) x the fix noise (``failsafe.position_noise_m`` / ``yaw_noise_deg``) plus what an acceleration of
``max_accel_mps2`` (``max_yaw_accel_dps2``) can add in dt: a x (dt + dt^2/2). Rejected:

``jump``          farther than ``failsafe.max_position_jump_m`` from the prediction
``speed``         faster than ``failsafe.max_speed_mps`` from the last accepted fix, beyond the noise
                  (two fixes 1 ms apart differ by their noise, not by a speed)
``innovation``    off the position prediction by more than the allowance
``yaw_innovation`` an ATTITUDE yaw off the heading its own ``yawspeed`` integrated since the last
                  accepted yaw (``failsafe.yaw_gyro``, :class:`GyroHeading`: the integrated heading
                  is the yaw meanwhile), or with ``failsafe.gate_yaw`` alone off the constant-rate
                  yaw prediction by more than its allowance (the previous yaw is kept)

A rejected fix is not adopted because a timer ran out: the allowance grows only as far as the
vehicle could have gone off the prediction (``max_accel_mps2``). Relocation: rejected fixes that agree
with each other (each within the allowance of the previous one moved by the tracker's
velocity) for ``failsafe.relocation_s`` and at least ``relocation_samples`` fixes are a genuine
relocation: the newest is accepted, the tracker re-anchors on it, ``PoseSample.epoch`` counts
up (the loop re-anchors the controller without a transient) and a note is logged. Fixes that
do not agree with each other (a burst of outliers) restart the candidate and are never
accepted. Agreeing fixes after a silence (no accepted fix for longer than the pose timeout)
are taken as they are, without a relocation step: the vehicle moved unseen.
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
from auvftc.service.core.frames import geodetic_to_ned, wrap
from auvftc.service.messages import PoseSample

HDG_UNKNOWN = 65535
MS = 1_000_000  # ns
GATE_REASONS = ("jump", "speed", "innovation")  # position rejects by the gate (the others: invalid fixes)
STEP_FIXES = 3  # a relocation's step is measured on its first fixes
HORIZON_S = 3.0  # the tracker extrapolates its velocity this far at most (a held vehicle slows)
ALPHA, BETA = 0.5, 0.1  # alpha-beta tracker gains: position follows the fixes, velocity is smoothed
CAND_BETA = 0.3  # a relocation candidate learns its own velocity faster
RECENT = 64  # accepted fix stamps remembered (a repeat of one of them is a duplicate)
LATE_MAX = 16  # out-of-order fixes queued for the loop at most (it drains them every tick)


@dataclasses.dataclass
class Track:
    """An alpha-beta track of n coordinates at vehicle time ``ms``."""

    p: list[float]
    v: list[float]
    ms: int

    def clamp(self, vmax: float) -> Track:
        """Velocity at most ``vmax`` in norm (a velocity the vehicle cannot have is noise over a
        short dt)."""
        n = math.hypot(*self.v)
        if n > vmax:
            self.v = [v * vmax / n for v in self.v]
        return self

    def predict(self, ms: int) -> list[float]:
        """Last position + velocity x dt, dt at most ``HORIZON_S`` (a vehicle left alone slows)."""
        dt = min((ms - self.ms) * 1e-3, HORIZON_S)
        return [p + v * dt for p, v in zip(self.p, self.v)]


class Gate:
    """Innovation gate with the relocation rule for n coordinates (see the module docstring);
    ``angular``: coordinate differences are wrapped to (-pi, pi]."""

    def __init__(self, n: int, noise: float, accel: float, sigma: float, relocation_ms: int,
                 relocation_samples: int, silence_ms: int, vmax: float, angular: bool = False):
        self.n = n
        self.vmax = vmax
        self.silence_ms = silence_ms  # no accepted fix for longer: a relocation is no step
        self.base = sigma * math.sqrt(2.0) * noise
        self.accel = accel
        self.relocation_ms = relocation_ms
        self.relocation_samples = relocation_samples
        self.angular = angular
        self.track: Track | None = None
        self.candidate: Track | None = None  # rejected fixes that agree with each other
        self.cand_first_ms = 0
        self.cand_count = 0
        self.cand_step: list[float] = [0.0] * n  # sum of the candidate fixes' innovations
        self.step: list[float] | None = [0.0] * n  # the step of the last relocation (None: after a silence)
        self.rejected_since: int | None = None  # vehicle ms of the first fix rejected in a row

    def reset(self) -> None:
        self.track = self.candidate = None
        self.rejected_since = None

    def allowance(self, dt: float) -> float:
        dt = abs(dt)  # (back in time: an out-of-order fix against the track predicted back)
        return self.base + self.accel * (dt + 0.5 * dt * dt)

    def _diff(self, z: list[float], p: list[float]) -> list[float]:
        d = [a - b for a, b in zip(z, p)]
        return [float(wrap(x)) for x in d] if self.angular else d

    def innovation(self, z: list[float], ms: int) -> tuple[float, float]:
        """(|z - prediction|, allowance) against the track (0, inf without one)."""
        if self.track is None:
            return 0.0, math.inf
        d = self._diff(z, self.track.predict(ms))
        return math.hypot(*d), self.allowance((ms - self.track.ms) * 1e-3)

    def accept(self, z: list[float], ms: int) -> None:
        """Update the track with an accepted fix (alpha-beta), clear the candidate."""
        t = self.track
        if t is None or ms <= t.ms:
            self.track = Track(list(z), [0.0] * self.n, ms)
        else:
            dt = (ms - t.ms) * 1e-3
            pred = t.predict(ms)
            r = self._diff(z, pred)
            if math.hypot(*r) > self.base:  # accepted only for the growth (after a gap): re-anchor on it
                self.track = Track(list(z), t.v, ms)
            else:
                self.track = Track([p + ALPHA * e for p, e in zip(pred, r)],
                                   [v + BETA * e / dt for v, e in zip(t.v, r)], ms).clamp(self.vmax)
            if self.angular:
                self.track.p = [float(wrap(p)) for p in self.track.p]
        self.candidate = None
        self.rejected_since = None

    def reject(self, z: list[float], ms: int) -> bool:
        """A fix the gate rejected: True if it completes a relocation (then it is accepted:
        the track re-anchors on it with the candidate's velocity)."""
        if self.rejected_since is None:
            self.rejected_since = ms
        c = self.candidate
        if c is not None and ms > c.ms:
            d = self._diff(z, c.predict(ms))
            if math.hypot(*d) <= self.allowance((ms - c.ms) * 1e-3):
                # the candidate's own velocity: the difference of its first two fixes, then alpha-beta
                dt = (ms - c.ms) * 1e-3
                pred = c.predict(ms)
                if self.cand_count == 1:
                    p, v = list(z), [e / dt for e in self._diff(z, c.p)]
                else:
                    p = [a + ALPHA * e for a, e in zip(pred, d)]
                    v = [a + CAND_BETA * e / dt for a, e in zip(c.v, d)]
                self.candidate = Track(p, v, ms).clamp(self.vmax)
                self.cand_count += 1
                self._add_step(z, ms)
                if ms - self.cand_first_ms >= self.relocation_ms and self.cand_count >= self.relocation_samples:
                    after_silence = self.track is not None and self.cand_first_ms - self.track.ms > self.silence_ms
                    self.track = Track(list(z), self.candidate.v, ms)
                    # after a silence the vehicle moved unseen: where it is now is no step of the frame
                    self.step = None if after_silence else [
                        s / min(self.cand_count, STEP_FIXES) for s in self.cand_step]
                    self.candidate = None
                    self.rejected_since = None
                    return True
                return False
        v = self.track.v if self.track is not None else [0.0] * self.n
        self.candidate = Track(list(z), list(v), ms)
        self.cand_first_ms, self.cand_count = ms, 1
        self.cand_step = [0.0] * self.n
        self._add_step(z, ms)
        return False

    def _add_step(self, z: list[float], ms: int) -> None:
        """The relocation's step: the mean of the first ``STEP_FIXES`` candidate fixes against the
        track's prediction (later ones add the prediction's own drift while the controller coasts)."""
        if self.track is not None and self.cand_count <= STEP_FIXES:
            self.cand_step = [a + b for a, b in zip(self.cand_step, self._diff(z, self.track.predict(ms)))]


GYRO_GAP_MS = 500  # ATTITUDE silent longer: the integrated rate starts again from the next yaw


class GyroHeading:
    """The yaw gate on the vehicle's rate gyro (``failsafe.yaw_gyro``): the heading integrated
    from ATTITUDE.yawspeed (trapezoid, on the vehicle's clock) since the last accepted yaw
    predicts the next one; the allowance is ``base`` plus ``drift`` x the time since that yaw.
    A yaw off it is rejected and :attr:`est` (the integrated heading) is the heading meanwhile.
    Rejected yaws whose offsets from the integrated heading agree (each within ``base`` of their
    mean) for ``relocation_ms`` and ``samples`` yaws are a new heading (a relocation by their
    mean offset, :attr:`step`); yaws rejected that long without agreeing: :attr:`lost`."""

    def __init__(self, noise: float, drift: float, sigma: float, relocation_ms: int, samples: int):
        self.base = sigma * math.sqrt(2.0) * noise
        self.drift = drift  # [rad/s]
        self.relocation_ms = relocation_ms
        self.samples = samples
        self.step = 0.0
        self.reset()

    def reset(self) -> None:
        self.est: float | None = None  # [rad]
        self.ms = 0
        self.rate = 0.0
        self.accepted_ms = 0
        self.rejected_since: int | None = None  # vehicle ms of the first yaw rejected in a row
        self.cand: tuple[int, int, float] | None = None  # agreeing rejects: (first ms, count, sum of offsets)
        self.history: deque[tuple[int, float, float]] = deque(maxlen=RECENT)  # (ms, est, rate)

    @property
    def lost(self) -> bool:
        return self.rejected_since is not None and self.ms - self.rejected_since > self.relocation_ms

    def allowance(self, ms: int) -> float:
        return self.base + self.drift * abs(ms - self.accepted_ms) * 1e-3

    def judge(self, yaw: float, rate: float, ms: int) -> tuple[str, float]:
        """One ATTITUDE (yaw wrapped [rad], rate [rad/s], newer than the last): ("accept" |
        "reject" | "relocate", its offset from the integrated heading [rad])."""
        if self.est is None or ms - self.ms > GYRO_GAP_MS:
            self._take(yaw, rate, ms)
            return "accept", 0.0
        self.est = float(wrap(self.est + 0.5 * (self.rate + rate) * (ms - self.ms) * 1e-3))
        self.ms, self.rate = ms, rate
        d = float(wrap(yaw - self.est))
        if abs(d) <= self.allowance(ms):
            self._take(yaw, rate, ms)
            return "accept", d
        if self.rejected_since is None:
            self.rejected_since = ms
        c = self.cand
        if c is None or abs(wrap(d - c[2] / c[1])) > self.base:
            self.cand = (ms, 1, d)
        else:
            self.cand = c = (c[0], c[1] + 1, c[2] + d)
            if ms - c[0] >= self.relocation_ms and c[1] >= self.samples:
                self.step = c[2] / c[1]
                self._take(yaw, rate, ms)
                return "relocate", d
        self.history.append((ms, self.est, rate))
        return "reject", d

    def agrees(self, yaw: float, ms: int) -> bool:
        """An out-of-order yaw against the integrated heading of its time (the newest entry
        before it, moved by its rate)."""
        before = next((h for h in reversed(self.history) if h[0] <= ms), None)
        if before is None:
            return False
        h_ms, est, rate = before
        return abs(wrap(yaw - est - rate * (ms - h_ms) * 1e-3)) <= self.base

    def _take(self, yaw: float, rate: float, ms: int) -> None:
        self.est, self.ms, self.rate, self.accepted_ms = yaw, ms, rate, ms
        self.rejected_since = self.cand = None
        self.history.append((ms, yaw, rate))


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


class PoseDecoder:
    """Stateful decoder: feed it vehicle messages, read :attr:`latest`."""

    def __init__(self, cfg: Config):
        fs = cfg.failsafe
        self.source = cfg.link.position_source
        self.timeout_ns = round(fs.pose_timeout_s * 1e9)
        self.max_jump = fs.max_position_jump_m
        self.max_speed = fs.max_speed_mps
        lat0, lon0 = cfg.link.origin_lat_deg, cfg.link.origin_lon_deg
        self.origin: tuple[float, float] | None = None if lat0 is None else (lat0, lon0)
        self.latest: PoseSample | None = None
        self.rejects: Counter[str] = Counter()
        self.accepted = 0
        self.relocations = 0
        self.notes: list[str] = []  # operator-facing gate events, drained by the caller
        self.gate_yaw = fs.gate_yaw
        reloc_ms = round(fs.relocation_s * 1e3)
        timeout_ms = round(fs.pose_timeout_s * 1e3)
        self.pos_gate = Gate(2, fs.position_noise_m, fs.max_accel_mps2, fs.gate_sigma, reloc_ms,
                             fs.relocation_samples, timeout_ms, fs.max_speed_mps)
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
        self._step: tuple[float, float, float] = (0.0, 0.0, 0.0)  # of the last relocation (x, y, psi)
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
                    self.notes.append(f"pose gate: yaw {math.degrees(off):+.1f} deg off the heading the gyro "
                                      f"integrated (gate {math.degrees(gyro.allowance(ms)):.1f} deg): rejected, "
                                      "the heading goes on on the gyro")
                self._gyro_rejected += 1
                if gyro.lost:
                    return  # the fixes find no yaw: the pose goes stale, the failsafe holds
                yaw = gyro.est
            elif verdict == "relocate":
                self._gyro_rejected = 0
                self._relocated(t_ns, f"yaw {math.degrees(gyro.step):+.1f} deg", (0.0, 0.0, gyro.step))
            elif self._gyro_rejected:
                self.notes.append(f"pose gate: the yaw agrees with the gyro's heading again "
                                  f"({self._gyro_rejected} rejected)")
                self._gyro_rejected = 0
            g.accept([yaw], ms)  # (the constant-rate track stays current for a vehicle whose rate stops)
        elif self.gate_yaw and (off := g.innovation([yaw], ms))[0] > off[1]:  # (error, allowance)
            self.rejects["yaw_innovation"] += 1
            if not g.reject([yaw], ms):
                err, allow = off
                self._gate_note(t_ns, f"yaw {math.degrees(err):.1f} deg off the prediction "
                                      f"(gate {math.degrees(allow):.1f} deg)")
                return
            self._relocated(t_ns, None if g.step is None else f"yaw {math.degrees(g.step[0]):+.1f} deg",
                            (0.0, 0.0, 0.0 if g.step is None else g.step[0]))
        else:
            g.accept([yaw], ms)
            if self.pos_gate.rejected_since is None:
                self._end_gating(t_ns)
        if self._yaw_ms is not None:
            self.yaw_interval.add((ms - self._yaw_ms) * MS)
        self._yaw, self._yaw_ms = (yaw, t_ns), ms
        self._recent_yaw.append(ms)
        if self.latest is not None and t_ns - self.latest.t_ns <= self.timeout_ns:
            self.latest = dataclasses.replace(self.latest, psi=yaw, epoch=self.relocations, step=self._step,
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
        hdg = None if msg.hdg == HDG_UNKNOWN else math.radians(msg.hdg / 100.0)
        return self._accept(x, y, self._yaw_now(t_ns, hdg, msg.time_boot_ms), msg.time_boot_ms, t_ns, "global")

    def _on_local(self, msg: Any, t_ns: int) -> PoseSample | None:
        return self._accept(float(msg.x), float(msg.y), self._yaw_now(t_ns, None, msg.time_boot_ms),
                            msg.time_boot_ms, t_ns, "local")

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
                source: str) -> PoseSample | None:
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
        err, allow = g.innovation([x, y], boot_ms)
        if err > allow:
            dt = (boot_ms - self._boot_ms) * 1e-3 if self._boot_ms is not None else math.inf
            dist = math.hypot(x - g.track.p[0], y - g.track.p[1]) if g.track is not None else 0.0
            reason = ("jump" if err > self.max_jump else
                      "speed" if (dist - g.base) / max(dt, 1e-3) > self.max_speed else "innovation")
            self.rejects[reason] += 1
            if not g.reject([x, y], boot_ms):
                self._gate_note(t_ns, f"position {err:.2f} m off the prediction (gate {allow:.2f} m, {reason})")
                return None
            self._relocated(t_ns, None if g.step is None else f"position {g.step[0]:+.2f}, {g.step[1]:+.2f} m",
                            (0.0, 0.0, 0.0) if g.step is None else (g.step[0], g.step[1], 0.0))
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
                                 step=self._step, boot_ms=boot_ms,
                                 yaw_boot_ms=yaw_ms)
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
            self.notes.append(f"pose gate: {what}: rejected, coasting on the prediction")
        else:
            self._gating = (self._gating[0], t_ns)

    def _end_gating(self, t_ns: int | None) -> None:
        if self._gating is not None and t_ns is not None:
            self.notes.append(f"pose gate: fixes agree with the prediction again after "
                              f"{(t_ns - self._gating[0]) / 1e9:.2f} s ({self._gated} rejected)")
        self._gating, self._gated = None, 0

    def _relocated(self, t_ns: int, what: str | None, step: tuple[float, float, float]) -> None:
        """A relocation (``what``: its step, for the note), or with ``what`` None the fixes after a
        silence agreeing somewhere else than predicted: taken as they are, no relocation epoch."""
        rs = self.pos_gate.relocation_ms / 1e3
        rule = f"consistent for >= {rs:g} s and {self.pos_gate.relocation_samples} fixes"
        if what is None:
            self.notes.append(f"pose re-acquired after a silence off the prediction ({rule})")
        else:
            self.relocations += 1
            self._step = step
            self.notes.append(f"pose relocation accepted: {what} off the prediction, {rule}")
        other = self.yaw_gate if self.pos_gate.rejected_since is None else self.pos_gate
        self._gating = None if other.rejected_since is None else self._gating
        self._gated = 0 if self._gating is None else self._gated
