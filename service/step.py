"""One control period's decisions, pure: the pose's freshness, coasting, relocations, the failsafe,
the pilot's tick and the stick.

Everything that flies a pilot drives this one step: the service's loop (``loop.ControlLoop``,
the I/O shell around it: clock, schedule, MAVLink, recorder, events), the offline simulation
(``auvftc.missions.offline``), calibrate's dry run (``auvftc.missions.dry_run``) and the tests'
missions. It reads no clock and touches no socket: time and every input come in as arguments,
the decisions go out as a :class:`Step` (and as the calls it makes on the pilot and the failsafe).

The rules, in the order a step applies them:

1. Freshness (:class:`PoseTiming`): coast on the observer's prediction of x, y (and of the yaw
   unless a fresh accepted yaw is at hand: one within its stream's late interval) instead of
   acting on a pose that is not new: while the pose gate (``pose.PoseDecoder.gating``) rejects
   fixes that keep arriving, up to ``failsafe.coast_s`` after the first; when the newest fix is
   late (2.5 usual intervals, ``pose.Interval``) up to the pose timeout, and beyond it by up to
   ``coast_s`` while the yaw still arrives (a position dropout; ``failsafe.late_fix``). The pose
   age the failsafe judges is then that of the newest fix received (rejected or not) or of the
   yaw; after that the stale pose holds as usual.
2. Relocation: a pose whose ``epoch`` changed (a relocation the gate accepted) re-anchors a
   started pilot (``Pilot.relocate``); the reference moves with it unless the NED origin is
   configured (``link.origin_lat_deg``), and a relocation that brings the fixes back within the
   gate's noise allowance (``gate_sigma`` sqrt(2) ``position_noise_m``) of the frame they had left
   cancels the offset exactly.
3. The failsafe (``failsafe.Failsafe``) on the pose's age and the link (:class:`Link`).
4. Out-of-order fixes (:class:`LateFix`, dated by the caller) of the pose's epoch go to the
   pilot's delay line while tracking.
5. The pilot ticks once it has started, or when tracking: a hold unless tracking (the observer
   alone, corrected by the fix when it is within the pose timeout and not coasted over); coasting
   only while tracking. A non-finite output is reported to the failsafe (a hold).
6. The stick: the pilot's while tracking with a finite output, and in a hold that keeps the
   heading (the failsafe's ``heading``, ``failsafe.hold_heading``: only the position is stale and
   the yaw is fresh; the pilot ticks with the gate's newest yaw and sends a yaw moment alone),
   else :data:`NEUTRAL` (too deep, ``failsafe.max_depth_m``: an ascent, :meth:`ControlStep.ascent`).

With ``dof: 4`` the pilot's eta is (x, y, psi, z), z the pose's depth; a pose without one is a
stale pose (the failsafe's ``depth_missing``: a hold, dead reckoning on the last depth).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from auvftc.schema import Config
from auvftc.service.core.interfaces import Pilot
from auvftc.service.core.tracking import TickBrief, TickOutput
from auvftc.service.failsafe import Decision, Failsafe, Inputs, late_fix
from auvftc.service.messages import PoseSample

NEUTRAL = (0, 0, 0)  # stick x, y, r


class Fix(NamedTuple):
    """A pose as the step reads it (the service passes its ``messages.PoseSample``, which has
    these fields too; the offline drivers this lighter record)."""

    t_ns: int  # when its position fix arrived [ns, the step's clock]
    x: float
    y: float
    psi: float
    epoch: int = 0  # relocations accepted so far
    jump: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the last relocation's jump off the prediction
    z: float | None = None  # 4-DOF: the measured depth [m, down] (None: none)


Pose = PoseSample | Fix


class PoseTiming(NamedTuple):
    """How fresh the pose is beyond its fix's arrival (the pose decoder's gate; offline: the
    configured sample rates). Times on the step's clock [ns]."""

    fix_late_ns: int  # a position fix older than this is late
    yaw_late_ns: int  # the same for the yaw
    yaw: tuple[float, int] | None = None  # the newest accepted yaw [rad] and when it arrived
    gating: tuple[int, int] | None = None  # (first, newest) arrival of the fixes the gate is rejecting


class Link(NamedTuple):
    """The vehicle as the failsafe judges it (offline: :data:`LINK_OK`)."""

    heartbeat_age_s: float | None  # None: never heard
    armed: bool = True
    manual: bool = True
    operator_stop: bool = False


LINK_OK = Link(0.0)


class LateFix(NamedTuple):
    """An out-of-order sample: a position (x, y) or, ``yaw``, (psi,), when it was taken [s, the
    pilot's clock; None: no instant, no clock estimate yet] and the relocation epoch it belongs to."""

    taken: float | None
    value: tuple[float, ...]
    yaw: bool
    epoch: int


class Relocation(NamedTuple):
    """A re-anchoring this step made: the jump [dx, dy, dpsi] and the pilot's offset after it."""

    jump: np.ndarray
    offset: np.ndarray
    shift: bool  # the reference moved with it


class Step(NamedTuple):
    """What one step decided."""

    decision: Decision  # the failsafe's (transition, send, disarm)
    out: TickOutput | TickBrief | None  # the pilot's tick (None: it did not tick; TickBrief: record=False)
    stick: Sequence[float]  # what to send: the pilot's stick or NEUTRAL
    coast: bool  # the pilot ticked on the prediction
    relocation: Relocation | None = None
    heading: bool = False  # a hold keeping the heading: the stick is the pilot's yaw moment alone


