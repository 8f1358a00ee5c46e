"""Seeded link impairments for one direction of a datagram link (``sim.impair_in/out``).

A :class:`DatagramDelayLine` takes datagrams in (``push``) and gives them back when they are due
(``pop_due``), after applying, per datagram and in this order:

- loss: dropped with probability ``loss``;
- duplicate: sent twice with probability ``duplicate`` (each copy gets its own jitter);
- delay: released ``delay_s + U(0, jitter_s)`` seconds after it was pushed;
- reorder: with probability ``reorder`` a copy is held back and released right after the next
  copy pushed (or after ``delay_s + jitter_s + REORDER_HOLD_S`` if nothing follows).

Times are whatever the caller passes (the bridge passes wall-clock seconds in both clock
modes). Five uniform draws per push, whatever the settings, so the random sequence depends
only on the seed and the number of datagrams.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc.schema import Impairment

REORDER_HOLD_S = 0.05  # longest a held-back datagram waits for a successor [s]


@dataclass
class ImpairStats:
    """Counters of one direction."""

    pushed: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0


class DatagramDelayLine:
    """Loss, duplication, delay/jitter and reordering of datagrams (see module docstring)."""

    def __init__(self, imp: Impairment, seed: int | list[int]):
        self.imp = imp
        # changes nothing: no loss, duplication, delay, jitter or reordering
        self.passthrough = not (imp.loss or imp.duplicate or imp.delay_s or imp.jitter_s or imp.reorder)
        self.rng = np.random.default_rng(seed)
        self.stats = ImpairStats()
        self._heap: list[tuple[float, int, Any]] = []
        self._seq = 0
        self._held: tuple[float, float, Any] | None = None  # (release, pushed_at, item)

    def _schedule(self, release: float, item: Any) -> None:
        heapq.heappush(self._heap, (release, self._seq, item))
        self._seq += 1

    def push(self, now: float, item: Any) -> None:
        """Offer one datagram at time ``now`` [s]."""
        imp = self.imp
        u_loss, u_dup, u_jit1, u_jit2, u_reorder = self.rng.random(5)
        self.stats.pushed += 1
        if u_loss < imp.loss:
            self.stats.lost += 1
            return
        jitters = [u_jit1]
        if u_dup < imp.duplicate:
            self.stats.duplicated += 1
            jitters.append(u_jit2)
        for u_jit in jitters:
            release = now + imp.delay_s + u_jit * imp.jitter_s
            if self._held is None and u_reorder < imp.reorder:
                self._held = (release, now, item)
                self.stats.reordered += 1
                continue
            self._schedule(release, item)
            if self._held is not None:
                held_release, _, held_item = self._held
                self._held = None
                self._schedule(max(release, held_release), held_item)

    def next_due(self) -> float | None:
        """Earliest time at which ``pop_due`` will return something [s], or None."""
        times = [self._heap[0][0]] if self._heap else []
        if self._held is not None:
            times.append(self._held[1] + self.imp.delay_s + self.imp.jitter_s + REORDER_HOLD_S)
        return min(times) if times else None

    def pop_due(self, now: float) -> list[Any]:
        """The datagrams due at ``now``, in release order."""
        if self._held is not None:
            release, pushed_at, item = self._held
            if now >= pushed_at + self.imp.delay_s + self.imp.jitter_s + REORDER_HOLD_S:
                self._held = None
                self._schedule(release, item)
        out = []
        while self._heap and self._heap[0][0] <= now:
            out.append(heapq.heappop(self._heap)[2])
        self.stats.delivered += len(out)
        return out
