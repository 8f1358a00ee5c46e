"""The garbage collector's pauses, kept off the control loop's deadlines.

A full (generation 2) collection walks every tracked object; with pymavlink's dialect, numpy and
the service loaded that is ~50 k objects and several milliseconds, enough to miss a 200 Hz
deadline. :meth:`GcWatch.freeze` is called once start-up is over: it collects what start-up left
and moves the survivors to the permanent generation, so later collections walk only what the run
itself allocates (a tick's objects die young; see CPython's ``gc.freeze``). The watch times every
collection (``gc.callbacks``) for the run's stats.
"""

from __future__ import annotations

import gc
import time
from typing import Any


class GcWatch:
    """Counts and times the collections of each generation while installed."""

    def __init__(self) -> None:
        self.collections = [0, 0, 0]
        self.pause_ns = [0, 0, 0]  # total per generation
        self.max_ns = 0
        self.frozen = 0
        self._t0 = 0

    def __enter__(self) -> GcWatch:
        gc.callbacks.append(self._callback)
        return self

    def __exit__(self, *exc: object) -> None:
        gc.callbacks.remove(self._callback)

    def freeze(self) -> None:
        """Collect, then exempt every surviving object from later collections."""
        gc.collect()
        gc.freeze()
        self.frozen = gc.get_freeze_count()

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._t0 = time.perf_counter_ns()
            return
        g = info["generation"]
        took = time.perf_counter_ns() - self._t0
        self.collections[g] += 1
        self.pause_ns[g] += took
        self.max_ns = max(self.max_ns, took)

    def stats(self) -> dict[str, Any]:
        return {"collections": list(self.collections), "pause_ms": [round(p / 1e6, 3) for p in self.pause_ns],
                "max_pause_ms": round(self.max_ns / 1e6, 3), "frozen_objects": self.frozen}
