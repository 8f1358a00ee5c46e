"""The fault matrix's verdicts (tools/robustness/faults.py ``judge``): the band a case is held to, against
the nominal it names."""

from __future__ import annotations

from auvftc.tools.robustness import faults as F

CASES = {c.name: c for c in F.CASES}


def _row(post_m: float) -> dict:
    return {"case": "x", "crashed": False, "went_neutral": False, "neutral_latency_s": None,
            "post": {"pos_rms_m": post_m}}


def test_a_case_is_judged_against_twice_its_nominal_unless_it_says_otherwise():
    nominal = 0.5
    assert F.judge(_row(0.9), CASES["delay200"], nominal)["in_band"]
    assert not F.judge(_row(1.2), CASES["delay200"], nominal)["pass"]  # beyond 2 x
    ac = CASES["acoustic500"]
    assert ac.nominal == "acoustic1hz" and ac.band_x == 3.0
    v = F.judge(_row(1.2), ac, nominal)  # within 3 x the 1 Hz case's error
    assert v["band_m"] == 1.5 and v["pass"]
    assert not F.judge(_row(1.6), ac, nominal)["pass"]


def test_the_1hz_reference_is_reported_not_judged_against_the_10hz_nominal():
    v = F.judge(_row(1.7), CASES["acoustic1hz"], 0.1)
    assert v["in_band"] is False and v["pass"]
