"""The chaos soak's draw (tools/robustness/chaos.py): the whole catalogue, sensor and link, with random
parameters in their ranges, each fault over before the next one's recovery window; the recovery
distribution per kind."""

from __future__ import annotations

import numpy as np

from auvftc.tools.robustness import cases, chaos


def test_every_kind_of_the_catalogue_is_drawn_link_ones_with_random_parameters() -> None:
    drawn = chaos.draw_faults(np.random.default_rng(7), 120.0 + 60.0 * 400, 60.0)
    kinds = {chaos.fault_kind(f) for f in drawn}
    catalogue = {chaos.fault_kind(f) for case in cases.SENSOR_CASES for f in case.sensor}
    assert kinds == catalogue | {"loss/link", "latency/link", "dropout/link"}
    link = [f for f in drawn if f["stream"] == "link"]
    assert all(0.2 <= f["loss"] <= 0.9 and 2.0 <= f["duration_s"] <= 15.0 for f in link if f["kind"] == "loss")
    assert all(0.05 <= f["latency_s"] <= 0.5 for f in link if f["kind"] == "latency")
    assert all(0.5 <= f["duration_s"] <= 10.0 for f in link if f["kind"] == "dropout")
    ends = [f["start_s"] + f["duration_s"] for f in drawn]
    assert all(end + chaos.RECOVER_S <= nxt["start_s"] for end, nxt in zip(ends, drawn[1:]))
    assert chaos.draw_faults(np.random.default_rng(7), 600.0, 60.0) == drawn[:8]  # seeded: a prefix


def test_recovery_distribution_counts_the_faults_that_did_not_recover() -> None:
    d = chaos._distribution([0.0, 2.0, None, 4.0])
    assert d == {"n": 4, "median": 2.0, "p95": 3.8, "max": 4.0, "not_recovered": 1}
    assert chaos._distribution([None]) == {"n": 1, "median": None, "p95": None, "max": None, "not_recovered": 1}
    assert chaos._distribution([]) is None
