"""The MAVLink contract both sides keep (docs/mavlink.md): mode ids, stick range, identities;
and the line the SITL plant announces its port with.

The service (``auvftc run``) and the SITL plant (``auvftc sim``) import these values from here
and nowhere else, so the two ends cannot drift apart. How a stick becomes a force is the
actuator map's business (``service/core/thrusters.py``), shared the same way.

``auvftc sim: listening on udp HOST:PORT (MODE, sysid N, GCS sysid M)`` on the plant's stderr
(:func:`listening_line`): a parent that started it with ``--port 0`` learns the bound port from
it (:func:`listening_port`; ``auvftc.procs.Plant`` waits for it).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# ArduSub custom modes (HEARTBEAT.custom_mode)
MODE_MANUAL = 19
ARDUSUB_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE",
                 9: "SURFACE", 16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT", 21: "SURFTRAK"}
MODE_IDS = {name: mode for mode, name in ARDUSUB_MODES.items()}

# MANUAL_CONTROL: x forward, y lateral, r yaw in [-STICK_MAX, STICK_MAX]; z heave 0..1000
STICK_MAX = 1000
Z_NEUTRAL = 500

# RC_CHANNELS_OVERRIDE in MANUAL, as ArduSub maps it (1-based channel numbers)
RC_NEUTRAL_US = 1500
RC_MIN_US, RC_MAX_US = 1100, 1900
RC_CHANNELS = {"roll": 2, "throttle": 3, "yaw": 4, "forward": 5, "lateral": 6}  # roll, throttle: 4-DOF

# identities
GCS_SYSID = 255  # ArduSub's default SYSID_MYGCS / MAV_GCS_SYSID
GCS_PARAMS = ("SYSID_MYGCS", "MAV_GCS_SYSID")
ONBOARD_COMPID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER

# the SITL plant's ground truth: DEBUG_FLOAT_ARRAY named TRUTH_NAME, data[:len(TRUTH_FIELDS)]
TRUTH_NAME = "SIM_STATE"
TRUTH_FIELDS = ("x", "y", "psi", "u", "v", "r", "tau_x", "tau_y", "tau_n",
                "tau_cmd_x", "tau_cmd_y", "tau_cmd_n", "d_x", "d_y", "d_n", "vc_n", "vc_e")
# dof 4: the same, then depth and heave velocity (down positive) and the heave force applied and commanded
TRUTH_FIELDS_4DOF = (*TRUTH_FIELDS, "z", "w", "tau_z", "tau_cmd_z")

# EKF_STATUS_REPORT.flags a position the vehicle stands by needs
EKF_POS_OK = mavlink.EKF_POS_HORIZ_ABS
EKF_UNINITIALIZED = mavlink.EKF_UNINITIALIZED


# lockstep: which step a setpoint answers, in MANUAL_CONTROL.aux6 (enabled_extensions stays 0, so
# an autopilot ignores it); the SITL plant applies one answer per step and drops the rest
LOCKSTEP_TAG_MOD = 32767


def lockstep_tag(time_boot_ms: int) -> int:
    """The tag of the step whose marker (SYSTEM_TIME) said ``time_boot_ms``; 0 means untagged."""
    return int(time_boot_ms) % LOCKSTEP_TAG_MOD + 1


def manual_control(stick: Sequence[float], target: int, tag: int = 0) -> mavlink.MAVLink_manual_control_message:
    """MANUAL_CONTROL for stick (x, y, r) with neutral heave, or (x, y, r, z) (z 0..1000, > 500 up),
    no buttons; ``tag``: lockstep_tag."""
    x, y, r = (max(-STICK_MAX, min(STICK_MAX, int(v))) for v in stick[:3])
    z = max(0, min(2 * Z_NEUTRAL, int(stick[3]))) if len(stick) > 3 else Z_NEUTRAL
    return mavlink.MAVLink_manual_control_message(target, x, y, z, r, 0, aux6=tag)


LISTENING = "listening on udp "  # what a parent waits for on the plant's stderr
_LISTENING = re.compile(LISTENING + r"(\S+):(\d+)")


def listening_line(host: str, port: int, mode: str, system_id: int, gcs_sysid: int) -> str:
    """The announcement :func:`listening_port` recognises."""
    return f"auvftc sim: {LISTENING}{host}:{port} ({mode}, sysid {system_id}, GCS sysid {gcs_sysid})"


def listening_port(line: str) -> int | None:
    """The port announced by a :func:`listening_line` (None for any other line)."""
    m = _LISTENING.search(line)
    return int(m.group(2)) if m else None
