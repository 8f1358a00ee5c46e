"""`auvftc simulate`: offline closed loop in one process, no network, exact and deterministic.

plant (RK4, ZOH on tau) -> sampled, noisy pose -> Autopilot.tick (observer, controller,
saturation) -> plant, at the configured control rate. The same Autopilot runs in the
service, and the pose is sampled by the SITL plant's own sensor model
(``sim_bridge.sensors.PoseSampler``: same noise, bias, rates, latencies and seeds), so this is
the reference the SITL path is checked against. A pose that stops arriving (a scheduled
dropout, a non-finite burst) is treated as the service treats it: the service's coasting rule
(``failsafe.late_fix``: a fix late by 2.5 of its intervals) and its ``Failsafe`` on the pose's
age (hold, neutral, then the resume); the link, arming and mode are always fine offline.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.autopilot import Autopilot, TickOutput
from auvftc.service.core.frames import wrap
from auvftc.service.core.thrusters import plant_actuator
from auvftc.service.failsafe import Failsafe, Inputs, late_fix
from auvftc.service.io.topics import truth_message
from auvftc.service.pose import Interval
from auvftc.sim_bridge.sensors import PoseSampler
from auvftc.sim_bridge.vehicle import SimulatedVehicle

ZERO = np.zeros(3)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", choices=["paper", "dsc", "pid"], help="override controller.kind")
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration_s")
    p.add_argument("--rate", type=float, metavar="HZ", help="override controller.rate_hz")
    p.add_argument("--out", metavar="FILE.mcap", help="record the run to this MCAP file")
    p.add_argument("--model", action="append", metavar="FILE",
                   help="merge a model file (the output of auvftc identify / calibrate) over the config: its "
                        "model and actuation sections win; repeatable")


@dataclass
class SimulationResult:
    t: np.ndarray
    e: np.ndarray
    tau: np.ndarray
    tau_cmd: np.ndarray
    nu_hat: np.ndarray
    nu_true: np.ndarray
    eta_true: np.ndarray
    eta_d: np.ndarray
    saturated: np.ndarray
    metrics: dict = field(default_factory=dict)


def run(cfg: Config, recorder=None) -> SimulationResult:
    """Closed loop for simulation.duration_s at controller.rate_hz; pure apart from the recorder.

    Per tick the loop keeps references to the tick's own arrays (each tick and each plant step
    makes new ones) and stacks them once at the end; the true error is computed there too."""
    rate = cfg.controller.rate_hz
    dt = 1.0 / rate
    n = int(round(cfg.simulation.duration_s * rate))
    vehicle = SimulatedVehicle(cfg)
    # sticks through thrusters (a thruster map on either side), or the wrench itself (the paper)
    stick_mode = cfg.actuation.map == "thrusters" or cfg.plant.thrusters is not None
    pilot = Autopilot(cfg, stick=stick_mode)
    thrusters = plant_actuator(cfg) if stick_mode else None
    sampler = PoseSampler(cfg, vehicle.h, rate)
    sampler.poll(vehicle.x)
    limits = cfg.actuation.limits if cfg.actuation.saturation else None
    tau, tau_cmd, nu_hat, eta_d, state, sat = [], [], [], [], [], []
    tick, pose, advance = pilot.tick, sampler.pose, sampler.advance
    late = deque([ZERO] * round(cfg.simulation.setpoint_delay_s * rate))  # wrenches sent, not yet in effect
    stale = _Staleness(cfg)
    velocity = None if sampler.velocity is None else sampler.velocity.latest
    for k in range(n):
        t = k * dt
        track, coast, coast_yaw, measured = stale.judge(t, sampler.arrived)
        out: TickOutput = tick(t, pose(), hold=not track, coast=coast, coast_yaw=coast_yaw, measured=measured,
                               taken=sampler.taken, velocity=None if velocity is None else velocity(round(t * 1e9)))
        stale.tracked = track
        x = vehicle.x  # [eta, nu] at the tick
        tau.append(out.tau)
        tau_cmd.append(out.tau_cmd)
        nu_hat.append(out.nu_hat)
        eta_d.append(out.eta_d)
        state.append(x)
        sat.append(out.saturated)
        if recorder is not None:
            # /tracking_error: the measured error (as the controller saw it) and the true one,
            # which the metrics below and the log's summary score
            t_ns = int(round(t * 1e9))
            recorder.write_tick(dataclasses.replace(out, e_true=_true_error(x[:3], out.eta_d)), t_ns, limits)
            recorder.write("/truth", t_ns, truth_message(t, x[:3], x[3:]))
        wrench = out.tau if thrusters is None else thrusters.wrench(out.stick)
        if late:
            late.append(wrench)
            wrench = late.popleft()
        advance(vehicle, dt, wrench)
    x = np.array(state).reshape(-1, 6)
    eta_true, eta_d_arr = x[:, :3].copy(), np.array(eta_d).reshape(-1, 3)
    res = SimulationResult(t=np.arange(n) * dt, e=_true_error(eta_true, eta_d_arr),
                           tau=np.array(tau).reshape(-1, 3), tau_cmd=np.array(tau_cmd).reshape(-1, 3),
                           nu_hat=np.array(nu_hat).reshape(-1, 3), nu_true=x[:, 3:].copy(), eta_true=eta_true,
                           eta_d=eta_d_arr, saturated=np.array(sat, dtype=bool))
    res.metrics = metrics(cfg, res)
    if len(stale.failsafe.transitions) > 1:  # beyond waiting -> tracking (absent from a run without holds)
        res.metrics["failsafe_events"] = {"count": len(stale.failsafe.transitions), "events": [
            {"t_s": tr.t_ns / 1e9, "from": tr.from_state, "to": tr.to_state, "reason": tr.reason}
            for tr in stale.failsafe.transitions]}
        res.metrics["coasting_ticks"] = stale.coasting
    if sampler.velocity is not None:  # (absent with the default observer source)
        res.metrics["velocity"] = {"source": cfg.observer.velocity_source, "ticks": dict(pilot.velocity_ticks),
                                   "rejects": dict(sampler.velocity.rejects)}
    return res


class _Staleness:
    """The service's reaction to a pose that stops arriving, offline (the loop's rule,
    ``service.loop.ControlLoop.tick``): the usual intervals from the configured sample rates."""

    def __init__(self, cfg: Config):
        fs = cfg.failsafe
        self.failsafe = Failsafe(cfg)
        self.timeout_ns, self.coast_ns = round(fs.pose_timeout_s * 1e9), round(fs.coast_s * 1e9)
        dt_ns = 1e9 / cfg.controller.rate_hz
        self.late_ns = []
        for rate in (cfg.sensors.gps.rate_hz, cfg.sensors.compass.rate_hz):
            iv = Interval(self.timeout_ns)
            iv.add(round(1e9 / rate) if rate else round(dt_ns))
            self.late_ns.append(iv.late_ns)
        self.tracked = False
        self.coasting = 0

    def judge(self, t: float, arrived: tuple[float, float]) -> tuple[bool, bool, bool, bool]:
        """(track, coast, coast with the measured yaw, the pose measured) at tick time t."""
        now = round(t * 1e9)
        fix_ns, yaw_ns = round(arrived[0] * 1e9), round(arrived[1] * 1e9)
        yaw_ok = now - yaw_ns <= self.late_ns[1]
        coast, by_yaw = late_fix(now - fix_ns, self.late_ns[0], yaw_ok, self.timeout_ns,
                                 self.coast_ns) if self.tracked else (False, False)
        age_ns = yaw_ns if by_yaw else fix_ns
        dec = self.failsafe.update(Inputs(now, (now - age_ns) / 1e9, 0.0, True, True))
        coast = coast and dec.track
        self.coasting += coast
        return dec.track, coast, yaw_ok, not coast and now - fix_ns <= self.timeout_ns


def _true_error(eta_true: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Tracking error of the vehicle (not of the noisy measurement): e(t) of docs/control_law.md
    (rows of [x - x_d, y - y_d, wrap(psi - psi_d)], or one such row)."""
    e = eta_true - eta_d
    e[..., 2] = wrap(e[..., 2])
    return e


