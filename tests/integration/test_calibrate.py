"""`auvftc calibrate` against the SITL plant: real processes, real UDP on 127.0.0.1, real MCAP files.

The plant is a BlueROV2-like vehicle (ArduSub's default thrusters, quadratic damping) in lockstep;
the plans are short (one axis, two levels, steps of a second or two) so each flight takes seconds.
Scenarios: the plan flown as planned, with the speed limit cutting the fast steps; a tiny radius
stopping everything; SIGINT mid-plan; the dry run sending nothing; bad input rejected before
anything is sent. Plus the pure pieces (plan order, speed estimate, zig-zag limits) on their own.
"""

from __future__ import annotations

import base64
import json
import math
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config, procs
from auvftc.missions.sitl import free_udp_port
from auvftc.service.calibration.estimators import RateEstimator
from auvftc.service.calibration.manoeuvres import ManoeuvrePilot
from auvftc.service.calibration.plan import build_plan, plan_length_s
from auvftc.service.core.thrusters import ThrusterMap

RATE = 50  # controller.rate_hz (ticks per second of sim time)

VEHICLE = {  # the same vessel for the plant (truth) and the model (what the dry run simulates)
    "m11": 10.5, "m22": 10.5, "m33": 0.268, "Xu": 0.0, "Yv": 0.0, "Nr": 0.0,
    "Xuu": 48.3, "Yvv": 62.1, "Nrr": 7.08, "coriolis": False,
}
SHORT_PLAN = {"axes": ["surge"], "levels": [0.3, 1.0], "step_s": 1.5, "rest_s": 1.0, "zigzag_cycles": 1,
              "zigzag_half_period_s": 1.0, "max_speed_mps": 0.6}


def write_config(tmp_path: Path, name: str = "cal.yaml", **sections: dict) -> Path:
    data = {
        "plant": {**VEHICLE, "thrusters": {}},
        "model": dict(VEHICLE),
        "actuation": {"map": "thrusters"},
        "disturbance": {"sine_amplitude": 0.0},
        "sensors": {"gps": {"rate_hz": 10, "noise_std_m": 0.01}, "compass": {"rate_hz": 20, "noise_std_deg": 0.1}},
        "link": {"param_check_timeout_s": 0.3, "heartbeat_wait_s": 10, "arm_on_start": True,
                 "set_manual_on_start": True},
        "failsafe": {"stop_action": "neutral"},
        "sim": {"port": 0},
        "recorder": {"directory": str(tmp_path / "logs")},
        "calibrate": dict(SHORT_PLAN),
    }
    for section, values in sections.items():
        data.setdefault(section, {}).update(values)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def lockstep_sim(cfg: Path) -> procs.Plant:
    """``auvftc sim --mode lockstep`` on a free port."""
    port = free_udp_port()
    sim = procs.Plant(cfg, mode="lockstep", port=port, timeout=15.0)
    assert sim.port == port
    return sim


@pytest.fixture
def sim_for():
    sims: list[procs.Plant] = []

    def start(cfg: Path) -> procs.Plant:
        sims.append(lockstep_sim(cfg))
        return sims[-1]

    yield start
    for s in sims:
        s.stop(10, signal.SIGINT)


def calibrate_cmd(cfg: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "auvftc", "calibrate", "--config", str(cfg), "--json", *extra]


def fly(cfg: Path, port: int, out: Path, *extra: str, timeout: float = 120) -> tuple[int, dict, str]:
    proc = subprocess.run(calibrate_cmd(cfg, "--lockstep", "--connection", f"udpout:127.0.0.1:{port}",
                                        "--out", str(out), *extra),
                          capture_output=True, text=True, timeout=timeout)
    lines = proc.stdout.strip().splitlines()
    assert lines, proc.stderr
    return proc.returncode, json.loads(lines[-1]), proc.stderr


