"""Closed-loop behaviour of the controllers on the simulated plant (offline, deterministic)."""

import math
from pathlib import Path

import numpy as np
import pytest

from auvftc import config
from auvftc.missions.offline import run
from auvftc.service.core.tracking import KINDS, TrackingPilot
from auvftc.sim_bridge.vehicle import SimulatedVehicle

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_paper_table3_reproduces_the_papers_rmse():
    """Issue 2 done-when: rmse.x/y within 10 % of 0.0427/0.0565, rmse.psi within 25 % of 0.0463."""
    m = run(config.load(CONFIG / "paper_table3.yaml")).metrics
    assert m["rmse"]["x"] == pytest.approx(0.0427, rel=0.10)
    assert m["rmse"]["y"] == pytest.approx(0.0565, rel=0.10)
    assert m["rmse"]["psi"] == pytest.approx(0.0463, rel=0.25)
    assert m["mse_steady"]["x"] < 1e-4 and m["mse_steady"]["y"] < 1e-4


def test_same_config_gives_identical_numbers():
    cfg = config.replace(config.load(CONFIG / "vehicle_realistic.yaml"), **{"simulation.duration_s": 8.0})
    a, b = run(cfg), run(cfg)
    assert a.metrics == b.metrics
    np.testing.assert_array_equal(a.e, b.e)


@pytest.mark.parametrize("kind", KINDS)
def test_every_controller_stays_bounded_on_the_realistic_vehicle(kind):
    """Noise, current, thrust limits, 50 Hz: 200 s stay bounded and track within 0.3 m."""
    cfg = config.replace(config.load(CONFIG / "vehicle_realistic.yaml"),
                         **{"simulation.duration_s": 200.0, "controller.kind": kind})
    res = run(cfg)
    assert np.all(np.isfinite(res.e))
    late = res.t >= 100
    assert np.max(np.abs(res.e[late, :2])) < 0.3
    limits = np.array(cfg.actuation.limits)
    assert np.array_equal(res.tau, np.clip(res.tau_cmd, -limits, limits))  # applied = saturated command
    assert np.all(np.abs(res.tau) <= np.array([60, 60, 15]) + 1e-9)


def test_yaw_tracks_across_the_pi_boundary_on_a_full_circle():
    """psi_d grows through +-pi several times; the wrapped error must stay small throughout."""
    cfg = config.loads(
        "plant: {initial: {x: 0, y: 0, yaw_deg: 0}}\n"
        "controller: {rate_hz: 200}\n"
        "trajectory: {kind: circle, radius: 3, omega: 0.5}\n"
    )
    veh, ap = SimulatedVehicle(cfg), TrackingPilot(cfg)
    dt = 1 / 200
    worst = 0.0
    crossings = 0
    last = veh.eta[2]
    for k in range(int(40 / dt)):
        out = ap.tick(k * dt, veh.eta.copy())
        veh.step(dt, out.tau)
        psi = math.remainder(veh.eta[2], 2 * math.pi)
        crossings += abs(psi - last) > math.pi
        last = psi
        if k * dt > 5:
            worst = max(worst, abs(out.e[2]))
    assert crossings >= 3  # the heading really went round: 3 turns (12.6 s period, 40 s)
    assert worst < 0.05


def test_an_observer_driven_nn_law_keeps_nu_hat_an_estimate():
    """controller.nn_law: observer. Driven by the observer's correction instead of the tracking
    error, the NN learns f(nu): the observer's velocity error falls (it was biased by an NN that
    cancels tracking error), and the tracking is no worse. The default stays the paper's (32).
    (Under the paper's law (32): the robust law's own nu_hat error is already 0.054 here.)"""
    base = config.replace(config.load(CONFIG / "scenarios" / "vehicle_realistic.yaml"),
                          **{"simulation.duration_s": 60.0, "simulation.steady_from_s": 20.0,
                             "controller.adaptation": "paper", "controller.start_ramp": False})
    assert base.controller.nn_law == "tracking"
    paper = run(base).metrics
    obs = run(config.replace(base, **{"controller.nn_law": "observer"})).metrics

    def nu_err(m):
        return math.sqrt(sum(v * v for v in m["observer_rmse"].values()))

    def pos(m):
        return math.hypot(m["rmse_steady"]["x"], m["rmse_steady"]["y"])

    assert nu_err(obs) < 0.7 * nu_err(paper), (nu_err(obs), nu_err(paper))
    assert pos(obs) < 1.1 * pos(paper), (pos(obs), pos(paper))
