"""The earth-frame estimate's fourth component (dof 4, controller.current.vertical,
service/core/current_vertical.py): the plant's vertical disturbance schedule, the estimate against
the plant's truth after a buoyancy step and in a downwelling, the depth's recovery, the baselines,
its bound, saturation freeze and surface rule, and what the operator sees (/current, `auvftc log
summary`, the run's /log line)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from test_loop import Rig

from auvftc import config
from auvftc.missions.offline import run
from auvftc.schema import HeaveKeyframe
from auvftc.service.core import current
from auvftc.service.core.current_vertical import damping_inverse
from auvftc.sim_bridge.vehicle import SimulatedVehicle

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "config" / "scenarios"
SPEED_TOL = 0.03  # the issue's: within 0.03 m/s of the truth 30 s after a change
# ... and the matching force for the 2 N buoyancy step: 5 % of it (measured: 0.042 N at worst)
FORCE_TOL = 0.1


def scenario(name: str, **changes) -> config.Config:
    cfg = config.load(SCENARIOS / f"{name}.yaml")
    return config.replace(cfg, **changes) if changes else cfg


def test_the_plant_schedule_changes_the_buoyancy_and_the_water():
    """The plant's truth: holding the old buoyancy's force, a vehicle 2 N heavier from 10 s sinks at
    sqrt(2 / Zww); at neutral in a 0.05 m/s downwelling it moves with the water; before the first
    keyframe its values, linear between keyframes, the last after it."""
    base = scenario("buoyancy_step")
    b0, zww = base.plant.buoyancy_n, base.plant.Zww
    sched = (HeaveKeyframe(10.0, 0.0, 0.0), HeaveKeyframe(10.0, -2.0, 0.0), HeaveKeyframe(20.0, -2.0, 0.0),
             HeaveKeyframe(30.0, -1.0, 0.05))
    cfg = config.replace(base, **{"disturbance.heave_schedule": sched, "plant.initial.z": 5.0})
    v = SimulatedVehicle(cfg)
    hold = np.array([0.0, 0.0, 0.0, b0])  # Z = the buoyancy: neutral before the step
    seen = {}
    for _ in range(4000):  # 40 s
        v.step(0.01, hold)
        seen[round(v.t, 2)] = (v.heave_disturbance(), float(v.x[7]))
    assert seen[5.0][0] == (b0, 0.0) and abs(seen[9.99][1]) < 1e-12  # at rest before the step
    assert seen[10.01][0] == pytest.approx((b0 - 2.0, 0.0))
    assert seen[19.99][1] == pytest.approx(math.sqrt(2.0 / zww), rel=1e-3)  # sinking at terminal speed
    assert seen[25.0][0] == pytest.approx((b0 - 1.5, 0.025))  # half way between the keyframes
    # after 30 s: 1 N heavier in a 0.05 m/s downwelling: the relative velocity sqrt(1 / Zww)
    assert seen[40.0][0] == pytest.approx((b0 - 1.0, 0.05))
    assert seen[40.0][1] == pytest.approx(0.05 + math.sqrt(1.0 / zww), rel=1e-3)


def test_the_estimate_takes_a_buoyancy_step_and_the_depth_recovers():
    """buoyancy_step: 2 N heavier at 60 s. Before: below 0.05 N; from 30 s after the step, the heave
    force within FORCE_TOL of the plant's at every tick; the depth error's 5 s RMS back within 1.2 x
    the pre-step steady RMSE within 15 s of the step (measured 12 s; the issue's bar: 20 s) and the
    whole post-step RMSE too (measured 1.01 x)."""
    res = run(scenario("buoyancy_step", **{"simulation.duration_s": 120.0}))
    t, force, true = res.t, res.current[:, 4], res.current_true[:, 2]
    assert np.abs(force[(t >= 30) & (t < 60)]).max() < 0.05
    late = t >= 90
    assert np.abs(force[late] - true[late]).max() <= FORCE_TOL
    assert true[late] == pytest.approx(2.0)  # the truth: the model misses 2 N down
    ez = res.e[:, 3]
    pre = math.sqrt(np.mean(ez[(t >= 20) & (t < 60)] ** 2))
    peak = t[np.argmax(np.abs(ez) * (t >= 60))]
    back = next(e for e in np.arange(peak + 5.0, t[-1], 0.5)
                if math.sqrt(np.mean(ez[(t >= e - 5.0) & (t < e)] ** 2)) <= 1.2 * pre)
    assert back - 60.0 <= 15.0, (pre, peak, back)
    assert math.sqrt(np.mean(ez[t >= 80] ** 2)) <= 1.2 * pre


def test_the_estimate_reads_a_downwelling():
    """downwelling: 0.05 m/s down from 60 s; from 30 s after the change the vertical current reading
    within 0.03 m/s of the plant's at every tick (measured: 0.014 m/s), and within it in still water
    before (measured: 0.017)."""
    res = run(scenario("downwelling", **{"simulation.duration_s": 120.0}))
    t, down, true = res.t, res.current[:, 3], res.current_true[:, 3]
    still, late = (t >= 30) & (t < 60), t >= 90
    assert np.abs(down[still]).max() <= SPEED_TOL
    assert np.abs(down[late] - true[late]).max() <= SPEED_TOL
    assert true[late] == pytest.approx(0.05)


@pytest.mark.parametrize("kind", ["pid", "dsc"])
def test_the_baselines_get_the_same_vertical_estimate(kind):
    """buoyancy_step with the baselines: the same estimate (within FORCE_TOL 30 s after the step), and
    it pays: the depth after the step tracks better with it than without it (measured, 80-120 s:
    pid 0.0033 m against 0.0061, dsc 0.0034 against 0.0082)."""
    cfg = scenario("buoyancy_step", **{"controller.kind": kind, "simulation.duration_s": 120.0})
    on = run(cfg)
    late = on.t >= 90
    assert np.abs(on.current[late, 4] - on.current_true[late, 2]).max() <= FORCE_TOL
    off = run(config.replace(cfg, **{"controller.current.vertical": False}))
    assert off.current.shape[1] == 3  # the horizontal estimate alone
    after = on.t >= 80
    rms = [math.sqrt(np.mean(r.e[after, 3] ** 2)) for r in (on, off)]
    assert rms[0] < rms[1], rms


def test_the_estimate_is_bounded_frozen_while_saturated_and_off_at_the_surface():
    """A 40 N buoyancy loss (more than the thrusters' 25.74 N): with saturation: freeze the estimate
    does not move while Z saturates; with saturation: off it is held at its bound (min(D(max_speed),
    limit_z) = 25.74 N); from the surface start it learns nothing until the vehicle is min_depth_m
    deep."""
    cfg = scenario("buoyancy_step", **{"simulation.duration_s": 75.0, "disturbance.heave_schedule": (
        HeaveKeyframe(60.0, 0.0, 0.0), HeaveKeyframe(60.0, -40.0, 0.0))})
    res = run(cfg)
    force = res.current[:, 4]
    sat = np.abs(res.tau[:, 3] - res.tau_cmd[:, 3]) > 0.01 * cfg.actuation.limit_z
    after = np.flatnonzero(sat[:-1] & (res.t[:-1] >= 60))
    assert len(after) > 500  # it cannot hold it
    assert np.abs(force[after + 1] - force[after]).max() == 0.0
    # (the rule is on the measured depth: 5 mm noise, so 3 cm of margin on the true one)
    shallow = np.flatnonzero(res.eta_true[:, 3] >= cfg.controller.current.min_depth_m - 0.03)[0]
    assert res.t[shallow] > 1.0 and np.all(force[:shallow] == 0.0) and np.any(force[shallow:] != 0.0)
    free = run(config.replace(cfg, **{"controller.current.saturation": "off"}))
    assert np.abs(free.current[:, 4]).max() <= cfg.actuation.limit_z + 1e-9
    assert free.current[-1, 4] == pytest.approx(cfg.actuation.limit_z)


def test_the_vertical_current_reading_inverts_the_damping():
    """down = w - D^-1(D(w) - force): the force a current w_c puts on the model's damping reads back
    as w_c, at rest and while moving; quadratic, linear and mixed damping."""
    def drag(zw: float, zww: float, x: float) -> float:
        return zw * x + zww * abs(x) * x

    for zw, zww in ((0.0, 68.978), (20.0, 0.0), (5.0, 40.0)):
        for w in (0.0, 0.2, -0.3):
            for wc in (0.05, -0.1, 0.0):
                force = drag(zw, zww, w) - drag(zw, zww, w - wc)
                assert w - damping_inverse(zw, zww, drag(zw, zww, w) - force) == pytest.approx(wc, abs=1e-12)
    assert math.isnan(damping_inverse(0.0, 0.0, 1.0))


def test_the_run_records_the_vertical_component_and_the_summary_reports_it(tmp_path):
    """`auvftc simulate --out` of buoyancy_step: /current gains down, down_force_n, down_uncertainty_n
    (the horizontal keys kept), and `auvftc log summary --json` reads them back: 2 N down at the end."""
    log = tmp_path / "run.mcap"
    sim = subprocess.run([sys.executable, "-m", "auvftc", "simulate", "--config",
                          str(SCENARIOS / "buoyancy_step.yaml"), "--duration", "100", "--out", str(log), "--json"],
                         capture_output=True, text=True, timeout=180)
    assert sim.returncode == 0, sim.stderr
    m = json.loads(sim.stdout)["current"]
    assert m["down_force_n"] == pytest.approx(2.0, abs=FORCE_TOL) and m["true_down_force_n"] == pytest.approx(2.0)
    with log.open("rb") as f:
        msgs = [json.loads(m.data) for _, ch, m in make_reader(f).iter_messages(topics=["/current"])]
    assert len(msgs) == 100 * 50
    assert set(msgs[-1]) == {"t", "north", "east", "speed", "direction_deg", "uncertainty", "down", "down_force_n",
                             "down_uncertainty_n"}
    assert msgs[-1]["down_force_n"] == pytest.approx(2.0, abs=FORCE_TOL)
    out = subprocess.run([sys.executable, "-m", "auvftc", "log", "summary", str(log), "--json"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    c = json.loads(out.stdout)["current"]
    assert c["last"]["down_force_n"] == pytest.approx(2.0, abs=FORCE_TOL)
    assert c["max_abs_down_force_n"] >= c["last"]["down_force_n"]
    text = subprocess.run([sys.executable, "-m", "auvftc", "log", "summary", str(log)], capture_output=True,
                          text=True, timeout=60)
    assert "vertical      last +2.0" in text.stdout or "vertical      last +1.9" in text.stdout, text.stdout


def test_the_run_line_reports_the_vertical_component():
    """The service's /log line (code current): a heave force change beyond report_force_n is worth a
    line even when the horizontal estimate has not moved, and the line says it in words."""
    r = Rig()
    r.loop._current_note((0.0, 0.0, 0.0, 0.0, 0.3, 0.01))  # 0.3 N: below report_force_n (0.5)
    assert r.events == []
    r.loop._current_note((0.0, 0.0, 0.0, 0.17, 2.0, 0.05))
    assert r.events == [("current 0.00 m/s to 0 deg +-0.00 m/s; heave force 2.00 N down +-0.05 N "
                         "(as a vertical current: 0.17 m/s down)", "info")]
    r.loop._current_note((0.0, 0.0, 0.0, 0.17, 2.3, 0.05))  # moved 0.3 N since that line: none
    assert len(r.events) == 1
    assert current.describe(0.0, 0.1, 0.01, -0.05, -0.4, 0.02).endswith(
        "heave force 0.40 N up +-0.02 N (as a vertical current: 0.05 m/s up)")
