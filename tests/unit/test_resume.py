"""The resume after a pose dropout: bounded heading swing (issue: < 10 deg after a 5 s position
dropout with the heartbeat alive), for every controller, through the service's own pose path
(tests/pose_mission: decoder, loop, failsafe) and offline (``auvftc simulate``, which treats a
stale pose as the service does). Deterministic: no sockets, no wall clock."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pose_mission import Fault, fly, mission_config

from auvftc import config as config_mod
from auvftc.missions import offline
from auvftc.schema import Config, SensorFault
from auvftc.service.core.tracking import KINDS, TrackingPilot
from auvftc.sim_bridge.vehicle import SimulatedVehicle
from auvftc.tools.robustness.fault_effect import effects

T0 = 40.0
POSITION = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")
# The swing bounds below were measured with the paper's adaptive law (32), at one phase of the circle
# (T0). The heading a neutral hold leaves depends on that phase for every law (paper: 2-23 deg over
# T0 = 30..70 s, the robust law 2-20 deg): the Munk moment of the vehicle's own motion turns it. The
# presets' hold keeps the heading instead (failsafe.hold_heading, on in vehicle_realistic.yaml):
# test_the_hold_keeps_the_heading_at_every_phase_of_the_circle.
PAPER_LAW = {"controller.adaptation": "paper", "controller.start_ramp": False}


@pytest.mark.parametrize("kind", KINDS)
def test_a_5_s_position_dropout_swings_the_heading_less_than_10_deg(kind):
    """Coast on the prediction (the yaw, still arriving, corrects the observer), hold for the rest
    of the 5 s, then rejoin: the true heading stays within 10 deg of the mission's."""
    res = fly(mission_config(**{"controller.kind": kind, **PAPER_LAW}), T0 + 20,
              (Fault(T0, T0 + 5.0, dropout=True, streams=POSITION),))
    held = np.array([s != "tracking" for s in res.state])
    assert held[res.window(T0, T0 + 5.1)].any() and not held[res.window(T0 + 5.1, T0 + 20)].any()
    assert res.coast[res.window(T0, T0 + 3.0)].mean() > 0.8
    heading = np.degrees(np.abs(res.e_true[:, 2]))
    assert heading[res.window(T0 - 10, T0)].max() < 4.0
    assert heading[res.window(T0, T0 + 20)].max() < 10.0
    assert res.pos_err()[res.t >= T0 + 18].max() < 0.2  # back on the mission


def test_the_hold_keeps_the_heading_at_every_phase_of_the_circle():
    """The presets' law (robust) and hold (failsafe.hold_heading): a 5 s position dropout at five
    phases of the circle, each held for its last 1.5 s with a yaw moment alone (surge and sway
    neutral): the true heading stays within 5 deg of the mission's (measured: 1.4-2.7 deg over
    T0 = 30..70 s); the same dropout at T0 = 40 s under a neutral hold swings it by 20 deg."""
    def swing(t0: float, **changes) -> float:
        res = fly(mission_config(**changes), t0 + 20, (Fault(t0, t0 + 5.0, dropout=True, streams=POSITION),))
        held = np.array([s == "hold" for s in res.state])
        assert held[res.window(t0, t0 + 5.1)].any()
        return float(np.degrees(np.abs(res.e_true[res.window(t0, t0 + 20), 2])).max())

    assert mission_config().failsafe.hold_heading and mission_config().controller.adaptation == "robust"
    assert max(swing(t0) for t0 in (30.0, 40.0, 50.0, 60.0, 70.0)) < 5.0
    assert swing(40.0, **{"failsafe.hold_heading": False}) > 15.0


def test_the_resume_rejoins_instead_of_attacking_the_error_at_full_saturation():
    """The same dropout with the rejoin off (rejoin limits 0) after a neutral hold: the error the
    hold left is attacked at once and the heading swings by tens of degrees; the rejoin is what
    bounds it."""
    cfg = mission_config(**{"failsafe.rejoin_speed_mps": 0.0, "failsafe.rejoin_rate_dps": 0.0,
                            "failsafe.hold_heading": False})
    res = fly(cfg, T0 + 20, (Fault(T0, T0 + 5.0, dropout=True, streams=POSITION),))
    assert np.degrees(np.abs(res.e_true[res.window(T0 + 5, T0 + 20), 2])).max() > 15.0


