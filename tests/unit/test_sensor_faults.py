"""Scheduled sensor faults (sensors.faults): each kind on the SITL streams and in the offline
sampler, window edges on plant steps, and the config errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import ConfigError, load, loads, replace
from auvftc.schema import Config, SensorFault
from auvftc.service.core.frames import geodetic_to_ned
from auvftc.sim_bridge.sensors import PoseSampler, StreamSet, sensor_streams
from auvftc.sim_bridge.vehicle import SimulatedVehicle

H = 0.001
GPI, RAW, ATT, LOCAL = 33, 24, 30, 32
RATES = {"sensors.gps.rate_hz": 10.0, "sensors.compass.rate_hz": 20.0}


def fault(**kw) -> SensorFault:
    return SensorFault(**{"stream": "pose", "start_s": 0.2, "duration_s": 0.2, **kw})


def cfg_with(*faults: SensorFault, **changes) -> Config:
    return replace(Config(), **{**RATES, **changes, "sensors.faults": faults})


def messages(cfg: Config, n_end: int = 1000, x_of_n=lambda n: np.zeros(6)) -> list[tuple[int, object]]:
    """Every (step, message) the SITL streams send over steps 0..n_end, each packed and parsed back
    (what a receiver gets)."""
    s = StreamSet(H, sensor_streams(cfg, H))
    mav = mavlink.MAVLink(None)
    out = []
    for n in range(n_end + 1):
        for m in s.poll(n, x_of_n(n)):
            out.append((n, mav.decode(bytearray(m.pack(mavlink.MAVLink(None))))))
    return out


def of(got, msg_id):
    return [(n, m) for n, m in got if m.get_msgId() == msg_id]


def north_east(m, cfg: Config) -> tuple[float, float]:
    return geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, cfg.sensors.origin_lat_deg, cfg.sensors.origin_lon_deg)


def test_no_faults_changes_nothing():
    a, b = messages(cfg_with()), messages(replace(Config(), **RATES))
    assert [(n, m.get_msgbuf()) for n, m in a] == [(n, m.get_msgbuf()) for n, m in b]


def test_dropout_of_one_stream_in_its_window_only():
    # the window [200, 400) ms: the position messages sent at 200 and 300 go, the one at 400 is back
    cfg = cfg_with(fault(kind="dropout", stream="position"))
    got = messages(cfg)
    for msg_id in (GPI, RAW, LOCAL):
        assert [n for n, _ in of(got, msg_id)] == [0, 100, 400, 500, 600, 700, 800, 900, 1000]
    assert [n for n, _ in of(got, ATT)] == list(range(0, 1001, 50))  # the yaw stream goes on
    yaw_only = messages(cfg_with(fault(kind="dropout", stream="yaw")))
    assert [n for n, _ in of(yaw_only, ATT)] == [0, 50, 100, 150, *range(400, 1001, 50)]
    assert len(of(yaw_only, GPI)) == 11


def test_position_jump_offsets_every_position_message_and_nothing_else():
    cfg = cfg_with(fault(kind="jump", stream="position", north_m=8.0, east_m=-3.0))
    got = messages(cfg, x_of_n=lambda n: np.array([1.0, 2.0, 0.5, 0, 0, 0]))
    for n, m in of(got, GPI):
        jumped = 200 <= n < 400
        assert north_east(m, cfg) == (pytest.approx(9.0 if jumped else 1.0, abs=0.02),
                                      pytest.approx(-1.0 if jumped else 2.0, abs=0.02))
        assert m.hdg == 2865  # 0.5 rad: the heading is not a position
    for n, m in of(got, LOCAL):
        assert (m.x, m.y) == ((9.0, -1.0) if 200 <= n < 400 else (1.0, 2.0))
    assert all(m.yaw == pytest.approx(0.5) for _, m in of(got, ATT))


def test_yaw_jump_wraps_and_reaches_attitude_and_hdg_on_stream_pose():
    cfg = cfg_with(fault(kind="jump", stream="pose", yaw_deg=30.0))
    got = messages(cfg, x_of_n=lambda n: np.array([0, 0, math.radians(170.0), 0, 0, 0]))
    for n, m in of(got, ATT):
        want = -160.0 if 200 <= n < 400 else 170.0
        assert math.degrees(m.yaw) == pytest.approx(want, abs=1e-4)
    assert [m.hdg for n, m in of(got, GPI) if 200 <= n < 400] == [20000, 20000]
    att_only = messages(cfg_with(fault(kind="jump", stream="yaw", yaw_deg=30.0)))
    assert all(m.hdg == 0 for _, m in of(att_only, GPI))


def test_nan_and_inf_in_float_fields_and_invalid_integers():
    got = messages(cfg_with(fault(kind="nan")))
    bad = [m for n, m in of(got, ATT) if 200 <= n < 400]
    assert len(bad) == 4 and all(math.isnan(m.yaw) and math.isnan(m.yawspeed) for m in bad)
    local = [m for n, m in of(got, LOCAL) if 200 <= n < 400]
    assert local and all(math.isnan(m.x) and math.isnan(m.vy) for m in local)
    gpi = [m for n, m in of(got, GPI) if 200 <= n < 400]
    assert gpi and all((m.lat, m.lon, m.vx, m.hdg) == (-2**31, -2**31, -2**15, 65535) for m in gpi)
    raw = [m for n, m in of(got, RAW) if 200 <= n < 400]
    assert raw and all(m.lat == -2**31 and m.vel == 65535 for m in raw)
    assert all(math.isfinite(m.yaw) for n, m in of(got, ATT) if not 200 <= n < 400)
    inf = messages(cfg_with(fault(kind="nan", stream="yaw", value="-inf")))
    assert [m.yaw for n, m in of(inf, ATT) if 200 <= n < 400] == [-math.inf] * 4


def test_freeze_repeats_the_last_values_with_fresh_stamps():
    got = messages(cfg_with(fault(kind="freeze", stream="position")), x_of_n=lambda n: np.array([n * H, 0, 0, 0, 0, 0]))
    local = of(got, LOCAL)
    assert [(n, m.time_boot_ms) for n, m in local] == [(n, n) for n in range(0, 1001, 100)]
    x = {n: m.x for n, m in local}
    assert x[200] == x[300] == pytest.approx(0.1)  # the message sent at 100 ms, repeated
    assert x[400] == pytest.approx(0.4)


def test_time_boot_ms_step_inside_the_window_only():
    got = messages(cfg_with(fault(kind="time_step", stream="position", time_step_ms=-150)))
    assert [m.time_boot_ms for _, m in of(got, GPI)][:5] == [0, 100, (200 - 150), (300 - 150), 400]
    assert [m.time_usec for n, m in of(got, RAW) if n == 300] == [150_000]
    assert [m.time_boot_ms for n, m in of(got, ATT)] == list(range(0, 1001, 50))  # other stream untouched
    wrapped = messages(cfg_with(fault(kind="time_step", stream="yaw", start_s=0.0, time_step_ms=-1)))
    assert of(wrapped, ATT)[0][1].time_boot_ms == 2**32 - 1  # uint32, modulo 2^32


def test_latency_step_delays_samples_taken_in_the_window_and_keeps_order():
    got = messages(cfg_with(fault(kind="latency", stream="yaw", latency_s=0.12)),
                   x_of_n=lambda n: np.array([0, 0, n * H, 0, 0, 0]))  # yaw = t [rad]
    att = of(got, ATT)
    # samples at 200, 250, 300, 350 leave 120 ms late; the one taken at 400 (after the window)
    # waits behind them: nothing overtakes
    sent = {round(m.yaw * 1000): n for n, m in att}
    assert [sent[k] for k in (150, 200, 250, 300, 350, 400, 450, 500)] == [150, 320, 370, 420, 470, 470, 470, 500]
    assert all(m.time_boot_ms == n for n, m in att)  # stamped with the send time
    assert [n for n, _ in att] == sorted(n for n, _ in att)


def test_window_edges_are_whole_plant_steps():
    # start 0.1995 s rounds to step 200 (first sample in), end 0.3 s = step 300 (excluded)
    got = messages(cfg_with(fault(kind="dropout", stream="position", start_s=0.1995, duration_s=0.1005)))
    assert [n for n, _ in of(got, GPI)][:4] == [0, 100, 300, 400]
    got = messages(cfg_with(fault(kind="dropout", stream="position", start_s=0.2006, duration_s=0.0994)))
    assert [n for n, _ in of(got, GPI)][:4] == [0, 100, 200, 300]  # starts at step 201: 200 is sent


def test_faults_never_change_the_noise_of_other_messages():
    noisy = {"sensors.gps.noise_std_m": 0.3, "sensors.compass.noise_std_deg": 2.0}
    clean = messages(cfg_with(**noisy))
    faulty = messages(cfg_with(fault(kind="dropout"), fault(kind="jump", start_s=0.5, north_m=2.0), **noisy))
    after = [(n, m.get_msgbuf()) for n, m in clean if n >= 700]
    assert after == [(n, m.get_msgbuf()) for n, m in faulty if n >= 700]


def test_offline_sampler_sees_the_same_schedule():
    cfg = cfg_with(fault(kind="jump", stream="position", start_s=0.3, duration_s=0.2, north_m=8.0),
                   fault(kind="nan", stream="yaw", start_s=0.6, duration_s=0.1),
                   fault(kind="dropout", stream="position", start_s=0.8, duration_s=0.15))
    v = SimulatedVehicle(cfg)
    sampler = PoseSampler(cfg, v.h, 50.0)
    sampler.poll(v.x)
    poses = {}
    for k in range(50):
        sampler.advance(v, 0.02, np.zeros(3))
        poses[round((k + 1) * 20)] = sampler.pose()
    x0 = cfg.plant.initial.x  # the vehicle drifts < 1 mm in 1 s under the default disturbance
    assert poses[280][0] == pytest.approx(x0, abs=1e-3) and poses[300][0] == pytest.approx(x0 + 8.0, abs=1e-3)
    assert poses[500][0] == pytest.approx(x0, abs=1e-3)
    assert sampler.rejected == 2 and all(np.isfinite(p).all() for p in poses.values())  # NaN yaw not taken
    assert poses[640][2] == poses[600][2]  # yaw kept through the burst
    assert poses[940][0] == poses[800][0]  # position kept through the dropout


@pytest.mark.parametrize(("item", "expect"), [
    ("{kind: spike, start_s: 1, duration_s: 1}", "sensors.faults[0].kind: expected one of dropout, jump"),
    ("{kind: dropout, start_s: 1, duration_s: -2}", "sensors.faults[0].duration_s: expected a number > 0, got -2"),
    ("{kind: dropout, start_s: -1, duration_s: 2}", "sensors.faults[0].start_s: expected a number >= 0"),
    ("{kind: dropout, duration_s: 2}", "sensors.faults[0].start_s: missing (expected a number)"),
    ("{kind: dropout, start_s: 2}", "sensors.faults[0].duration_s: missing (expected a number)"),
    ("{stream: yaw, start_s: 1, duration_s: 2}", "sensors.faults[0].kind: missing (expected one of dropout"),
    ("{kind: jump, start_s: 1, duration_s: 2}", "kind jump needs a non-zero north_m, east_m or yaw_deg"),
    ("{kind: jump, stream: yaw, start_s: 1, duration_s: 2, north_m: 3}", "stream yaw (ATTITUDE) has no position"),
    ("{kind: latency, start_s: 1, duration_s: 2}", "latency_s: missing: kind latency needs a non-zero latency_s"),
    ("{kind: time_step, start_s: 1, duration_s: 2}", "kind time_step needs a non-zero time_step_ms"),
    ("{kind: dropout, start_s: 1, duration_s: 2, latency_s: 0.2}",
     "latency_s: only for kind latency or reorder, not dropout"),
    ("{kind: reorder, start_s: 1, duration_s: 2, every_n: 2}", "kind reorder needs a non-zero latency_s"),
    ("{kind: loss, start_s: 1, duration_s: 2, loss: 0.5}", "kind loss needs stream link"),
    ("{kind: nan, stream: link, start_s: 1, duration_s: 2}", "stream link takes kinds dropout, latency, loss"),
    ("{kind: loss, stream: link, start_s: 1, duration_s: 2}", "kind loss needs a non-zero loss"),
    ("{kind: dropout, start_s: 1, duration_s: 2, nort_m: 3}", "sensors.faults[0].nort_m: unknown key (did you mean "
                                                           "north_m?"),
    ("{kind: nan, stream: gps, start_s: 1, duration_s: 2}", "stream: expected one of position, yaw, pose"),
])
def test_config_errors_name_file_line_and_key(tmp_path: Path, item: str, expect: str):
    p = tmp_path / "bad.yaml"
    # a valid item first: the bad one is faults[1], on line 4
    p.write_text(f"sensors:\n  faults:\n    - {{kind: dropout, start_s: 0, duration_s: 1}}\n    - {item}\n")
    with pytest.raises(ConfigError) as exc:
        load(p)
    assert len(exc.value.problems) == 1, exc.value.problems
    assert exc.value.problems[0].startswith(f"{p}:4: ")
    assert expect.replace("faults[0]", "faults[1]") in exc.value.problems[0]


def test_a_valid_schedule_loads_and_survives_replace():
    cfg = loads("sensors:\n  faults:\n    - {kind: nan, stream: yaw, start_s: 1, duration_s: 2, value: inf}\n"
                "    - {kind: jump, start_s: 3, duration_s: 1, north_m: 8}\n")
    assert cfg.sensors.faults[0] == SensorFault(kind="nan", stream="yaw", start_s=1.0, duration_s=2.0, value="inf")
    assert cfg.sensors.faults[1].stream == "pose" and cfg.sensors.faults[1].north_m == 8.0
    assert replace(cfg, **{"controller.kind": "pid"}).sensors.faults == cfg.sensors.faults


def test_fault_effect_measures_what_a_fault_does_to_the_true_vehicle():
    from auvftc.tools.robustness import fault_effect

    base = load(Path(__file__).resolve().parents[2] / "config" / "vehicle_realistic.yaml")
    cfg = replace(base, **{"simulation.duration_s": 12.0, "sensors.faults": (
        fault(kind="jump", stream="position", start_s=5.0, duration_s=2.0, north_m=3.0),
        fault(kind="jump", stream="yaw", start_s=5.0, duration_s=2.0, yaw_deg=360.0))})
    jump, full_turn = fault_effect.effects(cfg, settle_s=3.0)
    # the controller chases the false fix: the true vehicle moves (today: no gate offline)
    assert jump["max_true_shift_m"] > 0.3 and jump["after_max_true_shift_m"] >= jump["max_true_shift_m"]
    # a 2 pi yaw jump wraps to the same heading: nothing happens
    assert full_turn["max_true_shift_m"] == 0.0 and full_turn["max_true_heading_deg"] == 0.0


def test_reorder_holds_up_single_samples_stamped_when_due_and_newer_ones_overtake():
    got = messages(cfg_with(fault(kind="reorder", stream="position", latency_s=0.25, every_n=2)),
                   x_of_n=lambda n: np.array([n * H, 0, 0, 0, 0, 0]))  # x = t [m]
    local = of(got, LOCAL)
    # taken in [200, 400) ms: 200 and 300; the first of every 2 (200) leaves 250 ms late with its
    # own stamp, after the ones taken at 300 and 400 overtook it
    assert [(n, m.time_boot_ms) for n, m in local][:7] == [(0, 0), (100, 100), (300, 300), (400, 400),
                                                           (450, 200), (500, 500), (600, 600)]
    assert next(m.x for n, m in local if n == 450) == pytest.approx(0.2)  # the sample of 200 ms
    assert [n for n, _ in of(got, ATT)] == list(range(0, 1001, 50))  # the yaw stream is untouched
    # offline: the held-up sample is older than the ones taken since: not taken
    cfg = cfg_with(fault(kind="reorder", stream="position", latency_s=0.25, every_n=2))
    v = SimulatedVehicle(cfg)
    sampler = PoseSampler(cfg, v.h, 50.0)
    sampler.poll(v.x)
    taken = []
    for _ in range(30):
        sampler.advance(v, 0.02, np.zeros(3))
        taken.append(sampler.taken[0])
    assert taken == sorted(taken) and 0.2 not in taken


# ---------------------------------------------------------------------- stream link (the bridge's)
def link(*faults: SensorFault, seed: int = 2):
    from auvftc.sim_bridge.sensor_faults import LinkFaults

    return LinkFaults(faults, H, seed)


def msg(kind: str):
    return {"HEARTBEAT": mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 4, 3),
            "GPI": mavlink.MAVLink_global_position_int_message(0, 1, 1, 0, 0, 0, 0, 0, 0),
            "SYSTEM_TIME": mavlink.MAVLink_system_time_message(0, 0),
            "TRUTH": mavlink.MAVLink_debug_float_array_message(0, b"SIM_STATE", 0, [0.0] * 58)}[kind]


def test_link_dropout_silences_and_deafens_the_vehicle_but_not_the_marker_or_the_truth():
    lf = link(fault(kind="dropout", stream="link"))
    sent = {k: [n for n in range(0, 600, 50) if lf.send(msg(k), n)] for k in ("HEARTBEAT", "GPI", "SYSTEM_TIME",
                                                                                "TRUTH")}
    assert sent["HEARTBEAT"] == sent["GPI"] == [0, 50, 100, 150, 400, 450, 500, 550]
    assert sent["SYSTEM_TIME"] == sent["TRUTH"] == list(range(0, 600, 50))
    assert [n for n in range(0, 600, 50) if lf.receive_lost(69, n)] == [200, 250, 300, 350]
    assert (lf.lost, lf.lost_in) == (8, 4)


def test_link_loss_is_a_seeded_draw_per_message_and_step_both_ways():
    a = link(fault(kind="loss", stream="link", start_s=0.0, duration_s=10.0, loss=0.3))
    b = link(fault(kind="loss", stream="link", start_s=0.0, duration_s=10.0, loss=0.3))
    out = [a.send(msg("GPI"), n) for n in range(5000)]
    b.send(msg("HEARTBEAT"), 7)  # other messages in between change nothing
    assert out == [b.send(msg("GPI"), n) for n in range(5000)]
    assert 0.27 < 1 - sum(out) / 5000 < 0.33
    lost_in = sum(a.receive_lost(69, n) for n in range(5000))
    assert 0.27 < lost_in / 5000 < 0.33 and a.lost_in == lost_in
    other_seed = link(fault(kind="loss", stream="link", start_s=0.0, duration_s=10.0, loss=0.3), seed=3)
    assert out != [other_seed.send(msg("GPI"), n) for n in range(5000)]


def test_link_latency_holds_everything_in_order_and_nothing_overtakes_at_the_end():
    lf = link(fault(kind="latency", stream="link", latency_s=0.12))
    out = []
    for n in range(0, 600, 10):
        out += [(n, m.get_type()) for m in lf.release(n)]
        if lf.send(msg("GPI"), n):
            out.append((n, "now"))
        assert not lf.receive_lost(69, n)  # the setpoints go on time
    # sent at 200..390 leave 120 ms later; those sent at 400..500 wait behind the last held one (510)
    assert [n for n, k in out if k == "now"] == list(range(0, 200, 10)) + list(range(510, 600, 10))
    assert [n for n, k in out if k != "now"] == list(range(320, 510, 10)) + [510] * 12
    assert lf.delayed == 31 and lf.next_release() is None
