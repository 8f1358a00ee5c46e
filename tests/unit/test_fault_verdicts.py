"""The fault matrix's verdicts (tools/robustness/faults.py ``judge``): the band a case is held to, against
the nominal it names."""

from __future__ import annotations

import yaml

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


def test_repeats_are_independent_impairment_draws_judged_against_one_nominal(tmp_path):
    """``auvftc faults --case loss50 --repeat 3``: loss50 three times on seeds sim.seed + 0, 1, 2 (each
    written into its run's config), the nominal it is judged by once; one run keeps the config's seed."""
    assert F.repeat_seeds(3, 1) == [None] and F.repeat_seeds(3, 3) == [3, 4, 5]
    jobs = F.matrix_jobs(["nominal", "loss50"], tmp_path, 3, 3, frozenset({"loss50"}))
    assert [(c.name, s, d.name) for c, s, d in jobs] == [
        ("nominal", None, "nominal"), ("loss50", 3, "loss50.r1"), ("loss50", 4, "loss50.r2"),
        ("loss50", 5, "loss50.r3")]
    for case, seed, d in jobs:
        cfg = yaml.safe_load(F.case_config(case, d, seed=seed).read_text())
        assert cfg["sim"].get("seed") == seed  # (None: not set, the schema's 3)
        assert cfg["sim"].get("impair_in", {}).get("loss", 0.0) == (0.5 if case.name == "loss50" else 0.0)
    rows = [_row(p) for p in (0.08, 0.10, 0.30, 0.12)]
    for (c, s, _), r in zip(jobs, rows):
        r.update(case=c.name, seed=s)
    F.judge_rows(jobs, rows)
    assert [r.get("repeat") for r in rows] == [None, 1, 2, 3]
    assert {r["verdict"]["band_m"] for r in rows[1:]} == {0.16}  # max(2 x 0.08, 0.08 + 0.05)
    assert [r["verdict"]["in_band"] for r in rows[1:]] == [True, False, True]
    s = F.repeat_summary(rows)["loss50"]
    assert (s["runs"], s["in_band"], s["seeds"], s["pos_rms_max_m"]) == (3, 2, [3, 4, 5], 0.30)
