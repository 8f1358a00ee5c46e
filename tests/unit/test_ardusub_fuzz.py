"""The simulated ArduSub's handler under hostile RC overrides, parameter messages and MAVFTP:
never raises, never commands a force from garbage, parameters stay finite and in range."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import plant_datagram
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc import config as config_mod

CONFIG = Path(__file__).resolve().parents[2] / "config"
FUZZ = settings(max_examples=int(os.environ.get("AUVFTC_FUZZ_EXAMPLES", "200")), deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
NAMES = ["SYSID_MYGCS", "MAV_GCS_SYSID", "SYSID_THISMAV", "RC_OVERRIDE_TIME", "FS_PILOT_INPUT", "FS_PILOT_TIMEOUT",
         "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "JS_GAIN_DEFAULT", "NO_SUCH_PARAM", "", "X" * 16]

floats = st.one_of(st.floats(width=32), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 0.5, 255.0, 1e9]))
pwm = st.one_of(st.integers(0, 65535), st.sampled_from([0, 65535, 1099, 1100, 1500, 1900, 1901]))
msgs = st.one_of(
    st.builds(lambda t, c, ch: mavlink.MAVLink_rc_channels_override_message(t, c, *ch),
              st.sampled_from([0, 1, 2, 255]), st.sampled_from([0, 1, 2]), st.lists(pwm, min_size=8, max_size=8)),
    st.builds(lambda n, v, t: mavlink.MAVLink_param_set_message(1, 1, n.encode(), v, t),
              st.sampled_from(NAMES), floats, st.integers(0, 255)),
    st.builds(lambda n, i: mavlink.MAVLink_param_request_read_message(1, 1, n.encode(), i),
              st.sampled_from(NAMES), st.integers(-32768, 32767)),
    st.just(mavlink.MAVLink_param_request_list_message(1, 1)),
    st.builds(lambda p: mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, p),
              st.lists(st.integers(0, 255), min_size=251, max_size=251)),
    st.builds(lambda x, y, r: mavlink.MAVLink_manual_control_message(1, x, y, 500, r, 0),
              *[st.integers(-32768, 32767)] * 3),
)


def pack(msg: mavlink.MAVLink_message) -> bytes:
    out: list[bytes] = []

    class Sink:
        def write(self, data: bytes) -> None:
            out.append(bytes(data))

    mavlink.MAVLink(Sink(), 255, 190).send(msg)
    return out[0]


@pytest.fixture(params=["linear", "thrusters"])
def bridge(request):
    from auvftc.sim_bridge.bridge import SimBridge

    cfg = config_mod.load(CONFIG / "sim.yaml")
    if request.param == "thrusters":
        cfg = config_mod.replace(cfg, **{"plant.thrusters": {"gain": 0.5}})
    sim = SimBridge(cfg)
    plant_datagram(sim, pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)))
    assert sim.ardusub.armed
    return sim


@FUZZ
@given(batch=st.lists(msgs, min_size=1, max_size=12))
def test_hostile_pilot_input_and_parameters(bridge, batch) -> None:
    plant_datagram(bridge, b"".join(pack(m) for m in batch))
    ap = bridge.ardusub
    # the force commanded is finite and no more than what full stick / full motor input gives
    full = np.abs(ap.actuator.wrench([1000, 1000, 1000])) + np.abs(ap.actuator.wrench([1000, -1000, 1000]))
    tau = ap.tau()
    assert np.isfinite(tau).all() and (np.abs(tau) <= full + 1e-9).all()
    assert (np.abs(ap.axes) <= 1000).all()  # the held input is a stick, whatever PWM came in
    values = ap.params.values()
    assert all(math.isfinite(v) for v in values.values())
    assert 1 <= values["SYSID_MYGCS"] <= 255 and 0.01 <= values["RC_OVERRIDE_TIME"] <= 120
    assert values["FS_GCS_ENABLE"] in (0, 1, 2) and values["FS_PILOT_INPUT"] in (0, 1, 2)
    assert ("JS_GAIN_DEFAULT" in values) == (bridge.cfg.plant.thrusters is not None)
