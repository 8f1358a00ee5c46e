"""calibrate's heave (``dof: 4``): the plan (a dive, steps up and down at the levels, zig-zags, a
drift, an ascent), and the manoeuvre pilot's depth limits flown on the 4-DOF plant (braking before
the band's edges, dives toward its middle from either side, the out-of-band rule, no depth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvftc import config
from auvftc.missions.dry_run import dry_run, format_dry_run, simulate_plan
from auvftc.schema import Config
from auvftc.service.calibration.manoeuvres import ManoeuvrePilot
from auvftc.service.calibration.plan import build_plan, plan_length_s
from auvftc.service.core.thrusters import plant_actuator
from auvftc.sim_bridge.vehicle import SimulatedVehicle

RATE = 50
HEAVE = {"m11": 10.5, "m22": 10.5, "m33": 0.268, "Xu": 0.0, "Yv": 0.0, "Nr": 0.0, "Xuu": 48.3, "Yvv": 62.1,
         "Nrr": 7.08, "coriolis": False, "mz": 10.5, "Zww": 68.978, "buoyancy_n": 0.62687}


def heave_cfg(**changes: object) -> Config:
    keys = {f"{s}.{k}": v for s in ("plant", "model") for k, v in HEAVE.items()}
    return config.replace(Config(), **{"dof": 4, **keys, "actuation.map": "thrusters",
                                       "disturbance.sine_amplitude": (0.0, 0.0, 0.0), "plant.rate_hz": 200.0,
                                       "calibrate.axes": ("heave",), "calibrate.levels": (0.3, 1.0),
                                       "calibrate.step_s": 5.0, "calibrate.rest_s": 2.0,
                                       "calibrate.zigzag_cycles": 1, "calibrate.drift_s": 10.0, **changes})


def fly(cfg: Config, depth: bool = True, seconds: float = 400.0) -> tuple[ManoeuvrePilot, list[tuple[float, ...]]]:
    """The pilot on the exact pose of the 4-DOF plant (``depth`` False: a 3-entry pose): (t, z, w,
    z stick) per tick."""
    pilot = ManoeuvrePilot(cfg, build_plan(cfg.calibrate, cfg.dof))
    v, act = SimulatedVehicle(cfg), plant_actuator(cfg)
    track = []
    for k in range(round(seconds * RATE)):
        x, y, psi, _, _, _, z, w = v.x.tolist()
        out = pilot.tick(k / RATE, (x, y, psi, z) if depth else (x, y, psi))
        track.append((k / RATE, z, w, float(out.stick[-1])))
        if pilot.finished:
            break
        v.step(1.0 / RATE, act.wrench(out.stick))
    return pilot, track


def test_the_heave_plan() -> None:
    c = heave_cfg().calibrate
    plan = build_plan(c, 4)
    kinds = [(s.axis, s.kind, s.stick[3]) for s in plan]
    dive, ascend = ("heave", "dive", 250), ("heave", "ascend", 750)
    step = [("heave", "step", z) for z in (650, 350, 1000, 0)]
    rest = ("heave", "rest", 500)
    assert kinds == [("-", "rest", 500), dive, step[0], rest, step[1], rest, dive, step[2], rest, step[3], rest,
                     dive, ("heave", "zigzag", 750), ("heave", "zigzag", 250), rest, dive,
                     ("heave", "drift", 500), ascend]
    assert all(s.stick[:3] == (0, 0, 0) and len(s.stick) == 4 for s in plan)
    assert plan_length_s(plan) == pytest.approx(2 + 4 * 30 + 4 * 7 + 2 * 3 + 2 + 10 + 30)
    assert [s.excitation for s in plan].count(True) == 6
    # 3-DOF (and the horizontal axes of a 4-DOF plan): as before, z neutral in 4-DOF
    three = build_plan(config.Config().calibrate)
    assert all(len(s.stick) == 3 for s in three) and not any(s.axis == "heave" for s in three)
    four = build_plan(config.Config().calibrate, 4)
    assert [s.stick for s in four] == [(*s.stick, 500) for s in three]


def test_the_plan_dives_brakes_and_keeps_the_depth_band() -> None:
    cfg = heave_cfg()
    pilot, track = fly(cfg)
    assert pilot.state.stop_reason == "completed"
    z = np.array([p[1] for p in track])
    first = next(i for i, p in enumerate(track) if p[1] >= 3.0)  # the first dive reached the middle
    assert z.max() <= 5.0 and z[first:].min() >= 0.95, (z.max(), z[first:].min())
    res = {r.index: r for r in pilot.state.results}
    ends = {(pilot.plan[i].kind, pilot.plan[i].level): r.end for i, r in res.items()}
    assert ends[("dive", -0.5)] == "depth"
    # the full-stick step up hits the band's edge: it ends on the depth and brakes (full opposite
    # stick); every step that ends on the depth brakes
    full = [r for i, r in res.items() if pilot.plan[i].kind == "step" and pilot.plan[i].level == 1.0]
    assert full[0].end == "depth" and full[0].brake_s > 0.2, full[0].row()
    assert all(r.brake_s > 0.1 for i, r in res.items() if pilot.plan[i].kind == "step" and r.end == "depth")
    braking = [p for p in track if p[3] in (0.0, 1000.0)]
    assert braking  # full z stick: the 1.0 steps and the brakes
    # the stop prediction: braking at full stick from 0.6 m/s down stops within a few cm of it
    assert pilot.stop_depth(3.0, 0.6) == pytest.approx(3.0 + 0.6 * pilot.lookahead_s + 10.5 * 0.36 / (2 * 26.37),
                                                       rel=1e-3)
    assert pilot.stop_depth(3.0, 0.0) == 3.0
    d = dry_run(cfg, pilot.plan)
    lo, hi = d["with_limits"]["depth_m"]
    assert d["limits"]["max_depth_m"] == 5.0 and lo == 0.0 and 4.0 < hi <= 5.0
    assert "depth (limits 1-5 m)" in format_dry_run(d) and "mz 10.5 kg" in format_dry_run(d)


def test_a_dive_from_below_the_middle_goes_up_and_out_of_band_segments_end() -> None:
    pilot, track = fly(heave_cfg(**{"plant.initial.z": 4.6}), seconds=6.0)
    assert track[RATE // 2][3] == 500  # the first rest
    assert track[3 * RATE][3] == 750  # the dive: up, toward 3 m
    # a buoyant vehicle in a dead-band step (level 0.1: no thrust) drifts up out of the band: it ends
    pilot, track = fly(heave_cfg(**{"calibrate.levels": (0.1,), "calibrate.rest_s": 0.0, "plant.buoyancy_n": 5.0,
                                    "model.buoyancy_n": 5.0, "calibrate.min_depth_m": 2.5,
                                    "calibrate.max_depth_m": 4.0}), seconds=60.0)
    ends = {pilot.plan[r.index].kind + str(pilot.plan[r.index].level): r for r in pilot.state.results}
    assert ends["step-0.1"].end == "depth" and ends["step-0.1"].depth_m[0] < 2.5


def test_heave_without_a_depth_in_the_pose_stops_the_plan() -> None:
    pilot, track = fly(heave_cfg(), depth=False, seconds=10.0)
    assert pilot.state.stop_reason == "no_depth" and "no depth in the pose" in pilot.state.stop_text
    assert all(p[3] == 500 for p in track)  # it never drove the vertical motors


def test_the_dry_run_of_the_heave_plan_is_the_pilots_flight() -> None:
    cfg = heave_cfg()
    plan = build_plan(cfg.calibrate, cfg.dof)
    flown = simulate_plan(cfg, plan, limits=True)
    assert flown["stopped"] == "completed" and 3.0 < flown["max_heave_speed_mps"] * 5 < 3.5
    heave_rows = [r for r in flown["segments"] if "depth_m" in r]
    assert len(heave_rows) == len(plan) - 1 and all(math.isfinite(r["brake_s"]) for r in heave_rows)
