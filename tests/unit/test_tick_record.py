"""The offline tick's brief record (``TrackingPilot(record=False)``: what ``auvftc simulate`` without a
log, campaigns and tuning make each tick) holds the values of the full record the service makes,
through tracking, saturation, the stick map, a hold with and without the heading kept, the resume
and coasting; and an offline run is the same with or without a log."""

from __future__ import annotations

import numpy as np
import pytest

from auvftc import config as config_mod
from auvftc.missions import offline
from auvftc.service.core.record import TickBrief, TickOutput
from auvftc.service.core.tracking import TrackingPilot
from auvftc.sim_bridge.vehicle import SimulatedVehicle


def _same(brief: TickBrief, full: TickOutput) -> None:
    assert type(brief) is TickBrief and type(full) is TickOutput
    assert brief.t == full.t and brief.saturated == full.saturated
    assert brief.hold == full.hold and brief.finite == full.finite and brief.current == full.current
    for name in ("eta_d", "tau_cmd", "tau", "nu_hat"):
        assert np.asarray(getattr(brief, name), dtype=float).tolist() == getattr(full, name).tolist(), name
    assert (brief.stick is None) == (full.stick is None)
    if full.stick is not None:
        assert np.asarray(brief.stick).tolist() == np.asarray(full.stick).tolist()


@pytest.mark.parametrize("preset, changes", [("vehicle_realistic", {}), ("bluerov2", {}), ("paper_table3", {}),
                                             ("vehicle_realistic", {"observer.setpoint_delay_s": 0.06})])
def test_the_brief_record_holds_the_full_records_values(preset, changes):
    """(The last: a setpoint delay, the law acting 3 ticks ahead, the record of now.)"""
    cfg = config_mod.replace(config_mod.load(str(config_mod.preset_dir() / f"{preset}.yaml")), **changes)
    stick = cfg.actuation.map == "thrusters" or cfg.plant.thrusters is not None
    full, brief = TrackingPilot(cfg, stick=stick), TrackingPilot(cfg, stick=stick, record=False)
    vehicle = SimulatedVehicle(cfg)
    dt = full.dt
    for k in range(160):
        t = k * dt
        eta = vehicle.x[[0, 1, 2, 6]] if cfg.dof == 4 else vehicle.x[:3]
        kw = {"hold": 60 <= k < 80, "heading": 70 <= k < 80, "coast": 100 <= k < 110, "coast_yaw": k % 2 == 0,
              "taken": (t, t)}
        a, b = full.tick(t, eta.copy(), **kw), brief.tick(t, eta.copy(), **kw)
        _same(b, a)
        vehicle.step(dt, np.array(a.tau))


def test_an_offline_run_is_the_same_with_a_log(tmp_path):
    from auvftc.service.io.recorder import Recorder

    cfg = config_mod.load(str(config_mod.preset_dir() / "vehicle_realistic.yaml"))
    cfg = config_mod.replace(cfg, **{"simulation.duration_s": 4.0, "recorder.directory": str(tmp_path)})
    rec = Recorder(cfg.recorder, cfg, run_name="brief")
    try:
        logged = offline.run(cfg, recorder=rec)
    finally:
        rec.close()
    plain = offline.run(cfg)
    for name in ("e", "tau", "tau_cmd", "nu_hat", "nu_true", "eta_true", "eta_d", "saturated", "current"):
        assert np.array_equal(getattr(plain, name), getattr(logged, name)), name
    assert plain.metrics == logged.metrics
