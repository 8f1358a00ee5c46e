"""PoseDecoder: MAVLink position/attitude -> validated NED PoseSample, rejects by reason."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.schema import Config
from auvftc.service.core.frames import ned_to_geodetic
from auvftc.service.pose import PoseDecoder

LAT0, LON0 = 47.3769, 8.5417
S = 1_000_000_000


def gpi(ms: int, north: float, east: float, hdg_deg: float | None = 90.0):
    lat, lon = ned_to_geodetic(north, east, LAT0, LON0)
    hdg = 65535 if hdg_deg is None else round(hdg_deg * 100)
    return mavlink.MAVLink_global_position_int_message(ms, round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, hdg)


def att(ms: int, yaw: float):
    return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def lpn(ms: int, x: float, y: float):
    return mavlink.MAVLink_local_position_ned_message(ms, x, y, 0.0, 0.0, 0.0, 0.0)


def decoder(**changes) -> PoseDecoder:
    cfg = replace(Config(), **{"link.origin_lat_deg": LAT0, "link.origin_lon_deg": LON0, **changes})
    return PoseDecoder(cfg)


def test_global_position_with_attitude_yaw():
    d = decoder()
    d.on_message(att(0, 0.5), 0)
    p = d.on_message(gpi(0, 3.0, -4.0), 1000)
    assert p is not None and p.source == "global"
    assert p.x == pytest.approx(3.0, abs=0.01) and p.y == pytest.approx(-4.0, abs=0.01)
    assert p.psi == pytest.approx(0.5)
    assert d.latest is p and p.t_ns == 1000


def test_hdg_is_the_fallback_and_no_yaw_is_rejected():
    d = decoder()
    p = d.on_message(gpi(0, 0.0, 0.0, hdg_deg=270.0), 0)
    assert p.psi == pytest.approx(-math.pi / 2)
    assert d.on_message(gpi(100, 0.0, 0.0, hdg_deg=None), S // 10) is None
    assert d.rejects["no_yaw"] == 1


def test_attitude_after_the_fix_updates_its_yaw():
    d = decoder()
    d.on_message(gpi(0, 1.0, 1.0), 0)
    d.on_message(att(5, 4.0), 5_000_000)  # wrapped to (-pi, pi]
    assert d.latest.psi == pytest.approx(4.0 - 2 * math.pi)
    assert d.latest.x == pytest.approx(1.0, abs=0.01)


def test_origin_is_the_first_good_fix_when_not_configured():
    d = PoseDecoder(Config())
    assert d.on_message(mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0), 0) is None
    assert d.rejects["no_fix"] == 1
    lat, lon = ned_to_geodetic(10.0, 0.0, LAT0, LON0)
    p = d.on_message(gpi(0, 10.0, 0.0), 0)
    assert d.origin == pytest.approx((lat, lon), abs=1e-7)
    assert (p.x, p.y) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_local_source_uses_local_position_only():
    d = decoder(**{"link.position_source": "local"})
    d.on_message(att(0, -1.0), 0)
    assert d.on_message(gpi(0, 5.0, 5.0), 0) is None
    p = d.on_message(lpn(0, 1.25, -2.5), 0)
    assert (p.x, p.y, p.psi, p.source) == (1.25, -2.5, -1.0, "local")


def test_rejects_by_reason():
    # a gate loose enough (4 m/s^2 off the prediction, 1 cm noise) that the hard limits decide
    d = decoder(**{"link.position_source": "local", "failsafe.max_position_jump_m": 2.0,
                   "failsafe.max_speed_mps": 3.0, "failsafe.position_noise_m": 0.01,
                   "failsafe.max_accel_mps2": 4.0})
    d.on_message(att(0, 0.0), 0)
    assert d.on_message(lpn(1000, 0.0, 0.0), 0) is not None
    assert d.on_message(lpn(1000, 0.1, 0.0), S // 100) is None  # same vehicle time: duplicate
    assert d.on_message(lpn(900, 0.1, 0.0), S // 100) is None  # older than the track's first fix
    assert d.on_message(lpn(1100, 2.5, 0.0), S // 10) is None  # 2.5 m > 2 m
    assert d.on_message(lpn(1100, 0.5, 0.0), S // 10) is None  # 5 m/s > 3 m/s
    assert d.on_message(lpn(1100, float("nan"), 0.0), S // 10) is None
    assert d.on_message(lpn(1100, 0.2, 0.0), S // 10) is not None  # 2 m/s: fine
    assert dict(d.rejects) == {"stale": 2, "jump": 1, "speed": 1, "non_finite": 1}
    assert d.accepted == 2 and d.out_of_order == 0


def test_an_older_fix_goes_to_the_delay_line_a_repeat_is_a_duplicate() -> None:
    """Fixes at 10 Hz of a vehicle at 1 m/s north. One overtaken by the next (the link reordered
    them) is queued as out of order, never the latest; a repeat of an accepted stamp, one older
    than observer.history_s (2 s) before the newest, or one before the track's re-anchoring is
    stale; one off the track predicted back to its stamp is an innovation reject."""
    d = decoder(**{"link.position_source": "local"})
    for k in (*range(18), 19):  # the fix of 2800 ms is held up on the link
        d.on_message(att(1000 + 100 * k, 0.0), k * S // 10)
        assert d.on_message(lpn(1000 + 100 * k, 0.1 * k, 0.0), k * S // 10) is not None
    newest = d.latest
    assert d.on_message(lpn(2800, 1.8, 0.0), 2 * S) is None  # overtaken by the fix of 2900 ms
    assert d.latest is newest and [(f.yaw, f.boot_ms, f.value, f.t_ns) for f in d.late] == [
        (False, 2800, (1.8, 0.0), 2 * S)]
    assert d.on_message(lpn(2800, 1.8, 0.0), 2 * S) is None  # the same datagram again
    assert d.on_message(lpn(2900, 1.9, 0.0), 2 * S) is None  # a repeat of the newest
    assert d.on_message(lpn(800, -0.2, 0.0), 2 * S) is None  # 2.1 s before the newest
    assert d.on_message(lpn(2850, 5.0, 0.0), 2 * S) is None  # 3.1 m off where the track was then
    assert (d.out_of_order, dict(d.rejects)) == (1, {"stale": 3, "innovation": 1}) and len(d.late) == 1
    assert d.gating is None and d.latest is newest  # the gate's episode and the track untouched
    d.reanchor()  # origin reset: the queue is dropped, nothing before the new anchor is late
    assert not d.late
    d.on_message(lpn(3000, 2.0, 0.0), 2 * S + S // 10)
    assert d.on_message(lpn(2950, 1.95, 0.0), 2 * S + S // 10) is None and d.rejects["stale"] == 4
    # an ATTITUDE overtaken by a newer one: out of order too (its yaw, not the newest); a repeat is stale
    d.on_message(att(3100, 0.03), 2 * S + S // 10)
    d.on_message(att(3050, 0.02), 2 * S + S // 10)
    d.on_message(att(3100, 0.03), 2 * S + S // 10)
    assert d.yaw == (pytest.approx(0.03), 2 * S + S // 10) and d.rejects["stale"] == 5
    assert [(f.yaw, f.boot_ms, f.value) for f in d.late] == [(True, 3050, (pytest.approx(0.02),))]
    assert d.out_of_order == 2
    off = decoder(**{"link.position_source": "local", "observer.delay_compensation": False})
    off.on_message(att(0, 0.0), 0)
    off.on_message(lpn(1000, 0.0, 0.0), 0)
    assert off.on_message(lpn(950, 0.0, 0.0), S // 100) is None and (off.out_of_order, off.rejects["stale"]) == (0, 1)


def test_checks_reanchor_after_a_dropout():
    d = decoder(**{"link.position_source": "local"})
    d.on_message(att(0, 0.0), 0)
    d.on_message(lpn(60_000, 0.0, 0.0), 0)
    d.on_message(att(0, 0.0), 2 * S)
    # vehicle rebooted (time_boot_ms reset) and moved 4 m during a 2 s dropout: accepted
    p = d.on_message(lpn(10, 4.0, 0.0), 2 * S)
    assert p is not None and p.x == 4.0
