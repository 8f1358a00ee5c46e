"""References: analytic derivatives agree with finite differences; psi_d stays continuous."""

import math

import numpy as np
import pytest

from auvftc.schema import TrajectoryConfig
from auvftc.service.core.trajectory import Circle, FigureEight, Waypoints, make_reference


def _fd(path, t, h=1e-5):
    p_plus, p_minus = path.sample(t + h)[0], path.sample(t - h)[0]
    v_plus, v_minus = path.sample(t + h)[1], path.sample(t - h)[1]
    return (p_plus - p_minus) / (2 * h), (v_plus - v_minus) / (2 * h)


@pytest.mark.parametrize("path", [Circle(5.0, 0.1), FigureEight(4.0, 0.2)])
def test_analytic_derivatives_match_finite_differences(path):
    for t in np.linspace(0.3, 60.0, 17):
        _, v, a = path.sample(t)
        v_fd, a_fd = _fd(path, t)
        np.testing.assert_allclose(v, v_fd, atol=1e-6)
        np.testing.assert_allclose(a, a_fd, atol=1e-6)
        floats = path.sample_floats(t)
        np.testing.assert_allclose(floats, np.concatenate(path.sample(t)).tolist(), rtol=0, atol=0)


def test_paper_circle_heading_is_w_t_and_unwrapped():
    ref = make_reference(TrajectoryConfig(kind="circle", radius=5.0, omega=0.1))
    for t in np.arange(0.0, 200.0, 0.05):  # three turns: psi_d passes pi, 2 pi, ...
        r = ref.sample(t)
        assert r.eta[2] == pytest.approx(0.1 * t, abs=1e-9)
        assert r.eta_dot[2] == pytest.approx(0.1, abs=1e-9)


def test_figure_eight_heading_has_no_jumps():
    ref = make_reference(TrajectoryConfig(kind="figure8", radius=4.0, omega=0.2))
    psi = np.array([ref.sample(t).eta[2] for t in np.arange(0.0, 100.0, 0.02)])
    assert np.max(np.abs(np.diff(psi))) < 0.05  # no 2 pi steps although atan2 wraps


def test_waypoints_are_continuous_and_end_at_the_last_point():
    wp = Waypoints([(0, 0), (10, 0), (10, 10), (0, 10)], speed=0.5, blend_radius=2.0)
    ts = np.arange(0.0, wp.total + 5.0, 0.01)
    pos = np.array([wp.sample(t)[0] for t in ts])
    vel = np.array([wp.sample(t)[1] for t in ts])
    assert np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) < 0.5 * 0.01 * 1.5  # no jumps
    moving = ts < wp.total - 1e-6
    speed = np.linalg.norm(vel[moving], axis=1)
    assert np.all(speed > 0.3) and np.all(speed <= 0.5 + 1e-9)  # blends slow down, never stop
    np.testing.assert_allclose(pos[-1], [0, 10], atol=1e-9)
    assert np.all(vel[ts > wp.total + 1e-6] == 0)


def test_relative_reference_starts_at_the_vehicle_pose_along_its_heading():
    start = np.array([3.0, -2.0, math.pi / 2])  # facing east
    ref = make_reference(TrajectoryConfig(kind="circle", radius=5.0, omega=0.1, relative=True), start)
    r0 = ref.sample(0.0)
    np.testing.assert_allclose(r0.eta, start, atol=1e-12)
    assert r0.eta_dot[1] > 0 and abs(r0.eta_dot[0]) < 1e-12  # initially moving east


def test_the_displayed_path_is_the_reference_and_leaves_it_untouched():
    """``TrackingPilot.reference_path`` (``/reference_path``): the mission's positions around now, on
    the placed (relative, relocated) reference; sampling it changes nothing the controller uses."""
    from auvftc import config
    from auvftc.service.core.tracking import TrackingPilot

    cfg = config.load(config.preset_dir() / "bluerov2.yaml")  # relative circle, r = 5 m
    ap, twin = TrackingPilot(cfg, stick=True), TrackingPilot(cfg, stick=True)
    start = np.array([3.0, -2.0, 0.4, 1.0])  # (x, y, psi, z: the preset is dof 4)
    for a in (ap, twin):
        a.start(10.0, start)
    assert ap.reference_path(10.0, 30.0, 60.0, 1.0)[0] == pytest.approx((3.0, -2.0))  # not before the start
    eta = start.copy()
    for k in range(1, 400):  # 8 s; psi_d winds past +-pi on the way
        t = 10.0 + 0.02 * k
        path = ap.reference_path(t, 30.0, 60.0, 1.0)
        a, b = ap.tick(t, eta), twin.tick(t, eta)
        np.testing.assert_array_equal(a.eta_d, b.eta_d)
        np.testing.assert_array_equal(a.tau, b.tau)
    back = int((t - ap.t0) // 1.0)  # whole seconds since the start (fewer than 30)
    assert len(path) == back + 1 + 60
    assert np.allclose(path[back], a.eta_d[:2], atol=1e-12)  # "now" is the tick's reference
    centre = start[:2] + 5.0 * np.array([-math.sin(start[2]), math.cos(start[2])])  # the circle placed on the start
    assert np.allclose(np.hypot(*(np.array(path) - centre).T), 5.0, atol=1e-9)
    ap.relocate(np.array([1.0, 2.0, 0.0]), shift=True)  # a relocation moves the mission: the path too
    moved = ap.reference_path(t, 30.0, 60.0, 1.0)
    assert np.allclose(np.array(moved) - np.array(path), [1.0, 2.0])
