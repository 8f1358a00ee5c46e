"""The identification manoeuvres of the ``calibrate`` section, in flying order (:func:`build_plan`).

Neutral for ``rest_s``, then per axis in ``axes`` order, for each level a step of +level and one of
-level (stick = level * 1000 on that axis only, the other axes neutral), each held up to ``step_s``
and followed by ``rest_s`` of neutral (alternating signs bring the vehicle back toward the start),
then ``zigzag_cycles`` cycles of +/- ``zigzag_level`` for ``zigzag_half_period_s`` each, then a rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvftc.schema import CalibrateConfig

AXES = ("surge", "sway", "yaw")
STICK_MAX = 1000
MIN_SEGMENTS = 2  # per axis, excitation segments (steps, zig-zag sides) needed for identification


@dataclass(frozen=True)
class Segment:
    """One piece of the plan: a constant stick held up to ``duration_s``."""

    index: int
    axis: str  # surge | sway | yaw | "-" (the rests)
    kind: str  # step | zigzag | rest
    level: float  # signed fraction of full stick on ``axis``
    stick: tuple[int, int, int]
    duration_s: float

    @property
    def limited(self) -> bool:
        """The speed / yaw-rate limits end it early (the excitations, not the rests)."""
        return self.kind != "rest"

    def row(self) -> dict[str, Any]:
        return {"index": self.index, "axis": self.axis, "kind": self.kind, "level": self.level,
                "stick": list(self.stick), "duration_s": self.duration_s}


def build_plan(c: CalibrateConfig) -> list[Segment]:
    """The manoeuvres of the ``calibrate`` section, in flying order (module docstring)."""
    pieces: list[tuple[str, str, float, float]] = []  # (axis, kind, signed level, duration)

    def rest() -> None:
        if c.rest_s > 0:
            pieces.append(("-", "rest", 0.0, c.rest_s))

    rest()
    for axis in c.axes:
        for level in c.levels:
            for sign in (1.0, -1.0):
                pieces.append((axis, "step", sign * level, c.step_s))
                rest()
        if c.zigzag_cycles:
            for _ in range(c.zigzag_cycles):
                for sign in (1.0, -1.0):
                    pieces.append((axis, "zigzag", sign * c.zigzag_level, c.zigzag_half_period_s))
            rest()
    plan = []
    for i, (axis, kind, level, duration) in enumerate(pieces):
        stick = [0, 0, 0]
        if axis in AXES:
            stick[AXES.index(axis)] = max(-STICK_MAX, min(STICK_MAX, round(level * STICK_MAX)))
        plan.append(Segment(i, axis, kind, level, (stick[0], stick[1], stick[2]), duration))
    return plan


def plan_length_s(plan: list[Segment]) -> float:
    return sum(s.duration_s for s in plan)
