"""Core maths: frames, RBF, command filter, observer and adaptive law, closed loop."""

import math
from pathlib import Path

import numpy as np
import pytest

from auvftc import config
from auvftc.service.core.command_filter import FilterGains, filter_rate, filter_step
from auvftc.service.core.frames import J, geodetic_to_ned, ned_to_geodetic, unwrap_to, wrap, wrap_float
from auvftc.service.core.observer import NNWeights
from auvftc.service.core.rbf import RBF

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_J_is_a_rotation_for_every_heading():
    for psi in np.linspace(-7, 7, 57):
        R = J(psi)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
    # body surge at heading 90 deg (east) moves the vehicle east in NED
    np.testing.assert_allclose(J(math.pi / 2) @ [1.0, 0, 0], [0, 1, 0], atol=1e-12)


def test_wrap_maps_into_half_open_interval():
    assert wrap(math.pi) == pytest.approx(math.pi)
    assert wrap(-math.pi) == pytest.approx(math.pi)
    assert wrap(math.pi + 1e-6) == pytest.approx(-math.pi + 1e-6)
    assert wrap(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    a = np.linspace(-20, 20, 1001)
    w = wrap(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert unwrap_to(-3.1, 3.1) == pytest.approx(2 * math.pi - 3.1)
    # one convention for floats and arrays: -pi maps to +pi, the float path is the array path
    assert wrap(-math.pi) == wrap_float(-math.pi) == math.pi and wrap(np.array([-math.pi]))[0] == math.pi
    assert [wrap_float(float(v)) for v in a] == w.tolist()


def test_geodetic_round_trip_is_below_a_centimetre_within_a_km():
    lat0, lon0 = 47.3769, 8.5417
    for n, e in [(1000.0, 0.0), (0.0, 1000.0), (-700.0, 700.0)]:
        lat, lon = ned_to_geodetic(n, e, lat0, lon0)
        n2, e2 = geodetic_to_ned(lat, lon, lat0, lon0)
        assert abs(n2 - n) < 1e-6 and abs(e2 - e) < 1e-6
    # 1e-3 deg of latitude is ~111.2 m at 47 deg
    n, _ = geodetic_to_ned(lat0 + 1e-3, lon0, lat0, lon0)
    assert n == pytest.approx(111.2, abs=0.3)


def test_rbf_peaks_at_its_centres():
    net = RBF.grid((-1, 2, 5), (-1, 1, 5), (-1, 1, 5), 0.6)
    assert net.size == 125
    phi = net.into(net.centres[17].tolist(), np.empty(net.size))
    assert phi[17] == pytest.approx(1.0)
    assert np.argmax(phi) == 17 and np.all(phi <= 1.0)


def test_command_filter_tracks_a_sinusoid_and_its_derivative():
    """After a finite time the filter output follows alpha1 and its rate follows alpha1_dot."""
    g = FilterGains((30.0, 30.0, 30.0), (30.0, 30.0, 30.0), kappa=10.0)
    dt = 1e-3
    w = np.array([0.5, 1.0, 2.0])
    phi1, phi2 = (0.3, 0.3, 0.3), (0.0, 0.0, 0.0)  # start off the signal
    worst_pos = worst_rate = 0.0
    for k in range(int(20 / dt)):
        t = k * dt
        alpha = np.sin(w * t)
        rate = filter_rate(phi1, phi2, tuple(alpha.tolist()), g)
        if t > 5.0:
            worst_pos = max(worst_pos, float(np.max(np.abs(np.array(phi1) - alpha))))
            worst_rate = max(worst_rate, float(np.max(np.abs(np.array(rate) - w * np.cos(w * t)))))
        phi1, phi2 = filter_step(dt, phi1, phi2, rate, g.r2)
    assert worst_pos < 0.01
    assert worst_rate < 0.1


def _paper_example(seconds: float, monkeypatch=None, flip_sign: bool = False):
    from auvftc.missions.offline import run

    if flip_sign:  # theta_dot = -Gamma phi nu2^T - sigma theta instead of (32)
        step = NNWeights.step
        monkeypatch.setattr(NNWeights, "step",
                            lambda self, nu2, hg, decay: step(self, tuple(-v for v in nu2), hg, decay))
    cfg = config.replace(config.load(CONFIG / "paper_example.yaml"), **{"simulation.duration_s": seconds})
    res = run(cfg)
    late = res.t >= 10.0
    d = (res.nu_hat - res.nu_true)[late]
    return np.sqrt(np.mean(d**2, axis=0)), np.mean(d, axis=0), res


def test_observer_converges_on_the_paper_example():
    """Issue 2: after 10 s the velocity estimate is within 0.05 m/s, 0.05 rad/s of the truth."""
    rmse, _, _ = _paper_example(30.0)
    assert np.all(rmse < 0.05), rmse


def test_adaptive_law_sign_matters(monkeypatch):
    """With (32) read literally (minus sign), the NN biases the velocity estimate by ~1 m/s."""
    _, bias_good, _ = _paper_example(30.0)
    _, bias_bad, res = _paper_example(30.0, monkeypatch, flip_sign=True)
    assert np.max(np.abs(bias_good)) < 0.05
    assert np.max(np.abs(bias_bad)) > 0.3