# (gate_yaw) -> when the position and the yaw were taken [s]; gate_yaw: the yaw is the timing's
# newest accepted one, not the pose's (coasting through a position dropout)
Instants = Callable[[bool], "tuple[float, float] | None"]


class ControlStep:
    """The rules of the module docstring, with their state: the failsafe (injected: its owner
    reads its state), whether the last step tracked, the epoch the pilot is anchored on, the
    ticks coasted."""

    def __init__(self, cfg: Config, pilot: Pilot, failsafe: Failsafe):
        fs = cfg.failsafe
        self.pilot = pilot
        self.failsafe = failsafe
        self.coast_ns = round(fs.coast_s * 1e9)
        self.timeout_ns = round(fs.pose_timeout_s * 1e9)
        self.shift = cfg.link.origin_lat_deg is None  # relocations move the mission frame
        self.return_m = fs.gate_sigma * math.sqrt(2.0) * fs.position_noise_m  # a relocation back: within the noise
        self.epoch: int | None = None  # the pose epoch the pilot is anchored on
        self.tracked = False  # the last step tracked
        self.coasting = 0  # ticks run on the prediction
        self.dof = cfg.dof
        self._depth = 0.0  # the last depth a pose had (4-DOF)
        self.ascent = (0, 0, 0, round(500 + 500 * fs.ascend_stick))  # stick x, y, r, z: up

    def __call__(self, t: float, now_ns: int, pose: Pose | None, link: Link, *,
                 timing: PoseTiming | None = None, late: Sequence[LateFix] = (),
                 taken: Instants | None = None,
                 velocity: tuple[float, float, float] | None = None) -> Step:
        """One period: ``t`` the pilot's time [s], ``now_ns`` the step's clock (the ages' reference),
        ``pose`` the newest (its ``t_ns``: when its fix arrived), ``timing`` None: the pose is taken
        as it comes (no coasting), ``taken`` the instants the pilot's delay compensation uses,
        ``velocity`` the vehicle's fresh report."""
        now = now_ns
        coast, yaw_ok, yaw = False, False, None
        age_ns = None if pose is None else pose.t_ns
        if pose is not None and timing is not None:
            yaw = timing.yaw
            yaw_ok = yaw is not None and now - yaw[1] <= timing.yaw_late_ns
            gating = timing.gating
            if gating is not None and now - gating[0] <= self.coast_ns:
                coast, age_ns = True, gating[1]  # fixes arrive but are rejected
            elif self.tracked:  # a late fix: no frozen pose as if new; a position dropout, yaw alive: dead reckoning
                coast, by_yaw = late_fix(now - pose.t_ns, timing.fix_late_ns, yaw_ok, self.timeout_ns, self.coast_ns)
                if by_yaw:
                    age_ns = yaw[1]
        relocation = None if pose is None or pose.epoch == self.epoch else self._reanchor(pose)
        z = None if pose is None or self.dof == 3 else getattr(pose, "z", None)
        no_depth = pose is not None and self.dof == 4 and z is None
        dec = self.failsafe.update(Inputs(now, None if age_ns is None else (now - age_ns) / 1e9, link.heartbeat_age_s,
                                          link.armed, link.manual, link.operator_stop, z, no_depth, yaw_ok))
        out = None
        pilot = self.pilot
        heading = dec.heading and pilot.holds_heading
        if pose is not None and dec.track:  # out-of-order fixes: the delay line replays from their own ticks
            for fix in late:
                if fix.epoch == pose.epoch and fix.taken is not None:
                    pilot.late_fix(fix.taken, fix.value, fix.yaw)
        if pose is not None and (dec.track or pilot.started):
            coast = coast and dec.track
            self.coasting += coast
            gate_yaw = (coast or heading) and yaw_ok
            eta = (pose.x, pose.y, yaw[0] if gate_yaw else pose.psi)
            if self.dof == 4:  # eta = (x, y, psi, z); without a depth, the last one (a hold, not measured)
                self._depth = self._depth if z is None else z
                eta = (*eta, self._depth)
            out = pilot.tick(t, eta, hold=not dec.track, coast=coast, coast_yaw=yaw_ok,
                             measured=not coast and not no_depth and now - pose.t_ns <= self.timeout_ns,
                             taken=None if taken is None else taken(gate_yaw), velocity=velocity,
                             heading=heading)
            if not out.finite:
                self.failsafe.report_non_finite(now)
        else:
            coast = False
        self.tracked = dec.track
        flies = out is not None and out.finite and (dec.track or heading and out.stick is not None)
        stick = out.stick if flies else self.ascent if dec.ascend else NEUTRAL
        return Step(dec, out, stick, coast, relocation, heading and out is not None and out.finite)

    def _reanchor(self, pose: Pose) -> Relocation | None:
        """Rule 2: a new epoch re-anchors a started pilot (the first epoch only anchors)."""
        moved = None
        if self.epoch is not None and self.pilot.started:
            jump = np.array(pose.jump)
            back = -self.pilot.offset
            if self.shift and math.hypot(jump[0] - back[0], jump[1] - back[1]) <= self.return_m:
                jump[:2] = back[:2]  # the fixes came back to the frame they had left: the offset is 0 again
            self.pilot.relocate(jump, self.shift)
            moved = Relocation(jump, self.pilot.offset, self.shift)
        self.epoch = pose.epoch
        return moved
