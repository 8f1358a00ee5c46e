"""An offline, deterministic mission through the service's own pose path, with scheduled pose faults.

The SITL plant's pieces (``sim_bridge.vehicle`` RK4, ``sim_bridge.sensors`` streams: real
GLOBAL_POSITION_INT / ATTITUDE frames with their noise) feed the service's ``PoseDecoder``; the
``ControlLoop`` (``ManualClock``, failsafe, ``TrackingPilot`` in stick mode) answers with
MANUAL_CONTROL, which the plant's actuator map turns into a wrench. No sockets, no wall clock:
the same run gives the same numbers. Faults are applied to the frames between the plant and
the decoder: a position jump (N, E metres), a yaw jump, or a dropout of the pose streams with
the heartbeat alive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from auvftc import config as config_mod
from auvftc.contract import MODE_MANUAL
from auvftc.schema import Config
from auvftc.service.clock import ManualClock
from auvftc.service.core.frames import geodetic_to_ned, ned_to_geodetic, wrap
from auvftc.service.core.thrusters import plant_actuator
from auvftc.service.core.tracking import TrackingPilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.loop import ControlLoop, VehicleStatus
from auvftc.service.pose import PoseDecoder
from auvftc.sim_bridge.sensors import StreamSet, sensor_streams
from auvftc.sim_bridge.vehicle import SimulatedVehicle

POSE_MSGS = ("GLOBAL_POSITION_INT", "ATTITUDE", "LOCAL_POSITION_NED")


@dataclass(frozen=True)
class Fault:
    """From t0 to t1 [s]: a position offset (N, E) [m], a yaw offset [rad], or no pose at all;
    ``moved`` (N, E [m], yaw [rad]) displaces the vehicle itself at t1 (where a frozen link's
    vehicle turns up: the SITL plant catches up a SIGSTOP on its last command)."""

    t0: float
    t1: float
    jump: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    dropout: bool = False
    streams: tuple[str, ...] = POSE_MSGS  # what a dropout drops
    moved: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def active(self, t: float) -> bool:
        return self.t0 <= t < self.t1


@dataclass
class Result:
    t: np.ndarray
    e_true: np.ndarray  # true vehicle vs the mission's original reference [x, y, psi]
    state: list[str]
    coast: np.ndarray
    nu_hat: np.ndarray  # the observer's velocity estimate [u, v, r] per tick
    nu_true: np.ndarray
    est_err: np.ndarray  # the true pose less the observer's eta_hat [x, y, psi] per tick (its dead reckoning)
    events: list[str] = field(default_factory=list)
    rejects: dict[str, int] = field(default_factory=dict)
    relocations: int = 0

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0) & (self.t < t1)

    def pos_err(self) -> np.ndarray:
        return np.hypot(self.e_true[:, 0], self.e_true[:, 1])


def mission_config(**changes) -> Config:
    """vehicle_realistic under the fault matrix's failsafe (pose timeout 0.5 s, neutral stop)."""
    cfg = config_mod.load(config_mod.resolve_path("vehicle_realistic.yaml"))
    base = {"failsafe.pose_timeout_s": 0.5, "failsafe.stop_timeout_s": 30.0, "failsafe.stop_action": "neutral"}
    return config_mod.replace(cfg, **{**base, **changes})


def _faulty(m, t: float, faults: tuple[Fault, ...], cfg: Config):
    """The frame as the service receives it (None: dropped)."""
    kind = m.get_type()
    for f in faults:
        if not f.active(t) or kind not in POSE_MSGS:
            continue
        if f.dropout and kind in f.streams:
            return None
        if kind == "GLOBAL_POSITION_INT" and f.jump != (0.0, 0.0):
            lat0, lon0 = cfg.sensors.origin_lat_deg, cfg.sensors.origin_lon_deg
            n, e = geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, lat0, lon0)
            lat, lon = ned_to_geodetic(n + f.jump[0], e + f.jump[1], lat0, lon0)
            m.lat, m.lon = round(lat * 1e7), round(lon * 1e7)
        if f.yaw:
            if kind == "ATTITUDE":
                m.yaw = float(wrap(m.yaw + f.yaw))
            elif kind == "GLOBAL_POSITION_INT" and m.hdg != 65535:
                m.hdg = round(math.degrees((math.radians(m.hdg / 100) + f.yaw) % (2 * math.pi)) * 100) % 36000
    return m


