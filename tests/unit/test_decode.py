"""The one MAVLink decoder (service/decode.py) and its two readers: the service's supervision of a
live stream and identify's reading of a log judge the same stamps the same way."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.service import decode
from auvftc.service.codes import Code
from auvftc.service.supervision import VehicleMonitor
from auvftc.tools.identify.flight import _retime


def test_heartbeat_armed_bit_and_mode() -> None:
    armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    hb = decode.heartbeat(mavlink.MAVLink_heartbeat_message(12, 3, armed, 19, 4, 3))
    assert (hb.armed, hb.custom_mode, hb.manual, hb.active) == (True, 19, True, True)
    hb = decode.heartbeat(mavlink.MAVLink_heartbeat_message(12, 3, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19, 4, 3))
    assert (hb.armed, hb.active) == (False, False)
    assert not decode.heartbeat(mavlink.MAVLink_heartbeat_message(12, 3, armed, 0, 4, 3)).active  # STABILIZE


@pytest.mark.parametrize("gap,ms,ours,kind", [
    (100, 5100, 100.0, None),  # the stream goes on
    (-800, 4200, 20.0, None),  # within 1 s back: reordering
    (-60_000, 300, 2500.0, Code.VEHICLE_REBOOT),  # back to a time counted since a 2.5 s silence
    (-5000, 55_000, 100.0, Code.CLOCK_STEP),  # back, but further than the silence could count
    (30_000, 90_000, 100.0, Code.CLOCK_STEP),  # on, far beyond what our clock went
    (3000, 9000, 2500.0, None),  # on by the silence (+ 1 s): a dropout, not a step
])
def test_discontinuity_tells_a_reboot_from_a_clock_step(gap, ms, ours, kind) -> None:
    assert decode.discontinuity(gap, ms, ours) == kind


def test_the_uint32_wrap_is_no_step_back() -> None:
    assert decode.stamp_gap(2**32 - 100, 50) == 150
    assert decode.stamp_gap(2**32 - 100, 50, wraps=False) == 50 - (2**32 - 100)  # (TIMESYNC's tc1 does not wrap)


def test_heading_and_text_fields() -> None:
    assert decode.heading_rad(decode.HDG_UNKNOWN) is None and decode.heading_rad(18000) == pytest.approx(np.pi)
    assert decode.text_field(b"Arm: Battery\x00\x00junk") == "Arm: Battery" and decode.text_field("ok") == "ok"
    assert (decode.msg_name(decode.msg_id("ATTITUDE")), decode.msg_name(99999)) == ("ATTITUDE", "99999")


def _stream() -> tuple[np.ndarray, np.ndarray]:
    """An ATTITUDE stream at 10 Hz on our clock: a clock step 30 s on at 5 s (the stream goes on),
    then a reboot (3 s of silence, the stamps from 200 ms) at 10 s."""
    t = np.concatenate([np.arange(0, 10, 0.1), np.arange(13, 16, 0.1)])
    boot = np.where(t < 5, 1000 + t * 1e3, 31_000 + t * 1e3)
    boot = np.where(t >= 13, 200 + (t - 13) * 1e3, boot).round()
    return t, boot


def test_the_service_and_identify_break_the_same_stream_at_the_same_samples() -> None:
    t, boot = _stream()
    monitor, kinds = VehicleMonitor(), []
    for ts, ms in zip(t, boot):
        notes = monitor.on_message(mavlink.MAVLink_attitude_message(int(ms), 0, 0, 0, 0, 0, 0), float(ts))
        kinds += [(round(float(ts), 1), n.kind) for n in notes]
    assert kinds == [(5.0, Code.CLOCK_STEP), (13.0, Code.VEHICLE_REBOOT)]
    # identify retimes each stretch of one vehicle clock by its own offset: exact on jitter-free times
    assert np.allclose(_retime(t, boot), t, atol=1e-9)
    # and with receive jitter the stamps take it out, per stretch
    jitter = np.random.default_rng(1).uniform(0.0, 0.05, len(t))
    assert np.abs(_retime(t + jitter, boot) - (t + np.median(jitter))).max() < 0.03


def test_identify_unwraps_the_uint32_wrap() -> None:
    t = np.arange(0, 2, 0.1)
    boot = ((2**32 - 1000 + t * 1e3) % 2**32).round()
    assert np.allclose(_retime(t, boot), t, atol=1e-9)
