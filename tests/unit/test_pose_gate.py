"""The pose gate (innovation gating + relocation rule), coasting and the resume after a hold.

Decoder cases feed MAVLink messages straight into ``PoseDecoder``; the pilot cases tick an
offline ``TrackingPilot``; the mission cases fly vehicle_realistic through the service's own pose
path (``tests/pose_mission.py``: plant + sensor frames + decoder + ControlLoop, ManualClock).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pose_mission import Fault, fly, mission_config
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.core.frames import ned_to_geodetic
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.pose import PoseDecoder
from auvftc.sim_bridge.vehicle import SimulatedVehicle

LAT0, LON0 = 47.3769, 8.5417
MS = 1_000_000


def lpn(ms: int, x: float, y: float):
    return mavlink.MAVLink_local_position_ned_message(ms, x, y, 0.0, 0.0, 0.0, 0.0)


def att(ms: int, yaw: float, rate: float = 0.0):
    return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, rate)


def gpi(ms: int, north: float, east: float):
    lat, lon = ned_to_geodetic(north, east, LAT0, LON0)
    return mavlink.MAVLink_global_position_int_message(ms, round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, 9000)


def local_decoder(**changes) -> PoseDecoder:
    return PoseDecoder(replace(Config(), **{"link.position_source": "local", "failsafe.position_noise_m": 0.05,
                                            **changes}))


class Feed:
    """A vehicle at 0.5 m/s north, fixes at 10 Hz, ATTITUDE (yaw 0) with each; service time =
    vehicle time."""

    def __init__(self, dec: PoseDecoder):
        self.dec = dec
        self.ms = 0

    def fix(self, dx: float = 0.0, dy: float = 0.0, dt_ms: int = 100):
        self.ms += dt_ms
        self.dec.on_message(att(self.ms, 0.0), self.ms * MS)
        return self.dec.on_message(lpn(self.ms, 0.5 * self.ms / 1000 + dx, dy), self.ms * MS)

    @classmethod
    def tracking(cls, dec: PoseDecoder) -> Feed:
        """A feed whose first 2 s of fixes the decoder has taken (its track is established)."""
        f = cls(dec)
        for _ in range(20):
            f.fix()
        return f


def test_fixes_ms_apart_at_start_up_are_noise_not_speed():
    """The fault matrix's start-up `speed` reject: the plant restarts a stream when the service sets
    its rate, so two fixes arrive 9 ms apart, each with its own noise (0.07 m here: 8 m/s by
    distance over time). Judged beyond the fixes' noise they are fine."""
    d = PoseDecoder(replace(Config(), **{"link.origin_lat_deg": LAT0, "link.origin_lon_deg": LON0}))
    d.on_message(att(600, 0.0), 600 * MS)
    assert d.on_message(gpi(617, 0.0, 0.0), 617 * MS) is not None
    assert d.on_message(gpi(626, 0.05, -0.05), 626 * MS) is not None
    assert d.rejects == {}


def test_single_outlier_is_rejected_and_never_adopted():
    d = local_decoder()
    f = Feed(d)
    for _ in range(20):
        assert f.fix() is not None
    assert f.fix(dx=8.0) is None  # an 8 m outlier
    assert d.rejects["jump"] == 1 and d.gating is not None
    assert any(n.kind == "pose_gated" and "rejected, coasting" in n.text for n in d.notes)
    # then a silence longer than the pose timeout: the outlier is not adopted when it ends
    p = f.fix(dt_ms=2000)
    assert p is not None and p.x == pytest.approx(0.5 * f.ms / 1000) and p.epoch == 0
    assert d.gating is None and d.relocations == 0
    assert any(n.kind == "pose_gate_clear" for n in d.notes)