def read_log(path: str) -> dict[str, list]:
    """/setpoint sticks, /truth states and the MANUAL_CONTROL frames sent, from a finished MCAP."""
    out: dict[str, list] = {"setpoint": [], "truth": [], "manual": []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # written by the recorder's finish: the log is closed
        for _, ch, m in reader.iter_messages(topics=["/setpoint", "/truth", "/mavlink/out"]):
            d = json.loads(m.data)
            if ch.topic == "/setpoint":
                out["setpoint"].append((d["x"], d["y"], d["r"]))
            elif ch.topic == "/truth":
                out["truth"].append(d)
            else:
                msgs = mavlink.MAVLink(None).parse_buffer(base64.b64decode(d["data"])) or []
                out["manual"] += [(x.x, x.y, x.r) for x in msgs if x.get_type() == "MANUAL_CONTROL"]
    return out


def runs(seq: list) -> list[tuple]:
    """Run-length encoding: [(value, count), ...]."""
    out: list[list] = []
    for v in seq:
        if out and out[-1][0] == v:
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [tuple(r) for r in out]


# ---------------------------------------------------------------------- flights
def test_flies_the_plan_and_cuts_steps_at_the_speed_limit(tmp_path, sim_for):
    cfg_path = write_config(tmp_path)
    cfg = config.load(cfg_path)
    plan = build_plan(cfg.calibrate)
    sim = sim_for(cfg_path)
    out = tmp_path / "model.yaml"
    rc, res, err = fly(cfg_path, sim.port, out)
    assert res["stop_reason"] == "completed" and res["completed"], err
    assert [r["index"] for r in res["segments"]] == [s.index for s in plan]
    log = read_log(res["log"])
    # /setpoint: the plan's sticks in order, each for its planned number of ticks unless cut
    flown = runs(log["setpoint"])
    assert [v for v, _ in flown] == [s.stick for s in plan]
    ends = {r["index"]: r for r in res["segments"]}
    for s, (_, n) in zip(plan, flown):
        if ends[s.index]["end"] == "time":
            assert n == round(s.duration_s * RATE) or (s.index == plan[-1].index and n >= round(s.duration_s * RATE))
        else:
            assert n < round(s.duration_s * RATE)
    # the +-1.0 steps (terminal speed ~1.03 m/s) are cut by the 0.6 m/s limit, the +-0.3 ones (~0.31) are not
    cut = {plan[i].level for i, r in ends.items() if r["end"] == "speed"}
    assert cut == {1.0, -1.0}
    assert all(r["peak_speed_mps"] <= 0.6 for i, r in ends.items() if plan[i].kind == "step" and abs(plan[i].level)
               == 0.3)
    # the measured speed that cut a step is real: ground truth was past the limit by then
    t_cut = [sum(n for _, n in flown[:k + 1]) / RATE for k, s in enumerate(plan) if ends[s.index]["end"] == "speed"]
    truth_speed = [(d["t"], math.hypot(d["u"], d["v"])) for d in log["truth"]]
    t0 = truth_speed[0][0]
    for tc in t_cut:
        assert max(sp for t, sp in truth_speed if t - t0 <= tc + 0.1) > 0.6
    assert max(abs(x) for x, _, _ in log["setpoint"]) == 1000 and {y for _, y, _ in log["setpoint"]} == {0}
    assert log["manual"][-1] == (0, 0, 0)
    assert rc == 0, (res.get("identify_error"), res.get("missing"), err)
    # identified from what was flown: the surge parameters of the plant, the model file an overlay
    assert res["model"] == str(out)
    p, src = res["identify"]["parameters"], res["identify"]["source"]
    assert src["m11"] == "fitted" and p["m11"] == pytest.approx(VEHICLE["m11"], rel=0.05)
    assert src["Xuu"] == "fitted" and p["Xuu"] == pytest.approx(VEHICLE["Xuu"], rel=0.05)
    merged = config.load(cfg_path, overlays=[out])
    assert merged.model.m11 == pytest.approx(p["m11"]) and merged.model.Xuu == pytest.approx(p["Xuu"])


def test_a_tiny_radius_stops_the_plan_with_neutral(tmp_path, sim_for):
    cfg_path = write_config(tmp_path, calibrate={"radius_m": 0.05})
    sim = sim_for(cfg_path)
    rc, res, err = fly(cfg_path, sim.port, tmp_path / "model.yaml")
    assert rc == 1
    assert res["stop_reason"] == "radius" and not res["completed"]
    assert "beyond radius_m 0.05 m" in res["stop_text"] and "beyond radius_m 0.05 m" in err
    assert len(res["segments"]) < res["segments_planned"]
    assert res["segments"][-1]["end"] == "radius"
    log = read_log(res["log"])
    flown = runs(log["setpoint"])
    # the rest, then the first step cut short by the radius, then neutral until the service stopped
    assert flown[0][0] == (0, 0, 0) and flown[1][0] == (300, 0, 0) and flown[1][1] < 1.5 * RATE
    assert flown[-1][0] == (0, 0, 0) and len(flown) == 3
    assert log["manual"][-1] == (0, 0, 0)
    assert list(res["missing"]) == ["surge"] and "identification needs 2 or more" in res["missing"]["surge"]
    assert res["model"] is None and not (tmp_path / "model.yaml").exists()


@pytest.mark.parametrize("sig, reason, end", [(signal.SIGINT, "interrupted", "interrupted"),
                                               (signal.SIGUSR1, "failsafe", "failsafe")])
def test_signal_mid_plan_sends_neutral_and_finishes_the_log(tmp_path, sim_for, sig, reason, end):
    """SIGINT: the service stops (neutral, log finished); SIGUSR1: operator stop, the plan ends there."""
    cfg_path = write_config(tmp_path, calibrate={"levels": [0.2, 0.3, 0.4, 0.5], "step_s": 4.0, "rest_s": 2.0,
                                                 "max_speed_mps": 2.0})
    sim = sim_for(cfg_path)
    proc = procs.Child(calibrate_cmd(cfg_path, "--lockstep", "--connection", f"udpout:127.0.0.1:{sim.port}",
                                     "--out", str(tmp_path / "model.yaml")))
    try:
        assert proc.err is not None
        assert proc.err.wait_for("segment 4/", 120) is not None, proc.stderr_text()
        rc, res = proc.stop(30, sig)
    finally:
        proc.kill()
    rest = proc.stderr_text()
    assert rc == 1, rest
    assert res is not None
    assert res["stop_reason"] == reason
    if sig == signal.SIGUSR1:
        assert "operator_stop" in res["stop_text"]
    assert res["segments"][-1]["end"] == end and 4 <= len(res["segments"]) < res["segments_planned"]
    assert "stopping: neutral sent" in rest
    log = read_log(res["log"])
    assert log["manual"][-1] == (0, 0, 0)  # the last MANUAL_CONTROL on the wire
    if sig == signal.SIGUSR1:  # the plan itself ended: its last ticks were neutral too
        assert log["setpoint"][-1] == (0, 0, 0)
    assert [v for v, _ in runs(log["setpoint"])][:4] == [(0, 0, 0), (200, 0, 0), (0, 0, 0), (-200, 0, 0)]


def test_realtime_flight_completes(tmp_path):
    """The same machinery on wall time (as against ArduSub): a 2.5 s plan, sticks in plan order."""
    cfg_path = write_config(tmp_path, calibrate={"levels": [0.5], "step_s": 0.5, "rest_s": 0.5,
                                                 "zigzag_cycles": 0, "max_speed_mps": 2.0})
    port = free_udp_port()
    sim = procs.Plant(cfg_path, mode="realtime", port=port, timeout=15.0)
    try:
        assert sim.port == port
        proc = subprocess.run(calibrate_cmd(cfg_path, "--connection", f"udpout:127.0.0.1:{port}", "--out",
                                            str(tmp_path / "model.yaml")), capture_output=True, text=True, timeout=120)
    finally:
        sim.stop(10, signal.SIGINT)
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["stop_reason"] == "completed", proc.stderr
    cfg = config.load(cfg_path)
    plan = build_plan(cfg.calibrate)
    assert [v for v, _ in runs(read_log(res["log"])["setpoint"]) if v != (0, 0, 0)] == [
        s.stick for s in plan if s.stick != (0, 0, 0)]
    # 1 s of excitation is too little to identify: said so, no model written, exit 1
    assert proc.returncode == 1 and "surge" in res["missing"] and res["model"] is None


# ---------------------------------------------------------------------- no traffic
def listener() -> tuple[socket.socket, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.3)
    return sock, sock.getsockname()[1]


def assert_silent(sock: socket.socket) -> None:
    with pytest.raises(socket.timeout):
        sock.recvfrom(65536)
    sock.close()


def test_dry_run_prints_plan_and_excursion_and_sends_nothing(tmp_path):
    cfg_path = write_config(tmp_path, calibrate={"levels": [0.5, 1.0], "step_s": 6.0, "max_speed_mps": 2.0})
    cfg = config.load(cfg_path)
    sock, port = listener()
    proc = subprocess.run(calibrate_cmd(cfg_path, "--dry-run", "--connection", f"udpout:127.0.0.1:{port}"),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    plan = build_plan(cfg.calibrate)
    assert d["plan"] == [s.row() for s in plan]
    assert d["duration_s"] == pytest.approx(sum(s.duration_s for s in plan))
    # a 6 s full-stick surge step reaches the terminal speed of X = Xuu u^2 (tau from ArduSub's mixer)
    X = ThrusterMap(cfg.actuation.thrusters).wrench((1000, 0, 0))[0]
    assert d["excursion"]["max_speed_mps"] == pytest.approx(math.sqrt(X / VEHICLE["Xuu"]), rel=0.01)
    assert d["excursion"]["max_yaw_rate_dps"] == pytest.approx(0.0, abs=1e-9)
    assert 0 < d["with_limits"]["max_distance_m"] <= d["excursion"]["max_distance_m"]
    assert d["with_limits"]["stopped"] == "completed"
    assert_silent(sock)
    assert not (tmp_path / "logs").exists()
    text = subprocess.run([a for a in calibrate_cmd(cfg_path, "--dry-run") if a != "--json"], capture_output=True,
                          text=True, timeout=60).stdout
    assert "worst case" in text and "surge  step    (1000, 0, 0)" in text and "nothing was sent" in text


def line_of(path: Path, key: str) -> int:
    """1-based line of ``a.b`` (its key) or ``a.b[i]`` (that item) in a YAML file."""
    node = yaml.compose(path.read_text())
    parts = key.replace("]", "").replace("[", ".").split(".")
    for part in parts:
        if part.isdigit():
            node = node.value[int(part)]
            mark = node.start_mark
        else:
            k, node = next((k, v) for k, v in node.value if k.value == part)
            mark = k.start_mark
    return mark.line + 1


def test_bad_calibrate_section_exits_2_before_sending(tmp_path):
    bad = {"levels": [0.5, 1.5], "axes": ["surge", "roll"], "step_s": 0, "max_speed_mps": 9.0}
    cfg_path = write_config(tmp_path, calibrate=bad)
    sock, port = listener()
    proc = subprocess.run(calibrate_cmd(cfg_path, "--lockstep", "--connection", f"udpout:127.0.0.1:{port}", "--out",
                                        str(tmp_path / "m.yaml")), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    for needle in ("calibrate.levels[1]: expected a number > 0 and <= 1, got 1.5",
                   "calibrate.axes[1]: expected one of surge, sway, yaw, heave, got 'roll'",
                   "calibrate.step_s: expected a number > 0 and <= 60, got 0",
                   "calibrate.max_speed_mps: expected < failsafe.max_speed_mps (5"):
        assert f"{cfg_path}:{line_of(cfg_path, needle.split(':')[0])}: {needle}" in proc.stderr
    assert_silent(sock)
    assert not (tmp_path / "logs").exists()
    # cross checks: an axis twice, nothing to excite
    with pytest.raises(config.ConfigError) as exc:
        config.load(write_config(tmp_path, "twice.yaml", calibrate={"axes": ["yaw", "yaw"], "levels": [],
                                                                    "zigzag_cycles": 0}))
    text = "\n".join(exc.value.problems)
    assert "calibrate.axes: expected one or more of surge, sway, yaw, heave, each once, got ['yaw', 'yaw']" in text
    assert "calibrate.levels: expected at least one step level or zig-zag cycle, got none" in text


@pytest.mark.parametrize("extra, needle", [
    (("--mass", "-3"), "--mass: expected a number > 0, got -3"),
    (("--out", "/nonexistent/dir/model.yaml"), "directory /nonexistent/dir does not exist"),
])
def test_bad_arguments_exit_2_before_sending(tmp_path, extra, needle):
    cfg_path = write_config(tmp_path)
    sock, port = listener()
    args = ["--lockstep", "--connection", f"udpout:127.0.0.1:{port}", "--out", str(tmp_path / "m.yaml"), *extra]
    proc = subprocess.run(calibrate_cmd(cfg_path, *args), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and needle in proc.stderr
    assert_silent(sock)


# ---------------------------------------------------------------------- the pure pieces
def test_plan_alternates_signs_in_level_order_then_zigzags():
    cfg = config.loads(yaml.safe_dump({"calibrate": {"axes": ["yaw", "surge"], "levels": [0.2, 0.5], "step_s": 3,
                                                     "rest_s": 2, "zigzag_cycles": 2, "zigzag_level": 0.4,
                                                     "zigzag_half_period_s": 1.5}}))
    plan = build_plan(cfg.calibrate)
    kinds = [(s.axis, s.kind, s.level, s.duration_s) for s in plan]
    steps = [("yaw", "step", 0.2, 3.0), ("yaw", "step", -0.2, 3.0), ("yaw", "step", 0.5, 3.0),
             ("yaw", "step", -0.5, 3.0)]
    rest = ("-", "rest", 0.0, 2.0)
    expect_yaw = [rest]
    for st in steps:
        expect_yaw += [st, rest]
    expect_yaw += [("yaw", "zigzag", 0.4, 1.5), ("yaw", "zigzag", -0.4, 1.5)] * 2 + [rest]
    assert kinds[:len(expect_yaw)] == expect_yaw
    assert plan[1].stick == (0, 0, 200) and plan[3].stick == (0, 0, -200)
    assert [s.stick for s in plan if s.axis == "surge" and s.kind == "step"] == [
        (200, 0, 0), (-200, 0, 0), (500, 0, 0), (-500, 0, 0)]
    assert plan_length_s(plan) == pytest.approx(1 * 2 + 2 * (4 * (3 + 2) + 4 * 1.5 + 2))


def test_speed_estimate_from_a_gps_staircase():
    est = RateEstimator()
    # 0.8 m/s north-east at 45 deg, heading turning at 0.5 rad/s across the +-pi wrap; GPS at 10 Hz,
    # heading at 20 Hz, ticks at 50 Hz (the latest sample repeats between updates)
    for k in range(200):
        t = k / RATE
        tg, ta = math.floor(t * 10) / 10, math.floor(t * 20) / 20
        psi = math.remainder(3.0 + 0.5 * ta, 2 * math.pi)
        est.add(t, 0.8 * tg / math.sqrt(2), 0.8 * tg / math.sqrt(2), psi)
    vn, ve = est.ned_velocity()
    assert math.hypot(vn, ve) == pytest.approx(0.8, rel=0.02)
    assert math.atan2(ve, vn) == pytest.approx(math.pi / 4, abs=0.01)
    assert est.yaw_rate() == pytest.approx(0.5, rel=0.02)


def test_pilot_limits_only_cut_a_zigzag_side_that_drives_faster():
    cfg = config.loads(yaml.safe_dump({"calibrate": {"axes": ["surge"], "levels": [], "rest_s": 0,
                                                     "zigzag_cycles": 1, "zigzag_half_period_s": 4.0,
                                                     "max_speed_mps": 0.5}}))
    plan = build_plan(cfg.calibrate)
    assert [s.level for s in plan] == [0.5, -0.5]
    pilot = ManoeuvrePilot(cfg, plan)
    x = 0.0
    sticks = []
    speeds = [0.8] * 60 + [0.8 - 0.02 * k for k in range(100)]  # fast forward, then braking and reversing
    for k, u in enumerate(speeds):
        out = pilot.tick(k / RATE, (x, 0.0, 0.0))
        sticks.append(int(out.stick[0]))
        x += u / RATE
    res = pilot.state.results
    assert res[0].end == "speed" and res[0].flown_s < 4.0  # +0.5 pushed past 0.5 m/s forward
    # -0.5 brakes the forward motion first: not cut then, only once it drives backward past the limit
    assert res[1].end == "speed"
    t1 = res[1].t_start_s + res[1].flown_s
    k_back = next(k for k, u in enumerate(speeds) if u < -0.5)
    assert t1 > k_back / RATE
    assert pilot.state.stop_reason == "completed" and sticks[-1] == 0
    assert pilot.tick(len(speeds) / RATE, (x, 0.0, 0.0), hold=True).stick.tolist() == [0.0, 0.0, 0.0]


def test_pilot_stops_on_a_failsafe_hold():
    cfg = config.loads(yaml.safe_dump({"calibrate": dict(SHORT_PLAN)}))
    plan = build_plan(cfg.calibrate)
    finished = []
    pilot = ManoeuvrePilot(cfg, plan, on_finish=lambda: finished.append(True))
    for k in range(80):
        assert pilot.tick(k / RATE, (0.0, 0.0, 0.0)).stick is not None
    out = pilot.tick(80 / RATE, (0.0, 0.0, 0.0), hold=True)
    assert out.stick.tolist() == [0.0, 0.0, 0.0] and out.tau.tolist() == [0.0, 0.0, 0.0]
    assert pilot.state.stop_reason == "failsafe" and finished == [True]
    assert pilot.tick(81 / RATE, (0.0, 0.0, 0.0)).stick.tolist() == [0.0, 0.0, 0.0]  # stays over
    assert pilot.state.results[-1].end == "failsafe" and pilot.state.results[-1].index == 1


def test_pilot_cuts_a_yaw_step_at_the_yaw_rate_limit_and_leaves_the_radius_to_neutral():
    cfg = config.loads(yaml.safe_dump({"calibrate": {"axes": ["yaw"], "levels": [0.5], "step_s": 2.0, "rest_s": 0.5,
                                                     "zigzag_cycles": 0, "max_yaw_rate_dps": 30.0,
                                                     "radius_m": 1.0}}))
    plan = build_plan(cfg.calibrate)
    pilot = ManoeuvrePilot(cfg, plan)
    psi = 0.0
    for k in range(100):  # turning at 60 deg/s while the +0.5 yaw step is on
        out = pilot.tick(k / RATE, (0.0, 0.0, psi))
        psi = math.remainder(psi + math.radians(60.0) / RATE * (out.stick[2] > 0), 2 * math.pi)
    first = pilot.state.results[1]
    assert plan[1].stick == (0, 0, 500) and first.end == "yaw_rate" and first.flown_s < 0.5
    assert first.peak_yaw_rate_dps > 30.0
    # drifting away during the next segments: beyond 1 m the plan stops, neutral from then on
    k0, x = 100, 0.0
    while not pilot.finished and k0 < 400:
        x += 1.0 / RATE
        pilot.tick(k0 / RATE, (x, 0.0, psi))
        k0 += 1
    assert pilot.state.stop_reason == "radius" and 1.0 < x < 1.05
    assert pilot.tick(k0 / RATE, (x, 0.0, psi)).stick.tolist() == [0.0, 0.0, 0.0]
