"""observer.velocity_source: the vehicle's velocity reports (real pymavlink frames) decoded and
checked, the tracking pilot using them (vehicle / blend) or nu_hat (observer, or a stale report), the
offline simulation's reports, and the config's validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod
from auvftc.missions import offline
from auvftc.schema import Config, SensorFault
from auvftc.service.core.tracking import KINDS, TrackingPilot
from auvftc.service.core.velocity import VelocityReports
from auvftc.sim_bridge.sensors import PoseSampler
from auvftc.sim_bridge.vehicle import SimulatedVehicle

MS = 1_000_000


def gpi(ms: int, vx_cms: int, vy_cms: int):
    return mavlink.MAVLink_global_position_int_message(ms, 473769000, 85417000, 0, 0, vx_cms, vy_cms, 0, 9000)


def lpn(ms: int, vx: float, vy: float):
    return mavlink.MAVLink_local_position_ned_message(ms, 1.0, 2.0, 0.0, vx, vy, 0.0)


def att(ms: int, yawspeed: float):
    return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, 0.3, 0.0, 0.0, yawspeed)


def wire(msg):
    """The frame as the service receives it: packed and parsed back by pymavlink."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.parse_char(msg.pack(mav))


def test_reports_decode_global_cm_per_s_and_attitude_yawspeed():
    v = VelocityReports(Config())
    assert v.latest(0) is None
    v.on_message(wire(gpi(100, 30, -40)), 100 * MS)
    assert v.latest(100 * MS) is None  # no yaw rate yet
    v.on_message(wire(att(110, 0.2)), 110 * MS)
    assert v.latest(120 * MS) == pytest.approx((0.3, -0.4, 0.2))
    assert v.kinds == ("ATTITUDE", "GLOBAL_POSITION_INT")


def test_local_source_reads_local_position_ned_in_m_per_s():
    v = VelocityReports(config_mod.replace(Config(), **{"link.position_source": "local"}))
    v.on_message(wire(gpi(100, 30, -40)), 100 * MS)  # not this source's
    v.on_message(wire(lpn(100, 0.5, 0.25)), 100 * MS)
    v.on_message(wire(att(100, -0.1)), 100 * MS)
    assert v.latest(100 * MS) == pytest.approx((0.5, 0.25, -0.1))


def test_non_finite_and_implausible_reports_are_rejected_and_counted():
    v = VelocityReports(Config())
    v.on_message(wire(gpi(100, 30, 40)), 100 * MS)
    v.on_message(wire(att(100, 0.1)), 100 * MS)
    v.on_message(wire(att(120, math.nan)), 120 * MS)
    v.on_message(wire(lpn(120, math.inf, 0.0)), 120 * MS)  # not read with the global source
    v.on_message(wire(gpi(140, -32768, -32768)), 140 * MS)  # what a NaN becomes in the int16 field
    v.on_message(wire(att(140, 50.0)), 140 * MS)
    assert dict(v.rejects) == {"non_finite": 1, "implausible": 2}
    assert v.latest(150 * MS) == pytest.approx((0.3, 0.4, 0.1))  # the last valid ones


def test_a_stale_report_is_not_used():
    cfg = config_mod.replace(Config(), **{"observer.velocity_timeout_s": 0.2})
    v = VelocityReports(cfg)
    v.on_message(wire(gpi(0, 10, 0)), 0)
    v.on_message(wire(att(0, 0.0)), 0)
    assert v.latest(200 * MS) is not None and v.latest(201 * MS) is None


def _tracking(cfg: Config, velocity: bool, ticks: int = 300):
    """The paper's circle closed on the plant model; the report is the true velocity in NED."""
    ap, vehicle = TrackingPilot(cfg), SimulatedVehicle(cfg)
    out = None
    for k in range(ticks):
        nu, psi = vehicle.nu, vehicle.eta[2]
        ned = (math.cos(psi) * nu[0] - math.sin(psi) * nu[1], math.sin(psi) * nu[0] + math.cos(psi) * nu[1], nu[2])
        out = ap.tick(k * ap.dt, vehicle.eta, velocity=ned if velocity else None)
        vehicle.step(ap.dt, out.tau)
    return ap, vehicle, out


@pytest.mark.parametrize("kind", KINDS)
def test_vehicle_source_puts_the_report_in_the_law(kind):
    cfg = config_mod.replace(Config(), **{"observer.velocity_source": "vehicle", "controller.kind": kind})
    ap, vehicle, out = _tracking(cfg, True)
    assert out.velocity == "vehicle" and ap.velocity_ticks == {"vehicle": 300}
    # the law ran on the report (the observer then advanced one step from it)
    nu_before = vehicle.nu
    psi = vehicle.eta[2]
    ned = (math.cos(psi) * nu_before[0] - math.sin(psi) * nu_before[1],
           math.sin(psi) * nu_before[0] + math.cos(psi) * nu_before[1], nu_before[2])
    ap._use_velocity(psi, ned)
    assert ap.ctrl.observer.nu_hat.tolist() == pytest.approx(nu_before.tolist(), abs=1e-9)
    _, _, fallback = _tracking(cfg, False, 10)
    assert fallback.velocity == "observer"


