"""The robust adaptive law (controller.adaptation: robust) and the start ramp, in closed loop with the
simulated vehicle: each part does what it is for, and the paper law (32) does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvftc import config
from auvftc.service.core.tracking import TrackingPilot
from auvftc.sim_bridge.vehicle import SimulatedVehicle

PRESET = config.resolve_path("vehicle_realistic.yaml")


def preset(**changes):
    return config.replace(config.load(PRESET), **changes)


def fly(cfg, seconds: float, noise_m: float = 0.0, noise_deg: float = 0.0, seed: int = 0):
    """Closed loop on the true pose, sampled at the rates of link.stream_rates (GLOBAL_POSITION_INT,
    ATTITUDE) with white noise and held between samples; returns the pilot and, per tick,
    ||theta_j|| / bound_j (robust) or ||theta_j|| (paper)."""
    rng = np.random.default_rng(seed)
    veh, pilot = SimulatedVehicle(cfg), TrackingPilot(cfg)
    dt, rates = pilot.dt, cfg.link.stream_rates
    every = [max(1, round(cfg.controller.rate_hz / r)) for r in (rates.GLOBAL_POSITION_INT, rates.ATTITUDE)]
    bounds = np.array(pilot.ctrl.robust.bounds) if pilot.ctrl.robust is not None else np.ones(3)
    norms, eta = [], np.zeros(3)
    for k in range(int(round(seconds / dt))):
        if k % every[0] == 0:
            eta[:2] = veh.x[:2] + rng.normal(0.0, noise_m, 2)
        if k % every[1] == 0:
            eta[2] = veh.x[2] + rng.normal(0.0, math.radians(noise_deg))
        out = pilot.tick(k * dt, eta)
        veh.step(dt, out.tau)
        norms.append(np.linalg.norm(pilot.ctrl.theta, axis=0) / bounds)
    return pilot, np.array(norms)


FAR = {"plant.initial.x": 0.0, "plant.initial.y": -10.0, "plant.initial.yaw_deg": 170.0, "controller.start_ramp": False,
       "controller.gamma": 30.0, "disturbance.current_ned": (0.0, 0.0)}


def test_a_saturated_transient_cannot_push_the_weights_past_their_bound():
    """10 m off and 170 deg wrong, learning fast (gamma 30) while saturated (no saturation-awareness):
    (32) winds the weights up well past the bound; the projection holds every column at it."""
    robust = {"controller.adaptation": "robust", "controller.robust.saturation": "off",
              "controller.robust.dead_zone": 0}
    pilot, norms = fly(preset(**FAR, **robust), 20.0)
    assert norms.max() <= 1.0 + 1e-9
    assert norms.max() > 0.99  # it is the bound that holds them, not a transient too small to reach it
    bounds = np.array(pilot.ctrl.robust.bounds)
    _, paper = fly(preset(**FAR, **{"controller.adaptation": "paper"}), 20.0)
    assert (paper / bounds).max() > 2.0


def test_the_bound_keeps_the_networks_force_within_the_thrust_limits():
    """With every column at its bound, M_hat theta^T phi(nu) stays within actuation.limits for any nu."""
    cfg = preset(**{"controller.adaptation": "robust"})
    pilot = TrackingPilot(cfg)
    ctrl, rng = pilot.ctrl, np.random.default_rng(3)
    theta = rng.normal(0.0, 1.0, ctrl.theta.shape)
    theta *= np.array(ctrl.robust.bounds) / np.linalg.norm(theta, axis=0)
    peak = np.zeros(3)
    for nu in rng.uniform((-1.5, -1.5, -1.5), (2.5, 1.5, 1.5), (2000, 3)):
        phi = np.exp(-((ctrl.rbf.centres - nu) ** 2).sum(axis=1) * ctrl.rbf.inv_b2)
        # the worst theta of this norm for this phi: aligned with phi
        aligned = np.outer(phi / np.linalg.norm(phi), ctrl.robust.bounds)
        for th in (theta, aligned):
            peak = np.maximum(peak, np.abs(ctrl.model.times_M(*(th.T @ phi).tolist())))
    assert np.all(peak <= np.array(cfg.actuation.limits) * (1 + 1e-9))
    assert np.all(peak >= 0.9 * np.array(cfg.actuation.limits))  # and the bound is not needlessly tight


@pytest.mark.parametrize("mode", ["freeze", "scale"])
def test_an_axis_saturated_throughout_learns_nothing(mode):
    """Yaw limited to 0.02 N m (always saturated): freeze learns nothing on yaw, scale learns at the
    applied share of the rate (here < 1 %), while surge and sway, not saturated, learn; with
    saturation-awareness off the same run learns on yaw at once."""
    tiny = {"actuation.limits": (60.0, 60.0, 0.02), "plant.thrust_limits": (60.0, 60.0, 0.02),
            "controller.adaptation": "robust", "controller.robust.dead_zone": 0, "controller.start_ramp": False}
    _, norms = fly(preset(**tiny, **{"controller.robust.saturation": mode}), 10.0)
    _, off = fly(preset(**tiny, **{"controller.robust.saturation": "off"}), 10.0)
    assert norms[:, 0].max() > 0.02 and norms[:, 1].max() > 0.02
    assert off[50, 2] > 0.5  # 1 s: the unaware law is at its (tiny) bound already
    if mode == "freeze":
        assert norms[:, 2].max() == 0.0
    else:  # the first tick (same state in both runs): the step at the applied share of the rate
        assert 0.0 < norms[0, 2] < 0.05 * off[0, 2]


def test_noise_alone_leaves_the_weights_near_zero():
    """Holding station with nothing to learn (the controller's model is the vehicle's, fed forward, no
    disturbance) under the preset's 10 Hz GPS and 20 Hz compass noise (0.05 m, 0.5 deg, declared to
    the service): over a minute the dead zone keeps the network's force under 10 % of the thrust limit
    (the median of 4 noise draws under 6 %); without it the noise drives the weights about 2.5 times
    as far."""
    still = {"trajectory.kind": "hold", "controller.nominal_model": True, "controller.start_ramp": False,
             "disturbance.sine_amplitude": (0.0, 0.0, 0.0), "disturbance.current_ned": (0.0, 0.0),
             "plant.initial.x": 0.0, "plant.initial.y": 0.0, "plant.initial.yaw_deg": 0.0,
             "controller.adaptation": "robust", "controller.robust.saturation": "off",
             "controller.robust.noise": "dead_zone"}  # (auto: leakage with the nominal model)
    cfg, bare = preset(**still), preset(**still, **{"controller.robust.dead_zone": 0})
    noise = (cfg.failsafe.position_noise_m, cfg.failsafe.yaw_noise_deg)
    quiet = [fly(cfg, 60.0, *noise, seed=s)[1].max() for s in range(4)]
    noisy = [fly(bare, 60.0, *noise, seed=s)[1].max() for s in range(4)]
    assert np.median(quiet) < 0.06 and max(quiet) < 0.25
    assert np.median(noisy) > 2.0 * np.median(quiet)


def test_slow_fixes_do_not_drive_the_position_learning():
    """A 1 Hz position stream (acoustic-style) is too slow for the adaptive loop's bandwidth: surge and
    sway learn nothing; yaw (ATTITUDE at 20 Hz) still learns."""
    cfg = preset(**{"link.stream_rates.GLOBAL_POSITION_INT": 1.0, "controller.adaptation": "robust",
                    "controller.start_ramp": False})
    pilot, norms = fly(cfg, 20.0)
    assert pilot.ctrl.robust.rate[:2] == (0.0, 0.0) and pilot.ctrl.robust.rate[2] == 1.0
    assert norms[:, :2].max() == 0.0 and norms[:, 2].max() > 0.0


def test_a_far_start_starts_its_reference_at_the_vehicle():
    """start_ramp: the reference tracked at the first tick is the vehicle's pose (z1 = 0 while the
    recorded error against the mission is the 10 m offset), joins the mission within rejoin_max_s,
    and nothing is learnt meanwhile; without it the first tick attacks the whole error."""
    far = {"plant.initial.x": 0.0, "plant.initial.y": -10.0, "plant.initial.yaw_deg": 90.0,
           "controller.adaptation": "robust"}
    cfg = preset(**far, **{"controller.start_ramp": True})
    veh, pilot = SimulatedVehicle(cfg), TrackingPilot(cfg)
    first = pilot.tick(0.0, veh.x[:3])
    assert np.allclose(first.z1, 0.0, atol=1e-12)
    assert math.hypot(first.e[0], first.e[1]) == pytest.approx(10.0)
    assert abs(first.e[2]) == pytest.approx(math.pi / 2)
    dt, ramp_s, out, theta_during = pilot.dt, cfg.failsafe.rejoin_max_s, first, []
    for k in range(1, int(round((ramp_s + 2.0) / dt))):
        t = k * dt
        veh.step(dt, out.tau)
        out = pilot.tick(t, veh.x[:3])
        if t < ramp_s - dt:
            theta_during.append(out.theta_norm)
    assert max(theta_during) == 0.0
    # after the ramp the law tracks the mission itself: z1 (of eta_hat, feedback: observer) and the
    # recorded error (of eta, against the mission) differ by eta_hat - eta only
    assert np.allclose(out.z1[:2] - out.e[:2], out.eta_hat[:2] - out.eta[:2], atol=1e-9)
    plain = TrackingPilot(preset(**far, **{"controller.start_ramp": False})).tick(0.0, first.eta)
    assert math.hypot(plain.z1[0], plain.z1[1]) == pytest.approx(10.0)


def test_the_noise_defence_follows_the_model():
    """robust.noise auto: (32)'s leakage and no dead zone with the model fed forward, the dead zone and
    the robust law's own leakage (0) without; dead_zone and leakage force one."""
    def law(path, **changes):
        cfg = config.replace(config.load(config.resolve_path(path)), **changes)
        return cfg, TrackingPilot(cfg).ctrl.robust

    cfg, fed = law("scenarios/bluerov2.yaml")
    assert cfg.controller.nominal_model and fed.leakage and fed.floor == 0.0 and fed.sigma == cfg.controller.sigma > 0
    cfg, bare = law("vehicle_realistic.yaml")
    assert not cfg.controller.nominal_model and not bare.leakage
    assert bare.floor > 0.0 and bare.sigma == cfg.controller.robust.sigma == 0.0
    _, forced = law("scenarios/bluerov2.yaml", **{"controller.robust.noise": "dead_zone"})
    assert not forced.leakage and forced.floor > 0.0 and forced.sigma == 0.0
    _, forced = law("vehicle_realistic.yaml", **{"controller.robust.noise": "leakage"})
    assert forced.leakage and forced.floor == 0.0


