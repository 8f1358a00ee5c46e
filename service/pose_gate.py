"""The pose gate (pure): which fixes and yaws agree with where the vehicle can be.

:class:`Gate` (one for the position, one for the yaw, ``pose.PoseDecoder``): each fix is compared
with the prediction of an alpha-beta tracker of the accepted fixes (last accepted + velocity x dt,
dt on the vehicle's clock, the velocity extrapolated ``HORIZON_S`` at most). Its allowance is
``gate_sigma`` x sqrt(2) x the fix noise (``failsafe.position_noise_m`` / ``yaw_noise_deg``) plus
the growth after dt: accel x dt (the tracker's velocity) + a x dt^2/2 (an acceleration off the
prediction), accel = ``max_accel_mps2`` (``max_yaw_accel_dps2``). a is ``reach`` (the position
gate: what the thrusters can give the vehicle, ``actuation.limits`` over the model's inertia) for
the first fix after the last accepted one, however long the gap (fixes lost on the link, a hold
meanwhile: nothing says the vehicle kept to the prediction, and it can have gone as far as its
thrust takes it; between two fixes in a row dt^2/2 keeps that small), and accel once a fix since
was rejected: fixes that arrive and disagree are evidence, and the allowance grows no faster.
:class:`GyroHeading` (``failsafe.yaw_gyro``) judges each yaw against the
heading the rate gyro integrated since the last accepted one.

A rejected fix is not adopted because a timer ran out: the allowance grows only as far as the
vehicle could have gone off the prediction (``max_accel_mps2``). Relocation: rejected fixes that
agree with each other (each within the allowance of the previous one moved by the tracker's
velocity) for ``failsafe.relocation_s`` and at least ``relocation_samples`` fixes are a genuine
relocation: the newest is accepted and the tracker re-anchors on it (its :attr:`Gate.jump`: the
first fixes' mean offset off the prediction). Fixes that do not agree with each other (a burst
of outliers) restart the candidate and are never accepted. Agreeing fixes after a silence (no
accepted fix for longer than the pose timeout) are taken as they are, without a relocation
jump: the vehicle moved unseen.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

from auvftc.service.core.frames import wrap

STEP_FIXES = 3  # a relocation's jump is measured on its first fixes
HORIZON_S = 3.0  # the tracker extrapolates its velocity this far at most (a held vehicle slows)
ALPHA, BETA = 0.5, 0.1  # alpha-beta tracker gains: position follows the fixes, velocity is smoothed
CAND_BETA = 0.3  # a relocation candidate learns its own velocity faster
RECENT = 64  # accepted stamps remembered (a repeat of one of them is a duplicate; the gyro's history)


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
                 relocation_samples: int, silence_ms: int, vmax: float, angular: bool = False,
                 reach: float | None = None):
        """``reach``: the vehicle's own acceleration bound for the first fix after the last
        accepted one (None, or below ``accel``: ``accel``)."""
        self.n = n
        self.vmax = vmax
        self.silence_ms = silence_ms  # no accepted fix for longer: a relocation is no step
        self.base = sigma * math.sqrt(2.0) * noise
        self.accel = accel
        self.reach = accel if reach is None else max(reach, accel)
        self.relocation_ms = relocation_ms
        self.relocation_samples = relocation_samples
        self.angular = angular
        self.track: Track | None = None
        self.candidate: Track | None = None  # rejected fixes that agree with each other
        self.cand_first_ms = 0
        self.cand_count = 0
        self.cand_step: list[float] = [0.0] * n  # sum of the candidate fixes' innovations
        self.jump: list[float] | None = [0.0] * n  # the jump of the last relocation (None: after a silence)
        self.rejected_since: int | None = None  # vehicle ms of the first fix rejected in a row

    def reset(self) -> None:
        self.track = self.candidate = None
        self.rejected_since = None

    def allowance(self, dt: float, reach: bool = False) -> float:
        """The allowance after dt [s] (back in time: an out-of-order fix against the track predicted
        back); ``reach``: the dt^2/2 term with the vehicle's own acceleration while no fix since the
        last accepted one was rejected (module docstring)."""
        dt = abs(dt)
        a = self.reach if reach and self.rejected_since is None else self.accel
        return self.base + self.accel * dt + a * 0.5 * dt * dt

    def _diff(self, z: list[float], p: list[float]) -> list[float]:
        d = [a - b for a, b in zip(z, p)]
        return [float(wrap(x)) for x in d] if self.angular else d

    def innovation(self, z: list[float], ms: int, reach: bool = False) -> tuple[float, float]:
        """(|z - prediction|, allowance) against the track (0, inf without one); ``reach``: a new
        fix (:meth:`allowance`; an out-of-order one is judged without)."""
        if self.track is None:
            return 0.0, math.inf
        d = self._diff(z, self.track.predict(ms))
        return math.hypot(*d), self.allowance((ms - self.track.ms) * 1e-3, reach)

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
                    self.jump = None if after_silence else [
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
    mean offset, :attr:`jump`); yaws rejected that long without agreeing: :attr:`lost`."""

    def __init__(self, noise: float, drift: float, sigma: float, relocation_ms: int, samples: int):
        self.base = sigma * math.sqrt(2.0) * noise
        self.drift = drift  # [rad/s]
        self.relocation_ms = relocation_ms
        self.samples = samples
        self.jump = 0.0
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
                self.jump = c[2] / c[1]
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