def test_a_burst_of_outliers_that_disagree_is_never_accepted():
    d = local_decoder()
    f = Feed.tracking(d)
    rng = np.random.default_rng(3)
    for _ in range(40):  # 4 s of garbage, 2-6 m off in random directions
        a, r = rng.uniform(0, 2 * math.pi), rng.uniform(2.0, 6.0)
        assert f.fix(r * math.cos(a), r * math.sin(a)) is None
    assert d.relocations == 0 and d.latest.x == pytest.approx(0.5 * 2.0)
    assert sum(d.rejects[k] for k in ("jump", "speed", "innovation")) == 40
    assert f.fix() is not None  # the vehicle where the prediction says: accepted at once


def test_consistent_fixes_at_a_new_place_are_a_relocation_after_the_rule():
    d = local_decoder(**{"failsafe.relocation_s": 1.0, "failsafe.relocation_samples": 5})
    f = Feed.tracking(d)
    t_first = f.ms + 100
    accepted = [f.fix(dx=3.0) for _ in range(15)]
    k = next(i for i, p in enumerate(accepted) if p is not None)
    assert k == 10 and f.ms - 400 == t_first + 1000  # 11 agreeing fixes over 1.0 s: accepted on the last
    p = accepted[k]
    assert p.epoch == 1 and d.relocations == 1
    assert p.jump == pytest.approx((3.0, 0.0, 0.0), abs=0.05)  # off the prediction, not off the old fix
    assert all(q is not None and q.epoch == 1 for q in accepted[k + 1:])  # the new place is the track now
    assert any(n.kind == "relocation" and "position +3.00" in n.text for n in d.notes)


def test_fixes_that_agree_after_a_silence_are_reacquired_without_a_relocation_step():
    # thrusters too weak to reach the new place (1 N: 0.04 m/s^2): the gap allows max_accel_mps2's growth alone
    d = local_decoder(**{"actuation.limits": (1.0, 1.0, 1.0)})
    f = Feed.tracking(d)
    f.ms += 3000  # 3 s without a fix; then the vehicle is 4 m east of where the tracker predicts
    out = [f.fix(dy=4.0) for _ in range(12)]
    assert out[0] is None and d.rejects["innovation"] >= 1
    p = next(q for q in out if q is not None)
    assert p.epoch == 0 and p.jump == (0.0, 0.0, 0.0) and d.relocations == 0  # no frame step
    assert p.y == pytest.approx(4.0) and any(n.kind == "pose_reacquired" for n in d.notes)


def test_the_first_fix_after_lost_ones_is_judged_on_what_the_thrusters_can_do():
    """loss50's false rejects (measured: a fix 0.33 m off after 0.3 s without one, a gate of 0.32 m;
    coasting on a wrong prediction followed, then a relocation by the tracker's own error): fixes
    lost on the link say nothing about where the vehicle went, so the first one after the gap is
    judged on the thrust's acceleration (60 N / 25.8 kg here: a dt^2/2 x 2.33 m/s^2 term), a jump between
    two fixes in a row still on the noise; once a fix was rejected the growth is max_accel_mps2's again."""
    d = local_decoder()
    f = Feed.tracking(d)
    assert f.fix(dy=0.33, dt_ms=300) is not None and d.rejects == {}  # 0.3 s of lost fixes, then 0.33 m off
    assert d.pos_gate.allowance(0.3, reach=True) == pytest.approx(0.283 + 0.1 * 0.3 + 60 / 25.8 * 0.045, abs=1e-3)
    f = Feed.tracking(local_decoder())
    assert f.fix(dy=0.33) is None  # 0.33 m off the fix 0.1 s before: beyond noise and thrust (0.305 m)
    g = f.dec.pos_gate
    assert g.rejected_since is not None and g.allowance(2.0, reach=True) == pytest.approx(g.allowance(2.0))
    assert f.fix(dy=0.6, dt_ms=1000) is None  # (a gap after a reject: the configured growth, 0.1 m/s^2)


