"""The water current: the controller's earth-frame estimate (``controller.current``) and the
simulated plant's current schedule (``disturbance.current_schedule``). Re-exported by
:mod:`auvftc.schema`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from auvftc.schema_fields import key as _f


@dataclass(frozen=True)
class CurrentConfig:
    """The earth-frame current estimate (docs/control_law.md, "The water current")."""

    enabled: bool = _f(
        False, "estimate the water current in the earth frame and feed it to the observer (6) and the law (every "
        "controller); false = the paper")
    gain: float = _f(
        0.7, "integral gain of the estimate on its observer's earth-frame innovation (averaged over filter_s) "
        "[m/s per m s]; used only with time_s: null (a gain that fits one vehicle's damping)", gt=0, le=10)
    time_s: float | None = _f(
        3.0, "time constant of the estimate on a steady current error [s], the same on every vehicle: the "
        "integral's step is normalised by the model's sensitivity of the acceleration to the velocity through "
        "the water and by the observer gains; null = the fixed gain", gt=0, le=600)
    max_speed_mps: float = _f(1.0, "bound of the estimate's speed (radial projection) [m/s]", gt=0, le=5)
    filter_s: float = _f(
        2.0, "time constant of the innovation average the estimate integrates [s]", gt=0, le=60)
    dead_zone: float = _f(
        3.0, "noise-aware estimation: no update while the averaged horizontal innovation is within dead_zone x "
        "the average the fix noise alone leaves (failsafe.position_noise_m at the position stream's rate), full "
        "rate beyond twice that; 0 = off", ge=0, le=10)
    dead_zone_share: float = _f(
        0.3, "share of the update kept inside the dead zone: a slow integral (time constant time_s / share) closes "
        "the error the dead zone would leave (in current units it is ~0.1 m/s on a lightly damped vessel); 0 = no "
        "update inside it", ge=0, le=1)
    noise_wander_mps: float = _f(
        0.02, "noise-aware estimation: the wander (1-sigma per axis) the position fixes' noise alone may leave in the "
        "estimate [m/s]; on fixes noisier or sparser than that supports (failsafe.position_noise_m at the position "
        "stream's rate, e.g. one 0.3 m acoustic fix a second) the integral's step is cut to keep it there; 0 = off",
        ge=0, le=1)
    jump_gate: float = _f(
        4.0, "a position fix whose innovation exceeds what a current within max_speed_mps could leave (twice it "
        "through the model and the observer gains) by more than jump_gate x the innovation's 1-sigma from fix "
        "noise (failsafe.position_noise_m) is a pose fault, not a current: the estimate's observer restarts on "
        "it and nothing is learnt from it (counted); 0 = off", ge=0, le=100)
    saturation: Literal["freeze", "off"] = _f(
        "freeze", "saturation-aware estimation: freeze = no update on a tick whose applied surge or sway force is "
        "off its command by more than 1 % of its limit; off = update regardless")
    hold_drift: bool = _f(
        True, "the failsafe hold's dead reckoning moves with the estimate: the model's damping acts on the velocity "
        "through the water, so a neutral vehicle drifts with the current; false = on the velocity over ground, as "
        "the paper's model")
    predict_drift: bool = _f(
        False, "the delay line's prediction (late fixes, the setpoint lead, observer.model: nominal) likewise; off: "
        "its learnt disturbance d_hat already takes up the current's force there, and with the estimate in it the "
        "tracking was no better (docs/control_law.md, \"The water current\")")
    uncertainty_s: float = _f(
        20.0, "window of the estimate's reported uncertainty (the RMS of its wander about its running mean) [s]",
        gt=0, le=600)
    report_speed_mps: float = _f(
        0.05, "auvftc run logs a /log line (code current) when the estimate moved this far in speed since the last "
        "line [m/s]", gt=0)
    report_direction_deg: float = _f(
        20.0, "... or this far in direction (while faster than report_speed_mps) [deg]", gt=0, le=180)
    vertical: bool = _f(
        True, "dof 4: the estimate's fourth component, the heave force the model misses (a buoyancy change, a "
        "vertical current), fed to the heave observer and law; the heave network then has no bias weight")
    vertical_time_s: float = _f(
        2.0, "dof 4: time constant of the vertical component on a steady heave force [s]", gt=0, le=600)
    vertical_filter_s: float = _f(
        1.0, "dof 4: time constant of the depth innovation average the vertical component integrates [s]", gt=0,
        le=60)
    min_depth_m: float = _f(
        0.5, "dof 4: the vertical component learns only deeper than this (at the surface the vehicle loses its "
        "buoyancy) [m]", ge=0)
    report_force_n: float = _f(
        0.5, "dof 4: ... or its vertical component moved this far in heave force [N]", gt=0)


@dataclass(frozen=True)
class CurrentKeyframe:
    """One point of the simulated current's schedule: speed and direction at ``t_s``; between two
    keyframes both change linearly (a direction change turns the current, its speed kept); two
    keyframes at the same time: a step."""

    t_s: float = _f(0.0, "plant time [s]", ge=0)
    speed_mps: float = _f(0.0, "current speed [m/s]", ge=0)
    direction_deg: float = _f(0.0, "where the current flows to, from north clockwise [deg] (270 -> 360 turns on "
                                   "through north; 350 -> 10 turns back 340 deg)")


@dataclass(frozen=True)
class HeaveKeyframe:
    """One point of the simulated vertical disturbance's schedule (``dof: 4``): the change of the net
    buoyancy and the vertical current at ``t_s``, both linear between keyframes; two keyframes at the
    same time: a step."""

    t_s: float = _f(0.0, "plant time [s]", ge=0)
    buoyancy_change_n: float = _f(0.0, "added to plant.buoyancy_n while submerged, + = floats up [N]")
    current_down_mps: float = _f(0.0, "the vertical current, NED down (replaces disturbance.current_down_mps) "
                                      "[m/s]")
