"""Configuration: frozen dataclasses loaded from YAML and validated in one place.

One schema serves every command: a YAML file overrides any subset of the defaults below, so
``config/sitl_paper.yaml`` can configure both the plant (``sim``) and the service (``run``).
Every problem is reported at once, each with file, line and key path::

    config/bad.yaml:12: controller.r: expected a number with 0 < r < 1, got 1.5

Field metadata understood by the validator: ``gt``, ``ge``, ``lt``, ``le`` (bounds),
``doc`` (one line, used in error messages and in the config reference). A field typed
``tuple[float, float, float]`` also accepts a scalar, which is broadcast to the three axes.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]


def _f(default: Any, doc: str = "", **bounds: float) -> Any:
    """A dataclass field with a default, bounds and a one-line doc."""
    meta = dict(bounds, doc=doc)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- plant (SPEC §2)
@dataclass(frozen=True)
class InitialState:
    x: float = _f(0.0, "initial north position [m]")
    y: float = _f(0.0, "initial east position [m]")
    yaw_deg: float = _f(0.0, "initial heading [deg]")
    u: float = _f(0.0, "initial surge velocity [m/s]")
    v: float = _f(0.0, "initial sway velocity [m/s]")
    r: float = _f(0.0, "initial yaw rate [rad/s]")


@dataclass(frozen=True)
class PlantConfig:
    m11: float = _f(25.8, "surge inertia [kg]", gt=0)
    m22: float = _f(33.8, "sway inertia [kg]", gt=0)
    m33: float = _f(2.76, "yaw inertia [kg m^2]", gt=0)
    Xu: float = _f(12.0, "linear surge damping [kg/s]", ge=0)
    Yv: float = _f(17.0, "linear sway damping [kg/s]", ge=0)
    Nr: float = _f(0.5, "linear yaw damping [kg m^2/s]", ge=0)
    Xuu: float = _f(2.5, "quadratic surge damping X_u|u| [kg/m]", ge=0)
    Yvv: float = _f(17.0, "quadratic sway damping Y_v|v| [kg/m]", ge=0)
    Nrr: float = _f(0.1, "quadratic yaw damping N_r|r| [kg m^2]", ge=0)
    mass_factor: float = _f(1.0, "true/nominal inertia ratio (parameter perturbation)", gt=0)
    damping_factor: float = _f(1.0, "true/nominal damping ratio (parameter perturbation)", ge=0)
    rate_hz: float = _f(1000.0, "RK4 integration rate [Hz]", ge=10, le=100000)
    thruster_lag_s: float = _f(0.0, "first-order thruster time constant, 0 = none [s]", ge=0)
    thrust_limits: Vec3 | None = _f(None, "physical actuator limits [N, N, N m]; null = none", gt=0)
    initial: InitialState = field(default_factory=InitialState)


@dataclass(frozen=True)
class DisturbanceConfig:
    sine_amplitude: Vec3 = _f((0.1, 0.1, 0.1), "amplitude of d = A sin(w t) [N, N, N m]")
    sine_omega: float = _f(1.0, "angular frequency of the sinusoidal disturbance [rad/s]", ge=0)
    current_ned: Vec2 = _f((0.0, 0.0), "ocean current in NED [m/s]")
    current_variation: float = _f(0.0, "slow current speed variation amplitude [m/s]", ge=0)
    current_period_s: float = _f(300.0, "period of the slow current variation [s]", gt=0)
    random_std: Vec3 = _f((0.0, 0.0, 0.0), "band-limited random force std [N, N, N m]")
    random_bandwidth_hz: float = _f(0.5, "bandwidth of the random force [Hz]", gt=0)
    seed: int = _f(1, "seed of the random disturbance")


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
class SensorsConfig:
    gps: GpsConfig = field(default_factory=GpsConfig)
    compass: CompassConfig = field(default_factory=CompassConfig)
    origin_lat_deg: float = _f(47.3769, "latitude of the NED origin of the simulated world", ge=-89, le=89)
    origin_lon_deg: float = _f(8.5417, "longitude of the NED origin of the simulated world", ge=-180, le=180)
    seed: int = _f(2, "seed of the sensor noise")
    system_time_rate_hz: float = _f(1.0, "SYSTEM_TIME stream rate in realtime mode [Hz]", ge=0)


# --------------------------------------------------------------------------- control (SPEC §3)
@dataclass(frozen=True)
class ActuationConfig:
    full_scale: Vec3 = _f((100.0, 100.0, 25.0), "force/moment at stick 1000 [N, N, N m]", gt=0)
    saturation: bool = _f(False, "clip tau to limits (and compensate, SPEC §3 anti-windup)")
    limits: Vec3 = _f((60.0, 60.0, 15.0), "saturation limits [N, N, N m]", gt=0)
    anti_windup: bool = _f(True, "feed tau_applied - tau_commanded into xi2 when saturating")


@dataclass(frozen=True)
class RbfConfig:
    u_grid: Vec3 = _f((-1.0, 2.0, 5.0), "centre grid for u: lo, hi, count")
    v_grid: Vec3 = _f((-1.0, 1.0, 5.0), "centre grid for v: lo, hi, count")
    r_grid: Vec3 = _f((-1.0, 1.0, 5.0), "centre grid for r: lo, hi, count")
    width: float = _f(0.6, "Gaussian width b", gt=0)


@dataclass(frozen=True)
class ObserverConfig:
    K1: Vec3 = _f((10.0, 10.0, 10.0), "position correction gain K1", gt=0)
    K2: Vec3 = _f((50.0, 50.0, 50.0), "velocity correction gain K2", gt=0)
    rbf: RbfConfig = field(default_factory=RbfConfig)


@dataclass(frozen=True)
class PidConfig:
    wn: Vec3 = _f((1.0, 1.0, 2.0), "closed-loop natural frequency per axis [rad/s]", gt=0)
    zeta: Vec3 = _f((1.0, 1.0, 1.0), "closed-loop damping ratio per axis", gt=0)
    integral_ratio: float = _f(0.1, "integral corner as a fraction of wn (0 = no integral)", ge=0)
    integral_limit: Vec3 = _f((20.0, 20.0, 5.0), "anti-windup clamp on the integral term [N, N, N m]", ge=0)


@dataclass(frozen=True)
class DscConfig:
    k1: Vec3 | None = _f(None, "k1 for the dsc baseline; null = controller.k1", gt=0)
    k2: Vec3 | None = _f(None, "k2 for the dsc baseline; null = controller.k2", gt=0)


@dataclass(frozen=True)
class ControllerConfig:
    kind: Literal["paper", "dsc", "pid"] = _f("paper", "controller: paper | dsc | pid")
    rate_hz: float = _f(50.0, "control rate [Hz]", ge=10, le=5000)
    k1: Vec3 = _f((15.0, 15.0, 15.0), "virtual-control gain k1 (21)", gt=0)
    k2: Vec3 = _f((30.0, 30.0, 30.0), "control-law gain k2 (22)", gt=0)
    C1: Vec3 = _f((30.0, 30.0, 30.0), "compensation gain C1 (19)", gt=0)
    C2: Vec3 = _f((30.0, 30.0, 30.0), "compensation gain C2 (20)", gt=0)
    s1: Vec3 = _f((1.0, 1.0, 1.0), "finite-time gain s1 (19), (21)", ge=0)
    s2: Vec3 = _f((1.0, 1.0, 1.0), "finite-time gain s2 (20), (22)", ge=0)
    r: float = _f(0.6, "fractional power r, 0 < r < 1", gt=0, lt=1)
    filter_r1: Vec3 = _f((30.0, 30.0, 30.0), "command filter gain r1 (16)", gt=0)
    filter_r2: Vec3 = _f((30.0, 30.0, 30.0), "command filter gain r2 (17)", gt=0)
    filter_kappa: float = _f(1.0, "atan(kappa e) sharpness in (16); 1 = the paper", gt=0)
    gamma: float = _f(30.0, "adaptation gain Gamma (32)", ge=0)
    sigma: float = _f(1.0, "sigma-modification leakage (32)", ge=0)
    adapt: bool = _f(True, "run the adaptive NN law")
    feedback: Literal["measured", "observer"] = _f(
        "measured", "pose fed back in z1 (14): the measurement (paper) or the observer's eta_hat (input filtering)")
    substeps: int = _f(1, "explicit Euler sub-steps per control tick", ge=1, le=100)
    pid: PidConfig = field(default_factory=PidConfig)
    dsc: DscConfig = field(default_factory=DscConfig)


@dataclass(frozen=True)
class Waypoint:
    x: float = _f(0.0, "north [m]")
    y: float = _f(0.0, "east [m]")


@dataclass(frozen=True)
class TrajectoryConfig:
    kind: Literal["circle", "figure8", "waypoints", "hold"] = _f("circle", "reference shape")
    radius: float = _f(5.0, "circle radius / figure-eight half-width [m]", gt=0)
    omega: float = _f(0.1, "angular rate of circle / figure-eight [rad/s]", gt=0)
    speed: float = _f(0.3, "waypoint cruise speed [m/s]", gt=0)
    blend_radius: float = _f(1.0, "waypoint corner blend radius [m]", ge=0)
    waypoints: tuple[Waypoint, ...] = _f((), "waypoint list (kind: waypoints)")
    relative: bool = _f(False, "start the reference at the vehicle's pose at start")
    offset: Vec2 = _f((0.0, 0.0), "NED offset of the reference origin [m]")


@dataclass(frozen=True)
class SimulationConfig:
    duration_s: float = _f(100.0, "offline run length [s]", gt=0)
    steady_from_s: float = _f(20.0, "start of the steady window for *_steady metrics [s]", ge=0)
    observer_from_s: float = _f(10.0, "observer_rmse is scored from this time on [s]", ge=0)


# --------------------------------------------------------------------------- service (SPEC §5)
@dataclass(frozen=True)
class StreamRates:
    GLOBAL_POSITION_INT: float = _f(10.0, "requested rate [Hz]", ge=0, le=200)
    ATTITUDE: float = _f(20.0, "requested rate [Hz]", ge=0, le=200)
    LOCAL_POSITION_NED: float = _f(0.0, "requested rate [Hz], 0 = not requested", ge=0, le=200)


@dataclass(frozen=True)
class LinkConfig:
    connection: str = _f("udpout:127.0.0.1:14555", "pymavlink connection string")
    source_system: int = _f(255, "our MAVLink sysid (must equal the vehicle's GCS sysid)", ge=1, le=255)
    source_component: int = _f(191, "our MAVLink compid (MAV_COMP_ID_ONBOARD_COMPUTER)", ge=1, le=255)
    vehicle_system: int = _f(1, "vehicle sysid", ge=1, le=255)
    vehicle_component: int = _f(1, "vehicle compid", ge=1, le=255)
    position_source: Literal["global", "local"] = _f("global", "GLOBAL_POSITION_INT or LOCAL_POSITION_NED")
    stream_rates: StreamRates = field(default_factory=StreamRates)
    heartbeat_wait_s: float = _f(30.0, "how long to wait for the vehicle at start [s]", gt=0)
    heartbeat_timeout_s: float = _f(3.0, "vehicle heartbeat loss after [s]", gt=0)
    origin_lat_deg: float | None = _f(None, "NED origin latitude; null = first good fix")
    origin_lon_deg: float | None = _f(None, "NED origin longitude; null = first good fix")
    arm_on_start: bool = _f(False, "arm the vehicle at start (off: the operator arms)")
    set_manual_on_start: bool = _f(False, "switch the vehicle to MANUAL at start")
    signing_key_file: str | None = _f(
        None, "MAVLink 2 signing key (32 bytes or 64 hex digits, mode 0600); null = no signing")
    signing_state_dir: str | None = _f(
        None, "where the signing timestamp is persisted (KEYNAME.timestamp); null = next to the key")
    command_timeout_s: float = _f(1.0, "wait this long for a COMMAND_ACK per try [s]", gt=0, le=30)
    command_tries: int = _f(3, "start-up commands are sent this many times without a COMMAND_ACK",
                            ge=1, le=100)
    param_check_timeout_s: float = _f(
        1.0, "wait this long for the vehicle's GCS sysid parameter at start; 0 = skip [s]", ge=0, le=30)
    rate_check_s: float = _f(
        2.0, "window for measuring stream rates; below 80 % of requested -> re-request [s]", gt=0)


@dataclass(frozen=True)
class FailsafeConfig:
    pose_timeout_s: float = _f(0.5, "pose older than this -> neutral, hold state [s]", gt=0)
    stop_timeout_s: float = _f(10.0, "after this long in failsafe -> stop_action [s]", gt=0)
    stop_action: Literal["neutral", "stop", "disarm"] = _f("stop", "what to do after stop_timeout_s")
    max_position_jump_m: float = _f(5.0, "reject a fix that jumps further than this [m]", gt=0)
    max_speed_mps: float = _f(5.0, "implausible speed between fixes [m/s]", gt=0)
    conflict_action: Literal["report", "stop"] = _f("stop", "another MANUAL_CONTROL source seen")
    require_armed_manual: bool = _f(True, "hold unless the vehicle reports armed and MANUAL (19)")


@dataclass(frozen=True)
class RecorderConfig:
    directory: str = _f("logs", "where MCAP files go")
    flush_interval_s: float = _f(1.0, "flush a chunk at least this often [s]", gt=0, le=10)
    rotate_mb: float = _f(256.0, "start a new file after this many MB (0 = never)", ge=0)
    rotate_s: float = _f(0.0, "start a new file after this many seconds (0 = never)", ge=0)
    keep_files: int = _f(50, "retention: keep this many files (0 = all)", ge=0)
    raw_frames: bool = _f(True, "record raw MAVLink frames in and out")
    queue_size: int = _f(20000, "messages waiting for the disk; beyond this they are dropped and counted", ge=100)


@dataclass(frozen=True)
class Impairment:
    loss: float = _f(0.0, "packet loss probability", ge=0, le=1)
    delay_s: float = _f(0.0, "fixed delay [s]", ge=0, le=10)
    jitter_s: float = _f(0.0, "uniform extra delay [0, jitter] [s]", ge=0, le=10)
    duplicate: float = _f(0.0, "duplication probability", ge=0, le=1)
    reorder: float = _f(0.0, "probability a packet is held back behind the next", ge=0, le=1)


@dataclass(frozen=True)
class SimConfig:
    bind: str = _f("127.0.0.1", "address the SITL endpoint binds")
    port: int = _f(14555, "UDP port the SITL endpoint binds (0 = any free port)", ge=0, le=65535)
    mode: Literal["realtime", "lockstep"] = _f("realtime", "clock mode")
    system_id: int = _f(1, "vehicle sysid", ge=1, le=255)
    component_id: int = _f(1, "vehicle compid", ge=1, le=255)
    gcs_sysid: int = _f(255, "MANUAL_CONTROL accepted only from this sysid (SYSID_MYGCS)", ge=1, le=255)
    pilot_timeout_s: float = _f(3.0, "pilot-input failsafe timeout (FS_PILOT_TIMEOUT) [s]", gt=0)
    truth_rate_hz: float = _f(50.0, "ground-truth debug stream rate [Hz]", ge=0)
    lockstep_step_s: float = _f(0.02, "plant advance per setpoint in lockstep [s]", gt=0)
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


@dataclass(frozen=True)
class Config:
    plant: PlantConfig = field(default_factory=PlantConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    actuation: ActuationConfig = field(default_factory=ActuationConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    recorder: RecorderConfig = field(default_factory=RecorderConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    source: str = "<defaults>"


# --------------------------------------------------------------------------- loading
class ConfigError(Exception):
    """Every problem found in one config file, each 'file:line: key: expected ..., got ...'."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