def test_blend_is_the_documented_weighted_mix_and_observer_ignores_reports():
    cfg = config_mod.replace(Config(), **{"observer.velocity_source": "blend", "observer.velocity_blend": 0.25})
    ap, _, _ = _tracking(cfg, True, 50)
    before = ap.ctrl.observer.nu_hat
    ap._use_velocity(0.0, (1.0, 2.0, 0.5))  # psi = 0: body = NED
    mix = 0.25 * np.array([1.0, 2.0, 0.5]) + 0.75 * before
    assert ap.ctrl.observer.nu_hat.tolist() == pytest.approx(mix.tolist())
    _, _, a = _tracking(Config(), False, 100)
    reported, _, b = _tracking(Config(), True, 100)  # the paper's default: reports ignored
    assert a.tau.tolist() == b.tau.tolist() and b.velocity == "observer" and not reported.velocity_ticks


def test_the_loop_logs_which_velocity_the_law_uses():
    """Through the ControlLoop: the report used while fresh, nu_hat when it stops, each change a
    /log line (the log's record of the source; the run stats count the ticks)."""
    from test_loop import FakeRecorder

    from auvftc.service.clock import ManualClock
    from auvftc.service.failsafe import Failsafe
    from auvftc.service.loop import ControlLoop, VehicleStatus
    from auvftc.service.messages import PoseSample

    cfg = config_mod.replace(Config(), **{"trajectory.kind": "hold", "observer.velocity_source": "vehicle"})
    clock, rec, reports = ManualClock(), FakeRecorder(), VelocityReports(cfg)
    ap = TrackingPilot(cfg, stick=True)
    loop = ControlLoop(cfg, clock, ap, Failsafe(cfg), pose=lambda: PoseSample(clock.now_ns(), 1.0, 0.0, 0.0),
                       vehicle=VehicleStatus(heartbeat_t=0.0, armed=True, custom_mode=19), send=lambda m: None,
                       recorder=rec, wall=lambda: 0.0, velocity=reports.latest)
    for k in range(60):  # reports for the first 0.4 s, then none (timeout 0.5 s)
        clock.set(k * 20 * MS)
        if k < 20:
            reports.on_message(wire(gpi(k * 20, 10, 0)), k * 20 * MS)
            reports.on_message(wire(att(k * 20, 0.0)), k * 20 * MS)
        loop.tick(k * 20 * MS)
    logs = [p["message"] for p in rec.topic("/log")]
    assert logs == ["velocity: the vehicle's report in use (vehicle)",
                    "velocity: no fresh vehicle report, the observer's nu_hat in use"]
    assert [p["code"] for p in rec.topic("/log")] == ["velocity_source"] * 2
    assert ap.velocity_ticks == {"vehicle": 45, "observer": 15}


def test_offline_reports_carry_the_configured_noise_and_the_same_pose():
    """The offline sampler's velocity reports: the pose is drawn exactly as without them, the
    report's error is the configured noise."""
    base = config_mod.replace(config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml")), **{
        "sensors.gps.velocity_noise_std_mps": 0.05, "sensors.compass.yaw_rate_noise_std_dps": 0.5,
        "plant.initial.u": 0.5, "plant.initial.r": 0.1})
    vcfg = config_mod.replace(base, **{"observer.velocity_source": "vehicle"})
    va, vb = SimulatedVehicle(base), SimulatedVehicle(vcfg)
    rate = base.controller.rate_hz
    a, b = PoseSampler(base, va.h, rate), PoseSampler(vcfg, vb.h, rate)
    assert a.velocity is None and b.velocity is not None
    a.poll(va.x)
    b.poll(vb.x)
    err = []
    for k in range(1, 500):
        a.advance(va, 1 / rate, np.zeros(3))
        b.advance(vb, 1 / rate, np.zeros(3))
        assert a.pose().tolist() == b.pose().tolist()
        rep = b.velocity.latest(round(k / rate * 1e9))
        psi, nu = vb.x[2], vb.x[3:]
        true = (math.cos(psi) * nu[0] - math.sin(psi) * nu[1], math.sin(psi) * nu[0] + math.cos(psi) * nu[1], nu[2])
        err.append(np.subtract(rep, true))
    err = np.array(err)
    assert 0.03 < err[:, 0].std() < 0.07 and 0.03 < err[:, 1].std() < 0.07  # 10 Hz reports held between
    assert 0.3 < np.degrees(err[:, 2].std()) < 0.8


def test_offline_vehicle_source_falls_back_to_the_observer_in_a_nan_burst():
    cfg = config_mod.replace(config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml")), **{
        "simulation.duration_s": 10.0, "observer.velocity_source": "vehicle",
        "sensors.faults": (SensorFault(kind="nan", stream="pose", start_s=5.0, duration_s=1.0),)})
    res = offline.run(cfg)
    v = res.metrics["velocity"]
    assert v["source"] == "vehicle" and v["rejects"]["non_finite"] > 0
    assert v["ticks"]["vehicle"] > 400 and v["ticks"].get("observer", 0) > 0  # stale after the timeout
    assert res.metrics["rmse"]["x"] < 0.5


def test_config_rejects_an_unknown_velocity_source_naming_file_and_key(tmp_path: Path):
    path = tmp_path / "bad.yaml"
    path.write_text("observer:\n  velocity_source: dvl\n")
    with pytest.raises(config_mod.ConfigError) as exc:
        config_mod.load(path)
    text = str(exc.value)
    assert "bad.yaml" in text and "velocity_source" in text and "observer" in text and "vehicle" in text
    path.write_text("observer:\n  velocity_blend: 1.5\n")
    with pytest.raises(config_mod.ConfigError, match="velocity_blend"):
        config_mod.load(path)
