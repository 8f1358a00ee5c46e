"""The heading hold of a position-only failsafe hold (service/core/hold.py, failsafe.hold_heading):
the law on the nominal model, and the tracking pilot's hold tick that sends it (a yaw moment, surge
and sway neutral), against a neutral hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvftc import config as config_mod
from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.core.controller import nominal_model
from auvftc.service.core.hold import HeadingHold
from auvftc.service.core.tracking import TrackingPilot


def realistic(**changes) -> Config:
    return config_mod.replace(config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml")), **changes)


@pytest.mark.parametrize("preset", ["vehicle_realistic.yaml", "bluerov2.yaml", "cybership2.yaml"])
def test_on_the_nominal_model_the_yaw_acceleration_is_the_pd_s(preset):
    """N linearises the model's yaw row: the model's yaw acceleration under (0, 0, N) is
    r_d_dot - wn^2 e - 2 wn (r - r_d), whatever the velocity (the Munk and damping terms cancelled)."""
    cfg = config_mod.load(config_mod.resolve_path(preset))
    model = nominal_model(cfg)
    hold = HeadingHold(model, 3.0)
    rng = np.random.default_rng(7)
    for _ in range(50):
        u, v, r, psi, psi_d, r_d, r_d_dot = rng.uniform(-1, 1, 7) * (1.0, 0.3, 0.5, 3.0, 3.0, 0.2, 0.05)
        n = hold.moment(psi, (u, v, r), psi_d, r_d, r_d_dot)
        e = math.remainder(psi - psi_d, 2 * math.pi)
        assert model.accel(u, v, r, 0.0, 0.0, n)[2] == pytest.approx(r_d_dot - 9.0 * e - 6.0 * (r - r_d), abs=1e-9)


def test_the_moment_turns_the_heading_back_and_a_neutral_yaw_lets_the_vehicle_turn():
    """The nominal vehicle coasting sideways on (u 0.5, v 0.1 m/s: the Munk moment) from the mission's
    heading, held 2 s with surge and sway neutral: with the hold it stays within a degree; neutral it
    turns by more than 5 deg."""
    model = nominal_model(realistic())
    hold = HeadingHold(model, 3.0)

    def drift(held: bool) -> float:
        psi, nu, dt, worst = 0.0, (0.5, 0.1, 0.0), 0.001, 0.0
        for _ in range(2000):
            n = hold.moment(psi, nu, 0.0, 0.0, 0.0) if held else 0.0
            a = model.accel(*nu, 0.0, 0.0, n)
            nu = tuple(x + dt * y for x, y in zip(nu, a))
            psi += dt * nu[2]
            worst = max(worst, abs(psi))
        return math.degrees(worst)

    assert drift(True) < 1.0 and drift(False) > 5.0


def started(cfg: Config) -> TrackingPilot:
    pilot = TrackingPilot(cfg, stick=True)
    for k in range(25):
        pilot.tick(k * 0.02, (0.0, 0.0, 0.0))
    return pilot


def test_a_heading_hold_tick_sends_a_yaw_moment_alone_and_the_observer_follows_the_yaw():
    cfg = replace(realistic(), **{"trajectory.kind": "hold"})  # the mission's heading: 0
    pilot = started(cfg)
    for k in range(50):  # the vehicle 0.2 rad off the mission's heading; the position lost
        out = pilot.tick(0.5 + k * 0.02, (0.0, 0.0, 0.2), hold=True, measured=False, heading=True)
        assert out.hold and out.finite and out.stick[0] == out.stick[1] == 0 and out.stick[2] < 0
        assert out.tau[0] == out.tau[1] == 0 and out.tau[2] < 0
    assert out.eta_hat[2] == pytest.approx(0.2, abs=0.01)  # corrected by the yaw alone
    neutral = pilot.tick(1.5, (0.0, 0.0, 0.2), hold=True, measured=False)  # (the failsafe's call)
    assert not np.any(neutral.stick) and not np.any(neutral.tau)


def test_a_4_dof_heading_hold_leaves_the_heave_stick_neutral():
    cfg = replace(config_mod.load(config_mod.resolve_path("scenarios/depth_step.yaml")),
                  **{"failsafe.hold_heading": True})
    pilot = TrackingPilot(cfg, stick=True)
    for k in range(25):
        pilot.tick(k * 0.02, (0.0, 0.0, 0.0, 2.0))
    out = pilot.tick(0.5, (0.0, 0.0, 0.3, 2.0), hold=True, measured=False, heading=True)
    assert len(out.stick) == 4 and out.stick[0] == out.stick[1] == 0 and out.stick[2] < 0 and out.stick[3] == 500


# ---------------------------------------------------------------------- a hold in a current
@pytest.mark.parametrize("kind", ["paper", "pid"])
def test_a_neutral_hold_dead_reckons_the_vehicle_drifting_with_the_current(kind):
    """A neutral vehicle at rest over the ground in a 0.2 m/s current (north, the estimate has it):
    dead-reckoned through the water (``controller.current.hold_drift``) it speeds up to the
    water's velocity, as the real one does; over the ground (the paper's model) it stays at rest."""
    speeds = {}
    for drift in (True, False):
        cfg = replace(realistic(), **{"controller.kind": kind, "controller.current.hold_drift": drift})
        pilot = TrackingPilot(cfg)
        pilot.start(0.0, np.array((0.0, 0.0, 0.5)))  # heading 0.5 rad: the current is on the quarter
        ctrl = pilot.ctrl
        ctrl.current.v = (0.2, 0.0)
        for _ in range(1500):  # 30 s, no position: dead reckoning
            ctrl.observe(0.02, (None, None, 0.5))
        u, v, _ = ctrl.observer.nh
        speeds[drift] = (math.cos(0.5) * u - math.sin(0.5) * v, math.sin(0.5) * u + math.cos(0.5) * v)
    assert speeds[True] == pytest.approx((0.2, 0.0), abs=0.005)
    assert math.hypot(*speeds[False]) < 1e-9


def test_a_position_dropout_hold_in_a_current_dead_reckons_closer_to_the_truth():
    """The service's pose path (tests/pose_mission.py) in vehicle_realistic's 0.2 m/s current: the
    position lost for 10 s with the yaw alive (coasting, then the heading hold past coast_s). At the
    end the observer's pose is off the plant's true one by the drift the hold did not reckon with:
    through the water well under half of it over the ground (measured, sensors.seed 1-3: 0.34-0.46 m
    against 0.91-1.05 m)."""
    from pose_mission import Fault, fly, mission_config

    drop = Fault(20.0, 30.0, dropout=True, streams=("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"))
    end = {}
    for drift in (True, False):
        res = fly(mission_config(**{"controller.current.hold_drift": drift}), 30.0, faults=(drop,), dated=True)
        during = res.window(20.0, 30.0)
        assert sum(s == "hold" for s, d in zip(res.state, during) if d) > 300  # held for 6 s and more
        end[drift] = float(np.hypot(*res.est_err[during][-1, :2]))
    assert end[False] > 0.7 and end[True] < 0.6 * end[False], end
