"""The failsafe section (``failsafe``): staleness, the pose gate, coasting, holds, the rejoin ramp and
the depth limit. Re-exported by :mod:`auvftc.schema`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from auvftc.schema_fields import key as _f


@dataclass(frozen=True)
class FailsafeConfig:
    pose_timeout_s: float = _f(0.5, "pose older than this -> neutral, hold state [s]", gt=0)
    stop_timeout_s: float = _f(10.0, "after this long in failsafe -> stop_action [s]", gt=0)
    stop_action: Literal["neutral", "stop", "disarm"] = _f("stop", "what to do after stop_timeout_s")
    max_position_jump_m: float = _f(5.0, "reject a fix that jumps further than this [m]", gt=0)
    max_speed_mps: float = _f(5.0, "implausible speed between fixes, beyond the fixes' noise [m/s]", gt=0)
    position_noise_m: float = _f(0.2, "expected 1-sigma noise of a position fix, for the pose gate [m]", gt=0)
    gate_yaw: bool = _f(False, "gate ATTITUDE yaws too (off: a yaw is taken as it comes; 2 pi jumps are wrapped "
                        "either way). The yaw of a small vehicle under high gains outruns the gate's constant-rate "
                        "prediction: turn it on for a vehicle whose yaw acceleration stays within max_yaw_accel_dps2")
    yaw_gyro: bool = _f(True, "gate ATTITUDE yaws against the heading the vehicle's own rate (ATTITUDE.yawspeed, "
                        "the gyro) integrates from the last accepted yaw: a yaw that jumps while the gyro does not "
                        "turn is rejected and the heading goes on on the gyro (up to yaw_relocation_s); takes the "
                        "place of gate_yaw's constant-rate prediction while the rate arrives")
    gyro_drift_dps: float = _f(1.0, "with yaw_gyro: how fast the integrated rate may drift off the true heading "
                               "(bias, noise); the gate's allowance grows by this per second since the last "
                               "accepted yaw [deg/s]", gt=0)
    yaw_relocation_s: float = _f(10.0, "with yaw_gyro: rejected yaws that agree with each other this long are a "
                                 "new heading (a relocation: the vehicle turns to it); yaws rejected this long "
                                 "without agreeing leave the pose without a yaw (the failsafe holds) [s]", gt=0)
    yaw_noise_deg: float = _f(2.0, "expected 1-sigma noise of a yaw reading, for the pose gate [deg]", gt=0)
    gate_sigma: float = _f(4.0, "pose gate: a fix off the prediction by more than gate_sigma x sqrt(2) x noise "
                           "(+ the growth below) is an outlier", gt=0)
    max_accel_mps2: float = _f(0.1, "pose gate growth: the prediction may be off by max_accel x (dt + dt^2/2) "
                               "after dt s without an accepted fix (for the first fix after the last accepted "
                               "one the dt^2/2 term takes the thrusters' acceleration, actuation.limits over "
                               "the model's m11 / m22, if larger) [m/s^2]", gt=0)
    max_yaw_accel_dps2: float = _f(60.0, "pose gate growth for yaw, as max_accel_mps2 [deg/s^2]", gt=0)
    relocation_s: float = _f(1.0, "rejected fixes that agree with each other for this long are a relocation "
                             "(accepted, logged, the controller re-anchored) [s]", gt=0)
    relocation_samples: int = _f(5, "a relocation also needs at least this many agreeing fixes", ge=2)
    coast_s: float = _f(3.0, "while fixes arrive but are rejected, or only the position is missing (yaw alive), "
                        "the controller runs on the observer's prediction this long, then holds [s]", ge=0)
    rejoin_speed_mps: float = _f(
        0.25, "after a hold the reference rejoins the mission from where the vehicle resumed, converging no faster "
        "than this (on top of the mission's own speed) [m/s]; 0 = the position resumes on the mission's at once",
        ge=0)
    rejoin_rate_dps: float = _f(10.0, "the same for the heading [deg/s]; 0 = the heading resumes on the mission's "
                                "at once", ge=0)
    rejoin_max_s: float = _f(
        8.0, "the rejoin ramp lasts at most this long: from farther off (a long hold: the mission moved on) it "
        "converges faster than rejoin_speed_mps / rejoin_rate_dps, so the vehicle is back on the mission soon "
        "without attacking the whole error at saturation (which overshot it by metres) [s]", gt=0)
    rejoin_max_m: float = _f(
        20.0, "the rejoin ramps only when the vehicle resumed within this distance of the mission; farther it "
        "resumes on the mission's at once [m]", gt=0)
    hold_heading: bool = _f(
        False, "a hold whose only conditions are the position's (pose_stale, depth_missing) while the yaw still "
        "arrives (a position dropout past coast_s) keeps the heading on the mission's with a yaw moment, surge and "
        "sway neutral, instead of neutral on every axis (which leaves the vehicle to yaw freely on its own motion); "
        "every other hold, waiting and stopped stay neutral")
    hold_heading_wn: float = _f(3.0, "hold_heading: the heading loop's natural frequency (a critically damped PD "
                                "on the nominal model, service/core/hold.py) [rad/s]", gt=0, le=20)
    conflict_action: Literal["report", "stop"] = _f("stop", "another MANUAL_CONTROL source seen")
    max_depth_m: float | None = _f(
        None, "dof 4: a pose deeper than this holds the vehicle with an ascending z stick (ascend_stick), not "
        "neutral; null = no depth limit [m]", gt=0)
    ascend_stick: float = _f(0.5, "dof 4: the z stick of that ascent, as a fraction of full up stick", gt=0, le=1)
    depth_noise_m: float = _f(0.01, "dof 4: expected 1-sigma noise of a depth reading (the robust law's heave "
                              "dead zone) [m]", gt=0)
    require_armed_manual: bool = _f(True, "hold unless the vehicle reports armed and MANUAL (19)")
