"""Link impairments: each knob measurably does what it says, deterministically."""

from __future__ import annotations

import pytest

from auvftc.schema import Impairment
from auvftc.sim_bridge.impair import REORDER_HOLD_S, DatagramDelayLine


def feed(imp: Impairment, n: int = 4000, dt: float = 0.001, seed: int = 1):
    """Push items 0..n-1 every dt; returns [(delivery time, item)]."""
    line, out = DatagramDelayLine(imp, seed), []
    t = 0.0
    for i in range(n):
        t = i * dt
        line.push(t, i)
        out += [(t, x) for x in line.pop_due(t)]
    while line.next_due() is not None:
        t = max(t, line.next_due())
        out += [(t, x) for x in line.pop_due(t)]
    return line, out


def test_passthrough_is_immediate():
    line, out = feed(Impairment(), 100)
    assert out == [(i * 0.001, i) for i in range(100)]


def test_loss_and_duplicate_fractions():
    line, out = feed(Impairment(loss=0.25, duplicate=0.2))
    items = [x for _, x in out]
    assert 1 - len(set(items)) / 4000 == pytest.approx(0.25, abs=0.02)
    assert (len(items) - len(set(items))) / len(set(items)) == pytest.approx(0.2, abs=0.02)
    assert line.stats.lost + len(set(items)) == 4000


def test_delay_and_jitter():
    _, out = feed(Impairment(delay_s=0.05, jitter_s=0.02))
    lat = [t - x * 0.001 for t, x in out]
    assert min(lat) >= 0.05 - 1e-9 and max(lat) <= 0.071
    assert sum(lat) / len(lat) == pytest.approx(0.06, abs=0.002)


def test_reorder_holds_behind_next():
    line, out = feed(Impairment(reorder=0.1))
    items = [x for _, x in out]
    assert sorted(items) == list(range(4000))
    swaps = sum(b < a for a, b in zip(items, items[1:]))
    assert swaps == line.stats.reordered == pytest.approx(0.1 * 4000 * 0.9, rel=0.15)


def test_reorder_without_successor_is_released_after_hold():
    line = DatagramDelayLine(Impairment(reorder=1.0), 1)
    line.push(0.0, "a")
    assert line.pop_due(0.01) == []
    assert line.next_due() == pytest.approx(REORDER_HOLD_S)
    assert line.pop_due(REORDER_HOLD_S) == ["a"]


def test_deterministic_for_a_seed():
    imp = Impairment(loss=0.1, duplicate=0.1, reorder=0.1, jitter_s=0.01)
    assert feed(imp)[1] == feed(imp)[1]
    assert feed(imp)[1] != feed(imp, seed=2)[1]
