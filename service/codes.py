"""The stable codes of what the service reports (docs/mavlink.md, "Event codes"): the ``code`` of
every ``/log`` line it writes and the ``code``/``codes`` of every ``/failsafe`` transition.

A tool that judges a log (``auvftc faults``, the tests) matches these, never the human text
beside them, which may change. Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Code(StrEnum):
    """One code (a ``str``: it is written to JSON as its value)."""

    # failsafe conditions (``failsafe.Failsafe.conditions``, in its fixed order), /failsafe codes
    POSE_MISSING = "pose_missing"  # no pose yet
    POSE_STALE = "pose_stale"  # the pose is older than failsafe.pose_timeout_s
    NON_FINITE = "non_finite"  # the controller produced a non-finite value
    DEPTH_MISSING = "depth_missing"  # dof 4: the pose has no depth (a stale pose)
    TOO_DEEP = "too_deep"  # dof 4: deeper than failsafe.max_depth_m (held with an ascending z stick)
    HEARTBEAT_LOST = "heartbeat_lost"  # the vehicle's link silent for link.heartbeat_timeout_s
    DISARMED = "disarmed"  # the vehicle is not armed (failsafe.require_armed_manual)
    NOT_MANUAL = "not_manual"  # the vehicle is not in MANUAL (likewise)
    OPERATOR_STOP = "operator_stop"  # SIGUSR1, or a conflict stop (also the event's code on /log)
    CLEAR = "clear"  # no condition: the transition back to tracking

    # events on /log
    FAILSAFE = "failsafe"  # a failsafe transition (its conditions: the /failsafe message)
    VEHICLE_REBOOT = "vehicle_reboot"  # a stream's stamp went back to a time counted since its silence
    CLOCK_STEP = "clock_step"  # a stream's stamps stepped while it went on: re-based, not a reboot
    CLOCK_ESTIMATE_STEP = "clock_estimate_step"  # the vehicle clock estimate (timesync) restarted
    ORIGIN_RESET = "origin_reset"  # GPS_GLOBAL_ORIGIN / HOME_POSITION moved, the EKF lost its position
    REANCHOR = "reanchor"  # the NED frame re-anchored after an origin reset
    POSE_GATED = "pose_gated"  # the pose gate started rejecting fixes (or yaws): coasting
    POSE_GATE_CLEAR = "pose_gate_clear"  # the fixes (yaws) agree with the prediction again
    POSE_REACQUIRED = "pose_reacquired"  # fixes after a silence taken as they are (no relocation)
    RELOCATION = "relocation"  # the pose gate accepted a relocation
    PILOT_RELOCATED = "pilot_relocated"  # the controller re-anchored on the relocated pose
    HOLD_HEADING = "hold_heading"  # a hold began or stopped keeping the heading (failsafe.hold_heading)
    COMMAND_CONFLICT = "command_conflict"  # another source sends MANUAL_CONTROL to our vehicle
    OPERATOR_RESUME = "operator_resume"  # SIGUSR2
    TRACKING = "tracking"  # start-up is over: the control loop runs
    STOPPING = "stopping"  # the graceful stop began
    VELOCITY_SOURCE = "velocity_source"  # the velocity the law uses changed (observer.velocity_source)
    CURRENT = "current"  # the current estimate moved by more than controller.current.report_* since the last line
    STATUSTEXT = "statustext"  # a STATUSTEXT from the vehicle (name "vehicle")
    STARTUP = "startup"  # a start-up step's report (the vehicle, preflight, readiness, the model, origin)
    DEFAULT_MODEL = "default_model"  # the controller model is the built-in paper vessel
    CALIBRATION = "calibration"  # auvftc calibrate's manoeuvre pilot
    RECORDER_DROPPED = "recorder_dropped"  # the recorder dropped messages (name "recorder")


FAILSAFE_CONDITIONS: tuple[Code, ...] = (
    Code.POSE_MISSING, Code.POSE_STALE, Code.DEPTH_MISSING, Code.TOO_DEEP, Code.NON_FINITE, Code.HEARTBEAT_LOST,
    Code.DISARMED,
    Code.NOT_MANUAL, Code.OPERATOR_STOP)


@dataclass(frozen=True)
class Note:
    """Something a pure piece (``supervision.VehicleMonitor``, ``pose.PoseDecoder``) reports for
    its caller to act on: what (``kind``), the human text, its level, whether it goes to stderr."""

    kind: Code
    text: str
    level: str = "info"
    screen: bool = True