def test_with_the_model_fed_forward_the_robust_law_does_not_lose_to_32():
    """The BlueROV2 circle in its 0.2 m/s current (config/scenarios/bluerov2_current.yaml, 90 s): the
    robust law within 5 % of (32) as printed in steady position error; with the dead zone instead
    (the law before robust.noise) it stops learning with the vehicle ahead of the reference and
    loses by more than 10 %."""
    from auvftc.missions import offline

    def pos(**changes):
        cfg = config.replace(config.load(config.resolve_path("scenarios/bluerov2_current.yaml")),
                             **{"simulation.duration_s": 90.0, **changes})
        r = offline.run(cfg).metrics["rmse_steady"]
        return math.hypot(r["x"], r["y"])

    paper, robust = pos(**{"controller.adaptation": "paper"}), pos()
    dead_zone = pos(**{"controller.robust.noise": "dead_zone"})
    assert robust <= 1.05 * paper
    assert dead_zone > 1.1 * paper


def test_a_station_hold_with_nothing_to_learn_flies_as_learning_off():
    """config/scenarios/depth_step.yaml (the BlueROV2 holding station, its model fed forward, no
    current): the averaged drive stays within what the fix noise explains, so the robust law learns
    nothing and ties learning off; without the gate its leakage-bounded weights follow the noise and
    cost more than 10 %."""
    from auvftc.missions import offline

    def run(**changes):
        cfg = config.replace(config.load(config.resolve_path("scenarios/depth_step.yaml")), **changes)
        res = offline.run(cfg)
        r = res.metrics["rmse_steady"]
        return math.hypot(r["x"], r["y"])

    off, robust = run(**{"controller.adapt": False}), run()
    ungated = run(**{"controller.robust.drive_dead_zone": 0})
    assert robust <= 1.02 * off
    assert ungated > 1.1 * off


def test_where_the_drive_learns_the_wrong_way_the_axis_does_not_learn():
    """CyberShip II (config/cybership2.yaml: k1 0.5 < K1 / K2 = 1 in surge and sway) at rest on its
    circle, 120 s: (32)'s drive would push the network away from the vehicle, out to the projection's
    bound (at the bound the network holds its full 2 N against nothing: over 0.05 m steady); the sign
    share turns surge and sway learning off (yaw, k1 2 > 0.5, still learns) and the robust law flies
    within 10 % of learning off."""
    from auvftc.missions import offline

    base = config.replace(config.load(config.resolve_path("cybership2.yaml")), **{"simulation.duration_s": 120.0})

    def run(**changes):
        r = offline.run(config.replace(base, **changes)).metrics["rmse_steady"]
        return math.hypot(r["x"], r["y"])

    pilot = TrackingPilot(base)
    pilot.ctrl._make_gains()
    assert pilot.ctrl.robust.rate == (0.0, 0.0, 1.0)
    off, robust = run(**{"controller.adapt": False}), run()
    unsigned = run(**{"controller.robust.sign_aware": False})
    assert robust <= 1.1 * off
    assert unsigned > 0.05 > 4.0 * off
