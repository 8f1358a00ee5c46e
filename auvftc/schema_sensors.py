"""The ``sensors`` section: the simulated GPS, compass and depth sensor, and their scheduled faults
(``sensors.faults``). Re-exported by :mod:`auvftc.schema`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from auvftc.schema_fields import Vec2
from auvftc.schema_fields import key as _f


@dataclass(frozen=True)
class GpsConfig:
    rate_hz: float = _f(0.0, "position sample rate, 0 = every control tick [Hz]", ge=0)
    noise_std_m: float = _f(0.0, "white position noise std per axis [m]", ge=0)
    bias_m: Vec2 = _f((0.0, 0.0), "constant position bias N, E [m]")
    latency_s: float = _f(0.0, "measurement latency [s]", ge=0, le=5)
    velocity_noise_std_mps: float = _f(0.0, "white NED velocity noise std per axis [m/s]", ge=0)


@dataclass(frozen=True)
class CompassConfig:
    rate_hz: float = _f(0.0, "heading sample rate, 0 = every control tick [Hz]", ge=0)
    noise_std_deg: float = _f(0.0, "white heading noise std [deg]", ge=0)
    bias_deg: float = _f(0.0, "constant heading bias [deg]")
    latency_s: float = _f(0.0, "measurement latency [s]", ge=0, le=5)
    yaw_rate_noise_std_dps: float = _f(0.0, "white yaw-rate noise std [deg/s]", ge=0)


@dataclass(frozen=True)
class DepthConfig:
    """The depth (pressure) sensor of a 4-DOF plant (``dof: 4``): what LOCAL_POSITION_NED z and
    GLOBAL_POSITION_INT relative_alt carry (the newest reading at each message)."""

    rate_hz: float = _f(0.0, "depth sample rate, 0 = every control tick [Hz]", ge=0)
    noise_std_m: float = _f(0.0, "white depth noise std [m]", ge=0)
    bias_m: float = _f(0.0, "constant depth bias (positive: reads deeper) [m]")
    latency_s: float = _f(0.0, "measurement latency [s]", ge=0, le=5)
    seed: int | None = _f(None, "seed of the depth noise; null = sensors.seed")


SENSOR_FAULT_KINDS = ("dropout", "jump", "nan", "freeze", "time_step", "latency", "reorder", "loss")
LINK_FAULT_KINDS = ("dropout", "latency", "loss")  # the kinds stream "link" takes


@dataclass(frozen=True)
class SensorFault:
    """One scheduled fault of the simulated sensors (``sensors.faults``), active while
    start_s <= t < start_s + duration_s on the simulation clock (sim_bridge/sensor_faults.py).

    stream: position = GLOBAL_POSITION_INT, GPS_RAW_INT, LOCAL_POSITION_NED; yaw = ATTITUDE;
    pose = all four; link = the whole link (kinds dropout, latency, loss: every message to the
    service but SYSTEM_TIME and the ground truth, and dropout/loss also the setpoints back). The
    ground truth is never affected.
    """

    kind: Literal["dropout", "jump", "nan", "freeze", "time_step", "latency", "reorder", "loss"] | None = _f(
        None, "dropout (not sent) | jump (offset) | nan (invalid fields) | freeze (last values repeated) | "
        "time_step (time_boot_ms offset) | latency (extra delay) | reorder (single samples held up, "
        "overtaken) | loss (stream link: each message lost with probability loss); required")
    stream: Literal["position", "yaw", "pose", "link"] = _f(
        "pose", "messages affected: position (GLOBAL_POSITION_INT, GPS_RAW_INT, LOCAL_POSITION_NED), yaw "
        "(ATTITUDE), pose (both) or link (everything both ways but SYSTEM_TIME and the truth)")
    start_s: float | None = _f(None, "window start, simulation time since the plant started [s]; required", ge=0)
    duration_s: float | None = _f(None, "window length [s]; required", gt=0)
    north_m: float = _f(0.0, "jump: north offset of the reported position [m]")
    east_m: float = _f(0.0, "jump: east offset of the reported position [m]")
    yaw_deg: float = _f(0.0, "jump: offset of the reported heading [deg]")
    value: Literal["nan", "inf", "-inf"] = _f(
        "nan", "nan: the value of the float fields (integer fields: signed the type's minimum, what a C cast "
        "of a NaN gives on x86; unsigned its maximum, MAVLink's unknown)")
    time_step_ms: int = _f(0, "time_step: added to time_boot_ms (negative: back in time) [ms]")
    latency_s: float = _f(0.0, "latency: extra delay of the samples taken in the window (stream link: of the "
                              "messages sent in it); reorder: of the held-up ones [s]", ge=0, le=5)
    every_n: int = _f(3, "reorder: one sample in every_n of those taken in the window is held up", ge=1)
    loss: float = _f(0.0, "loss: probability that a message (either way) is lost", ge=0, le=1)


@dataclass(frozen=True)
class SensorsConfig:
    gps: GpsConfig = field(default_factory=GpsConfig)
    compass: CompassConfig = field(default_factory=CompassConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    origin_lat_deg: float = _f(47.3769, "latitude of the NED origin of the simulated world", ge=-89, le=89)
    origin_lon_deg: float = _f(8.5417, "longitude of the NED origin of the simulated world", ge=-180, le=180)
    seed: int = _f(2, "seed of the sensor noise")
    system_time_rate_hz: float = _f(1.0, "SYSTEM_TIME stream rate in realtime mode [Hz]", ge=0)
    faults: tuple[SensorFault, ...] = _f((), "scheduled sensor faults, in both simulate and sim (SensorFault)")
