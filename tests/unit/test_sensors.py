"""Sensor streams: schedule in plant steps, noise/bias/latency statistics, message fields."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.core.frames import geodetic_to_ned
from auvftc.sim_bridge.sensors import StreamSet, sensor_streams, steps_for_rate

H = 0.001
GPI, RAW, ATT, LOCAL = 33, 24, 30, 32


def suite(**changes) -> StreamSet:
    return StreamSet(H, sensor_streams(replace(Config(), **changes), H))


def run(streams: StreamSet, n_end: int, x_of_n=lambda n: np.zeros(6)):
    """Poll every step 0..n_end; returns (step, message) pairs."""
    out = []
    for n in range(n_end + 1):
        out += [(n, m) for m in streams.poll(n, x_of_n(n))]
    return out


def test_default_rates_and_rate_zero_means_control_rate():
    s = suite(**{"sensors.gps.rate_hz": 10.0, "sensors.compass.rate_hz": 0.0})
    got = run(s, 999)
    counts = {k: sum(m.get_msgId() == k for _, m in got) for k in (GPI, RAW, ATT, LOCAL)}
    assert counts == {GPI: 10, RAW: 10, ATT: 50, LOCAL: 10}  # compass at 1 / 0.02 s
    assert [n for n, m in got if m.get_msgId() == GPI] == list(range(0, 1000, 100))
    assert steps_for_rate(0.0, H) is None and steps_for_rate(30.0, H) == 33


def test_set_interval_default_and_disable():
    s = suite(**{"sensors.gps.rate_hz": 10.0})
    assert s.set_interval_us(GPI, 50_000, 0) and s.interval_us(GPI) == 50_000
    assert s.set_interval_us(ATT, -1, 0) and s.interval_us(ATT) == -1
    assert not s.set_interval_us(0, 1000, 0) and s.interval_us(0) is None
    got = run(s, 999)
    assert sum(m.get_msgId() == GPI for _, m in got) == 20
    assert sum(m.get_msgId() == ATT for _, m in got) == 0
    assert s.set_interval_us(GPI, 0, 1000) and s.interval_us(GPI) == 100_000


def test_set_interval_keeps_a_running_streams_phase():
    # the service requests the rate the stream already has 4 ms after a sample: no extra sample
    # 4 ms later (its noise over 4 ms would read as an implausible speed: a `speed` pose reject)
    s = suite(**{"sensors.gps.rate_hz": 10.0})
    got = run(s, 503)
    assert s.set_interval_us(GPI, 100_000, 504)
    got += [(n, m) for n in range(504, 1000) for m in s.poll(n, np.zeros(6))]
    assert [n for n, m in got if m.get_msgId() == GPI] == list(range(0, 1000, 100))
    assert s.set_interval_us(GPI, 50_000, 1000)  # faster: the new interval after the last sample
    assert s.set_interval_us(ATT, -1, 1000) and s.set_interval_us(ATT, 0, 1010)  # restarted: at once
    got = [(n, m) for n in range(1000, 1200) for m in s.poll(n, np.zeros(6))]
    assert [n for n, m in got if m.get_msgId() == GPI] == [1000, 1050, 1100, 1150]
    assert [n for n, m in got if m.get_msgId() == ATT][0] == 1010


def test_noise_and_bias_statistics_and_determinism():
    ch = {"sensors.gps.rate_hz": 1000.0, "sensors.gps.noise_std_m": 0.3,
          "sensors.gps.bias_m": (2.0, -1.0), "sensors.compass.rate_hz": 1000.0,
          "sensors.compass.noise_std_deg": 1.5, "sensors.compass.bias_deg": -3.0}
    got = run(suite(**ch), 3999)
    local = np.array([(m.x, m.y) for _, m in got if m.get_msgId() == LOCAL])
    assert local.mean(axis=0) == pytest.approx([2.0, -1.0], abs=0.02)
    assert local.std(axis=0) == pytest.approx([0.3, 0.3], rel=0.05)
    yaw = np.degrees([m.yaw for _, m in got if m.get_msgId() == ATT])
    assert yaw.mean() == pytest.approx(-3.0, abs=0.08) and yaw.std() == pytest.approx(1.5, rel=0.05)
    again = run(suite(**ch), 3999)
    assert [m.pack(mavlink.MAVLink(None)) for _, m in got] == [
        m.pack(mavlink.MAVLink(None)) for _, m in again]


def test_latency_sends_old_samples_stamped_with_send_time():
    s = suite(**{"sensors.gps.rate_hz": 10.0, "sensors.gps.latency_s": 0.25})
    got = run(s, 1000, lambda n: np.array([n * H, 0, 0, 0, 0, 0]))  # x = t [m]
    local = [(n, m) for n, m in got if m.get_msgId() == LOCAL]
    assert [n for n, _ in local] == list(range(0, 1001, 100))
    for n, m in local:
        assert m.time_boot_ms == n
        assert m.x == pytest.approx(max(0.0, (n - 250) * H))  # at rest before t = 0


def test_message_fields():
    cfg = Config()
    s = suite()
    x = np.array([100.0, -50.0, math.radians(-90.0), 1.0, 0.0, 0.2])  # heading west, 1 m/s
    got = {m.get_msgId(): m for m in s.poll(0, x)}
    gpi, raw, att = got[GPI], got[RAW], got[ATT]
    pn, pe = geodetic_to_ned(gpi.lat * 1e-7, gpi.lon * 1e-7, cfg.sensors.origin_lat_deg,
                             cfg.sensors.origin_lon_deg)
    assert (pn, pe) == (pytest.approx(100.0, abs=0.012), pytest.approx(-50.0, abs=0.012))
    assert gpi.hdg == 27000 and (gpi.vx, gpi.vy) == (0, -100) and gpi.relative_alt == 0
    assert raw.fix_type == 3 and raw.cog == 27000 and raw.vel == 100
    assert att.yaw == pytest.approx(-math.pi / 2) and att.yawspeed == pytest.approx(0.2)
    x[2] = 7.0  # continuous plant yaw: wrapped in ATTITUDE, 0..35999 in hdg
    got = {m.get_msgId(): m for m in suite().poll(0, x)}
    assert -math.pi < got[ATT].yaw <= math.pi and 0 <= got[GPI].hdg < 36000


def test_noise_is_the_seeded_generators_sequence_whatever_the_block():
    """The samplers' block-drawn noise is the stream generator's own sequence (the noise of a seed
    does not depend on how it is drawn), across a block boundary."""
    from auvftc.sim_bridge.noise import NOISE_BLOCK, Noise

    noise, ref = Noise(np.random.default_rng([3, 33])), np.random.default_rng([3, 33])
    got, want = [], []
    for k in [2, 2, 1] * (NOISE_BLOCK // 2):
        got.extend(noise.take(k))
        want.extend(ref.standard_normal(k).tolist() if k > 1 else [float(ref.standard_normal())])
    assert got == want


def test_position_sample_equals_its_numpy_formula():
    """GPS position = x[:2] + bias + std n, velocity = J(psi) nu + std n, exactly (bit for bit)."""
    from auvftc.service.core.frames import J
    from auvftc.sim_bridge.noise import Noise
    from auvftc.sim_bridge.sensors import SensorModel

    cfg = replace(Config(), **{"sensors.gps.noise_std_m": 0.7, "sensors.gps.bias_m": (0.3, -0.2),
                               "sensors.gps.velocity_noise_std_mps": 0.05})
    model, noise, ref = SensorModel(cfg), Noise(np.random.default_rng(5)), np.random.default_rng(5)
    for x in np.random.default_rng(1).normal(0.0, 3.0, (200, 6)):
        got = model.position(x, noise)
        pos = x[:2] + model.bias + 0.7 * ref.standard_normal(2)
        vel = (J(x[2]) @ x[3:])[:2] + 0.05 * ref.standard_normal(2)
        assert got == (*pos.tolist(), *vel.tolist())


# ---------------------------------------------------------------------- 4-DOF: the depth sensor
DEPTH = {"dof": 4, **{f"{s}.{k}": v for s in ("plant", "model") for k, v in (("mz", 10.5), ("Zww", 69.0),
                                                                             ("buoyancy_n", 0.627))}}


def _depth_run(cfg: Config, seconds: float = 4.0) -> tuple[list[tuple[float, float, float]], list[float]]:
    """The offline sampler on a vehicle diving at full z stick: (time, depth reading, its arrival)
    per control tick, and the true depth per plant step."""
    from auvftc.sim_bridge.sensors import PoseSampler
    from auvftc.sim_bridge.vehicle import SimulatedVehicle

    v = SimulatedVehicle(cfg)
    ps = PoseSampler(cfg, v.h, 50.0)
    ps.poll(v.x)
    out, true = [], [float(v.x[6])]
    for k in range(round(seconds * 50)):
        for _ in range(20):
            ps.advance(v, v.h, np.array([0.0, 0.0, 0.0, 25.74]))
            true.append(float(v.x[6]))
        z, at = ps.depth()
        out.append(((k + 1) * 0.02, z, at))
    return out, true


def test_offline_depth_reading_has_its_own_rate_latency_bias_and_seed():
    cfg = replace(Config(), **{**DEPTH, "plant.initial.z": 1.0, "sensors.gps.rate_hz": 10.0,
                               "sensors.depth.rate_hz": 5.0, "sensors.depth.latency_s": 0.2,
                               "sensors.depth.bias_m": 0.05})
    out, true = _depth_run(cfg)
    # it arrives with the position messages (10 Hz) and holds the depth sensor's newest reading (5 Hz,
    # 0.2 s late, 0.05 m deep): what LOCAL_POSITION_NED z carries in the SITL
    for t, z, at in out:
        assert at == pytest.approx(math.floor(t * 10 + 1e-9) / 10)
        sampled = max(0.0, math.floor(at * 5 + 1e-9) / 5 - 0.2)
        assert z == pytest.approx(true[round(sampled / H)] + 0.05, abs=1e-12)
    assert out[-1][1] > 2.5
    # noise: white, its std, from the depth seed (or the sensors' when it has none)
    noisy = {**DEPTH, "sensors.depth.noise_std_m": 0.1, "plant.initial.z": 10.0}
    clean = _depth_run(replace(Config(), **{**noisy, "sensors.depth.noise_std_m": 0.0}), 40.0)[0]
    a = [z - c for (_, z, _), (_, c, _) in zip(_depth_run(replace(Config(), **noisy), 40.0)[0], clean)]
    assert np.std(a) == pytest.approx(0.1, rel=0.15) and abs(np.mean(a)) < 0.03
    seeded = [z for _, z, _ in _depth_run(replace(Config(), **{**noisy, "sensors.depth.seed": 7}), 1.0)[0]]
    same = [z for _, z, _ in _depth_run(replace(Config(), **{**noisy, "sensors.depth.seed": 2}), 1.0)[0]]
    default = [z for _, z, _ in _depth_run(replace(Config(), **noisy), 1.0)[0]]
    assert same == default != seeded  # sensors.seed is 2
    # 3-DOF: no depth
    from auvftc.sim_bridge.sensors import PoseSampler

    assert PoseSampler(Config(), H, 50.0).depth() is None


def test_depth_stream_is_sitl_message_for_message():
    """The SITL's streams (sensor_streams) and the offline sampler draw the same depth readings."""
    cfg = replace(Config(), **{**DEPTH, "plant.initial.z": 3.0, "sensors.depth.noise_std_m": 0.02,
                               "sensors.depth.rate_hz": 20.0})
    streams = StreamSet(H, sensor_streams(cfg, H))
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.1])
    local = [m for n in range(0, 1000) for m in streams.poll(n, x)
             if m is not None and m.get_type() == "LOCAL_POSITION_NED"]
    press = [m for n in range(0, 1) for m in StreamSet(H, sensor_streams(cfg, H)).poll(n, x)
             if m is not None and m.get_type() == "SCALED_PRESSURE2"]
    assert len(local) == 50 and len(press) == 1  # gps at every control tick (50 Hz), depth 20 Hz
    rng = np.random.default_rng([cfg.sensors.seed, mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2])
    readings = [3.0 + 0.02 * d for d in rng.standard_normal(20)]  # one draw a sample
    assert [m.z for m in local] == pytest.approx([readings[int(m.time_boot_ms // 50)] for m in local], abs=1e-12)
    assert {m.vz for m in local} == {0.1}  # the heave velocity when the position is sampled (no velocity noise)
