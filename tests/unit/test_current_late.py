"""The current estimate (service/core/current.py) on late fixes, on fixes too noisy to learn from,
and through a far start's ramp, each against the plant's truth (issue 30: within 0.03 m/s and 10 deg
of it 30 s after a change)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from helpers import current_errors as _errors

from auvftc import config
from auvftc.missions.offline import run
from auvftc.service.core import current
from auvftc.service.core.controller import nominal_model

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "config" / "scenarios"
SPEED_TOL, DIR_TOL = 0.03, 10.0


def test_late_fixes_are_learnt_at_their_own_instant():
    """vehicle_realistic's circle in 0.2 m/s with every fix 0.5 s late (the service told the latency):
    from 30 s on within 0.03 m/s and 10 deg of the plant's current, and within 0.01 m/s (0.005). A fix
    more than a tick old used to teach the estimate nothing (it stayed at 0, 0.2 m/s off); compared
    with its observer's state now instead of at the fix's instant, the 0.25 m the vehicle moved
    meanwhile made it 0.021 m/s off."""
    cfg = config.replace(config.load(SCENARIOS / "vehicle_realistic.yaml"), **{
        "sensors.gps.latency_s": 0.5, "observer.position_latency_s": 0.5, "simulation.duration_s": 60.0})
    res = run(cfg)
    speed, direction = _errors(res, 30.0, 60.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)
    assert speed < 0.01, speed


def test_one_noisy_fix_a_second_is_not_learnt_as_a_current():
    """acoustic_hold (one 0.3 m fix a second, 0.5 s late): the fixes support no estimate (their noise
    alone would make a 3 s estimate wander by ~2 m/s), so the step is cut to what they support, and
    the estimate stays small and the station is kept as without it. Learnt at the full step, the
    late fixes drove it to its 1 m/s bound, 180 deg off, and the station error up 65 % (0.646 -> 1.065 m)."""
    cfg = config.replace(config.load(SCENARIOS / "acoustic_hold.yaml"), **{"simulation.duration_s": 120.0,
                                                                            "simulation.steady_from_s": 30.0})
    est = current.CurrentEstimator(cfg, nominal_model(cfg))
    assert est.rate < 1e-3 and est.time > 1000.0
    on = run(cfg)
    assert np.hypot(on.current[:, 0], on.current[:, 1]).max() < 0.05
    off = run(config.replace(cfg, **{"controller.current.enabled": False}))
    pos = [math.hypot(r.metrics["rmse_steady"]["x"], r.metrics["rmse_steady"]["y"]) for r in (on, off)]
    assert pos[0] < 1.02 * pos[1], pos


def _averaged_innovation(path: Path, sigma: float, fix_hz: float, seconds: float) -> tuple[float, float]:
    """The estimator alone, at rest, fed white fix noise (sigma) at fix_hz: the standard deviation of its
    averaged innovation (one axis) and what :func:`current.fix_innovation_noise` says it is."""
    cfg = config.replace(config.load(path), **{"controller.current.enabled": True,
                                                   "failsafe.position_noise_m": sigma,
                                                   "link.stream_rates.GLOBAL_POSITION_INT": fix_hz})
    est = current.CurrentEstimator(cfg, nominal_model(cfg))
    rng = np.random.default_rng(0)
    dt = 1.0 / cfg.controller.rate_hz
    ticks = round(cfg.controller.rate_hz / fix_hz)
    z, avg = (0.0, 0.0), []
    for k in range(int(seconds / dt)):
        if k % ticks == 0:
            z = (sigma * rng.standard_normal(), sigma * rng.standard_normal())
        est.fix = z
        est.update(dt, (z[0], z[1], 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False)
        if k * dt > 20.0 and k % ticks == 0:
            avg.append(est._avg[0])
    model = current.fix_innovation_noise(sigma, ticks, min(ticks, est._cap(dt)), cfg.controller.substeps, dt,
                                         cfg.observer.K1[0], cfg.observer.K2[0], cfg.controller.current.filter_s)
    return float(np.std(avg)), model


def test_the_fix_noise_model_is_the_estimators_own():
    """fix_innovation_noise (the discrete loop: a correction at each fix, free in between) against the
    estimator itself on noise: within 20 % at one fix a second and at 10 Hz. The continuous transfer
    (innovation_floor) is 6 x too small at one fix a second, where the observer jumps to each fix."""
    for sigma, hz, seconds in ((0.3, 1.0, 420.0), (0.05, 10.0, 120.0)):
        measured, model = _averaged_innovation(SCENARIOS / "vehicle_realistic.yaml", sigma, hz, seconds)
        assert abs(model / measured - 1.0) < 0.2, (sigma, hz, measured, model)
    continuous = current.innovation_floor(0.3, 1.0, 3.0, 3.0, 2.0)
    one_hz = current.fix_innovation_noise(0.3, 50, 16, 2, 0.02, 3.0, 3.0, 2.0)
    assert one_hz > 5.0 * continuous, (one_hz, continuous)


def test_far_start_learns_through_its_ramp_without_a_phantom():
    """far_start (10 m off the circle, heading 170 deg off, 0.2 m/s): the estimate learns on the start
    ramp's ticks within the thrust limits (the ramp ends at 8 s), is never further from the plant's
    current than it started (paused through the ramp, it restarted at the ramp's end and made a 0.6 m/s
    phantom, 0.36 m/s off still at 10-15 s), and from 30 s on is within 0.03 m/s and 10 deg of it."""
    cfg = config.replace(config.load(SCENARIOS / "far_start.yaml"), **{"simulation.duration_s": 60.0})
    res = run(cfg)
    est, true = res.current[:, :2], res.current_true[:, :2]
    err = np.hypot(*(est - true).T)
    assert err.max() <= np.hypot(*true[0]) + 0.01, err.max()
    assert err[(res.t >= 10.0) & (res.t < 15.0)].max() < 0.15
    speed, direction = _errors(res, 30.0, 60.0)
    assert speed <= SPEED_TOL and direction <= DIR_TOL, (speed, direction)


def test_no_phantom_turning_with_the_circle_without_sensor_noise():
    """vehicle_realistic with noise-free fixes (the model is the plant's): from 40 s on the estimate is
    within 0.006 m/s of the plant's current (0.003). Its observer compared each fix again at the
    tick's later sub-steps, with a state already moved on by u h along the track: a few mm of bias
    that N (~9 /s on this vessel) made a +-0.02 m/s phantom turning with the circle (0.021 m/s)."""
    cfg = config.replace(config.load(SCENARIOS / "vehicle_realistic.yaml"), **{
        "sensors.gps.noise_std_m": 0.0, "sensors.compass.noise_std_deg": 0.0, "simulation.duration_s": 100.0})
    speed, direction = _errors(run(cfg), 40.0, 100.0)
    assert speed < 0.006 and direction < 2.0, (speed, direction)
