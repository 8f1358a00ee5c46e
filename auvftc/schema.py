"""The configuration schema: frozen dataclasses, one per YAML section (docs/configuration.md).

Shared by every side (service, plant, tools); loading and validation live in
:mod:`auvftc.config`. Field metadata understood by the validator: ``gt``, ``ge``, ``lt``,
``le`` (bounds), ``doc`` (one line, used in error messages and in the config reference). A field
typed ``tuple[float, float, float]`` also accepts a scalar, which is broadcast to the three axes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from auvftc.schema_current import CurrentConfig
from auvftc.schema_current import CurrentKeyframe as CurrentKeyframe
from auvftc.schema_current import HeaveKeyframe as HeaveKeyframe
from auvftc.schema_failsafe import FailsafeConfig
from auvftc.schema_fields import Vec2, Vec3
from auvftc.schema_fields import key as _f
from auvftc.schema_sensors import LINK_FAULT_KINDS as LINK_FAULT_KINDS
from auvftc.schema_sensors import SENSOR_FAULT_KINDS as SENSOR_FAULT_KINDS
from auvftc.schema_sensors import CompassConfig as CompassConfig
from auvftc.schema_sensors import DepthConfig as DepthConfig
from auvftc.schema_sensors import GpsConfig as GpsConfig
from auvftc.schema_sensors import SensorFault as SensorFault
from auvftc.schema_sensors import SensorsConfig
from auvftc.schema_sim import BootConfig as BootConfig
from auvftc.schema_sim import Impairment as Impairment
from auvftc.schema_sim import SimConfig


# --------------------------------------------------------------------------- plant
@dataclass(frozen=True)
class InitialState:
    x: float = _f(0.0, "initial north position [m]")
    y: float = _f(0.0, "initial east position [m]")
    yaw_deg: float = _f(0.0, "initial heading [deg]")
    u: float = _f(0.0, "initial surge velocity [m/s]")
    v: float = _f(0.0, "initial sway velocity [m/s]")
    r: float = _f(0.0, "initial yaw rate [rad/s]")
    z: float = _f(0.0, "initial depth (NED down; dof 4) [m]")
    w: float = _f(0.0, "initial heave velocity (down positive; dof 4) [m/s]")


@dataclass(frozen=True)
class Vessel:
    """Rigid body, added mass and damping of a 3-DOF vessel (eq. (1)); defaults: the paper's example.

    M = [[m11, 0, 0], [0, m22, m23], [0, m32, m33]];
    D(nu) nu = [(Xu + Xuu|u|) u, (Yv + Yvv|v|) v + Yr r, (Nr + Nrr|r|) r + Nv v].
    With ``dof: 4`` also heave (NED z down, no pitch or roll):
    mz w_dot + Zw w + Zww |w| w = tau_z - b, b = buoyancy_n when submerged (3-DOF ignores these).
    """

    m11: float = _f(25.8, "surge inertia (mass + added mass) [kg]", gt=0)
    m22: float = _f(33.8, "sway inertia [kg]", gt=0)
    m33: float = _f(2.76, "yaw inertia [kg m^2]", gt=0)
    m23: float = _f(0.0, "sway-yaw inertia coupling M[1,2] [kg m]")
    m32: float = _f(0.0, "yaw-sway inertia coupling M[2,1] [kg m]")
    Xu: float = _f(12.0, "linear surge damping [kg/s]", ge=0)
    Yv: float = _f(17.0, "linear sway damping [kg/s]", ge=0)
    Nr: float = _f(0.5, "linear yaw damping [kg m^2/s]", ge=0)
    Xuu: float = _f(2.5, "quadratic surge damping X_u|u| [kg/m]", ge=0)
    Yvv: float = _f(17.0, "quadratic sway damping Y_v|v| [kg/m]", ge=0)
    Nrr: float = _f(0.1, "quadratic yaw damping N_r|r| [kg m^2]", ge=0)
    Yr: float = _f(0.0, "linear sway force per yaw rate D[1,2] [kg m/s]")
    Nv: float = _f(0.0, "linear yaw moment per sway speed D[2,1] [kg m/s]")
    coriolis: bool = _f(True, "include the Coriolis/centripetal term C(nu) nu (the paper: yes; ArduSub SITL: no)")
    mz: float | None = _f(None, "heave inertia (mass + added mass) [kg]; dof 4 needs it", gt=0)
    Zw: float = _f(0.0, "linear heave damping [kg/s]", ge=0)
    Zww: float | None = _f(None, "quadratic heave damping Z_|w|w [kg/m]; dof 4 needs it", ge=0)
    buoyancy_n: float | None = _f(
        None, "net buoyancy when fully submerged, positive = floats up (ArduSub SITL: SIM_BUOYANCY) [N]; dof 4 "
        "needs it")


HEAVE_KEYS = ("mz", "Zw", "Zww", "buoyancy_n")
REQUIRED_HEAVE_KEYS = ("mz", "Zww", "buoyancy_n")  # what dof 4 needs in plant and model (Zw defaults to 0)
VESSEL_KEYS = ("m11", "m22", "m33", "m23", "m32", "Xu", "Yv", "Nr", "Xuu", "Yvv", "Nrr", "Yr", "Nv", "coriolis",
               *HEAVE_KEYS)
REQUIRED_MODEL_KEYS = ("m11", "m22", "m33", "Xu", "Yv", "Nr", "Xuu", "Yvv", "Nrr")


@dataclass(frozen=True)
class ModelConfig(Vessel):
    """The controller's model of the vehicle: what the observer, the control law and the
    anti-windup use (``plant`` is only what the simulator simulates)."""


@dataclass(frozen=True)
class ThrustCurve:
    kind: Literal["deadband_quadratic", "linear", "table"] = _f(
        "deadband_quadratic", "motor output -> thrust: o|o| max_thrust_n outside the dead band, o max_thrust_n, "
        "or a table")
    deadband: float = _f(0.0625, "|motor output| below this gives no thrust (ArduSub ESC: 25 us of 400)", ge=0, lt=1)
    max_thrust_n: float = _f(51.48, "thrust at motor output +-1 [N]", gt=0)
    table: tuple[Vec2, ...] = _f((), "(motor output, thrust [N]) points, output increasing over [-1, 1] (kind: table)")


ARDUSUB_VECTORED: tuple[Vec3, ...] = ((-1.0, 1.0, 1.0), (-1.0, -1.0, -1.0), (1.0, 1.0, -1.0), (1.0, -1.0, 1.0))
ARDUSUB_VERTICAL: tuple[Vec2, ...] = ((-1.0, 1.0), (-1.0, -1.0))  # motors 5, 6: (throttle, roll)


@dataclass(frozen=True)
class ThrustersConfig:
    """ArduSub's stick -> mixer -> motor -> thrust path: the horizontal motors (x, y, r sticks) and,
    with ``dof: 4``, the vertical ones (z stick)."""

    gain: float = _f(0.5, "JS_GAIN_DEFAULT: stick +-1000 is a pilot input of +-gain", gt=0, le=1)
    motors: tuple[Vec3, ...] = _f(ARDUSUB_VECTORED,
                                  "per motor (forward, lateral, yaw) factors of the mixer (ArduSub vectored frame)")
    yaw_arm_m: float = _f(0.25, "moment arm: yaw moment = sum thrust_i yaw_i yaw_arm_m [m]", gt=0)
    curve: ThrustCurve = field(default_factory=ThrustCurve)
    vertical: tuple[Vec2, ...] = _f(
        ARDUSUB_VERTICAL, "dof 4: per vertical motor (throttle, roll) factors of the mixer; its thrust acts along "
        "body +z (down) with output o = clamp(throttle_i t + roll_i roll, -1, 1), t = throttle (> 0 up)")
    throttle_gain: float = _f(1.0, "JS_THR_GAIN: z stick -> throttle t = gain throttle_gain (z - 500) / 500",
                              gt=0, le=4)


@dataclass(frozen=True)
class PlantConfig(Vessel):
    """The simulated vehicle (true parameters = vessel keys scaled by the factors)."""

    mass_factor: float = _f(1.0, "true/nominal inertia ratio (parameter perturbation)", gt=0)
    damping_factor: float = _f(1.0, "true/nominal damping ratio (parameter perturbation)", ge=0)
    rate_hz: float = _f(1000.0, "RK4 integration rate [Hz]", ge=10, le=100000)
    thruster_lag_s: float = _f(0.0, "first-order thruster time constant, 0 = none [s]", ge=0)
    thrust_limits: Vec3 | None = _f(None, "physical actuator limits [N, N, N m]; null = none", gt=0)
    thrusters: ThrustersConfig | None = _f(
        None, "the true thrusters the plant turns sticks into force with; null = as actuation says")
    height_m: float = _f(0.254, "dof 4: vehicle height; buoyancy is lost once its centre is less than half of it "
                                "below the surface [m]", gt=0)
    floor_depth_m: float = _f(50.0, "dof 4: sea floor depth; the vehicle rests on it (its centre at most "
                                    "floor_depth_m - height_m / 2 deep) [m]", gt=0)
    initial: InitialState = field(default_factory=InitialState)


@dataclass(frozen=True)
class DisturbanceConfig:
    sine_amplitude: Vec3 = _f((0.1, 0.1, 0.1), "amplitude of d = A sin(w t) [N, N, N m]")
    sine_omega: float = _f(1.0, "angular frequency of the sinusoidal disturbance [rad/s]", ge=0)
    current_ned: Vec2 = _f((0.0, 0.0), "ocean current in NED [m/s]")
    current_variation: float = _f(0.0, "slow current speed variation amplitude [m/s]", ge=0)
    current_period_s: float = _f(300.0, "period of the slow current variation [s]", gt=0)
    current_schedule: tuple[CurrentKeyframe, ...] = _f(
        (), "the current over time (keyframes; non-empty: replaces current_ned, before the first keyframe its value)")
    current_down_mps: float = _f(0.0, "vertical current, NED down (dof 4 plant) [m/s]")
    heave_schedule: tuple[HeaveKeyframe, ...] = _f(
        (), "dof 4 plant: the buoyancy change and the vertical current over time (keyframes; non-empty: replaces "
        "current_down_mps, before the first keyframe its values)")
    random_std: Vec3 = _f((0.0, 0.0, 0.0), "band-limited random force std [N, N, N m]")
    random_bandwidth_hz: float = _f(0.5, "bandwidth of the random force [Hz]", gt=0)
    seed: int = _f(1, "seed of the random disturbance")


# --------------------------------------------------------------------------- control
@dataclass(frozen=True)
class ActuationConfig:
    map: Literal["linear", "thrusters"] = _f(
        "linear", "stick -> force: linear (stick 1000 = full_scale) or thrusters (ArduSub's mixer and thrust curve)")
    full_scale: Vec3 = _f((100.0, 100.0, 25.0), "force/moment at stick 1000, map: linear [N, N, N m]", gt=0)
    full_scale_z: float = _f(50.0, "dof 4, map: linear: heave force at full z stick (1000 up, 0 down) [N]", gt=0)
    thrusters: ThrustersConfig = field(default_factory=ThrustersConfig)
    saturation: bool = _f(False, "clip tau to limits (and compensate: the anti-windup of xi2)")
    limits: Vec3 = _f((60.0, 60.0, 15.0), "saturation limits [N, N, N m]", gt=0)
    anti_windup: bool = _f(True, "feed tau_applied - tau_commanded into xi2 when saturating")
    limit_z: float = _f(50.0, "dof 4: saturation limit of the heave force Z [N]", gt=0)


@dataclass(frozen=True)
class RbfConfig:
    u_grid: Vec3 = _f((-1.0, 2.0, 5.0), "centre grid for u: lo, hi, count")
    v_grid: Vec3 = _f((-1.0, 1.0, 5.0), "centre grid for v: lo, hi, count")
    r_grid: Vec3 = _f((-1.0, 1.0, 5.0), "centre grid for r: lo, hi, count")
    width: float = _f(0.6, "Gaussian width b", gt=0)
    w_grid: Vec3 = _f((-1.0, 1.0, 3.0), "dof 4: centre grid of the heave network's input w: lo, hi, count (the "
                      "width is ``width``)")
    w_bias: bool = _f(True, "dof 4: the heave network has a constant basis function too (what learns the net "
                      "buoyancy the model misses); not while controller.current's vertical component does (one "
                      "integrator per cause)")


@dataclass(frozen=True)
class ObserverConfig:
    K1: Vec3 = _f((10.0, 10.0, 10.0), "position correction gain K1", gt=0)
    K2: Vec3 = _f((50.0, 50.0, 50.0), "velocity correction gain K2", gt=0)
    K1_z: float = _f(5.0, "dof 4: K1 of the depth", gt=0)
    K2_z: float = _f(10.0, "dof 4: K2 of the heave velocity", gt=0)
    rbf: RbfConfig = field(default_factory=RbfConfig)
    delay_compensation: bool = _f(
        True, "late pose samples update the observer at the instant they were taken (a replay) and the law acts "
        "on the pose predicted to when its setpoint takes effect; false: every sample is taken as fresh")
    position_latency_s: float = _f(
        0.0, "age of a position fix beyond what its time_boot_ms says (an acoustic fix's travel and processing "
        "time) [s]", ge=0, le=5)
    yaw_latency_s: float = _f(0.0, "the same for the yaw [s]", ge=0, le=5)
    setpoint_delay_s: float | None = _f(
        None, "from a setpoint sent to its effect at the vehicle [s]; null = half the TIMESYNC round trip on a "
        "link (0 offline and before the first reply)", ge=0, le=5)
    history_s: float = _f(2.0, "how far back a late sample may still replay the observer [s]", gt=0, le=30)
    model: Literal["paper", "nominal"] = _f(
        "paper", "the observer between samples: paper = (6) with the controller's f_hat (the NN); nominal = the "
        "nominal model (the model section) with a learnt disturbance acceleration, the delay compensation's "
        "predictor (slow or late fixes)")
    velocity_source: Literal["observer", "vehicle", "blend"] = _f(
        "observer", "the body velocity nu the controller uses: observer = nu_hat of (6) (the paper: velocity "
        "unmeasured); vehicle = the vehicle's own report (GLOBAL_POSITION_INT / LOCAL_POSITION_NED vx, vy and "
        "ATTITUDE yawspeed, rotated into the body frame), the observer going on from it; blend = velocity_blend x "
        "the report + (1 - velocity_blend) x nu_hat each tick. A report older than velocity_timeout_s (or none): "
        "nu_hat")
    velocity_blend: float = _f(0.5, "blend: the report's weight per control tick", gt=0, le=1)
    velocity_timeout_s: float = _f(0.5, "a velocity report older than this is not used (nu_hat instead) [s]", gt=0)


@dataclass(frozen=True)
class PidConfig:
    wn: Vec3 = _f((1.0, 1.0, 2.0), "closed-loop natural frequency per axis [rad/s]", gt=0)
    zeta: Vec3 = _f((1.0, 1.0, 1.0), "closed-loop damping ratio per axis", gt=0)
    integral_ratio: float = _f(0.1, "integral corner as a fraction of wn (0 = no integral)", ge=0)
    integral_limit: Vec3 = _f((20.0, 20.0, 5.0), "anti-windup clamp on the integral term [N, N, N m]", ge=0)
    wn_z: float = _f(1.0, "dof 4: heave natural frequency [rad/s]", gt=0)
    zeta_z: float = _f(1.0, "dof 4: heave damping ratio", gt=0)
    integral_limit_z: float = _f(10.0, "dof 4: heave integral clamp (the buoyancy it may hold) [N]", ge=0)


@dataclass(frozen=True)
class DscConfig:
    k1: Vec3 | None = _f(None, "k1 for the dsc baseline; null = controller.k1", gt=0)
    k2: Vec3 | None = _f(None, "k2 for the dsc baseline; null = controller.k2", gt=0)
    k1_z: float | None = _f(None, "dof 4: heave k1 for the dsc baseline; null = controller.k1_z", gt=0)
    k2_z: float | None = _f(None, "dof 4: heave k2 for the dsc baseline; null = controller.k2_z", gt=0)


@dataclass(frozen=True)
class RobustConfig:
    """The robust adaptive law (controller.adaptation: robust; docs/control_law.md)."""

    weight_share: float = _f(
        1.0, "projection bound: the network's force on an axis (M_hat theta^T phi) stays within this share of "
        "actuation.limits (||theta_j|| <= share x (limit_j / M_hat_jj) / max ||phi||)", gt=0, le=10)
    projection_eps: float = _f(
        0.1, "smooth projection: the update's outward part fades out between ||theta_j||^2 = bound^2 / (1 + eps) "
        "and bound^2", gt=0, le=1)
    sigma: float = _f(0.0, "leakage of the robust law (controller.sigma is the paper law's): the projection bounds the "
                      "weights without it", ge=0)
    saturation: Literal["freeze", "scale", "off"] = _f(
        "freeze", "saturation-aware learning: freeze = no learning on an axis whose applied wrench is off its command "
        "by more than 1 % of its limit; scale = axis j's rate x the share of its command the actuators applied "
        "(clip(tau_applied / tau_cmd, 0, 1)); off = as (32)")
    dead_zone: float = _f(
        1.0, "noise-aware learning: no learning in surge and sway while the horizontal position error is within "
        "dead_zone x the error the fix noise leaves in the observer's pose (failsafe.position_noise_m at the "
        "position stream's rate, through the observer's K1, K2), full rate beyond twice that; 0 = off", ge=0, le=10)
    noise: Literal["auto", "dead_zone", "leakage"] = _f(
        "auto", "noise-aware learning in surge, sway and yaw: dead_zone = the dead zone (robust.dead_zone) and "
        "robust.sigma's leakage; leakage = no dead zone and (32)'s leakage controller.sigma; auto = leakage with "
        "controller.nominal_model (the network learns a small remainder, and the dead zone left an along-track bias "
        "of its own width), dead_zone without (the network carries the whole damping, which leakage biases)")
    rate_aware: bool = _f(
        True, "no faster learning than the position and yaw streams support (link.stream_rates of the position "
        "source, ATTITUDE): full rate while the adaptive loop's bandwidth Gamma max||phi||^2 / k2 is at most half the "
        "stream's rate, none from the rate on")
    drive_dead_zone: float = _f(
        2.0, "noise-aware learning: no learning in surge and sway while the horizontal drive nu2 averaged over "
        "drive_filter_s is within drive_dead_zone x the average the fix noise alone leaves in it (failsafe."
        "position_noise_m at the position stream's rate, through the observer's K1, K2 and the law's k1, k2), full "
        "rate beyond twice that; 0 = off. With the leakage only (robust.noise leakage, or auto with "
        "controller.nominal_model), and controller.nn_law tracking", ge=0, le=10)
    drive_filter_s: float = _f(2.0, "time constant of the averaged drive the gate above tests [s]", gt=0, le=60)
    sign_aware: bool = _f(
        True, "no learning on an axis where (32)'s drive would move f_hat away from the model error it sees "
        "(observer.K1 / observer.K2 > controller.k1: through the observer its learning feeds on its own error)")


@dataclass(frozen=True)
class ControllerConfig:
    kind: Literal["paper", "dsc", "pid"] = _f("paper", "controller: paper | dsc | pid")
    rate_hz: float = _f(50.0, "control rate [Hz]", ge=10, le=5000)
    schedule: Literal["pose", "fixed"] = _f(
        "pose", "when a realtime tick runs: pose = as soon as a fresh position and attitude pair arrives (the "
        "schedule phase-locked to the pose stream, the fixed-rate deadline the fallback); fixed = on the fixed-rate "
        "deadlines only. Lockstep and offline runs tick on the plant's steps either way")
    k1: Vec3 = _f((15.0, 15.0, 15.0), "virtual-control gain k1 (21)", gt=0)
    k2: Vec3 = _f((30.0, 30.0, 30.0), "control-law gain k2 (22)", gt=0)
    C1: Vec3 = _f((30.0, 30.0, 30.0), "compensation gain C1 (19)", gt=0)
    C2: Vec3 = _f((30.0, 30.0, 30.0), "compensation gain C2 (20)", gt=0)
    s1: Vec3 = _f((1.0, 1.0, 1.0), "finite-time gain s1 (19), (21)", ge=0)
    s2: Vec3 = _f((1.0, 1.0, 1.0), "finite-time gain s2 (20), (22)", ge=0)
    r: float = _f(0.6, "fractional power r, 0 < r < 1", gt=0, lt=1)
    filter_r1: Vec3 = _f((30.0, 30.0, 30.0), "command filter gain r1 (16)", gt=0)
    filter_r2: Vec3 = _f((30.0, 30.0, 30.0), "command filter gain r2 (17)", gt=0)
    k1_z: float = _f(1.0, "dof 4: heave k1 (21)", gt=0)
    k2_z: float = _f(3.0, "dof 4: heave k2 (22)", gt=0)
    C1_z: float = _f(5.0, "dof 4: heave C1 (19)", gt=0)
    C2_z: float = _f(5.0, "dof 4: heave C2 (20)", gt=0)
    s1_z: float = _f(0.3, "dof 4: heave s1 (19), (21)", ge=0)
    s2_z: float = _f(0.3, "dof 4: heave s2 (20), (22)", ge=0)
    filter_r1_z: float = _f(30.0, "dof 4: heave command filter r1 (16)", gt=0)
    filter_r2_z: float = _f(30.0, "dof 4: heave command filter r2 (17)", gt=0)
    substeps_z: int | None = _f(None, "dof 4: explicit Euler sub-steps per tick of the heave axis; null = substeps",
                                ge=1, le=100)
    filter_kappa: float = _f(1.0, "atan(kappa e) sharpness in (16); 1 = the paper", gt=0)
    gamma: float = _f(30.0, "adaptation gain Gamma (32)", ge=0)
    sigma: float = _f(1.0, "sigma-modification leakage (32)", ge=0)
    adapt: bool = _f(True, "run the adaptive NN law")
    nn_law: Literal["tracking", "observer", "composite"] = _f(
        "tracking", "what drives the adaptive law (32): tracking = nu2 (the paper); observer = the observer's "
        "velocity correction K2 J^T eta_tilde (the NN learns f(nu), nu_hat stays an estimate); composite = both")
    nn_observer_weight: float = _f(
        0.1, "nn_law observer / composite: the share of the observer's correction that drives (32) (1 made the "
        "observer-NN loop unstable on vehicle_realistic)", gt=0, le=1)
    feedback: Literal["measured", "observer"] = _f(
        "measured", "pose fed back in z1 (14): the measurement (paper) or the observer's eta_hat (input filtering)")
    substeps: int = _f(1, "explicit Euler sub-steps per control tick", ge=1, le=100)
    nominal_model: bool = _f(
        False, "f_hat = the model's -M^-1 (C + D) nu_hat + the NN (observer and law); false = the paper: the NN "
        "learns all of f(nu)")
    adaptation: Literal["paper", "robust"] = _f(
        "paper", "the adaptive law: paper = (32) as printed; robust = (32) with its weights projected onto a bound "
        "set by the actuator limits, learning only from the part of the error the actuators acted on and not from "
        "the fix noise (controller.robust)")
    robust: RobustConfig = field(default_factory=RobustConfig)
    current: CurrentConfig = field(default_factory=CurrentConfig)
    start_ramp: bool = _f(
        False, "at the start of tracking the reference starts at the vehicle and joins the mission on the rejoin "
        "ramp (failsafe.rejoin_*), with no learning while it runs, so a far start is not attacked at saturation")
    pid: PidConfig = field(default_factory=PidConfig)
    dsc: DscConfig = field(default_factory=DscConfig)


@dataclass(frozen=True)
class Waypoint:
    x: float = _f(0.0, "north [m]")
    y: float = _f(0.0, "east [m]")


@dataclass(frozen=True)
class DepthProfileConfig:
    """dof 4: the reference depth (NED z, down) beside the horizontal path (service/core/trajectory.py)."""

    levels: tuple[Vec2, ...] = _f(
        (), "(t [s], depth [m]) pairs, t ascending: from mission time t the reference depth moves to depth at "
        "rate_mps (the first from the vehicle's depth at dive_rate_mps); empty = hold the start depth")
    rate_mps: float = _f(0.1, "speed of the reference depth between levels [m/s]; 0 = steps", ge=0)
    dive_rate_mps: float = _f(0.2, "speed of the dive from the start depth to the first level [m/s]", gt=0)
    surface_at_s: float | None = _f(None, "from this mission time the reference rises to the surface (depth 0) at "
                                    "dive_rate_mps; null = never", ge=0)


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
    depth: DepthProfileConfig = field(default_factory=DepthProfileConfig)


@dataclass(frozen=True)
class SimulationConfig:
    duration_s: float = _f(100.0, "offline run length [s]", gt=0)
    steady_from_s: float = _f(20.0, "start of the steady window for *_steady metrics [s]", ge=0)
    observer_from_s: float = _f(10.0, "observer_rmse is scored from this time on [s]", ge=0)
    setpoint_delay_s: float = _f(
        0.0, "the plant applies each tick's wrench this much later (whole ticks; a link's setpoint delay) [s]",
        ge=0, le=5)


# --------------------------------------------------------------------------- service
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
    heartbeat_grace_s: float = _f(
        10.0, "while other messages from the vehicle keep arriving, its link counts as lost only once the last "
        "HEARTBEAT is this old (a lossy link drops heartbeats too); 0 = the HEARTBEAT alone counts [s]", ge=0)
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
    arm_timeout_s: float = _f(
        30.0, "start-up: arming and the MANUAL mode change are retried with backoff for this long [s]", gt=0)
    ready_timeout_s: float = _f(
        120.0, "start-up: wait this long for a pose the vehicle stands by (EKF using GPS / 3D fix) [s]", gt=0)
    origin_reset_action: Literal["hold", "stop"] = _f(
        "hold", "the vehicle's EKF origin moved or its position stepped: hold and re-anchor, or stop")
    timesync_rate_hz: float = _f(
        1.0, "TIMESYNC requests per second, for the vehicle clock offset and each fix's age; 0 = "
             "estimate from message stamps only", ge=0, le=50)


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
class CalibrateConfig:
    """`auvftc calibrate`: the identification manoeuvres, per axis, and their limits.

    Per axis in ``axes`` order: for each level (ascending as listed) a step of +level then one of
    -level (stick = level * 1000 on that axis only), each held up to ``step_s`` then neutral for
    ``rest_s``; then ``zigzag_cycles`` cycles of +/- ``zigzag_level``. A step ends early when the
    measured speed or yaw rate passes its limit; leaving ``radius_m`` ends the whole plan.
    Heave (``dof: 4``; z stick = 500 + 500 level, + = up): a dive to between the depth limits
    first, then the steps (up, then down) and zig-zags, each ending early (and braking) before it
    would leave ``min_depth_m``..``max_depth_m``, then a neutral drift of ``drift_s`` (the
    buoyancy) and an ascent to ``min_depth_m`` (service/calibration/plan.py).
    """

    axes: tuple[Literal["surge", "sway", "yaw", "heave"], ...] = _f(
        ("surge", "sway", "yaw"), "axes to excite, in order, each at most once (heave: dof 4)")
    levels: tuple[float, ...] = _f((0.1, 0.15, 0.2, 0.3, 0.45, 0.7, 1.0),
                                   "step stick levels as fractions of full stick, each flown + then -",
                                   gt=0, le=1)
    step_s: float = _f(6.0, "longest hold of one step [s]", gt=0, le=60)
    rest_s: float = _f(4.0, "neutral after each step and before the first [s]", ge=0, le=60)
    zigzag_cycles: int = _f(2, "zig-zag cycles (+ then -) per axis after the steps", ge=0, le=20)
    zigzag_level: float = _f(0.5, "zig-zag stick level (fraction of full stick)", gt=0, le=1)
    zigzag_half_period_s: float = _f(3.0, "zig-zag half period: longest hold of one side [s]", gt=0, le=30)
    max_speed_mps: float = _f(1.0, "a step ends early when the measured horizontal speed passes this [m/s]",
                              gt=0, le=10)
    max_yaw_rate_dps: float = _f(90.0, "a step ends early when the measured yaw rate passes this [deg/s]",
                                 gt=0, le=720)
    radius_m: float = _f(15.0, "beyond this distance from the start: neutral and the plan stops [m]", gt=0)
    max_depth_m: float = _f(5.0, "heave: the deepest the plan goes (a step down ends and brakes before it; "
                                 "deeper than it, the plan stops) [m]", gt=0)
    min_depth_m: float = _f(1.0, "heave: the shallowest the plan works at (a step up ends and brakes before "
                                 "it; rests and the drift end above it) [m]", gt=0)
    dive_level: float = _f(0.5, "heave: stick level of the dive to the working depth and of the final ascent",
                           gt=0, le=1)
    drift_s: float = _f(20.0, "heave: neutral drift after the steps, for the buoyancy [s]", ge=0, le=600)
    mass_kg: float | None = _f(
        None, "the one known quantity that fixes the force scale: m11 [kg]; null = keep actuation's max thrust",
        gt=0)


@dataclass(frozen=True)
class Config:
    dof: Literal[3, 4] = _f(3, "degrees of freedom: 3 = x, y, psi (the paper); 4 = x, y, z, psi (heave: the "
                               "vessel's mz, Zww, buoyancy_n in plant and model)")
    model: ModelConfig = field(default_factory=ModelConfig)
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
    calibrate: CalibrateConfig = field(default_factory=CalibrateConfig)
    source: str = "<defaults>"
