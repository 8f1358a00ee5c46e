"""DelayCompensator: a delayed fix predicted with the observer's own history."""

from __future__ import annotations

import math

import pytest

from auvftc.service.core.delay import DelayCompensator


def circle(t: float) -> tuple[float, float, float]:
    """A vehicle on a 5 m circle at 0.5 m/s: pose at t (psi unwrapped)."""
    w = 0.1
    return (5 * math.sin(w * t), 5 * (1 - math.cos(w * t)), w * t)


def test_a_delayed_fix_is_moved_by_what_the_estimate_did_since() -> None:
    dc = DelayCompensator()
    for k in range(101):  # the estimate at 50 Hz for 2 s
        dc.record(k * 0.02, circle(k * 0.02))
    t, s = 2.0, 1.8  # a fix 200 ms old
    pred = dc.predict(circle(s), s, t, circle(t), (0.5, 0.0, 0.1))
    assert pred == pytest.approx(circle(t), abs=1e-9)  # estimate exact -> prediction exact
    assert dc.compensated == 1


def test_the_innovation_is_taken_at_the_fix_time() -> None:
    """A biased fix shifts the prediction by its bias only, whatever the delay."""
    dc = DelayCompensator()
    for k in range(101):
        dc.record(k * 0.02, circle(k * 0.02))
    bias = (0.3, -0.2, 0.05)
    for s in (1.99, 1.9, 1.5, 1.0):
        meas = tuple(a + b for a, b in zip(circle(s), bias))
        pred = dc.predict(meas, s, 2.0, circle(2.0), (0.5, 0.0, 0.1))
        # (1.99 falls between two recorded estimates: the interpolation's chord error is ~2e-6 m)
        assert [p - c for p, c in zip(pred, circle(2.0))] == pytest.approx(bias, abs=1e-5)


def test_ahead_extrapolates_with_the_estimated_velocity() -> None:
    dc = DelayCompensator()
    dc.record(0.0, (0.0, 0.0, 0.0))
    pred = dc.predict((1.0, 2.0, math.pi / 2), 0.0, 0.0, (1.0, 2.0, math.pi / 2), (0.5, 0.1, 0.2), ahead=0.2)
    # heading north-east: surge 0.5 goes east (+y), sway 0.1 goes west (-x)
    assert pred == pytest.approx((1.0 - 0.02, 2.0 + 0.1, math.pi / 2 + 0.04), abs=1e-12)


def test_fresh_fix_passes_unchanged_and_too_old_is_counted() -> None:
    dc = DelayCompensator(history_s=1.0)
    for k in range(200):
        dc.record(k * 0.02, circle(k * 0.02))
    now = 199 * 0.02
    fresh = circle(now)
    assert dc.predict(fresh, now, now, circle(now), (0.5, 0.0, 0.1)) == fresh
    old = circle(1.0)
    assert dc.predict(old, 1.0, now, circle(now), (0.5, 0.0, 0.1)) == old  # beyond the 1 s history
    assert dc.too_old == 1 and dc.compensated == 0
