"""The baselines get the same help as the paper controller: an unbiased PID derivative, a PID
integrator that works on the stick path, and a dsc anti-windup (offline, deterministic)."""

from pathlib import Path

import numpy as np

from auvftc import config
from auvftc.schema import Config
from auvftc.service.core.frames import J
from auvftc.service.core.tracking import TrackingPilot
from auvftc.sim_bridge.vehicle import SimulatedVehicle

CONFIG = Path(__file__).resolve().parents[2] / "config"


def _fly(cfg: Config, kind: str, seconds: float, stick: bool = False, each=None) -> TrackingPilot:
    """TrackingPilot on the true pose of the simulated plant, the applied wrench fed back."""
    veh, ap = SimulatedVehicle(cfg), TrackingPilot(cfg, kind, stick=stick)
    for k in range(int(seconds / ap.dt)):
        eta = veh.eta.copy()
        out = ap.tick(k * ap.dt, eta)
        veh.step(ap.dt, out.tau)
        if each is not None:
            each(k * ap.dt, eta, out, veh)
    return ap


def test_pid_derivative_is_the_true_velocity_on_the_realistic_vehicle():
    """The velocity in the D term (J^T X_d_dot - e_b_dot) matches the true body-frame velocity;
    the observer's nu_hat alone (no damping model) is off by tenths of a m/s."""
    cfg = config.load(CONFIG / "vehicle_realistic.yaml")
    used, hat = [], []

    def each(t, eta, out, veh):
        if t >= 10.0:
            true = J(eta[2]).T @ (veh.eta - eta) / (1.0 / cfg.controller.rate_hz)
            used.append(J(eta[2]).T @ out.eta_d_dot + out.z2 - true)  # z2 = -e_b_dot
            hat.append(out.nu_hat - true)

    _fly(cfg, "pid", 30.0, each=each)
    bias, hat_bias = np.abs(np.mean(used, axis=0)), np.abs(np.mean(hat, axis=0))
    assert hat_bias[0] > 0.1  # the bias this removes is there
    assert np.all(bias[:2] < 0.02) and bias[2] < 0.01


def test_pid_integrates_under_stick_quantisation():
    """TrackingPilot(stick=True) rounds the command to integer stick steps: the integrator must
    still trim the current out as it does offline (not be frozen by the rounding)."""
    cfg = config.load(CONFIG / "vehicle_realistic.yaml")  # 0.2 m/s current: a constant disturbance
    offline = _fly(cfg, "pid", 20.0).ctrl.integral
    stick = _fly(cfg, "pid", 20.0, stick=True).ctrl.integral
    assert abs(offline[0]) > 0.05
    np.testing.assert_allclose(stick, offline, rtol=0.1, atol=0.005)


def test_pid_integrator_frozen_while_the_command_is_outside_the_limits():
    cfg = config.replace(config.load(CONFIG / "vehicle_realistic.yaml"),
                         **{"actuation.limits": (5.0, 5.0, 1.0), "plant.initial.x": 8.0,
                            "controller.start_ramp": False})  # a start attacked at saturation
    frozen = []

    def each(t, eta, out, veh):
        frozen.append(bool(np.all(np.abs(out.tau_cmd) > np.array(cfg.actuation.limits))))

    ap = _fly(cfg, "pid", 1.0, stick=True, each=each)
    assert all(frozen) and np.all(ap.ctrl.integral == 0.0)


def test_dsc_nn_does_not_wind_up_under_saturation():
    """Tight limits and a 5 m start error: with anti-windup the NN learns far less of the
    saturation-caused error than without (the paper's law (32), attacking the start at once; the
    robust law learns nothing on a saturated axis: test_robust_law)."""
    cfg = config.replace(config.load(CONFIG / "vehicle_realistic.yaml"),
                         **{"actuation.limits": (15.0, 15.0, 4.0), "plant.initial.x": 6.0,
                            "controller.adaptation": "paper", "controller.start_ramp": False})
    with_aw = _fly(cfg, "dsc", 20.0)
    without = _fly(config.replace(cfg, **{"actuation.anti_windup": False}), "dsc", 20.0)
    assert np.any(with_aw.ctrl.xi2 != 0.0) and np.all(without.ctrl.xi2 == 0.0)
    assert with_aw.ctrl.theta_norm < 0.5 * without.ctrl.theta_norm
