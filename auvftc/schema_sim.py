"""The ``sim`` section: the SITL plant's MAVLink endpoint (``auvftc sim``), its link impairments
and how its simulated autopilot boots. Re-exported by :mod:`auvftc.schema`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from auvftc.schema_fields import Vec2
from auvftc.schema_fields import key as _f


@dataclass(frozen=True)
class Impairment:
    loss: float = _f(0.0, "packet loss probability", ge=0, le=1)
    delay_s: float = _f(0.0, "fixed delay [s]", ge=0, le=10)
    jitter_s: float = _f(0.0, "uniform extra delay [0, jitter] [s]", ge=0, le=10)
    duplicate: float = _f(0.0, "duplication probability", ge=0, le=1)
    reorder: float = _f(0.0, "probability a packet is held back behind the next", ge=0, le=1)


@dataclass(frozen=True)
class BootConfig:
    """How the simulated autopilot starts (wall time since the plant started; 0 = at once)."""

    arm_refused_s: float = _f(
        0.0, "arming refused (MAV_RESULT_FAILED + CRITICAL STATUSTEXT) this long after boot; force-arm (param2 "
        "2989) skips it [s]", ge=0)
    arm_refused_text: str = _f("Arm: Battery 1 unhealthy", "the STATUSTEXT sent with a refused arm")
    ekf_origin_s: float = _f(
        0.0, "the EKF sets its origin this long after boot; before: GLOBAL_POSITION_INT lat = lon = 0, no "
        "LOCAL_POSITION_NED, EKF_UNINITIALIZED [s]", ge=0)
    ekf_gps_s: float = _f(
        0.0, "the EKF uses GPS this long after boot (STATUSTEXT, EKF_POS_HORIZ_ABS, GPS_RAW_INT 3D fix); before: "
        "position off by ekf_offset_m, GPS_RAW_INT no fix [s]", ge=0)
    ekf_offset_m: Vec2 = _f((0.0, 0.0), "position error N, E of the EKF before it uses GPS; then it steps to the "
                            "sensor model [m]")


@dataclass(frozen=True)
class SimConfig:
    bind: str = _f("127.0.0.1", "address the SITL endpoint binds")
    port: int = _f(14555, "UDP port the SITL endpoint binds (0 = any free port)", ge=0, le=65535)
    mode: Literal["realtime", "lockstep"] = _f("realtime", "clock mode")
    system_id: int = _f(1, "vehicle sysid", ge=1, le=255)
    component_id: int = _f(1, "vehicle compid", ge=1, le=255)
    gcs_sysid: int = _f(
        255, "SYSID_MYGCS / MAV_GCS_SYSID: MANUAL_CONTROL and RC overrides accepted only from this sysid", ge=1, le=255)
    pilot_timeout_s: float = _f(
        3.0, "RC_OVERRIDE_TIME: the last pilot input is held this long, then neutral (+ pilot failsafe "
        "STATUSTEXT) [s sim]", gt=0)
    truth_rate_hz: float = _f(50.0, "ground-truth debug stream rate [Hz]", ge=0)
    lockstep_step_s: float = _f(0.02, "plant advance per pilot input (MANUAL_CONTROL, RC override) in lockstep [s]",
                                gt=0)
    impair_in: Impairment = field(default_factory=Impairment)
    impair_out: Impairment = field(default_factory=Impairment)
    require_signing: bool = _f(False, "reject unsigned frames")
    signing_key_file: str | None = _f(None, "signing key file (32 bytes or 64 hex digits, mode 0600)")
    signing_state_dir: str | None = _f(
        None, "where the plant's signing timestamp is persisted (KEYNAME.sim.timestamp); null = next to the key")
    seed: int = _f(3, "seed of the impairments")
    initial_mode: int = _f(19, "ArduSub custom mode at boot (0 STABILIZE, 19 MANUAL, ...)", ge=0)
    lockstep_resend_s: float = _f(
        0.1, "lockstep: re-send the last step after this long without a setpoint [s wall]", gt=0)
    autopilot: Literal["ardupilotmega", "generic"] = _f(
        "ardupilotmega", "HEARTBEAT autopilot (ardupilotmega: ground stations show ArduSub mode names)")
    gcs_failsafe_s: float = _f(
        0.0, "FS_GCS_ENABLE / FS_GCS_TIMEOUT: armed, disarm after this long without a HEARTBEAT from the GCS sysid, "
        "0 = off [s wall]", ge=0)
    ekf_status_rate_hz: float = _f(0.0, "EKF_STATUS_REPORT rate, 0 = not sent (SET_MESSAGE_INTERVAL can start it) "
                                   "[Hz]", ge=0)
    boot: BootConfig = field(default_factory=BootConfig)