class _Problems:
    def __init__(self, source: str):
        self.source = source
        self.items: list[str] = []
        self.nodes: dict[str, yaml.Node] = {}  # key path -> the YAML key node that set it
        self.bad: set[str] = set()  # key paths that already have a problem

    def add(self, node: yaml.Node | None, path: str, msg: str) -> None:
        line = f":{node.start_mark.line + 1}" if node is not None else ""
        self.bad.add(path)
        self.items.append(f"{self.source}{line}: {path or '<top>'}: {msg}")

    def add_cross(self, paths: tuple[str, ...], msg: str) -> None:
        """A problem involving several keys: reported at the first of them present in the file
        (that line), and not at all when one of them already has its own problem (its value
        was replaced by the default, so the comparison would be spurious)."""
        if any(p == b or b.startswith(p + "[") for p in paths for b in self.bad):
            return
        node = next((self.nodes[p] for p in paths if p in self.nodes), None)
        self.add(node, paths[0], msg)


def _describe(node: yaml.Node) -> str:
    if isinstance(node, yaml.ScalarNode):
        return repr(node.value) if node.value != "" else "nothing"
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _scalar(node: yaml.Node) -> Any:
    value = yaml.constructor.SafeConstructor().construct_object(node, deep=True)
    # YAML 1.1 reads an unquoted 1e3 as a string: take it as the number it looks like
    plain = isinstance(node, yaml.ScalarNode) and node.style is None
    if plain and isinstance(value, str) and _FLOAT_RE.fullmatch(value):
        return float(value)
    return value