def test_yaw_jump_rejected_2pi_wrapped_and_persistent_offset_relocated():
    """The constant-rate yaw gate (failsafe.gate_yaw, without the gyro's)."""
    d = local_decoder(**{"failsafe.relocation_s": 0.5, "failsafe.gate_yaw": True, "failsafe.yaw_gyro": False})
    for k in range(20):
        d.on_message(att(k * 50, 0.2), k * 50 * MS)
    d.on_message(lpn(1000, 0.0, 0.0), 1000 * MS)
    d.on_message(att(1000, 0.2 + 2 * math.pi), 1000 * MS)  # a 2 pi jump: the same heading
    assert d.latest.psi == pytest.approx(0.2) and "yaw_innovation" not in d.rejects
    d.on_message(att(1050, 1.2), 1050 * MS)  # 1 rad off: rejected, the yaw kept
    assert d.rejects["yaw_innovation"] == 1 and d.latest.psi == pytest.approx(0.2)
    assert d.gating is not None
    assert d.on_message(lpn(1100, 0.0, 0.0), 1100 * MS).psi == pytest.approx(0.2)  # fixes keep the good yaw
    for k in range(2, 14):  # the offset persists: 0.6 s later it is a relocation
        d.on_message(att(1000 + 50 * k, 1.2), (1000 + 50 * k) * MS)
    assert d.relocations == 1 and d.latest.psi == pytest.approx(1.2) and d.latest.jump[2] == pytest.approx(1.0)
    assert d.gating is None


def _turning(d: PoseDecoder, ms0: int, ms1: int, yaw0: float, rate, offset=lambda ms: 0.0) -> float:
    """ATTITUDE at 50 Hz from ms0 to ms1 of a vehicle turning at rate(ms) [rad/s] from yaw0, the
    reported yaw + offset(ms), a fix with each; returns the true yaw at ms1."""
    yaw = yaw0
    for ms in range(ms0, ms1, 20):
        yaw += rate(ms) * 0.020  # (the rate held over each 20 ms: the trapezoid is exact at the ends)
        d.on_message(att(ms, math.remainder(yaw + offset(ms), math.tau), rate(ms + 1)), ms * MS)
        d.on_message(lpn(ms, 0.0, 0.0), ms * MS)
    return yaw


def test_gyro_gate_follows_any_turn_the_gyro_sees_and_keeps_a_compass_step_out():
    d = local_decoder()
    # a turn the constant-rate gate's 60 deg/s^2 could not follow: 0 -> 2 rad/s in 0.1 s and back
    yaw = _turning(d, 0, 3000, 0.0, lambda ms: 2.0 if 1000 <= ms < 2000 else 0.0)
    assert "yaw_innovation" not in d.rejects and d.latest.psi == pytest.approx(math.remainder(yaw, math.tau))
    # a 30 deg step of the reported yaw for 5 s, the gyro saying the vehicle turns steadily at 0.1 rad/s
    yaw = _turning(d, 3000, 8000, yaw, lambda ms: 0.1, lambda ms: math.radians(30))
    assert d.rejects["yaw_innovation"] == 250 and d.relocations == 0
    assert abs(math.remainder(d.latest.psi - yaw, math.tau)) < math.radians(1)  # the heading on the gyro
    assert any(n.kind == "pose_gated" and "goes on on the gyro" in n.text for n in d.notes)
    _turning(d, 8000, 8100, yaw, lambda ms: 0.1)  # the step ends: taken at once
    assert d.rejects["yaw_innovation"] == 250 and any(n.kind == "pose_gate_clear" for n in d.notes)


