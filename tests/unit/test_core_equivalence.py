"""The fast float code that runs (service/core, sim_bridge/kernel.py) against the numpy
transcription of the equations (tests/reference): one step of each piece, then one whole
controller tick and one plant step, on random states, gains and vessel models (off-diagonal
inertia m23/m32, cross damping Yr/Nv, Coriolis on/off, the controller's nominal model).

Agreement is to 1e-12 relative to the size of the terms that make up each result (the two
sides round differently: numpy's matrix products against hand-unrolled sums).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from reference import core as ref
from reference import plant as ref_plant

from auvftc.schema import Config, RobustConfig, StreamRates
from auvftc.service.core.adaptation import (
    BoundedWeights,
    accel_limits,
    applied_share,
    drive_floor,
    noise_floor,
    phi_max,
)
from auvftc.service.core.command_filter import FilterGains, filter_rate, filter_step
from auvftc.service.core.controller import (
    CompensationGains,
    LawGains,
    PaperController,
    compensation_step,
    control_law,
    virtual_control,
)
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import NNWeights, ObserverGains, observer_step
from auvftc.service.core.rbf import RBF
from auvftc.service.core.trajectory import RefSample
from auvftc.sim_bridge.vehicle import SimulatedVehicle

RTOL = 1e-12
SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])

val = st.floats(-5.0, 5.0, allow_nan=False)
pos = st.floats(0.1, 50.0, allow_nan=False)
nonneg = st.floats(0.0, 5.0, allow_nan=False)
angle = st.floats(-10.0, 10.0, allow_nan=False)
vec = st.tuples(val, val, val)
gain3 = st.tuples(pos, pos, pos)
nonneg3 = st.tuples(nonneg, nonneg, nonneg)
power = st.floats(0.3, 0.95)
step = st.floats(1e-4, 0.05)


@st.composite
def vessel(draw) -> VesselModel:
    """Inertia with sway-yaw coupling (kept well conditioned), damping with cross terms."""
    m11, m22, m33 = draw(st.floats(1, 100)), draw(st.floats(1, 100)), draw(st.floats(0.5, 50))
    lim = 0.5 * math.sqrt(m22 * m33)
    m23, m32 = draw(st.floats(-lim, lim)), draw(st.floats(-lim, lim))
    d = [draw(st.floats(0, 30)) for _ in range(6)]
    Yr, Nv = draw(st.floats(-5, 5)), draw(st.floats(-5, 5))
    return VesselModel(m11, m22, m33, m23, m32, *d, Yr, Nv, draw(st.booleans()))


def configure(**changes) -> Config:
    """Config() with ``section.key`` changes (the strategies keep every value within the schema's
    bounds; built without the loader's validation, which costs ~0.1 s a call)."""
    sections: dict[str, dict] = {}
    for key, v in changes.items():
        section, name = key.split(".")
        sections.setdefault(section, {})[name] = v
    cfg = Config()
    return dataclasses.replace(cfg, **{k: dataclasses.replace(getattr(cfg, k), **kw) for k, kw in sections.items()})


def A(v) -> np.ndarray:
    return np.array(v, dtype=float)


def close(fast, expected, scale) -> None:
    """|fast - expected| <= RTOL * scale elementwise (scale: size of the terms summed, at least
    the vector's own size: a coupled solve rounds one component by the others' magnitude)."""
    fast, expected = A(fast), A(expected)
    scale = np.maximum(np.broadcast_to(A(scale), expected.shape), max(np.abs(expected).max(), 1e-300))
    err = np.abs(fast - expected) / scale
    assert np.all(err <= RTOL), (fast, expected, float(err.max()))


def mag(*terms) -> np.ndarray:
    """Elementwise sum of |terms| (a scale for :func:`close`)."""
    return sum(np.abs(A(t)) for t in terms)


# ---------------------------------------------------------------------- pieces
@SETTINGS
@given(angle, vec, vec, vec, gain3, nonneg3, power, st.booleans())
def test_virtual_control_21(psi, z1, xi1, eta_d_dot, k1, s1, r, fractional):
    s1 = s1 if fractional else (0.0, 0.0, 0.0)
    g = LawGains(k1, (1.0, 1.0, 1.0), s1, (0.0, 0.0, 0.0), r, fractional)
    fast = virtual_control(math.cos(psi), math.sin(psi), z1, xi1, eta_d_dot, g)
    expected = ref.virtual_control(psi, A(z1), A(xi1), A(eta_d_dot), A(k1), A(s1), r)
    v = mag(A(k1) * A(z1), eta_d_dot, A(s1) * np.abs(A(z1) - A(xi1)) ** r)
    close(fast, expected, np.full(3, v.sum()))


@SETTINGS
@given(vec, vec, vec, gain3, gain3, st.floats(0.5, 20.0), step)
def test_command_filter_15_to_17(phi1, phi2, alpha1, r1, r2, kappa, h):
    g = FilterGains(r1, r2, kappa)
    rate = filter_rate(phi1, phi2, alpha1, g)
    expected = ref.filter_rate(A(phi1), A(phi2), A(alpha1), A(r1), kappa)
    e = A(phi1) - A(alpha1)
    close(rate, expected, mag(A(r1) * np.sqrt(np.abs(e)) * 2.0, phi2))
    p1, p2 = filter_step(h, phi1, phi2, rate, r2)
    d1, d2 = ref.filter_derivatives(A(phi2), A(rate), A(r2))
    close(p1, A(phi1) + h * d1, mag(phi1, h * d1))
    close(p2, A(phi2) + h * d2, mag(phi2, h * A(r2) * 2.0))


@SETTINGS
@given(step, angle, vec, vec, vec, vec, vec, gain3, gain3, vessel())
def test_observer_6(h, psi, eta_hat, nu_hat, eta_tilde, f_hat, tau, K1, K2, model):
    tau = A(tau) * 100.0
    fast = observer_step(h, math.cos(psi), math.sin(psi), eta_hat, nu_hat, eta_tilde, f_hat,
                         model.solve_M(*tau.tolist()), ObserverGains(K1, K2))
    d_eh, d_nh = ref.observer_derivatives(psi, A(eta_tilde), A(nu_hat), A(f_hat), tau, ref_plant.M(model),
                                          A(K1), A(K2))
    close(fast[0], A(eta_hat) + h * d_eh, mag(eta_hat, h * mag(nu_hat).sum(), h * A(K1) * A(eta_tilde)))
    m_inv = np.abs(np.linalg.inv(ref_plant.M(model)))
    close(fast[1], A(nu_hat) + h * d_nh,
          mag(nu_hat, h * A(f_hat), h * m_inv @ np.abs(tau), h * A(K2) * mag(eta_tilde).sum()) * 10)


@SETTINGS
@given(step, angle, vec, vec, vec, vec, gain3, gain3, nonneg3, nonneg3, power, st.booleans(), vec)
def test_compensation_19_20(h, psi, xi1, xi2, x2c, alpha1, C1, C2, s1, s2, r, fractional, windup):
    if not fractional:
        s1 = s2 = (0.0, 0.0, 0.0)
    g = CompensationGains(C1, C2, s1, s2, r, fractional)
    q1, q2 = compensation_step(h, math.cos(psi), math.sin(psi), xi1, xi2, x2c, alpha1, g, windup)
    d1, d2 = ref.compensation_derivatives(psi, A(xi1), A(xi2), A(x2c), A(alpha1), A(C1), A(C2), A(s1), A(s2), r,
                                          A(windup))
    sz = mag(A(C1) * A(xi1), A(C2) * A(xi2), x2c, alpha1, xi2, xi1, windup).sum() + 50.0
    close(q1, A(xi1) + h * d1, mag(xi1) + h * sz)
    close(q2, A(xi2) + h * d2, mag(xi2) + h * sz)


@SETTINGS
@given(angle, vec, vec, vec, vec, vec, gain3, nonneg3, power, st.booleans(), vessel())
def test_control_law_22(psi, z1, z2, nu2, x2c_dot, f_hat, k2, s2, r, fractional, model):
    s2 = s2 if fractional else (0.0, 0.0, 0.0)
    g = LawGains((1.0, 1.0, 1.0), k2, (0.0, 0.0, 0.0), s2, r, fractional)
    fast = control_law(math.cos(psi), math.sin(psi), z1, z2, nu2, x2c_dot, f_hat, g, model)
    Mm = ref_plant.M(model)
    expected = ref.control_law(psi, A(z1), A(z2), A(nu2), A(x2c_dot), A(f_hat), A(k2), A(s2), r, Mm)
    inner = mag(A(k2) * A(z2), x2c_dot, np.full(3, mag(z1).sum()), f_hat, A(s2) * np.abs(A(nu2)) ** r)
    close(fast, expected, np.abs(Mm) @ inner)


@SETTINGS
@given(vessel(), vec, vec)
# the sway component is rounding only
@example(VesselModel(1.0, 1.0, 9.0, 0.0, 1.5, *[0.0] * 8, False), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
def test_vessel_model_is_eq_1(model, nu, tau):
    """VesselModel.accel (the one eq. (1) of plant and controller) = M^-1 (tau - C nu - D nu)."""
    tau = A(tau) * 50.0
    fast = model.accel(*nu, *tau.tolist())
    expected = ref_plant.nu_dot(model, A(nu), tau)
    Mm, n = ref_plant.M(model), A(nu)
    forces = np.abs(tau) + np.abs(ref_plant.C(model, n)) @ np.abs(n) + np.abs(ref_plant.D(model, n)) @ np.abs(n)
    close(fast, expected, np.abs(np.linalg.inv(Mm)) @ forces * 10)


@SETTINGS
@given(st.integers(0, 2**31), st.tuples(*[st.floats(-3, 3)] * 3), vec, st.floats(0.1, 50.0),
       st.floats(0.0, 5.0), step)
def test_rbf_and_adaptive_law_32(seed, nu_hat, nu2, gamma, sigma, h):
    rbf = RBF.grid((-2.0, 2.0, 3), (-1.0, 1.0, 3), (-1.0, 1.0, 3), 0.8)
    theta = np.random.default_rng(seed).uniform(-5.0, 5.0, (rbf.size, 3))
    nn = NNWeights(rbf)
    nn.theta = theta
    f_hat = nn.evaluate(nu_hat)
    phi = ref.rbf(rbf.centres, 0.8, A(nu_hat))
    close(nn.phi, phi, phi * 1e2)
    close(f_hat, theta.T @ phi, np.abs(theta).T @ phi * 1e2)
    nn.step(nu2, h * gamma, 1.0 - h * sigma)
    expected = theta + h * ref.adaptive_law(theta, phi, A(nu2), gamma, sigma)
    close(nn.theta, expected, np.abs(theta) + h * gamma * np.outer(phi, np.abs(A(nu2))) * 1e2)


# ---------------------------------------------------------------------- the robust law
@SETTINGS
@given(st.integers(0, 2**31), st.tuples(*[st.floats(-2, 2)] * 3), vec, st.floats(0.1, 50.0), st.floats(0.0, 2.0),
       step, st.tuples(*[st.floats(0.05, 5.0)] * 3), st.floats(0.01, 1.0), st.sampled_from([0.3, 0.95, 1.0, 1.5]))
def test_projected_adaptive_law(seed, nu_hat, drive, gamma, sigma, h, bars, eps, size):
    """BoundedWeights.step = one Euler step of the projected law per column, cut back to the
    bound; ``size`` puts theta inside, on the projection's shell, at or beyond the bound."""
    rbf = RBF.grid((-2.0, 2.0, 3), (-1.0, 1.0, 3), (-1.0, 1.0, 3), 0.8)
    theta = np.random.default_rng(seed).normal(0.0, 1.0, (rbf.size, 3))
    theta *= size * A(bars) / np.linalg.norm(theta, axis=0)
    nn = BoundedWeights(rbf, bars, eps)
    nn.theta = theta
    nn.evaluate(nu_hat)
    phi = ref.rbf(rbf.centres, 0.8, A(nu_hat))
    drive = A(drive) * 20.0
    nn.step(tuple(drive.tolist()), h * gamma, 1.0 - h * sigma)
    expected = ref.robust_step(theta, phi, drive, gamma, sigma, A(bars), eps, h)
    close(nn.theta, expected, np.abs(theta) + h * gamma * np.outer(phi, np.abs(drive)) * 1e2 + A(bars) * 1e2)
    norms = np.linalg.norm(nn.theta, axis=0)
    assert np.all(norms <= A(bars) * (1 + 1e-9) + 1e-12) or size > 1.0  # from beyond, one step cuts it back
    assert np.all(norms <= np.maximum(A(bars), np.linalg.norm(theta, axis=0)) * (1 + 1e-9))
    close(nn._t2, norms**2, norms**2 * 1e3 + 1e-300)  # the carried squared norms are the norms


@SETTINGS
@given(vec, vec, st.sampled_from(["scale", "freeze", "off"]), st.floats(0.0, 1.2))
def test_applied_share(tau_cmd, frac, mode, clip_at):
    """How much of each axis' command was applied, the three ways the law can take it."""
    limits = A((60.0, 60.0, 15.0))
    cmd = A(tau_cmd) * 40.0
    applied = np.clip(cmd, -clip_at * limits, clip_at * limits)
    from auvftc.service.core.adaptation import RobustLaw

    law = RobustLaw.__new__(RobustLaw)
    law.saturation, law.tiny, law.tolerance = mode, tuple(1e-6 * limits), tuple(0.01 * limits)
    fast = law.applied(tuple(cmd.tolist()), tuple(applied.tolist()))
    close(fast, ref.applied_share(cmd, applied, mode, limits), np.ones(3))
    if mode == "scale":
        close(applied_share(tuple(cmd.tolist()), tuple(applied.tolist()), law.tiny), fast, np.ones(3))


@SETTINGS
@given(st.floats(0.001, 1.0), st.sampled_from([1.0, 5.0, 10.0, 50.0]), st.floats(0.5, 10.0), st.floats(0.5, 50.0))
def test_noise_floor_is_the_observer_filtered_fix_noise(sigma, rate, K1, K2):
    fast = noise_floor(sigma, rate, K1, K2)
    expected = ref.observer_noise(sigma, rate, K1, K2)
    assert fast == pytest.approx(expected, rel=1e-6)  # the reference integrates numerically


@pytest.mark.parametrize("sigma, rate, K1, K2, k1, k2, T", [(0.02, 10.0, 3.0, 3.0, 1.0, 3.0, 2.0),
                                                          (0.005, 20.0, 3.0, 3.0, 0.5, 1.5, 5.0),
                                                          (0.05, 5.0, 2.0, 4.0, 2.0, 2.0, 1.0)])
def test_drive_floor_is_the_averaged_drive_under_fix_noise_alone(sigma, rate, K1, K2, k1, k2, T):
    """drive_floor against the loop it describes, simulated: one axis of a double integrator, the
    observer (6) and the law (21), (22) without the finite-time terms, held white fix noise, z2 averaged
    over T; the sample standard deviation of 8 runs of 400 s against the integral (within 10 %)."""
    h, n = 0.005, 80000
    hold = round(1.0 / (rate * h))
    rng = np.random.default_rng(7)
    sds = []
    for _ in range(8):
        noise = np.repeat(rng.normal(0.0, sigma, n // hold + 1), hold)[:n]
        x = v = e = nh = avg = 0.0
        out = np.empty(n)
        for i in range(n):
            inn = x + noise[i] - e
            alpha = -k1 * e
            z2 = nh - alpha
            alpha_dot = -k1 * (nh + K1 * inn)
            u = -e - k2 * z2 + alpha_dot
            x, v = x + h * v, v + h * u
            e, nh = e + h * (nh + K1 * inn), nh + h * (u + K2 * inn)
            avg += h / T * (z2 - avg)
            out[i] = avg
        sds.append(out[int(20 * T / h):].std())
    measured = float(np.sqrt(np.mean(np.square(sds))))
    assert measured == pytest.approx(drive_floor(sigma, rate, K1, K2, k1, k2, T), rel=0.1)


@pytest.mark.parametrize("grid", [((-1.0, 2.0, 5), (-1.0, 1.0, 5), (-1.0, 1.0, 5), 0.6),
                                  ((-2.0, 2.0, 3), (-1.0, 1.0, 4), (-0.5, 0.5, 2), 0.8),
                                  ((0.0, 1.0, 1), (-1.0, 1.0, 3), (-1.0, 1.0, 6), 0.3)])
def test_phi_max_is_the_sup_of_the_activations(grid):
    rbf = RBF.grid(*grid)
    fast = phi_max(rbf)
    sampled = ref.phi_norm_max(rbf.centres, grid[3], 0.05)
    assert sampled <= fast * (1 + 1e-12) and fast <= sampled * (1 + 2e-3)


@SETTINGS
@given(vessel(), st.tuples(*[st.floats(1.0, 200.0)] * 3))
def test_accel_limits_keep_the_networks_force_within_the_limits(model, limits):
    """Every acceleration in the box f_max gives M_hat f within the limits, and the box is tight on
    some row (no smaller than it must be)."""
    f = A(accel_limits(model, limits))
    Mm = ref_plant.M(model)
    assert ref.accel_box_ok(Mm, f, A(limits))
    assert np.any(np.isclose(np.abs(Mm) @ f, A(limits), rtol=1e-9))


# ---------------------------------------------------------------------- a whole tick
@st.composite
def controller_case(draw):
    kind = draw(st.sampled_from(["paper", "dsc"]))
    m11, m22, m33 = draw(st.floats(5, 60)), draw(st.floats(5, 60)), draw(st.floats(1, 20))
    lim = 0.4 * math.sqrt(m22 * m33)
    changes = {
        "model.m11": m11, "model.m22": m22, "model.m33": m33,
        "model.m23": draw(st.floats(-lim, lim)), "model.m32": draw(st.floats(-lim, lim)),
        "model.Xu": draw(st.floats(0, 20)), "model.Yv": draw(st.floats(0, 20)), "model.Nr": draw(st.floats(0, 5)),
        "model.Xuu": draw(st.floats(0, 10)), "model.Yvv": draw(st.floats(0, 10)), "model.Nrr": draw(st.floats(0, 5)),
        "model.Yr": draw(st.floats(-2, 2)), "model.Nv": draw(st.floats(-2, 2)),
        "model.coriolis": draw(st.booleans()),
        "controller.kind": kind,
        "controller.nominal_model": draw(st.booleans()),
        "controller.feedback": draw(st.sampled_from(["measured", "observer"])),
        "controller.substeps": draw(st.integers(1, 3)),
        "controller.adapt": draw(st.booleans()),
        "controller.k1": draw(st.tuples(*[st.floats(0.5, 15)] * 3)),
        "controller.k2": draw(st.tuples(*[st.floats(0.5, 30)] * 3)),
        "controller.C1": draw(st.floats(1, 30)), "controller.C2": draw(st.floats(1, 30)),
        "controller.s1": draw(st.floats(0, 2)), "controller.s2": draw(st.floats(0, 2)),
        "controller.r": draw(st.floats(0.4, 0.9)),
        "controller.filter_r1": draw(st.floats(1, 30)), "controller.filter_r2": draw(st.floats(1, 30)),
        "controller.filter_kappa": draw(st.floats(1, 10)),
        "controller.gamma": draw(st.floats(0.1, 30)), "controller.sigma": draw(st.floats(0, 1)),
        "controller.adaptation": draw(st.sampled_from(["paper", "robust"])),
        "controller.robust": RobustConfig(
            sigma=draw(st.floats(0, 1)), saturation=draw(st.sampled_from(["scale", "freeze", "off"])),
            dead_zone=draw(st.floats(0, 3)), weight_share=draw(st.floats(0.05, 2)),
            projection_eps=draw(st.floats(0.01, 1)), rate_aware=draw(st.booleans()),
            noise=draw(st.sampled_from(["auto", "dead_zone", "leakage"])), drive_dead_zone=draw(st.floats(0, 3)),
            drive_filter_s=draw(st.floats(0.05, 5)), sign_aware=draw(st.booleans())),
        "failsafe.position_noise_m": draw(st.floats(0.01, 1.0)), "failsafe.yaw_noise_deg": draw(st.floats(0.1, 5)),
        "link.stream_rates": StreamRates(GLOBAL_POSITION_INT=draw(st.sampled_from([1.0, 10.0]))),
        "controller.rate_hz": draw(st.sampled_from([20.0, 50.0, 200.0])),
        "observer.K1": draw(st.tuples(*[st.floats(0.5, 10)] * 3)),
        "observer.K2": draw(st.tuples(*[st.floats(0.5, 50)] * 3)),
        "actuation.saturation": draw(st.booleans()),
        "actuation.anti_windup": draw(st.booleans()),
        "actuation.limits": (60.0, 60.0, 15.0),
    }
    cfg = configure(**changes)
    state = {k: A(draw(vec)) * s for k, s in (("eta_hat", 1.0), ("nu_hat", 0.3), ("phi1", 0.3),
                                               ("phi2", 0.3), ("xi1", 0.1), ("xi2", 0.1))}
    eta = A(draw(vec))
    eta_d, eta_d_dot = A(draw(vec)), A(draw(vec)) * 0.2
    theta_seed = draw(st.integers(0, 2**31))
    return cfg, state, eta, eta_d, eta_d_dot, theta_seed


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(controller_case())
def test_one_controller_tick_matches_the_equations(case):
    """PaperController / DSCController compute + advance = the reference tick (same state in)."""
    cfg, state, eta, eta_d, eta_d_dot, theta_seed = case
    from auvftc.service.core.tracking import make_controller

    ctrl: PaperController = make_controller(cfg)
    ref_eta = RefSample(eta_d, eta_d_dot, np.zeros(3))
    ctrl.start(eta, ref_eta)
    theta = np.random.default_rng(theta_seed).normal(0.0, 0.5, ctrl.theta.shape)
    ctrl.observer.eta_hat, ctrl.observer.nu_hat = state["eta_hat"], state["nu_hat"]
    ctrl.filter.phi1, ctrl.filter.phi2 = state["phi1"], state["phi2"]
    if ctrl.compensation:
        ctrl.xi1, ctrl.xi2 = state["xi1"], state["xi2"]
    elif ctrl.anti_windup:  # dsc: xi2 is its anti-windup state, xi1 stays 0
        state["xi1"] = np.zeros(3)
        ctrl.xi2 = state["xi2"]
    else:
        state["xi1"] = state["xi2"] = np.zeros(3)
    c, o, a = cfg.controller, cfg.observer, cfg.actuation
    rb = None
    if ctrl.robust is not None:  # theta drawn around the bound: inside, on the projection's shell, beyond
        theta *= draw_size(theta_seed) * A(ctrl.robust.bounds) / np.linalg.norm(theta, axis=0)
        law = ctrl.robust
        rb = ref.Robust(bars=A(law.bounds), eps=c.robust.projection_eps, sigma=law.sigma,
                        saturation=c.robust.saturation, limits=A(a.limits), rate=A(law.rate), floor_xy=law.floor,
                        gate_floor=law.gate_floor, gate_s=c.robust.drive_filter_s)
    ctrl.theta = theta
    own = c.dsc if ctrl.name == "dsc" else None
    frac = ctrl.name == "paper"
    g = ref.Gains(
        k1=A(own.k1 if own and own.k1 is not None else c.k1) * np.ones(3),
        k2=A(own.k2 if own and own.k2 is not None else c.k2) * np.ones(3),
        C1=A(c.C1) * np.ones(3), C2=A(c.C2) * np.ones(3),
        s1=A(c.s1) * np.ones(3) * frac, s2=A(c.s2) * np.ones(3) * frac, r=c.r,
        r1=A(c.filter_r1) * np.ones(3), r2=A(c.filter_r2) * np.ones(3), kappa=c.filter_kappa,
        K1=A(o.K1) * np.ones(3), K2=A(o.K2) * np.ones(3), gamma=c.gamma, sigma=c.sigma,
        centres=ctrl.rbf.centres, width=o.rbf.width, model=VesselModel.from_config(cfg.model),
        nominal=c.nominal_model, use_estimate=c.feedback == "observer", substeps=c.substeps,
        compensation=ctrl.compensation, adapt=c.adapt, anti_windup=a.saturation and a.anti_windup, robust=rb)
    limits = A(a.limits)

    def saturate(tau):
        return np.clip(tau, -limits, limits) if a.saturation else tau

    ref_state = ref.State(theta=theta.copy(), **{k: v.copy() for k, v in state.items()})
    first, tau_a, after = ref.tick(g, ref_state, eta.copy(), eta_d, eta_d_dot, 1.0 / c.rate_hz, saturate)

    terms = ctrl.compute(eta, ref_eta)
    Mm = ref_plant.M(g.model)
    inner = mag(g.k2 * first.z2, first.x2c_dot, np.full(3, mag(first.z1).sum()), first.f_hat,
                np.abs(theta).T @ first.phi, g.s2 * np.abs(first.nu2) ** g.r) + 1.0
    tau_scale = np.abs(Mm) @ inner * 10
    close(terms.tau_cmd, first.tau, tau_scale)
    for name in ("z1", "z2", "alpha1", "x2c", "x2c_dot"):
        close(getattr(terms, name), getattr(first, name), mag(getattr(first, name)) + 10.0)
    ctrl.advance(1.0 / c.rate_hz, eta, ref_eta, terms, saturate(terms.tau_cmd))
    # the states after a tick: errors are those of tau (x h / M) and of the state terms
    scale = 1.0 + tau_scale.max() / min(Mm.diagonal()) + 100.0
    close(ctrl.observer.eta_hat, after.eta_hat, scale)
    close(ctrl.observer.nu_hat, after.nu_hat, scale)
    close(ctrl.filter.phi1, after.phi1, scale)
    close(ctrl.filter.phi2, after.phi2, scale)
    close(ctrl.xi1, after.xi1, scale)
    close(ctrl.xi2, after.xi2, scale)
    close(ctrl.theta, after.theta, np.abs(after.theta) + scale)


def draw_size(seed: int) -> float:
    return (0.5, 0.97, 1.0, 1.2)[seed % 4]


# ---------------------------------------------------------------------- the plant
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.data())
def test_one_plant_step_is_rk4_of_eq_1(plant_path, data):
    """SimulatedVehicle.step over one plant step = generic RK4 of the matrix form of eq. (1),
    with thrust limits, thruster lag, the sine and random disturbance and a varying current;
    on the compiled plant and on the same source as plain Python (``plant_path``)."""
    d = data.draw
    m22, m33 = d(st.floats(5, 60)), d(st.floats(1, 20))
    lim = 0.4 * math.sqrt(m22 * m33)
    lag = d(st.sampled_from([0.0, 0.05, 0.3]))
    limits = d(st.sampled_from([None, (40.0, 40.0, 10.0)]))
    cfg = configure(**{
        "plant.m11": d(st.floats(5, 60)), "plant.m22": m22, "plant.m33": m33,
        "plant.m23": d(st.floats(-lim, lim)), "plant.m32": d(st.floats(-lim, lim)),
        "plant.Xu": d(st.floats(0, 20)), "plant.Yv": d(st.floats(0, 20)), "plant.Nr": d(st.floats(0, 5)),
        "plant.Xuu": d(st.floats(0, 10)), "plant.Yvv": d(st.floats(0, 10)), "plant.Nrr": d(st.floats(0, 5)),
        "plant.Yr": d(st.floats(-2, 2)), "plant.Nv": d(st.floats(-2, 2)), "plant.coriolis": d(st.booleans()),
        "plant.mass_factor": d(st.floats(0.5, 2.0)), "plant.damping_factor": d(st.floats(0.5, 2.0)),
        "plant.rate_hz": d(st.sampled_from([100.0, 1000.0])),
        "plant.thruster_lag_s": lag, "plant.thrust_limits": limits,
        "disturbance.sine_amplitude": d(st.tuples(*[st.floats(0, 5)] * 3)),
        "disturbance.sine_omega": d(st.floats(0, 3)),
        "disturbance.current_ned": d(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))),
        "disturbance.current_variation": d(st.sampled_from([0.0, 0.1])),
    })
    veh = SimulatedVehicle(cfg)
    x0 = A([d(val), d(val), d(angle), d(st.floats(-2, 2)), d(st.floats(-1, 1)), d(st.floats(-1, 1))])
    n_before = d(st.integers(0, 5))
    veh.step(n_before * veh.h, np.zeros(3)) if n_before else None
    veh.x = x0.copy()
    veh.tau_actual = A(d(vec)) * 10.0
    veh.dist.w = A(d(vec))  # the random force held over the step (its generator is off here)
    tau_cmd = A(d(vec)) * 20.0
    t, tau_prev = veh.t, veh.tau_actual.copy()
    x_ref, ta_ref = ref_plant.vehicle_step(
        veh.params, x0, t, veh.h, tau_cmd, tau_prev, lag, None if limits is None else A(limits),
        A(cfg.disturbance.sine_amplitude), cfg.disturbance.sine_omega, veh.dist.w.copy(), veh.dist.current_ned(t))
    veh.step(veh.h, tau_cmd)
    close(veh.tau_actual, ta_ref, np.abs(tau_prev) + np.abs(tau_cmd) + 1.0)
    accel = np.abs(np.linalg.inv(ref_plant.M(veh.params))) @ (np.abs(ta_ref) + 500.0)
    close(veh.x, x_ref, np.abs(x0) + veh.h * (np.concatenate([np.full(3, 10.0), accel]) + 10.0))
    assert veh.t == t + veh.h or math.isclose(veh.t, t + veh.h, rel_tol=1e-15)