_FLOAT_RE = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _is_vec3(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple and typing.get_args(tp) == (float, float, float)


def _convert(tp: Any, node: yaml.Node, path: str, meta: dict, probs: _Problems) -> Any:
    """Convert one YAML node to ``tp``; record problems and return None on failure."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if isinstance(node, yaml.ScalarNode) and _scalar(node) is None:
            return None
        inner = [a for a in args if a is not type(None)][0]
        return _convert(inner, node, path, meta, probs)
    if dataclasses.is_dataclass(tp):
        if not isinstance(node, yaml.MappingNode):
            probs.add(node, path, f"expected a mapping (section {tp.__name__}), got {_describe(node)}")
            return None
        return _build(tp, node, path, probs)
    if origin is tuple:
        if _is_vec3(tp) and isinstance(node, yaml.ScalarNode):
            val = _convert(float, node, path, meta, probs)
            return None if val is None else (val, val, val)
        if not isinstance(node, yaml.SequenceNode):
            probs.add(node, path, f"expected a list, got {_describe(node)}")
            return None
        if len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(args[0], n, f"{path}[{i}]", meta, probs) for i, n in enumerate(node.value)]
        else:
            if len(node.value) != len(args):
                probs.add(node, path, f"expected a list of {len(args)} numbers, got {len(node.value)} items")
                return None
            items = [_convert(a, n, f"{path}[{i}]", meta, probs) for i, (a, n) in enumerate(zip(args, node.value))]
        return None if any(i is None for i in items) else tuple(items)
    if not isinstance(node, yaml.ScalarNode):
        probs.add(node, path, f"expected {_type_name(tp)}, got {_describe(node)}")
        return None
    value = _scalar(node)
    if origin is Literal:
        if value not in args:
            probs.add(node, path, f"expected one of {', '.join(map(str, args))}, got {value!r}")
            return None
        return value
    if tp is bool:
        if not isinstance(value, bool):
            probs.add(node, path, f"expected true or false, got {value!r}")
            return None
        return value
    if tp is str:
        if not isinstance(value, str):
            probs.add(node, path, f"expected a string, got {value!r}")
            return None
        return value
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            tp is int and not isinstance(value, int)
        ):
            probs.add(node, path, f"expected {_type_name(tp)}{_bounds(meta)}, got {value!r}")
            return None
        if not math.isfinite(value) or not _in_bounds(value, meta):
            probs.add(node, path, f"expected {_type_name(tp)}{_bounds(meta)}, got {value!r}")
            return None
        return tp(value)
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # programming error


def _type_name(tp: Any) -> str:
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(tp, str(tp))


def _bounds(meta: dict) -> str:
    parts = [f"{op} {meta[k]:g}" for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")) if k in meta]
    return f" {' and '.join(parts)}" if parts else ""


def _in_bounds(v: float, meta: dict) -> bool:
    return not (
        ("gt" in meta and not v > meta["gt"])
        or ("ge" in meta and not v >= meta["ge"])
        or ("lt" in meta and not v < meta["lt"])
        or ("le" in meta and not v <= meta["le"])
    )


def _build(cls: type, node: yaml.MappingNode, path: str, probs: _Problems) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and f.name != "source"}
    kwargs: dict[str, Any] = {}
    seen: set[str] = set()
    for key_node, val_node in node.value:
        key = _scalar(key_node) if isinstance(key_node, yaml.ScalarNode) else None
        if not isinstance(key, str):
            probs.add(key_node, path, f"expected a key name, got {_describe(key_node)}")
            continue
        sub = f"{path}.{key}" if path else key
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            probs.add(key_node, sub, f"unknown key ({hint}known here: {', '.join(sorted(fields))})")
            continue
        if key in seen:
            probs.add(key_node, sub, "duplicate key")
        seen.add(key)
        probs.nodes[sub] = key_node
        value = _convert(hints[key], val_node, sub, dict(fields[key].metadata), probs)
        if value is not None or (_scalar_is_null(val_node) and _is_optional(hints[key])):
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # only when a required field is missing: a programming error
        probs.add(node, path, str(exc))
        return None


def _is_optional(tp: Any) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in typing.get_args(tp)


def _scalar_is_null(node: yaml.Node) -> bool:
    return isinstance(node, yaml.ScalarNode) and _scalar(node) is None


def _cross_checks(cfg: Config, probs: _Problems) -> None:
    """Checks that involve more than one key."""
    c = cfg.controller
    if c.rate_hz > cfg.plant.rate_hz:
        probs.add_cross(("controller.rate_hz", "plant.rate_hz"),
                        f"expected <= plant.rate_hz ({cfg.plant.rate_hz:g}), got {c.rate_hz:g}")
    for name in ("u_grid", "v_grid", "r_grid"):
        lo, hi, n = getattr(cfg.observer.rbf, name)
        if not (hi > lo and n >= 1 and float(n).is_integer()):
            probs.add_cross((f"observer.rbf.{name}",),
                            f"expected [lo, hi, count] with hi > lo and an integer count >= 1, got {[lo, hi, n]}")
    if cfg.trajectory.kind == "waypoints" and len(cfg.trajectory.waypoints) < 2:
        probs.add_cross(("trajectory.waypoints", "trajectory.kind"),
                        f"expected at least 2 waypoints for kind: waypoints, got {len(cfg.trajectory.waypoints)}")
    if (cfg.link.origin_lat_deg is None) != (cfg.link.origin_lon_deg is None):
        probs.add_cross(("link.origin_lat_deg", "link.origin_lon_deg"),
                        "expected both origin_lat_deg and origin_lon_deg, or neither")
    if cfg.failsafe.stop_timeout_s <= cfg.failsafe.pose_timeout_s:
        probs.add_cross(("failsafe.stop_timeout_s", "failsafe.pose_timeout_s"),
                        f"expected > failsafe.pose_timeout_s ({cfg.failsafe.pose_timeout_s:g}), "
                        f"got {cfg.failsafe.stop_timeout_s:g}")


def loads(text: str, source: str = "<string>") -> Config:
    """Parse and validate YAML text; raise ConfigError listing every problem."""
    probs = _Problems(source)
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        raise ConfigError([f"{source}{line}: not valid YAML: {getattr(exc, 'problem', exc)}"]) from None
    if root is None:
        cfg = Config()
    elif not isinstance(root, yaml.MappingNode):
        raise ConfigError([f"{source}:1: <top>: expected a mapping of sections, got {_describe(root)}"])
    else:
        cfg = _build(Config, root, "", probs)
    if cfg is not None:
        _cross_checks(cfg, probs)
    if probs.items:
        raise ConfigError(probs.items)
    return dataclasses.replace(cfg, source=source)


def load(path: str | Path) -> Config:
    """Load and validate a YAML config file (see module docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read config file: {exc.strerror or exc}"]) from None
    return loads(text, str(p))


def to_dict(cfg: Any) -> Any:
    """The resolved config as plain JSON-able data (for logs and `--check-config`)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [to_dict(v) for v in cfg]
    return cfg


def config_digest(resolved: dict[str, Any]) -> str:
    """sha256 of a resolved config dict (as ``to_dict`` gives it), excluding its source path."""
    d = dict(resolved)
    d.pop("source", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def config_hash(cfg: Config) -> str:
    """sha256 of the resolved config (excluding its source path)."""
    return config_digest(to_dict(cfg))


def replace(cfg: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` that accepts dotted paths: replace(cfg, **{"controller.kind": "pid"})."""
    nested: dict[str, dict[str, Any]] = {}
    flat: dict[str, Any] = {}
    for key, value in changes.items():
        head, _, rest = key.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            flat[head] = value
    for head, sub in nested.items():
        flat[head] = replace(getattr(cfg, head), **sub)
    return dataclasses.replace(cfg, **flat)


def default_config_dir() -> Path:
    """``config/`` of the checkout this package runs from (editable install), else ./config."""
    here = Path(__file__).resolve().parent.parent / "config"
    return here if here.is_dir() else Path("config")