def test_gyro_gate_takes_a_step_that_persists_as_a_relocation_and_loses_a_heading_it_cannot_place():
    d = local_decoder(**{"failsafe.yaw_relocation_s": 2.0})
    _turning(d, 0, 1000, 0.0, lambda ms: 0.0)
    _turning(d, 1000, 3100, 0.0, lambda ms: 0.0, lambda ms: 0.5)  # a new heading (an EKF yaw reset)
    assert d.relocations == 1 and d.latest.jump[2] == pytest.approx(0.5) and d.latest.psi == pytest.approx(0.5)
    _turning(d, 3100, 4000, 0.0, lambda ms: 0.0, lambda ms: 0.5)
    assert d.relocations == 1 and d.latest.psi == pytest.approx(0.5)
    # yaws that jump about without agreeing: on the gyro for yaw_relocation_s, then no yaw at all
    rejected = d.rejects["yaw_innovation"]
    _turning(d, 4000, 6000, 0.0, lambda ms: 0.0, lambda ms: 0.5 + (1.0 if ms // 20 % 2 else -1.0))
    assert d.rejects["yaw_innovation"] - rejected == 100 and d.latest.psi == pytest.approx(0.5)
    _turning(d, 6000, 6500, 0.0, lambda ms: 0.0, lambda ms: 0.5 + (1.0 if ms // 20 % 2 else -1.0))
    assert d.rejects["no_yaw"] >= 20 and d.latest.boot_ms < 6020  # the pose goes stale: the failsafe holds
    _turning(d, 6500, 6600, 0.0, lambda ms: 0.0, lambda ms: 0.5)  # the heading back where the gyro has it
    assert d.latest.boot_ms == 6580 and d.latest.psi == pytest.approx(0.5)


def test_gyro_gate_without_a_rate_takes_the_yaw_as_it_comes():
    d = local_decoder()
    for ms in range(0, 1000, 20):
        d.on_message(att(ms, 0.0, math.nan), ms * MS)
    d.on_message(att(1000, 1.0, math.nan), 1000 * MS)
    d.on_message(lpn(1000, 0.0, 0.0), 1000 * MS)
    assert "yaw_innovation" not in d.rejects and d.latest.psi == pytest.approx(1.0)


def test_mission_30_deg_yaw_step_for_5_s_leaves_the_true_heading_where_it_was():
    """The fault matrix's yaw_jump30 offline: the heading loop never sees the step (34.5 deg of
    true heading excursion with the gyro gate off)."""
    def excursion(**changes) -> float:
        r = fly(mission_config(**changes), 60.0, (Fault(40.0, 45.0, yaw=math.radians(30)),), dated=True)
        psi = np.degrees(np.abs(r.e_true[:, 2]))
        return float(psi[r.window(40, 60)].max() - psi[r.window(30, 40)].max())

    assert excursion() < 2.0
    assert excursion(**{"failsafe.yaw_gyro": False}) > 25.0


# ---------------------------------------------------------------------- the tracking pilot
def _pilot() -> TrackingPilot:
    return TrackingPilot(replace(Config(), **{"trajectory.kind": "hold"}))


def test_hold_propagates_the_observer_and_the_resume_keeps_nu_hat():
    """The observer dead-reckons through a hold (neutral wrench, no measurement); the resume starts
    from that nu_hat (not 0) with eta_hat on the new measurement. Closed loop on the plant model,
    no noise (the paper's circle)."""
    cfg = Config()
    ap, vehicle = TrackingPilot(cfg), SimulatedVehicle(cfg)
    dt = ap.dt
    for k in range(1000):  # 20 s tracking
        out = ap.tick(k * dt, vehicle.eta)
        vehicle.step(dt, out.tau)
    nu0, eh0 = ap.ctrl.observer.nu_hat, ap.ctrl.observer.eta_hat
    assert np.linalg.norm(nu0 - vehicle.nu) < 0.05 and np.linalg.norm(vehicle.nu[:2]) > 0.5
    stale = vehicle.eta
    for k in range(1000, 1050):  # 1 s hold, the pose stale
        out = ap.tick(k * dt, stale, hold=True, measured=False)
        assert out.hold and not out.tau.any()
        vehicle.step(dt, out.tau)
    nu1, eh1 = ap.ctrl.observer.nu_hat, ap.ctrl.observer.eta_hat
    assert not np.array_equal(nu1, nu0)  # (6) ran with tau = 0
    assert np.linalg.norm(eh1[:2] - vehicle.eta[:2]) < 0.2  # dead reckoning, not the frozen pose
    assert np.linalg.norm(eh1[:2] - eh0[:2]) > 0.3  # it moved on (the frozen pose: 0)
    out = ap.tick(1050 * dt, vehicle.eta)
    assert not out.hold
    assert out.eta_hat.tolist() == pytest.approx(vehicle.eta.tolist())  # re-anchored on the measurement
    assert out.nu_hat.tolist() == pytest.approx(nu1.tolist())  # the propagated nu_hat, not 0
    assert np.linalg.norm(nu1 - vehicle.nu) < 0.5 * np.linalg.norm(vehicle.nu)  # nu_hat = 0: 1.0


def test_relocate_moves_observer_and_reference_without_a_transient():
    ap = _pilot()
    for k in range(200):
        ap.tick(k * ap.dt, np.array([0.0, 0.0, 0.0]))
    before = ap.tick(200 * ap.dt, np.array([0.0, 0.0, 0.0]))
    ap.relocate(np.array([8.0, -2.0, 0.0]), shift=True)
    after = ap.tick(201 * ap.dt, np.array([8.0, -2.0, 0.0]))
    assert after.eta_d[:2].tolist() == pytest.approx([8.0, -2.0])
    assert after.e.tolist() == pytest.approx(before.e.tolist(), abs=1e-3)
    assert np.abs(after.tau - before.tau).max() < 0.5
    absolute = _pilot()
    absolute.tick(0.0, np.zeros(3))
    absolute.relocate(np.array([8.0, 0.0, 0.0]), shift=False)
    assert absolute.tick(absolute.dt, np.array([8.0, 0.0, 0.0])).e[0] == pytest.approx(8.0)  # frame kept


def test_coast_controls_on_the_prediction():
    ap = _pilot()
    for k in range(100):
        ap.tick(k * ap.dt, np.zeros(3))
    out = ap.tick(100 * ap.dt, np.array([8.0, 0.0, 0.0]), coast=True)
    assert out.eta.tolist() == pytest.approx(ap.ctrl.observer.eta_hat.tolist(), abs=1e-3)  # the fix unused
    assert abs(out.tau[0]) < 1.0


# ---------------------------------------------------------------------- missions
T0 = 40.0


def test_mission_8m_jump_moves_the_vehicle_less_than_half_a_metre():
    cfg = mission_config()
    res = fly(cfg, T0 + 20, (Fault(T0, T0 + 5, jump=(8.0, 0.0)),))
    pre, after = res.window(T0 - 10, T0), res.window(T0, T0 + 20)
    assert res.pos_err()[pre].max() < 0.15
    assert res.pos_err()[after].max() < 0.5  # the true vehicle, against the original reference
    assert res.relocations == 2  # onto the jumped fixes after relocation_s, and back
    assert res.pos_err()[res.t >= T0 + 15].max() < 0.15  # back in the frame it left: no offset left over
    assert set(res.state) == {"tracking"} and res.coast.sum() > 0
    assert res.rejects.get("jump", 0) >= 20


def test_mission_8m_jump_is_not_learnt_as_a_current():
    """The relocations of an 8 m jump leave the earth-frame current estimate (controller.current, on in
    vehicle_realistic) near where the same mission without the jump has it: the estimate's own
    observer re-anchors with the controller's. Left in the old frame, its innovation was the jump,
    learnt as a phantom current (0.54 m/s off here; it moved the vehicle 0.64 m in the fault matrix's
    pos_jump8). What is left (0.076 m/s, deterministic) is the rejoin's transient, which the estimate
    learns from as from any other."""
    estimates = []
    for faults in ((), (Fault(T0, T0 + 5, jump=(8.0, 0.0)),)):
        loops: list = []
        fly(mission_config(), T0 + 20, faults, loop_out=loops)
        estimates.append(np.array(loops[0].pilot.ctrl.current.v))
    assert np.linalg.norm(estimates[0]) > 0.05  # the scenario's current is being estimated
    assert np.linalg.norm(estimates[1] - estimates[0]) < 0.1, estimates


def test_mission_single_outlier_and_burst_never_reach_the_thrusters():
    cfg = mission_config()
    faults = (Fault(T0, T0 + 0.1, jump=(8.0, 0.0)), Fault(T0 + 5, T0 + 5.05, jump=(0.0, 3.0)),
              Fault(T0 + 5.2, T0 + 5.25, jump=(-3.0, 0.0)))
    res = fly(cfg, T0 + 15, faults)
    assert res.relocations == 0
    assert res.pos_err()[res.window(T0, T0 + 15)].max() < 0.2


def test_mission_position_dropout_with_the_yaw_alive_coasts_instead_of_holding():
    cfg = mission_config()
    res = fly(cfg, T0 + 15, (Fault(T0, T0 + 2.0, dropout=True, streams=("GLOBAL_POSITION_INT",)),))
    w = res.window(T0, T0 + 15)
    assert set(res.state) == {"tracking"}  # 2 s < pose timeout + coast_s: no neutral
    assert res.coast[res.window(T0, T0 + 2.0)].mean() > 0.8  # coasting from the first late fix on
    assert res.pos_err()[w].max() < 0.5
    assert np.degrees(np.abs(res.e_true[w, 2])).max() < 10.0


@pytest.mark.parametrize("seed", [105, 122, 164])
def test_mission_under_50_percent_loss_both_ways_keeps_its_fixes_and_its_mission(seed):
    """The fault matrix's loss50 through the service's pose path, deterministic: half the plant's
    frames and half the setpoints lost (a lost setpoint leaves the plant on the one before, as
    ArduSub). Steady true RMS (45-60 s) of these loss draws, measured: with the gate judging the first
    fix after lost ones on max_accel_mps2, 1.906 / 0.657 m for seeds 105 / 122 (71 / 16 true fixes
    rejected, 4 / 1 relocations by the gate's own prediction error); with that fixed but the current
    estimate's catch-up and integral step over a gap unbounded, 0.201 / 0.249 / 0.547 m for 105 / 122 /
    164 (the kicks after a gap learnt as a current of up to 1 m/s); now 0.060 / 0.077 / 0.089 m (no
    loss: 0.036; 100 draws: median 0.075, at most 0.143)."""
    res = fly(mission_config(), 60.0, loss=(0.5, 0.5), loss_seed=seed, dated=True)
    assert sum(res.rejects.get(k, 0) for k in ("jump", "speed", "innovation")) == 0  # every fix is true
    assert res.relocations == 0
    assert np.sqrt(np.mean(res.pos_err()[res.window(45.0, 60.0)] ** 2)) < 0.2


def test_a_frozen_position_is_rejected_while_moving_and_never_relocates():
    """A source that repeats its last position (new stamps) while the vehicle moves: rejected as
    ``frozen`` (the loop coasts); the fresh fixes after it are accepted, no relocation."""
    dec = local_decoder()
    feed = Feed(dec)
    for _ in range(30):
        assert feed.fix() is not None
    frozen_x = 0.5 * feed.ms / 1000
    for _ in range(30):  # 3 s of the same value while the vehicle goes on at 0.5 m/s
        feed.ms += 100
        dec.on_message(att(feed.ms, 0.0), feed.ms * MS)
        dec.on_message(lpn(feed.ms, frozen_x, 0.0), feed.ms * MS)
    assert dec.rejects["frozen"] == 29 and dec.gating is not None  # 31 identical: the first two pass
    back = feed.fix()  # the vehicle where it really is, 1.5 m on
    assert back is not None and back.x == pytest.approx(0.5 * feed.ms / 1000)
    assert dec.relocations == 0 and dec.gating is None


def test_a_vehicle_at_rest_may_repeat_its_position():
    dec = local_decoder()
    for k in range(1, 40):
        dec.on_message(att(k * 100, 0.0), k * 100 * MS)
        assert dec.on_message(lpn(k * 100, 3.0, 4.0), k * 100 * MS) is not None
    assert dec.rejects["frozen"] == 0
