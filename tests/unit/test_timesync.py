"""VehicleClock: offset, drift, steps and sample ages from TIMESYNC replies and message stamps."""

from __future__ import annotations

import numpy as np
import pytest

from auvftc.service.timesync import VehicleClock

S = 1_000_000_000


class Vehicle:
    """A vehicle clock: boot at service time ``boot_ns``, running ``1 + drift`` times as fast."""

    def __init__(self, boot_ns: int, drift_ppm: float = 0.0):
        self.boot_ns, self.rate = boot_ns, 1 + drift_ppm * 1e-6

    def now_ns(self, service_ns: float) -> int:
        return int((service_ns - self.boot_ns) * self.rate)

    def offset_ns(self, service_ns: float) -> float:
        return self.now_ns(service_ns) - service_ns


def round_trips(clock: VehicleClock, veh: Vehicle, t0: int, n: int, rng: np.random.Generator,
                period_ns: int = S, legs_ms: tuple[float, float] = (2.0, 20.0)) -> list:
    """``n`` requests, one per period, each leg a random delay in ``legs_ms``; the replies' steps."""
    steps = []
    for k in range(n):
        ts1 = t0 + k * period_ns
        up, down = (rng.uniform(*legs_ms) * 1e6 for _ in range(2))
        step = clock.on_timesync(veh.now_ns(ts1 + up), ts1, int(ts1 + up + down))
        if step is not None:
            steps.append(step)
    return steps


def test_round_trips_give_the_offset_within_the_best_half_round_trip() -> None:
    rng = np.random.default_rng(1)
    veh, clock = Vehicle(boot_ns=-123_456_789_000), VehicleClock()
    t0 = 10 * S
    assert round_trips(clock, veh, t0, 30, rng) == []
    est = clock.estimate
    assert est is not None and est.source == "timesync"
    true = veh.offset_ns(est.t_ns)
    assert abs(est.offset_ns - true) <= est.uncertainty_ns
    assert est.uncertainty_ns < 10e6  # the best of 30 round trips of 4-40 ms
    # a position stamped 150 ms ago (vehicle time) is 150 ms old, within the uncertainty
    now = t0 + 30 * S
    stamped_ms = veh.now_ns(now - 150e6) // 1_000_000
    assert clock.age_ns(stamped_ms, now) == pytest.approx(150e6, abs=est.uncertainty_ns + 1e6)


def test_drift_is_estimated_so_ages_stay_right_a_minute_later() -> None:
    rng = np.random.default_rng(2)
    veh, clock = Vehicle(boot_ns=-5 * S, drift_ppm=80.0), VehicleClock()
    round_trips(clock, veh, 0, 60, rng, legs_ms=(5.0, 6.0))
    est = clock.estimate
    assert est is not None
    assert est.drift_ppm == pytest.approx(80.0, abs=15.0)
    later = 59 * S + 30 * S  # 30 s after the last reply: without drift, 2.4 ms off
    assert abs(est.offset_at(later) - veh.offset_ns(later)) < 1.0e6


def test_a_vehicle_reboot_is_a_step_and_the_estimate_follows_it() -> None:
    rng = np.random.default_rng(3)
    clock = VehicleClock()
    round_trips(clock, Vehicle(boot_ns=-100 * S), 0, 10, rng)
    rebooted = Vehicle(boot_ns=10 * S)  # booted again at service time 10 s
    steps = round_trips(clock, rebooted, 10 * S + S // 2, 10, rng)
    assert len(steps) == 1 and clock.steps == 1
    assert steps[0].step_ns == pytest.approx(-110 * S, rel=1e-3)
    est = clock.estimate
    assert abs(est.offset_ns - rebooted.offset_ns(est.t_ns)) <= est.uncertainty_ns


def test_a_single_late_reply_is_not_a_step() -> None:
    rng = np.random.default_rng(4)
    veh, clock = Vehicle(boot_ns=-7 * S), VehicleClock()
    round_trips(clock, veh, 0, 10, rng)
    before = clock.estimate
    # one reply whose uplink took 2 s and downlink 1 ms: offset off by ~1 s
    ts1 = 10 * S
    assert clock.on_timesync(veh.now_ns(ts1 + 2 * S), ts1, ts1 + 2 * S + 1_000_000) is None
    assert clock.steps == 0
    assert clock.estimate == before  # held back, not fitted
    round_trips(clock, veh, 11 * S, 3, rng)
    assert clock.steps == 0


def test_replies_to_nobody_are_ignored() -> None:
    clock = VehicleClock()
    assert clock.on_timesync(5 * S, 20 * S, 10 * S) is None  # received before it was sent
    assert clock.on_timesync(0, 1 * S, 2 * S) is None  # tc1 = 0 is a request, not a reply
    assert clock.ignored == 2 and clock.estimate is None


def test_passive_stamps_bound_the_offset_from_below() -> None:
    rng = np.random.default_rng(5)
    veh, clock = Vehicle(boot_ns=-42 * S), VehicleClock()
    for k in range(200):  # 10 Hz positions, 3-30 ms transport delay
        t_sample = k * S // 10
        clock.on_stamp(veh.now_ns(t_sample) // 1_000_000, int(t_sample + rng.uniform(3e6, 30e6)))
    est = clock.estimate
    assert est is not None and est.source == "passive"
    err = veh.offset_ns(est.t_ns) - est.offset_ns
    assert 0 <= err < 5e6  # low by about the shortest delay seen (+ 1 ms stamp rounding)
    assert est.uncertainty_ns >= err - 1e6


def test_round_trips_take_over_from_stamps() -> None:
    rng = np.random.default_rng(6)
    veh, clock = Vehicle(boot_ns=-3 * S), VehicleClock()
    for k in range(20):
        clock.on_stamp(veh.now_ns(k * S // 10) // 1_000_000, k * S // 10 + 40_000_000)
    assert clock.estimate.source == "passive"
    round_trips(clock, veh, 2 * S, 5, rng)
    assert clock.estimate.source == "timesync" and clock.steps == 0
