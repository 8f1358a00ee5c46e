"""Command authority (pure): who else sends MANUAL_CONTROL to our vehicle.

A MANUAL_CONTROL for our vehicle from any other source is a conflict. It is reported the first
time each source is seen and again when the source comes back after ``CONFLICT_QUIET_S``
(caller's clock). With ``failsafe.conflict_action: stop`` the service also stops commanding:
the controller holds and nothing at all is sent to the vehicle (no MANUAL_CONTROL, no neutral,
no disarm: never fight, or disarm, a vehicle another pilot is flying) until an operator resume.
"""

from __future__ import annotations

from dataclasses import dataclass, field

CONFLICT_QUIET_S = 2.0  # a MANUAL_CONTROL source silent this long, seen again = a new conflict


@dataclass(frozen=True)
class Conflict:
    """A conflict to report (``stop``: commanding stops now)."""

    source: str
    stop: bool

    @property
    def text(self) -> str:
        return f"MANUAL_CONTROL also from {self.source}" + ("; stopping" if self.stop else "")


@dataclass
class CommandAuthority:
    """Feed it every MANUAL_CONTROL not from us (:meth:`on_manual_control`); nothing goes to
    the vehicle while :attr:`stopped`."""

    vehicle_system: int
    action: str = "stop"  # failsafe.conflict_action: "report" | "stop"
    conflicts: int = 0
    stopped: bool = False  # conflict stop in force: nothing goes to the vehicle
    sources: dict[str, float] = field(default_factory=dict)  # "sysid/compid" -> last seen [s]

    def on_manual_control(self, src_system: int, src_component: int, target: int, now_s: float) -> Conflict | None:
        """A MANUAL_CONTROL from another source; the conflict to report, if any."""
        if target != self.vehicle_system:
            return None
        self.conflicts += 1
        src = f"{src_system}/{src_component}"
        last = self.sources.get(src)
        self.sources[src] = now_s
        if last is not None and now_s - last < CONFLICT_QUIET_S:
            return None
        stop = self.action == "stop"
        if stop:
            self.stopped = True
        return Conflict(src, stop)

    def resume(self) -> None:
        """Operator resume."""
        self.stopped = False
