"""Lockstep pacing: a lockstep plant that keeps to a wall-clock rate (``auvftc sim --speed F``).

A lockstep plant steps as soon as the controller answers, as fast as the machine allows; paced,
step k (sim time s_k) waits until ``origin + s_k / speed`` of wall time, so a mission can be
watched live (``auvftc sitl --lockstep --live``: ``speed`` 1 is real time). The controller and
the plant still exchange exactly the same messages: the ground truth stays bit-identical. A step
that is already late goes at once; one later than ``REANCHOR_S`` (a stalled machine) moves the
origin instead of racing to catch up.
"""

from __future__ import annotations

REANCHOR_S = 0.5


class Pacer:
    """When each lockstep step is due on the wall clock.

    :param speed: sim seconds per wall second (> 0; 1 = real time).
    """

    def __init__(self, speed: float):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self.origin: float | None = None  # wall time of sim time 0
        self.reanchors = 0

    def delay(self, sim_s: float, now: float) -> float:
        """Wall seconds from ``now`` until the step that ends at sim time ``sim_s`` is due (0: now)."""
        if self.origin is None:
            self.origin = now - sim_s / self.speed
        late = now - (self.origin + sim_s / self.speed)
        if late > REANCHOR_S:
            self.origin += late
            self.reanchors += 1
            return 0.0
        return max(0.0, -late)