def fly(cfg: Config, duration_s: float, faults: tuple[Fault, ...] = (), dated: bool = False,
        loop_out: list | None = None, loss: tuple[float, float] = (0.0, 0.0), loss_seed: int = 0) -> Result:
    """The mission for ``duration_s`` of plant time; returns the true error per control tick.
    ``dated``: the loop dates fixes by their stamps (the plant's clock is ours, as in lockstep);
    ``loop_out`` receives the loop (its pieces' counters); ``loss``: the probability that a frame
    from the plant / a setpoint to it is lost (a lost setpoint leaves the plant on the one before,
    as ArduSub), drawn from ``loss_seed``."""
    rng = np.random.default_rng(loss_seed)
    vehicle = SimulatedVehicle(cfg)
    h = vehicle.h
    streams = StreamSet(h, sensor_streams(cfg, h))
    decoder = PoseDecoder(cfg)
    clock = ManualClock()
    status = VehicleStatus(heartbeat_t=0.0, armed=True, custom_mode=MODE_MANUAL)
    sent: list = []
    events: list[str] = []
    pilot = TrackingPilot(cfg, stick=True)
    loop = ControlLoop(cfg, clock, pilot, Failsafe(cfg), pose=lambda: decoder.latest, vehicle=status,
                       send=sent.append, event=lambda code, text, level: events.append(text),
                       wall=lambda: 0.0, gate=decoder, sample_time=(lambda ms: ms * 1e6) if dated else None)
    if loop_out is not None:
        loop_out.append(loop)
    act = plant_actuator(cfg)
    per_tick = round(1.0 / (cfg.controller.rate_hz * h))
    n_ticks = round(duration_s * cfg.controller.rate_hz)
    tau = np.zeros(3)
    ts, errs, states, coast, nu_hat, nu_true, est = [], [], [], [], [], [], []
    n = 0
    for _k in range(n_ticks):
        for _ in range(per_tick):
            t = n * h
            for f in faults:
                if any(f.moved) and n == round(f.t1 / h):
                    vehicle.x = vehicle.x + np.array([*f.moved, 0.0, 0.0, 0.0])
            for m in streams.poll(n, vehicle.x):
                m = _faulty(m, t, faults, cfg)
                if m is not None and not (loss[0] and rng.random() < loss[0]):
                    decoder.on_message(m, round(t * 1e9))
            vehicle.step(h, tau)
            n += 1
        t_ns = round(n * h * 1e9)
        clock.set(t_ns)
        before = loop.coasting
        loop.tick(t_ns)
        events += [n.text for n in decoder.notes]
        decoder.notes.clear()
        sp = sent[-1]
        if not (loss[1] and rng.random() < loss[1]):
            tau = act.wrench([sp.x, sp.y, sp.r])
        if pilot.started:
            # the original reference (no relocation offset), from the decoder's NED frame (origin: the
            # first fix) into the plant's
            ref = pilot.reference.sample(n * h - pilot.t0)
            n0, e0 = geodetic_to_ned(*decoder.origin, cfg.sensors.origin_lat_deg, cfg.sensors.origin_lon_deg)
            e = vehicle.eta - ref.eta - np.array([n0, e0, 0.0])
            e[2] = wrap(e[2])
            ts.append(n * h)
            errs.append(e)
            states.append(loop.failsafe.state)
            coast.append(loop.coasting > before)
            nu_hat.append(pilot.ctrl.observer.nu_hat)
            nu_true.append(vehicle.nu.copy())
            o = vehicle.eta - pilot.ctrl.observer.eta_hat - np.array([n0, e0, 0.0])
            o[2] = wrap(o[2])
            est.append(o)
    return Result(np.array(ts), np.array(errs), states, np.array(coast), np.array(nu_hat), np.array(nu_true),
                  np.array(est), events, dict(decoder.rejects),
                  decoder.relocations)
