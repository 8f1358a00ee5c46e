"""White noise drawn in blocks from a numpy Generator: the same sequence, no numpy call per draw."""

from __future__ import annotations

import numpy as np

NOISE_BLOCK = 1024  # draws per numpy call


class Noise:
    """A stream's white noise: its generator's standard normal draws, taken one at a time.

    Drawn in blocks of :data:`NOISE_BLOCK` (a Generator's ``standard_normal(k)`` continues the
    same sequence whatever k, so ``take(2)`` twice gives what two ``standard_normal(2)`` calls
    give): no numpy call per sample. The generator is this stream's alone.
    """

    __slots__ = ("rng", "_buf", "_i")

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self._buf: list[float] = []
        self._i = 0

    def take(self, k: int) -> list[float]:
        """The next k draws."""
        i, j = self._i, self._i + k
        if j > len(self._buf):
            self._buf = self._buf[i:] + self.rng.standard_normal(NOISE_BLOCK).tolist()
            i, j = 0, k
        self._i = j
        return self._buf[i:j]