def test_a_total_pose_dropout_holds_and_the_resume_adds_little_to_the_hold():
    """No pose at all (the heartbeat alive): neutral after the pose timeout (the vehicle drifts and
    turns on its own); the resume then does not swing the heading beyond where the hold left it."""
    res = fly(mission_config(), T0 + 20, (Fault(T0, T0 + 5.0, dropout=True),))
    heading = np.degrees(np.abs(res.e_true[:, 2]))
    at_resume = heading[res.window(T0 + 5.0, T0 + 5.1)].max()
    assert heading[res.window(T0 + 5.1, T0 + 20)].max() < at_resume + 2.0


def test_rejoin_starts_at_the_vehicle_and_ends_on_the_mission():
    """After a hold the tracked reference starts at the resumed pose (z1 = 0: no saturated
    attack), its extra speed within failsafe.rejoin_speed_mps (or what a ramp of rejoin_max_s
    needs), and joins the mission's within RAMP_PEAK x offset / limit (at most rejoin_max_s);
    the record (eta_d, e) is the mission's throughout."""
    cfg = Config()
    ap, vehicle = TrackingPilot(cfg), SimulatedVehicle(cfg)
    dt = ap.dt
    for k in range(500):
        vehicle.step(dt, ap.tick(k * dt, vehicle.eta).tau)
    for k in range(500, 700):  # 4 s neutral: the vehicle drifts off the reference
        vehicle.step(dt, ap.tick(k * dt, vehicle.eta, hold=True).tau)
    t = 700 * dt
    out = ap.tick(t, vehicle.eta)
    mission = ap._reference(t, rejoin=False)
    assert np.hypot(*out.e[:2]) > 0.3  # the mission error, recorded
    assert out.eta_d.tolist() == pytest.approx(mission.eta.tolist())
    assert np.abs(out.z1).max() < 1e-9  # the controller's own error: none at the resume
    t0, duration, off = ap._rejoin
    assert duration[0] == pytest.approx(min(1.875 * np.hypot(*off[:2]) / cfg.failsafe.rejoin_speed_mps,
                                            cfg.failsafe.rejoin_max_s))
    extra = [np.hypot(*(ap._reference(t + s)).eta_dot[:2] - ap._reference(t + s, rejoin=False).eta_dot[:2])
             for s in np.linspace(0, duration[0], 50)]
    # within rejoin_speed_mps, or faster as far as the ramp must to last rejoin_max_s at most
    limit = max(cfg.failsafe.rejoin_speed_mps, 1.875 * np.hypot(*off[:2]) / cfg.failsafe.rejoin_max_s)
    assert max(extra) <= limit * (1 + 1e-9)
    k_end = 700 + int(np.ceil(duration.max() / dt)) + 1
    for k in range(701, k_end + 1):
        vehicle.step(dt, ap.tick(k * dt, vehicle.eta).tau)
    assert ap._rejoin is None


def test_a_far_resume_rejoins_within_rejoin_max_s_without_overshooting():
    """Every pose stream lost for 10 s (the heartbeat alive): the vehicle resumes ~5 m off; the
    ramp, sped up to last failsafe.rejoin_max_s (8 s), brings it back without a saturated attack:
    on the mission 2 s after the ramp, the heading swing a third of going straight for it."""
    def fly_far(**changes):
        res = fly(mission_config(**PAPER_LAW, **changes), T0 + 30, (Fault(T0, T0 + 10.0, dropout=True),))
        err, after = res.pos_err(), res.window(T0 + 10.5, T0 + 30)
        return err, res, after

    err, res, after = fly_far()
    assert err[res.window(T0 + 10.0, T0 + 10.6)].max() > 4.0  # far off at the resume
    assert err[res.window(T0 + 20.0, T0 + 30)].max() < 0.15
    swing = np.degrees(np.abs(res.e_true[after, 2])).max()
    _, res0, after0 = fly_far(**{"failsafe.rejoin_max_m": 0.3})  # straight for the mission
    assert np.degrees(np.abs(res0.e_true[after0, 2])).max() > 2.5 * swing


