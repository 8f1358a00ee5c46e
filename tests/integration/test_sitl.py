"""`auvftc sitl`: plant and service as two processes; lockstep matches the offline simulation."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvftc import config
from auvftc.missions import offline as simulate
from auvftc.tools.logs import logread

ROOT = Path(__file__).resolve().parents[2]
SITL = ROOT / "config" / "sitl_paper.yaml"
S = 1_000_000_000
KEYS = {"mse", "rmse", "mse_steady", "rmse_steady", "observer_rmse", "tau_rms", "tau_peak", "loop",
        "failsafe_events", "log"}


def sitl(tmp_path: Path, *args: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(SITL), "--json",
                           "--log-dir", str(tmp_path), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    (line,) = proc.stdout.strip().splitlines()
    return json.loads(line)


def test_lockstep_matches_offline_simulation(tmp_path):
    m = sitl(tmp_path, "--duration", "30", "--lockstep")
    assert set(m) >= KEYS and Path(m["log"]).is_file()
    cfg = config.replace(config.load(SITL), **{"simulation.duration_s": 30.0})
    offline = simulate.run(cfg).metrics
    for axis in ("x", "y", "psi"):
        assert m["mse"][axis] == pytest.approx(offline["mse"][axis], rel=0.10)
    assert m["loop"]["missed_deadlines"] == 0 and m["loop"]["lateness_ms"]["max"] == 0.0
    assert m["failsafe_events"]["count"] == 1  # waiting -> tracking, nothing else
    assert m["observer_rmse"] is not None  # ground truth was recorded


def test_realtime_mission_reports_loop_timing(tmp_path):
    m = sitl(tmp_path, "--duration", "4", "--plots", str(tmp_path / "plots"))
    lp = m["loop"]
    assert set(lp) == {"lateness_ms", "compute_us", "missed_deadlines"}
    # no wall-clock bound (a loaded 2-core machine; speed is `auvftc bench`'s): the figures are the
    # log's, and by the loop's own schedule every 20 ms period of the 4 s is run at most once or
    # counted as missed
    loop = logread.series(logread.scan(m["log"], topics={"/loop"}), "/loop")
    late, cu, missed = loop["lateness_ms"], loop["compute_us"], loop["missed"]
    assert len(late) == m["service"]["ticks"] > 0 and int(missed.sum()) == lp["missed_deadlines"]
    assert lp["lateness_ms"]["p50"] == pytest.approx(np.percentile(late, 50))
    assert lp["lateness_ms"]["p99"] == pytest.approx(np.percentile(late, 99))
    assert lp["lateness_ms"]["max"] == pytest.approx(late.max()) and late.min() >= 0
    assert 0 < lp["compute_us"]["p50"] == pytest.approx(np.percentile(cu, 50))
    assert lp["compute_us"]["p99"] == pytest.approx(np.percentile(cu, 99))
    sched, trig = loop["t_sched_ns"], loop["trigger"]
    # controller.schedule: pose (the default): a tick starts at a fresh pose within a quarter
    # period before its deadline, the schedule moved by at most a tenth of a period per tick
    step = np.diff(sched) - 20_000_000 * (1 + missed[1:])
    assert np.all(np.abs(step) <= 0.35 * 20_000_000), step
    assert set(trig) <= {"pose", "deadline"} and m["service"]["schedule"]["pose_ticks"] == list(trig).count("pose")
    assert m["service"]["schedule"]["pose_to_setpoint_ms"]["n"] > 0
    # start-up's objects frozen out of the collector: no full collection walks them while tracking
    gcs = m["service"]["gc"]
    assert gcs["frozen_objects"] > 10_000 and len(gcs["collections"]) == 3
    # (locking onto the pose stream moves the schedule by less than a period: one tick more at most)
    assert len(late) + lp["missed_deadlines"] <= 201 and sched[-1] - sched[0] < 4 * S
    assert m["plots"] and all(Path(p).is_file() for p in m["plots"])


def test_pid_over_mavlink_tracks_as_offline_and_is_scored_by_the_truth(tmp_path):
    """vehicle_realistic (GLOBAL_POSITION_INT, origin at the first fix, stick rounding): the PID's
    integrator works on the MAVLink path, and the summary scores the true error (/truth moved to
    the service's frame by its /origin), not the measured one with the GPS noise in it."""
    preset = ROOT / "config" / "vehicle_realistic.yaml"
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(preset), "--controller", "pid",
                           "--lockstep", "--duration", "60", "--json", "--log-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    assert m["controller"] == "pid" and m["error_source"] == "true"
    assert m["service"]["current"] == {"jumps_not_learnt": 0}  # (the estimate's jump gate: a real current)
    cfg = config.replace(config.load(preset), **{"simulation.duration_s": 60.0, "controller.kind": "pid"})
    offline = simulate.run(cfg).metrics
    for axis in ("x", "y"):
        assert m["rmse_steady"][axis] == pytest.approx(offline["rmse_steady"][axis], rel=0.15)


def test_acoustic_fixes_over_mavlink_are_taken_not_fought(tmp_path):
    """acoustic_hold (1 Hz fixes, 0.3 m noise, 0.5 s latency, gusting current) through MAVLink in
    lockstep: every fix is taken (the scenario tells the gate the fixes' noise and what the vehicle
    can do between them), no relocation, no coasting, no hold, and the station is kept about as
    tightly as offline. With the gate's defaults it rejected the vehicle's real motion, coasted,
    relocated and drifted 6-7 m (RMSE)."""
    preset = ROOT / "config" / "scenarios" / "acoustic_hold.yaml"
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(preset), "--lockstep",
                           "--duration", "60", "--json", "--log-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    pose = m["service"]["pose"]
    assert pose["accepted"] >= 55 and pose["relocations"] == 0 and pose["coasting_ticks"] == 0, pose
    assert set(pose["rejects"]) <= {"stale"}, pose  # the plant's lockstep re-sends, nothing gated
    assert m["failsafe_events"]["count"] == 1  # waiting -> tracking, nothing else
    offline = simulate.run(config.replace(config.load(preset), **{"simulation.duration_s": 60.0})).metrics
    for axis in ("x", "y"):
        assert m["rmse_steady"][axis] < 1.2 and m["rmse_steady"][axis] < 1.6 * offline["rmse_steady"][axis]


def _pose_fault_alone(tmp_path: Path, kind: str, start: str) -> dict:
    """config/scenarios/pose_faults.yaml with only its fault whose line has ``kind`` (its
    ``start`` moved to 40 s), a 60 s mission, flown by ``auvftc sitl --lockstep``: its JSON."""
    text = (ROOT / "config" / "scenarios" / "pose_faults.yaml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.lstrip().startswith("- {kind") or kind in ln]
    text = "\n".join(lines).replace(start, "start_s: 40").replace("duration_s: 200", "duration_s: 60")
    path = tmp_path / "fault.yaml"
    path.write_text(text + "\n")
    assert len(config.load(path).sensors.faults) == 1
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(path), "--lockstep", "--json",
                           "--log-dir", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _true_heading_error(m: dict) -> tuple[np.ndarray, np.ndarray]:
    """(t [s] from the first tick, |true heading - the mission's| [deg]) from the run's log."""
    from auvftc.tools.logs.runseries import run_series

    rs = run_series(logread.scan(m["log"]))
    return rs.t - rs.t[0], np.degrees(np.abs(rs.e_true[:, 2]))


def test_lockstep_resume_after_a_5_s_position_dropout_keeps_the_heading(tmp_path):
    """config/scenarios/pose_faults.yaml's 5 s position dropout alone (moved to 40 s), through the
    real MAVLink path: the service coasts, holds, resumes and rejoins; the true heading (the log's
    /truth against /reference) stays within 10 deg of the mission's. The hold keeps the heading
    (failsafe.hold_heading: a yaw moment, surge and sway neutral; /log says so): a neutral hold
    left the vehicle to its Munk moment, 18-21 deg in the 1.6 s hold under the robust law."""
    m = _pose_fault_alone(tmp_path, "dropout", "start_s: 100")
    assert [(e["to"], e["reason"]) for e in m["failsafe_events"]["events"][1:]] == [
        ("hold", "pose_stale"), ("tracking", "clear")]
    assert m["service"]["pose"]["coasting_ticks"] > 100
    t, heading = _true_heading_error(m)
    assert heading[(t > 30) & (t < 40)].max() < 4.0
    assert heading[t >= 40].max() < 10.0
    scan = logread.scan(m["log"], topics={"/log", "/setpoint", "/failsafe"})
    said = [p["message"] for _, p in scan.payloads("/log") if p["code"] == "hold_heading"]
    assert len(said) == 2 and said[0].startswith("hold: keeping the heading") and "tracking" in said[1], said
    hold, back = [t for t, _ in scan.payloads("/failsafe")][1:]
    held = [p for t, p in scan.payloads("/setpoint") if hold <= t < back]
    assert len(held) >= 50 and all(p["x"] == p["y"] == 0 and not p["tracking"] for p in held)
    assert sum(p["r"] != 0 for p in held) > 0.9 * len(held)  # a yaw moment, not neutral


def test_lockstep_30_deg_yaw_step_is_kept_out_by_the_gyro(tmp_path):
    """pose_faults.yaml's 30 deg step of the reported yaw for 5 s (ATTITUDE and hdg; the gyro's
    yawspeed does not see it) alone at 40 s: every stepped yaw rejected, the heading goes on on the
    integrated rate, no hold, and the true heading moves less than 2 deg (the fault matrix's
    yaw_jump30 target: 10 deg)."""
    m = _pose_fault_alone(tmp_path, "yaw_deg: 30", "start_s: 150")
    assert len(m["failsafe_events"]["events"]) == 1  # waiting -> tracking only
    pose = m["service"]["pose"]
    assert 80 <= pose["rejects"]["yaw_innovation"] <= 101 and pose["relocations"] == 0, pose  # 20 Hz for 5 s
    t, heading = _true_heading_error(m)
    assert heading[t >= 40].max() - heading[(t > 30) & (t < 40)].max() < 2.0


def test_lockstep_vehicle_velocity_source_tracks_as_offline(tmp_path):
    """observer.velocity_source: vehicle through the real MAVLink path: the plant's
    GLOBAL_POSITION_INT vx, vy (cm/s) and ATTITUDE yawspeed, with their noise, decoded by the
    service; the law uses them (a /log line says so) and tracks as the offline simulation does."""
    text = (ROOT / "config" / "scenarios" / "vehicle_realistic.yaml").read_text()
    text = text.replace("observer:\n", "observer:\n  velocity_source: vehicle\n", 1).replace(
        "  gps: {rate_hz: 10, noise_std_m: 0.05}",
        "  gps: {rate_hz: 10, noise_std_m: 0.05, velocity_noise_std_mps: 0.05}", 1)
    path = tmp_path / "vehicle_velocity.yaml"
    path.write_text(text)
    cfg = config.replace(config.load(path), **{"simulation.duration_s": 60.0})
    assert cfg.observer.velocity_source == "vehicle" and cfg.sensors.gps.velocity_noise_std_mps == 0.05
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(path), "--lockstep",
                           "--duration", "60", "--json", "--log-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    m = json.loads(proc.stdout.strip().splitlines()[-1])
    off = simulate.run(cfg)
    offline = off.metrics
    assert offline["velocity"]["ticks"] == {"vehicle": 3000}
    for axis in ("x", "y"):
        assert m["rmse_steady"][axis] == pytest.approx(offline["rmse_steady"][axis], rel=0.15)
    scan = logread.scan(m["log"], topics={"/log", "/current"})
    lines = [p for _, p in scan.payloads("/log")]
    logs = [p["message"] for p in lines]
    assert "velocity: the vehicle's report in use (vehicle)" in logs
    assert not any("no fresh vehicle report" in line for line in logs)
    # the scenario's 0.2 m/s current flowing north: the service estimates it (controller.current), on
    # /current every tick, as the offline run does (within 0.03 m/s of it 30 s after the start, issue
    # 30), and says so on /log (code current) as the estimate grows
    cur = [p for _, p in scan.payloads("/current")]
    est = off.current[-1]
    assert len(cur) == 3000 and cur[-1]["speed"] == pytest.approx(math.hypot(est[0], est[1]), rel=0.15)
    assert cur[-1]["speed"] > 0.1 and min(cur[-1]["direction_deg"], 360.0 - cur[-1]["direction_deg"]) < 10.0
    said = [p["message"] for p in lines if p["code"] == "current"]
    assert said and said[0].startswith("current 0.0") and said[-1].startswith(("current 0.2", "current 0.1"))
    assert abs(cur[-1]["speed"] - 0.2) < 0.03, cur[-1]
