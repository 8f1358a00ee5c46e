"""Identification flights for the tests: a bluerov2-like plant flown in process, recorded as a real MCAP.

The plant is :class:`SimulatedVehicle` with ArduSub's default thrusters (``ThrustersConfig()``); the
sensor messages come from the SITL plant's own streams (``sim_bridge/sensors.py``: GPS and
velocity noise), are packed by pymavlink and recorded as raw ``/mavlink/in`` frames with the
recorder, as the service does in lockstep (frames of a step are logged before the step marker
moves the clock, i.e. one tick early); ``/setpoint`` holds the sticks sent, ``/pose`` the pose
decoded from the frames, ``/truth`` the plant state (never read by the identification).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.schema import Config, RecorderConfig, ThrustersConfig
from auvftc.service.core.frames import geodetic_to_ned
from auvftc.service.core.thrusters import plant_actuator
from auvftc.service.io import topics
from auvftc.service.io.recorder import Recorder
from auvftc.sim_bridge.sensors import StreamSet, sensor_streams
from auvftc.sim_bridge.vehicle import SimulatedVehicle

TRUTH = {"m11": 10.5, "m22": 10.5, "m33": 0.268, "Xu": 0.0, "Yv": 0.0, "Nr": 0.0,
         "Xuu": 48.3, "Yvv": 62.1, "Nrr": 7.08, "deadband": 0.0625, "max_thrust_n": 51.48}
DT = 0.02
NEAR_DEADBAND = (100, 115, 130, 150, 180)  # sticks around the dead band (125 at gain 0.5)
LARGE = (300, 600, 1000)
RATES_HZ = {"GLOBAL_POSITION_INT": 10.0, "ATTITUDE": 20.0}  # as the service requests them; the rest off


def plant_config(seed: int = 2) -> Config:
    """The simulated vehicle: bluerov2-like, no linear damping, no Coriolis, default thrusters, noisy
    sensors; the service side (``model``, ``actuation``) stays at the defaults (the paper's vehicle)."""
    return replace(Config(), **{
        "plant.m11": TRUTH["m11"], "plant.m22": TRUTH["m22"], "plant.m33": TRUTH["m33"],
        "plant.Xu": 0.0, "plant.Yv": 0.0, "plant.Nr": 0.0,
        "plant.Xuu": TRUTH["Xuu"], "plant.Yvv": TRUTH["Yvv"], "plant.Nrr": TRUTH["Nrr"],
        "plant.coriolis": False, "plant.thrusters": ThrustersConfig(), "plant.rate_hz": 100.0,
        "disturbance.sine_amplitude": (0.1, 0.1, 0.01), "disturbance.sine_omega": 0.3,
        "sensors.gps.noise_std_m": 0.02, "sensors.gps.velocity_noise_std_mps": 0.01,
        "sensors.compass.noise_std_deg": 0.3, "sensors.compass.yaw_rate_noise_std_dps": 0.5,
        "sensors.seed": seed,
        "actuation.map": "thrusters", "sim.lockstep_step_s": DT,
    })


def schedule(axes: Sequence[str] = ("surge", "sway", "yaw"), levels: Sequence[int] = NEAR_DEADBAND + LARGE,
             step_s: float = 2.0, rest_s: float = 1.0, zigzag: int = 2) -> list[tuple[float, tuple[int, int, int]]]:
    """Step sticks + and - at each level with neutral rests, then zig-zags, per axis: (duration, stick)."""
    out: list[tuple[float, tuple[int, int, int]]] = [(1.0, (0, 0, 0))]
    for axis in axes:
        k = ("surge", "sway", "yaw").index(axis)
        for level in levels:
            for sign in (1, -1):
                stick = [0, 0, 0]
                stick[k] = sign * level
                out += [(step_s, tuple(stick)), (rest_s, (0, 0, 0))]
        for _ in range(zigzag):
            for sign in (1, -1):
                stick = [0, 0, 0]
                stick[k] = sign * 500
                out.append((2.0, tuple(stick)))
        out.append((rest_s, (0, 0, 0)))
    return out


def _plant(cfg: Config, rates: dict[str, float]) -> tuple[SimulatedVehicle, object, int, StreamSet, object]:
    """The simulated vehicle, its true thrusters, plant steps per tick, its streams at ``rates``
    (the rest off) and a MAVLink packer."""
    vehicle = SimulatedVehicle(cfg)
    streams = StreamSet(vehicle.h, sensor_streams(cfg, vehicle.h))
    for msg_id in list(streams.streams):
        rate = rates.get(mavlink.mavlink_map[msg_id].msgname)
        streams.set_interval_us(msg_id, 1e6 / rate if rate else -1, 0)
    return (vehicle, plant_actuator(cfg), round(DT / vehicle.h), streams,
            mavlink.MAVLink(None, srcSystem=1, srcComponent=1))


def _heartbeat(rec: Recorder, mav: object, t_ns: int) -> None:
    """The vehicle's HEARTBEAT (armed, MANUAL) as a raw frame."""
    msg = mavlink.MAVLink_heartbeat_message(12, 3, mavlink.MAV_MODE_FLAG_SAFETY_ARMED | 1, 19, 4, 2)
    rec.write_raw("in", t_ns, msg.pack(mav), msg.id, 1, 1)


def write_log(path: Path, segments: Sequence[tuple[float, tuple[int, int, int]]], cfg: Config | None = None,
              raw_frames: bool = True) -> Path:
    """Fly ``segments`` and record the flight as the service would (module docstring)."""
    cfg = cfg or plant_config()
    vehicle, act, per_tick, streams, mav = _plant(cfg, RATES_HZ)
    lat0, lon0 = cfg.sensors.origin_lat_deg, cfg.sensors.origin_lon_deg
    rcfg = RecorderConfig(directory=str(path.parent), raw_frames=raw_frames, flush_interval_s=10.0)
    sticks = [stick for dur, stick in segments for _ in range(round(dur / DT))]
    pose = [0.0, 0.0, 0.0]
    with Recorder(rcfg, cfg, path=path, synchronous=True) as rec:
        for k, stick in enumerate(sticks):
            t_ns = k * round(DT * 1e9)
            frames_t = max(t_ns - round(DT * 1e9), 0)  # logged before the step marker moves the clock
            n = k * per_tick
            if k % 50 == 0:
                _heartbeat(rec, mav, frames_t)
            for msg in streams.poll(n, vehicle.x):
                data = msg.pack(mav)
                rec.write_raw("in", frames_t, data, msg.id, 1, 1)
                if msg.get_type() == "GLOBAL_POSITION_INT":
                    pose[0], pose[1] = geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, lat0, lon0)
                elif msg.get_type() == "ATTITUDE":
                    pose[2] = msg.yaw
            rec.write("/pose", t_ns, {"t": t_ns / 1e9, "x": pose[0], "y": pose[1], "psi": pose[2]})
            rec.write("/setpoint", t_ns, {"t": t_ns / 1e9, "x": int(stick[0]), "y": int(stick[1]), "z": 500,
                                          "r": int(stick[2]), "tracking": True})
            if k % 5 == 0:
                rec.write("/truth", t_ns, topics.truth_message(vehicle.t, vehicle.eta, vehicle.nu))
            vehicle.step(DT, np.asarray(act.wrench(stick)))
    return path


