"""The identification manoeuvres of the ``calibrate`` section, in flying order (:func:`build_plan`).

Neutral for ``rest_s``, then per axis in ``axes`` order, for each level a step of +level and one of
-level (stick = level * 1000 on that axis only, the other axes neutral), each held up to ``step_s``
and followed by ``rest_s`` of neutral (alternating signs bring the vehicle back toward the start),
then ``zigzag_cycles`` cycles of +/- ``zigzag_level`` for ``zigzag_half_period_s`` each, then a rest.

Heave (``dof: 4``; the z stick is 500 + 500 level, + = up, every other segment's z is 500): the
vehicle starts at the surface, so it first dives at ``dive_level`` to the middle of
``min_depth_m``..``max_depth_m`` (a ``dive``: toward the middle, down or up, ending there), and dives
back there before each level's pair of steps, before the zig-zags and before the drift (a buoyant
or heavy vehicle drifts off the middle while it rests); it flies the steps and zig-zags as above
(each side ending early, and braking, before it would leave the depth band: ``manoeuvres.py``),
then drifts at neutral for ``drift_s`` (the buoyancy) and ascends at ``dive_level`` to
``min_depth_m`` (an ``ascend``). Its rests are heave's (``axis`` heave): they too end when the
vehicle leaves the band.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvftc.schema import CalibrateConfig

AXES = ("surge", "sway", "yaw", "heave")  # the stick entry each axis drives: x, y, r, z
STICK_MAX = 1000
Z_NEUTRAL = 500
MIN_SEGMENTS = 2  # per axis, excitation segments (steps, zig-zag sides) needed for identification
DIVE_MAX_S = 30.0  # the longest dive to the working depth and the longest final ascent [s]


@dataclass(frozen=True)
class Segment:
    """One piece of the plan: a constant stick held up to ``duration_s``."""

    index: int
    axis: str  # surge | sway | yaw | heave | "-" (the rests of the other axes)
    kind: str  # step | zigzag | rest; heave also dive | drift | ascend
    level: float  # signed fraction of full stick on ``axis`` (heave: + up)
    stick: tuple[int, ...]  # (x, y, r), 4-DOF (x, y, r, z)
    duration_s: float

    @property
    def limited(self) -> bool:
        """The speed / yaw-rate limits end it early (the excitations, not the rests and drifts)."""
        return self.kind not in ("rest", "drift")

    @property
    def excitation(self) -> bool:
        """A step or zig-zag side: what identification counts (``MIN_SEGMENTS``)."""
        return self.kind in ("step", "zigzag")

    def row(self) -> dict[str, Any]:
        return {"index": self.index, "axis": self.axis, "kind": self.kind, "level": self.level,
                "stick": list(self.stick), "duration_s": self.duration_s}


def build_plan(c: CalibrateConfig, dof: int = 3) -> list[Segment]:
    """The manoeuvres of the ``calibrate`` section, in flying order (module docstring); ``dof`` 4:
    4-entry sticks (heave needs it)."""
    pieces: list[tuple[str, str, float, float]] = []  # (axis, kind, signed level, duration)

    def rest(axis: str = "-") -> None:
        if c.rest_s > 0:
            pieces.append((axis, "rest", 0.0, c.rest_s))

    rest()
    for axis in c.axes:
        heave = axis == "heave"
        own = "heave" if heave else "-"
        dive = [(axis, "dive", -c.dive_level, DIVE_MAX_S)] if heave else []  # to the band's middle
        for level in c.levels:
            pieces += dive
            for sign in (1.0, -1.0):
                pieces.append((axis, "step", sign * level, c.step_s))
                rest(own)
        if c.zigzag_cycles:
            pieces += dive
            for _ in range(c.zigzag_cycles):
                for sign in (1.0, -1.0):
                    pieces.append((axis, "zigzag", sign * c.zigzag_level, c.zigzag_half_period_s))
            rest(own)
        if heave:
            if c.drift_s > 0:
                pieces += dive
                pieces.append((axis, "drift", 0.0, c.drift_s))
            pieces.append((axis, "ascend", c.dive_level, DIVE_MAX_S))
    plan = []
    for i, (axis, kind, level, duration) in enumerate(pieces):
        plan.append(Segment(i, axis, kind, level, stick_of(axis, level, dof), duration))
    return plan


def stick_of(axis: str, level: float, dof: int = 3) -> tuple[int, ...]:
    """The stick of ``level`` on ``axis`` alone (others neutral; "-": all neutral)."""
    stick = [0, 0, 0] + ([Z_NEUTRAL] if dof == 4 else [])
    if axis == "heave":
        stick[3] = Z_NEUTRAL + max(-Z_NEUTRAL, min(Z_NEUTRAL, round(level * Z_NEUTRAL)))
    elif axis in AXES:
        stick[AXES.index(axis)] = max(-STICK_MAX, min(STICK_MAX, round(level * STICK_MAX)))
    return tuple(stick)


def plan_length_s(plan: list[Segment]) -> float:
    return sum(s.duration_s for s in plan)
