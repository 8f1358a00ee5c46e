"""Origin resets and position steps, handled per ``link.origin_reset_action`` (pure).

:class:`FrameAnchor` sits between the pose decoder and the control loop. Normally it passes
the decoder's pose through, shifted by its NED offset (zero until the first re-anchor). When
the vehicle's frame changes under us (:class:`~auvftc.service.supervision.VehicleMonitor` notes an
``origin_reset``: GPS_GLOBAL_ORIGIN or HOME_POSITION moved, the EKF lost ``EKF_POS_HORIZ_ABS``, or the
pose decoder rejected several fixes in a row as a jump):

``hold``   the loop gets no pose (failsafe ``pose_missing``: neutral, controller frozen) until
           the vehicle stands by its position again; the first fix after that re-anchors.
``stop``   the same, and nothing at all is sent to the vehicle (no MANUAL_CONTROL) until the
           operator resumes (SIGUSR2); then it re-anchors like ``hold``.

Re-anchoring: with the NED origin taken from the first fix (``link.origin_lat_deg`` unset),
the offset is moved by the step (last pose before the reset minus the first good one after),
so the vehicle's NED position is continuous: the mission goes on from where the vehicle is,
not from where its old estimate put it. With a configured origin the frame is absolute and
kept: the new position is taken as the truth and the controller resumes from it. Either way
the controller resumes from the new pose (``TrackingPilot`` re-initialises its observer on leaving
hold).
"""

from __future__ import annotations

import dataclasses

from auvftc.service.messages import PoseSample

OK, HOLD, STOPPED = "ok", "hold", "stopped"


class FrameAnchor:
    """The NED frame the controller sees, kept steady across vehicle origin resets."""

    def __init__(self, action: str = "hold", *, shift: bool = True):
        """``action``: ``hold`` or ``stop``; ``shift``: re-anchor by moving the offset (the
        origin came from the first fix) rather than keeping an absolute frame."""
        if action not in ("hold", "stop"):
            raise ValueError(f"origin reset action must be hold or stop, got {action!r}")
        self.action = action
        self.shift = shift
        self.state = OK
        self.offset = (0.0, 0.0)
        self.reason: str | None = None
        self.reanchors = 0
        self._before: PoseSample | None = None  # the last pose the controller saw before the reset

    @property
    def stopped(self) -> bool:
        """Nothing may be sent to the vehicle."""
        return self.state == STOPPED

    def pose(self, raw: PoseSample | None) -> PoseSample | None:
        """The decoder's latest pose in the controller's frame; None while a reset is pending."""
        if self.state != OK or raw is None:
            return None
        return self._shifted(raw)

    def on_reset(self, reason: str, raw_latest: PoseSample | None) -> str:
        """The vehicle's frame changed; returns the operator-facing text of what is done."""
        if self.state == OK:
            self._before = None if raw_latest is None else self._shifted(raw_latest)
        self.reason = reason
        self.state = STOPPED if self.action == "stop" else HOLD
        return (f"origin reset ({reason}): "
                + ("stopped commanding until operator resume" if self.stopped
                   else "neutral until the vehicle's position is good again"))

    def resume(self) -> None:
        """Operator resume: a stopped anchor waits for a good fix like ``hold``."""
        if self.state == STOPPED:
            self.state = HOLD

    def on_fix(self, raw: PoseSample, position_ok: bool) -> str | None:
        """An accepted fix from the decoder; re-anchors on it if a reset is pending and the
        vehicle stands by its position. Returns the re-anchor text, None otherwise."""
        if self.state != HOLD or not position_ok:
            return None
        before = self._before
        if self.shift and before is not None:
            self.offset = (before.x - raw.x, before.y - raw.y)
        step = None if before is None else ((raw.x + self.offset[0]) - before.x, (raw.y + self.offset[1]) - before.y)
        self.state = OK
        self.reanchors += 1
        self._before = None
        where = "frame kept (configured origin)" if not self.shift else "NED offset moved"
        moved = "" if step is None else f"; position {step[0]:+.2f}, {step[1]:+.2f} m from before"
        return (f"re-anchored after {self.reason}: {where} to {self.offset[0]:+.2f}, "
                f"{self.offset[1]:+.2f} m{moved}")

    def _shifted(self, raw: PoseSample) -> PoseSample:
        if self.offset == (0.0, 0.0):
            return raw
        return dataclasses.replace(raw, x=raw.x + self.offset[0], y=raw.y + self.offset[1])
