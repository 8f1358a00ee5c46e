"""The service's failsafe (docs/mavlink.md) as a pure state machine: inputs in, decision out.

States:

``waiting``   before the first tracking tick: neutral setpoints, controller not started.
``tracking``  every condition clear: the controller runs and its output is sent.
``hold``      a condition is active: neutral setpoints, controller state frozen (``hold=True``:
              no NN adaptation, no integrator growth). Back to ``tracking`` when all clear.
              With ``too_deep`` active the setpoint is an ascent instead of neutral
              (``Decision.ascend``: z stick 500 + 500 ``failsafe.ascend_stick``). With
              ``failsafe.hold_heading``, a hold whose conditions are only the position's
              (:data:`POSITION_CONDITIONS`) while the yaw is fresh (``Inputs.yaw_ok``) keeps the
              heading (``Decision.heading``: a yaw moment towards the mission's heading, surge
              and sway neutral; ``service/core/hold.py``).
``stopped``   ``hold`` lasted ``failsafe.stop_timeout_s``: ``failsafe.stop_action`` —
              ``neutral`` (keep sending neutral; resumes when clear, like ``hold``), ``stop``
              (stop sending setpoints) or ``disarm`` (send one disarm command, then neutral).
              ``stop``/``disarm`` are latched until :meth:`Failsafe.reset` (operator resume).

Conditions (``codes.Code``, stable: a transition's ``codes``, and its ``reason`` lists them comma
separated): ``pose_missing``, ``pose_stale`` (older than ``failsafe.pose_timeout_s``), with ``dof: 4``
``depth_missing`` (a pose without depth) and ``too_deep`` (deeper than ``failsafe.max_depth_m``), ``non_finite`` (a
non-finite controller output; held at least one pose timeout), ``heartbeat_lost`` (the vehicle's
link silent for ``link.heartbeat_timeout_s``: no HEARTBEAT, nor, while the last HEARTBEAT is at
most ``link.heartbeat_grace_s`` old, any other message), ``disarmed`` / ``not_manual`` (vehicle not
armed in MANUAL, when ``failsafe.require_armed_manual``), ``operator_stop``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from auvftc.schema import Config
from auvftc.service.codes import Code

WAITING, TRACKING, HOLD, STOPPED = "waiting", "tracking", "hold", "stopped"
# the conditions of a hold that may keep the heading (failsafe.hold_heading): the position is the problem
POSITION_CONDITIONS = frozenset((Code.POSE_STALE, Code.DEPTH_MISSING))


class Inputs(NamedTuple):
    """What the failsafe sees at one tick. Ages in seconds, None = never received. (Inputs and
    :class:`Decision` are made every tick: named tuples cost a third of a frozen dataclass.)"""

    t_ns: int  # service clock
    pose_age_s: float | None
    heartbeat_age_s: float | None
    armed: bool
    manual: bool
    operator_stop: bool = False
    depth_m: float | None = None  # dof 4: the pose's depth [m, down] (None: none, or 3-DOF)
    depth_missing: bool = False  # dof 4: the pose has no depth
    yaw_ok: bool = False  # a fresh accepted yaw is at hand (within its stream's late interval)


@dataclass(frozen=True)
class Transition:
    t_ns: int
    from_state: str
    to_state: str
    reason: str  # the codes, comma separated ("clear": none)
    codes: tuple[Code, ...] = ()  # the active conditions, in their fixed order

    @property
    def code(self) -> Code:
        """The first active condition, or ``clear``."""
        return self.codes[0] if self.codes else Code.CLEAR


class Decision(NamedTuple):
    """What the loop does this tick."""

    state: str
    track: bool  # run the controller (otherwise neutral, held)
    send: bool  # send a MANUAL_CONTROL setpoint
    disarm: bool  # send a disarm command now (once, on entering ``stopped`` with disarm)
    reasons: tuple[Code, ...]
    transition: Transition | None = None
    ascend: bool = False  # too deep: the setpoint is an ascent, not neutral
    heading: bool = False  # a hold that keeps the heading (failsafe.hold_heading), not neutral


# tracking on, every condition clear (what update() would make of it, made once)
STILL_TRACKING = Decision(TRACKING, True, True, False, ())


def late_fix(age_ns: int, late_ns: int, yaw_ok: bool, timeout_ns: int, coast_ns: int) -> tuple[bool, bool]:
    """A tracking tick whose newest position fix is ``age_ns`` old (late after ``late_ns``):
    (coast on the observer's prediction, the pose's age is the yaw's). A position dropout with
    the yaw alive (``yaw_ok``) coasts up to the pose timeout + ``coast_ns`` and the failsafe
    judges the yaw's age; otherwise a late fix coasts up to the pose timeout, then the stale
    pose holds. The control step (``service/step.py``) applies it for every driver."""
    if age_ns <= late_ns:
        return False, False
    if yaw_ok and age_ns <= timeout_ns + coast_ns:
        return True, True
    return age_ns <= timeout_ns, False


class Failsafe:
    """Decides, tick by tick, whether the controller may command the vehicle."""

    def __init__(self, cfg: Config):
        fs = cfg.failsafe
        self.pose_timeout_s = fs.pose_timeout_s
        self.stop_timeout_ns = round(fs.stop_timeout_s * 1e9)
        self.stop_action = fs.stop_action
        self.heartbeat_timeout_s = cfg.link.heartbeat_timeout_s
        self.require_armed_manual = fs.require_armed_manual
        self.max_depth_m = fs.max_depth_m
        self.hold_heading = fs.hold_heading
        self.state = WAITING
        self.since_ns: int | None = None  # when the current state was entered
        self._non_finite_ns: int | None = None
        self.transitions: list[Transition] = []

    def report_non_finite(self, t_ns: int) -> None:
        """The controller produced a non-finite value at ``t_ns``."""
        self._non_finite_ns = t_ns

    def reset(self) -> None:
        """Operator resume: leave a latched ``stopped`` (re-enters through ``waiting``)."""
        if self.state == STOPPED:
            self.state = WAITING
            self.since_ns = None

    def conditions(self, inp: Inputs) -> tuple[Code, ...]:
        """The active failsafe conditions, in a fixed order (``codes.FAILSAFE_CONDITIONS``)."""
        out = []
        if inp.pose_age_s is None:
            out.append(Code.POSE_MISSING)
        elif inp.pose_age_s > self.pose_timeout_s:
            out.append(Code.POSE_STALE)
        if inp.depth_missing:
            out.append(Code.DEPTH_MISSING)
        if self.max_depth_m is not None and inp.depth_m is not None and inp.depth_m > self.max_depth_m:
            out.append(Code.TOO_DEEP)
        if self._non_finite_ns is not None and (inp.t_ns - self._non_finite_ns) <= self.pose_timeout_s * 1e9:
            out.append(Code.NON_FINITE)
        if inp.heartbeat_age_s is None or inp.heartbeat_age_s > self.heartbeat_timeout_s:
            out.append(Code.HEARTBEAT_LOST)
        if self.require_armed_manual and not inp.armed:
            out.append(Code.DISARMED)
        if self.require_armed_manual and not inp.manual:
            out.append(Code.NOT_MANUAL)
        if inp.operator_stop:
            out.append(Code.OPERATOR_STOP)
        return tuple(out)

    def update(self, inp: Inputs) -> Decision:
        """Advance the state machine by one tick."""
        reasons = self.conditions(inp)
        old = self.state
        if old == TRACKING and not reasons:  # the usual tick: nothing to decide
            return STILL_TRACKING
        if self.since_ns is None:
            self.since_ns = inp.t_ns
        new = self._next(old, reasons, inp.t_ns)
        transition = None
        disarm = False
        if new != old:
            transition = Transition(inp.t_ns, old, new, ",".join(reasons) or Code.CLEAR.value, reasons)
            self.transitions.append(transition)
            self.state, self.since_ns = new, inp.t_ns
            disarm = new == STOPPED and self.stop_action == "disarm"
        send = not (new == STOPPED and self.stop_action == "stop")
        heading = self.hold_heading and new == HOLD and inp.yaw_ok and POSITION_CONDITIONS.issuperset(reasons)
        return Decision(new, new == TRACKING, send, disarm, reasons, transition, Code.TOO_DEEP in reasons, heading)

    def _next(self, state: str, reasons: tuple[Code, ...], t_ns: int) -> str:
        if state == STOPPED:
            return TRACKING if not reasons and self.stop_action == "neutral" else STOPPED
        if not reasons:
            return TRACKING
        if state == TRACKING:
            return HOLD
        if state == HOLD and t_ns - self.since_ns >= self.stop_timeout_ns:
            return STOPPED
        return state