def metrics(cfg: Config, res: SimulationResult) -> dict:
    from auvftc.tools.metrics import compute_metrics

    m = compute_metrics(res.t, res.e, res.tau, res.nu_hat, res.nu_true, steady_from_s=cfg.simulation.steady_from_s,
                        observer_from_s=cfg.simulation.observer_from_s, saturated=res.saturated,
                        error_source="true")
    m["controller"] = cfg.controller.kind
    m["rate_hz"] = cfg.controller.rate_hz
    m["config"] = cfg.source
    return m


def resolve(args: argparse.Namespace) -> Config:
    from auvftc.config import load_config

    cfg = load_config(args)
    changes = {}
    if args.controller:
        changes["controller.kind"] = args.controller
    if args.duration is not None:
        if not args.duration > 0:
            raise CommandError(f"--duration must be > 0, got {args.duration:g}")
        changes["simulation.duration_s"] = args.duration
    if args.rate is not None:
        if not 10 <= args.rate <= min(5000, cfg.plant.rate_hz):
            raise CommandError(f"--rate must be within 10..{min(5000, cfg.plant.rate_hz):g} Hz, got {args.rate:g}")
        changes["controller.rate_hz"] = args.rate
    return config_mod.replace(cfg, **changes) if changes else cfg


def main(args: argparse.Namespace) -> int:
    cfg = resolve(args)
    recorder = None
    if args.out:
        from auvftc.service.io.recorder import Recorder, RecorderError

        try:
            # inline: offline time runs as fast as the CPU, a separate writer would fall behind and drop
            recorder = Recorder(cfg.recorder, cfg, run_name="simulate", path=Path(args.out), synchronous=True)
        except RecorderError as exc:
            raise CommandError(str(exc)) from None
    try:
        res = run(cfg, recorder)
    finally:
        if recorder is not None:
            recorder.close()
    m = res.metrics
    if args.out:
        m["log"] = str(args.out)
    if args.json:
        print(json.dumps(m))
    else:
        print(format_metrics(m), file=sys.stdout)
        if args.out:
            print(f"log: {args.out}")
    return 0


def format_metrics(m: dict) -> str:
    def g(v: float | None) -> str:  # a metric the window did not cover (a run shorter than it) is null
        return "n/a" if v is None else f"{v:.4g}"

    lines = [f"controller {m['controller']} at {m['rate_hz']:g} Hz, {m['duration_s']:g} s ({m['config']})"]
    for key in ("rmse", "rmse_steady", "max_abs_steady"):
        v = m[key]
        lines.append(f"  {key:<15} x {g(v['x'])} m   y {g(v['y'])} m   psi {g(v['psi'])} rad")
    if m.get("observer_rmse"):
        o = m["observer_rmse"]
        lines.append(f"  {'observer_rmse':<15} u {g(o['u'])} m/s  v {g(o['v'])} m/s  r {g(o['r'])} rad/s")
    for key in ("tau_rms", "tau_peak", "tau_chatter"):
        if m.get(key):
            v = m[key]
            lines.append(f"  {key:<15} X {g(v['x'])} N   Y {g(v['y'])} N   N {g(v['n'])} N m")
    return "\n".join(lines)
