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
