"""The earth-frame current estimate (controller.current, service/core/current.py): against the
plant's truth after a step and under a turning current, the baselines' estimate, what the operator
sees (/current in the MCAP, `auvftc log summary`, the /log line's rule), the plant's schedule, and
which presets fly it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import current_errors as _errors
from mcap.reader import make_reader

from auvftc import config
from auvftc.missions.offline import run
from auvftc.schema import CurrentKeyframe
from auvftc.service.core import current
from auvftc.service.core.model import VesselModel
from auvftc.sim_bridge import kernel

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "config" / "scenarios"
SPEED_TOL, DIR_TOL = 0.03, 10.0  # the issue's: within 0.03 m/s and 10 deg of the truth 30 s after a change


def test_the_estimate_meets_the_truth_30_s_after_a_step():
    """current_step: still water, then 0.3 m/s at 60 s. Before: no current worth a line; from 30 s
    after the step on, within 0.03 m/s and 10 deg of the plant's current, and the tracking error
    back to what it was before the step."""
    res = run(config.load(SCENARIOS / "current_step.yaml"))
    before = (res.t >= 30) & (res.t < 60)
    assert np.hypot(res.current[before, 0], res.current[before, 1]).max() < 0.03
    speed, direction = _errors(res, 90.0, 150.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)
    err = np.hypot(res.e[:, 0], res.e[:, 1])
    pre = np.sqrt(np.mean(err[(res.t >= 20) & (res.t < 60)] ** 2))
    post = np.sqrt(np.mean(err[res.t >= 80] ** 2))
    assert post <= 1.2 * pre, (pre, post)
    assert res.current[:, 2].max() > 0.05 > res.current[-1, 2]  # the uncertainty rose with the step and fell


def test_the_estimate_meets_the_truth_30_s_after_the_start_on_the_paper_vessel():
    """vehicle_realistic (the paper's lightly damped vessel, 0.05 m GPS noise, 0.2 m/s from the start)
    for 120 s: from 30 s on within 0.03 m/s and 10 deg of the plant's current, as on the BlueROV2."""
    cfg = config.replace(config.load(SCENARIOS / "vehicle_realistic.yaml"), **{"simulation.duration_s": 120.0})
    res = run(cfg)
    speed, direction = _errors(res, 30.0, 120.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)
    assert res.metrics["current"]["jumps_not_learnt"] == 0  # the jump gate leaves a real current alone


def _converge(path: Path, time_s: float | None, seconds: float, water=(0.2, 0.1), r: float = 0.0
              ) -> list[float]:
    """The estimator alone on its own vessel's model as the plant (nu_dot = f0(nu - J^T V_c) + M^-1 tau),
    noise-free, fixes at every 50 Hz tick, no dead zone, a steady 0.5 m/s surge (yaw rate ``r``): the
    estimate's error |V_hat - V_c| [m/s] each second."""
    cfg = config.replace(config.load(path), **{"controller.current.time_s": time_s, "controller.current.dead_zone": 0.0,
                                                   "controller.substeps": 1})
    model = VesselModel.from_config(cfg.model)
    est = current.CurrentEstimator(cfg, model)
    dt, (vn, ve) = 0.02, water
    u0 = 0.5
    # the thrust that holds u0 (and r) through the water: f0 + M^-1 tau = 0 at the relative velocity
    eta, nu, out = (0.0, 0.0, 0.0), (u0 + vn, ve, r), []
    for k in range(int(seconds / dt)):
        c, s = math.cos(eta[2]), math.sin(eta[2])
        rel = (nu[0] - (c * vn + s * ve), nu[1] - (-s * vn + c * ve), nu[2])
        tau = model.times_M(*(-a for a in model.accel(u0, 0.0, r, 0.0, 0.0, 0.0)))
        acc = model.accel(*rel, *tau)
        est.update(dt, eta, nu, tau, True)
        nu = tuple(n + dt * a for n, a in zip(nu, acc))
        eta = (eta[0] + dt * (c * nu[0] - s * nu[1]), eta[1] + dt * (s * nu[0] + c * nu[1]), eta[2] + dt * nu[2])
        if k % 50 == 49:
            out.append(math.hypot(est.v[0] - vn, est.v[1] - ve))
    return out


@pytest.mark.parametrize("r", [0.0, 0.1])
def test_time_s_is_the_same_convergence_on_every_vehicle(r):
    """The normalised step (time_s): the BlueROV2 (quadratic damping, 10.5 kg) and the paper's vessel
    (light linear damping, 25.8 kg) have closed about the same share of a 0.22 m/s error 10 s in, and
    all but 0.01 m/s by 30 s, straight and on a 0.1 rad/s turn; with the fixed gain (time_s null) the
    paper vessel lags well behind."""
    paper, rov = SCENARIOS / "vehicle_realistic.yaml", SCENARIOS / "bluerov2_current.yaml"
    a, b = _converge(paper, 5.0, 30.0, r=r), _converge(rov, 5.0, 30.0, r=r)
    assert max(a[-1], b[-1]) < 0.01, (a, b)
    assert a[9] < 0.05 and 2.0 / 3.0 < a[9] / b[9] < 1.5, (a[9], b[9])
    fa, fb = _converge(paper, None, 30.0, r=r), _converge(rov, None, 30.0, r=r)
    assert fa[9] > 0.1 and fa[9] > 1.5 * fb[9], (fa[9], fb[9])


def test_the_wrench_passed_solved_is_the_same_estimate():
    """The controller hands update() the M^-1 tau_applied it has just made (``m_tau``): the estimate,
    its observer and its uncertainty are the ones update() makes from tau_applied itself, bit for bit,
    through fixes, learning and a pause."""
    cfg = config.replace(config.load(SCENARIOS / "vehicle_realistic.yaml"), **{"controller.current.dead_zone": 0.0})
    model = VesselModel.from_config(cfg.model)
    own, given = current.CurrentEstimator(cfg, model), current.CurrentEstimator(cfg, model)
    rng = np.random.default_rng(3)
    for k in range(400):
        eta = (0.01 * k + 0.02 * rng.standard_normal(), 0.3 * math.sin(0.01 * k), 0.2 + 0.001 * k)
        nu, tau = (0.5, 0.05 * rng.standard_normal(), 0.01), tuple(rng.uniform(-20.0, 20.0, 3))
        for est in (own, given):
            est.paused = 200 <= k < 220
            est.fix = (eta[0], eta[1]) if k % 5 == 0 else None
        own.update(0.02, eta, nu, tau, True)
        given.update(0.02, eta, nu, tau, True, model.solve_M(*tau))
    assert math.hypot(*own.v) > 0.0
    assert (own.v, own.eh, own.nh, own.report()) == (given.v, given.eh, given.nh, given.report())


def test_the_estimate_follows_a_turning_current():
    """current_turning's first 150 s (the direction turns 0.15 deg/s): from 30 s on the estimate stays
    within 0.03 m/s and 10 deg of the plant's current at every tick."""
    cfg = config.replace(config.load(SCENARIOS / "current_turning.yaml"), **{"simulation.duration_s": 150.0})
    speed, direction = _errors(run(cfg), 30.0, 150.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)


@pytest.mark.parametrize("kind", ["pid", "dsc"])
def test_the_baselines_get_the_same_estimate(kind):
    """bluerov2_current with the baselines: the same estimate, and it pays: the circle in the current
    tracks better with it than without it."""
    cfg = config.replace(config.load(SCENARIOS / "bluerov2_current.yaml"),
                         **{"controller.kind": kind, "simulation.duration_s": 60.0})
    on = run(cfg)
    speed, direction = _errors(on, 30.0, 60.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)
    off = run(config.replace(cfg, **{"controller.current.enabled": False}))
    assert off.current is None
    pos = [math.hypot(r.metrics["rmse_steady"]["x"], r.metrics["rmse_steady"]["y"]) for r in (on, off)]
    assert pos[0] < pos[1], pos


def test_the_estimate_is_bounded_and_frozen_while_saturated():
    """max_speed_mps bounds it; a 1.5 m/s current (beyond what the thrusters hold: saturated) leaves
    it at or below the bound; with saturation: freeze it does not grow while every tick saturates."""
    cfg = config.replace(config.load(SCENARIOS / "bluerov2_current.yaml"),
                         **{"disturbance.current_ned": (1.5, 0.0), "controller.current.max_speed_mps": 0.4,
                            "simulation.duration_s": 30.0})
    res = run(cfg)
    assert np.hypot(res.current[:, 0], res.current[:, 1]).max() <= 0.4 + 1e-9
    # surge or sway applied off its command by more than 1 % of its limit (a tick records the estimate
    # it started with: tick k's update shows at k + 1)
    limits = np.array(cfg.actuation.limits[:2])
    sat = (np.abs(res.tau[:, :2] - res.tau_cmd[:, :2]) > 0.01 * limits).any(axis=1)
    assert sat.mean() > 0.3  # the thrusters cannot hold it
    k = np.flatnonzero(sat[:-1])
    assert np.hypot(*(res.current[k + 1, :2] - res.current[k, :2]).T).max() == 0.0
    free = np.flatnonzero(~sat[:-1])
    assert np.hypot(*(res.current[free + 1, :2] - res.current[free, :2]).T).max() > 0.0


def test_the_run_writes_current_and_the_summary_reports_it(tmp_path):
    """`auvftc simulate --out` records /current every tick (speed, direction, uncertainty), and
    `auvftc log summary --json` reads it back: the estimate ends at the plant's 0.2 m/s to 225 deg."""
    log = tmp_path / "run.mcap"
    sim = subprocess.run([sys.executable, "-m", "auvftc", "simulate", "--config",
                          str(SCENARIOS / "bluerov2_current.yaml"), "--duration", "60", "--out", str(log), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    with log.open("rb") as f:
        msgs = [json.loads(m.data) for _, ch, m in make_reader(f).iter_messages(topics=["/current"])]
    assert len(msgs) == 60 * 50
    last = msgs[-1]
    assert set(last) == {"t", "north", "east", "speed", "direction_deg", "uncertainty"}
    assert last["speed"] == pytest.approx(math.hypot(last["north"], last["east"]))
    out = subprocess.run([sys.executable, "-m", "auvftc", "log", "summary", str(log), "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    c = json.loads(out.stdout)["current"]
    assert c["last"]["speed_mps"] == pytest.approx(0.2, abs=SPEED_TOL)
    assert c["last"]["direction_deg"] == pytest.approx(225.0, abs=DIR_TOL)
    assert c["steady_mean"]["speed_mps"] == pytest.approx(0.2, abs=SPEED_TOL)


def test_the_log_line_rule():
    """A line when the speed moved by more than report_speed_mps, or (both faster than it) the
    direction by more than report_direction_deg; not for the wander of a weak estimate."""
    assert not current.moved((0.0, 0.0), (0.04, 0.0), 0.05, 20.0)
    assert current.moved((0.0, 0.0), (0.06, 0.0), 0.05, 20.0)
    assert not current.moved((0.2, 0.0), (0.2 * math.cos(0.3), 0.2 * math.sin(0.3)), 0.05, 20.0)  # 17 deg
    assert current.moved((0.2, 0.0), (0.2 * math.cos(0.4), -0.2 * math.sin(0.4)), 0.05, 20.0)  # 23 deg
    assert not current.moved((0.03, 0.0), (0.0, 0.03), 0.05, 20.0)  # 90 deg, but below the speed
    assert current.describe(-0.1414, -0.1414, 0.01) == "current 0.20 m/s to 225 deg +-0.01 m/s"


def test_the_plant_schedule():
    """Keyframes: the first before it, linear speed and direction between, a step at equal times,
    the last after it; the sinusoidal variation along the current direction."""
    sched = [v for k in (CurrentKeyframe(10.0, 0.2, 0.0), CurrentKeyframe(20.0, 0.2, 90.0),
                         CurrentKeyframe(30.0, 0.2, 90.0), CurrentKeyframe(30.0, 0.5, 90.0))
             for v in (k.t_s, k.speed_mps, math.radians(k.direction_deg))]

    def at(t: float, var: float = 0.0) -> tuple[float, float]:
        return kernel.current_ned(9.0, 9.0, 1.0, 0.0, var, 40.0, np.array(sched), t)

    assert at(0.0) == pytest.approx((0.2, 0.0))
    assert at(15.0) == pytest.approx((0.2 * math.cos(math.pi / 4), 0.2 * math.sin(math.pi / 4)))  # turning, not a chord
    assert at(29.99) == pytest.approx((0.0, 0.2), abs=1e-12)
    assert at(30.0) == pytest.approx((0.0, 0.5), abs=1e-12)
    assert at(99.0) == pytest.approx((0.0, 0.5), abs=1e-12)
    assert at(10.0, 0.1) == pytest.approx((0.2 + 0.1 * math.sin(2 * math.pi * 10 / 40), 0.0))
    assert kernel.current_ned(0.1, 0.2, 1.0, 0.0, 0.0, 40.0, np.zeros(0), 5.0) == (0.1, 0.2)  # no schedule


def test_paper_presets_off_vehicle_presets_and_scenarios_on():
    for name in ("paper_table3", "paper_example", "sitl_paper"):
        assert not config.load(ROOT / "config" / f"{name}.yaml").controller.current.enabled, name
    for path in [*(ROOT / "config" / f"{n}.yaml" for n in ("default", "bluerov2", "bluerov2_naive",
                                                              "vehicle_realistic")), *SCENARIOS.glob("*.yaml")]:
        assert config.load(path).controller.current.enabled, path.name


def test_the_current_scenarios_say_what_they_claim():
    s = {n: config.load(SCENARIOS / f"{n}.yaml") for n in ("bluerov2_current", "current_step", "current_turning",
                                                            "lawnmower_current")}
    assert math.hypot(*s["bluerov2_current"].disturbance.current_ned) == pytest.approx(0.2, abs=1e-3)
    step = s["current_step"].disturbance.current_schedule
    assert [(k.t_s, k.speed_mps) for k in step] == [(60.0, 0.0), (60.0, 0.3)]
    turn = s["current_turning"].disturbance.current_schedule
    assert turn[-1].t_s - turn[0].t_s == 600.0 and turn[-1].direction_deg - turn[0].direction_deg == 90.0
    wp = s["lawnmower_current"].trajectory.waypoints
    legs = {round(math.degrees(math.atan2(b.y - a.y, b.x - a.x))) % 360 for a, b in zip(wp, wp[1:])}
    assert legs == {0, 90, 180, 270}  # it heads every way: the current meets it from every side


def test_pose_jumps_are_not_learnt_as_a_current():
    """pose_faults' position jumps (3 m at 40 s, 8 m at 60 s, 5 s each; offline no pose gate stops
    them) in 0.2 m/s: an innovation of metres is no current (one of 1 m/s leaves ~0.1 m). The
    estimate stays near the truth through them (learnt, it reached 0.55 m/s off) and is within
    0.03 m/s and 10 deg 30 s after the last ended; each edge of a jump counted."""
    cfg = config.replace(config.load(SCENARIOS / "pose_faults.yaml"), **{"simulation.duration_s": 100.0})
    res = run(cfg)
    speed, direction = _errors(res, 95.0, 100.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)
    speed, direction = _errors(res, 30.0, 100.0)
    assert speed <= 2 * SPEED_TOL and direction <= 2 * DIR_TOL, (speed, direction)
    assert res.metrics["current"]["jumps_not_learnt"] >= 4