# ---------------------------------------------------------------------- 4-DOF: calibrate's plan flown
HEAVE_TRUTH = {"mz": 10.5, "Zw": 0.0, "Zww": 68.978, "buoyancy_n": 0.62687}  # bluerov2 (ArduSub's SITL)
HEAVE_RATES_HZ = {"LOCAL_POSITION_NED": 10.0, "ATTITUDE": 20.0}  # bluerov2's link.position_source: local


def heave_config(seed: int = 2, **calibrate: object) -> Config:
    """:func:`plant_config` as a 4-DOF plant with bluerov2's heave (the model's heave too: the
    calibration plan brakes by it), its depth sensor noisy; ``calibrate`` keys over the defaults."""
    heave = {f"{s}.{k}": v for s in ("plant", "model") for k, v in HEAVE_TRUTH.items()}
    return replace(plant_config(seed), **{"dof": 4, **heave, "sensors.depth.rate_hz": 10.0,
                                          "sensors.depth.noise_std_m": 0.005, "plant.thrusters.throttle_gain": 1.0,
                                          **{f"calibrate.{k}": v for k, v in calibrate.items()}})


def fly_plan(path: Path, cfg: Config) -> tuple[Path, object]:
    """``auvftc calibrate``'s flight in process: the plan of ``cfg.calibrate`` flown by its
    ManoeuvrePilot through the control step on the plant, the pose decoded from the SITL plant's
    own frames (LOCAL_POSITION_NED x, y, z, ATTITUDE yaw), recorded as :func:`write_log` does.
    Returns the log and the pilot."""
    from auvftc.service.calibration.manoeuvres import ManoeuvrePilot
    from auvftc.service.calibration.plan import build_plan
    from auvftc.service.failsafe import Failsafe
    from auvftc.service.step import LINK_OK, ControlStep, Fix

    vehicle, act, per_tick, streams, mav = _plant(cfg, HEAVE_RATES_HZ)
    pilot = ManoeuvrePilot(cfg, build_plan(cfg.calibrate, cfg.dof))
    step = ControlStep(cfg, pilot, Failsafe(cfg))
    rcfg = RecorderConfig(directory=str(path.parent), raw_frames=True, flush_interval_s=10.0)
    pose = [0.0, 0.0, 0.0, 0.0]
    with Recorder(rcfg, cfg, path=path, synchronous=True) as rec:
        k = 0
        while not pilot.finished and k < 100_000:
            t_ns = k * round(DT * 1e9)
            frames_t = max(t_ns - round(DT * 1e9), 0)
            if k % 50 == 0:
                _heartbeat(rec, mav, frames_t)
            for msg in streams.poll(k * per_tick, vehicle.x):
                rec.write_raw("in", frames_t, msg.pack(mav), msg.id, 1, 1)
                if msg.get_type() == "LOCAL_POSITION_NED":
                    pose[0], pose[1], pose[3] = msg.x, msg.y, msg.z
                elif msg.get_type() == "ATTITUDE":
                    pose[2] = msg.yaw
            stick = step(k * DT, t_ns, Fix(t_ns, pose[0], pose[1], pose[2], z=pose[3]), LINK_OK).stick
            stick = tuple(stick) + (500,) * (4 - len(stick))
            rec.write("/pose", t_ns, {"t": t_ns / 1e9, "x": pose[0], "y": pose[1], "psi": pose[2]})
            rec.write("/setpoint", t_ns, {"t": t_ns / 1e9, "x": int(stick[0]), "y": int(stick[1]), "z": int(stick[3]),
                                          "r": int(stick[2]), "tracking": True})
            vehicle.step(DT, np.asarray(act.wrench(stick)))
            k += 1
    return path, pilot