def test_a_saturated_resume_far_off_and_turned_away_settles_on_the_mission():
    """A 10 s silent link after which the vehicle turns up 8.5 m further off and turned 80 deg (as
    a SIGSTOPped plant catches up on its last command): the rejoin is saturated for seconds. With
    no NN adaptation during the ramp the vehicle is back in its nominal band 15 s after the resume;
    learning that transient wound theta up (|theta| 0.2 -> 16) and biased the observer's velocity
    for tens of seconds (the same run then had 1.6 m RMS over 15-30 s after the resume)."""
    moved = (8.5, 0.0, np.radians(80.0))
    res = fly(mission_config(), T0 + 40, (Fault(T0 - 10.0, T0, dropout=True, moved=moved),), dated=True)
    err = res.pos_err()
    assert err[res.window(T0 + 0.5, T0 + 1.0)].min() > 10.0  # far off at the resume
    assert np.sqrt(np.mean(err[res.window(T0 + 15, T0 + 30)] ** 2)) < 0.2
    assert np.degrees(np.abs(res.e_true[res.window(T0 + 15, T0 + 40), 2])).max() < 5.0


def test_a_vehicle_resuming_far_off_goes_straight_for_the_mission():
    """Beyond failsafe.rejoin_max_m no rejoin ramp: the controller attacks the mission's error."""
    cfg = config_mod.replace(Config(), **{"failsafe.rejoin_max_m": 0.3})
    ap, vehicle = TrackingPilot(cfg), SimulatedVehicle(cfg)
    dt = ap.dt
    for k in range(500):
        vehicle.step(dt, ap.tick(k * dt, vehicle.eta).tau)
    for k in range(500, 700):  # 4 s neutral: the vehicle drifts > 0.3 m off the reference
        vehicle.step(dt, ap.tick(k * dt, vehicle.eta, hold=True).tau)
    out = ap.tick(700 * dt, vehicle.eta)
    assert np.hypot(*out.e[:2]) > 0.3 and ap._rejoin is None
    assert np.abs(out.z1 - out.e).max() < 1e-9  # the controller's error is the mission's


@pytest.mark.parametrize("kind", KINDS)
def test_offline_simulate_bounds_the_swing_of_the_scenario_dropout(kind):
    """pose_faults.yaml's 5 s position dropout alone, moved to 40 s: auvftc simulate (which coasts
    and holds like the service) against the same run without it, the true heading < 10 deg apart."""
    cfg = config_mod.load(config_mod.resolve_path("scenarios/pose_faults.yaml"))
    (drop,) = [f for f in cfg.sensors.faults if f.kind == "dropout"]
    assert drop.stream == "position" and drop.duration_s == 5.0
    fault = dataclasses.replace(drop, start_s=T0)
    cfg = config_mod.replace(cfg, **{"controller.kind": kind, "simulation.duration_s": T0 + 20,
                                     "sensors.faults": (fault,), **PAPER_LAW})
    (row,) = effects(cfg)
    assert row["max_true_heading_deg"] < 10.0 and row["after_max_true_heading_deg"] < 10.0


def test_offline_simulate_holds_on_a_total_pose_dropout_as_the_service_does():
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml")), **{
        "simulation.duration_s": 20.0,
        "sensors.faults": (SensorFault(kind="dropout", stream="pose", start_s=10.0, duration_s=2.0),)})
    res = offline.run(cfg)
    events = res.metrics["failsafe_events"]["events"]
    assert [(e["from"], e["to"], e["reason"]) for e in events[1:]] == [
        ("tracking", "hold", "pose_stale"), ("hold", "tracking", "clear")]
    assert events[1]["t_s"] == pytest.approx(10.0 + cfg.failsafe.pose_timeout_s, abs=0.05)
    assert events[2]["t_s"] == pytest.approx(12.0, abs=0.05)
    held = (res.t > events[1]["t_s"]) & (res.t < events[2]["t_s"])
    assert not res.tau[held].any()
