"""The offline closed loop in one process (``auvftc simulate``): no network, exact and deterministic.

plant (``sim_bridge.vehicle``: RK4, ZOH on tau) -> sampled, noisy pose -> the control step
(``service/step.py``: staleness, coasting, failsafe, then ``TrackingPilot.tick``: observer,
controller, saturation) -> plant, at the configured control rate. The step and the TrackingPilot are
the service's, and the pose is sampled by the SITL plant's own sensor model
(``sim_bridge.sensors.PoseSampler``: same noise, bias, rates, latencies and seeds), so this is the
reference the SITL path is checked against. A pose that stops arriving (a scheduled dropout, a
non-finite burst) is judged as the service judges it: its age by when the streams last sent
something usable (``PoseSampler.arrived``), the usual intervals from the configured sample rates;
the link, arming and mode are always fine offline (``step.LINK_OK``), and there is no pose gate
(no relocations, no out-of-order fixes).
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np

from auvftc.schema import Config
from auvftc.service.core.frames import wrap
from auvftc.service.core.tracking import TickBrief, TickOutput, TrackingPilot
from auvftc.service.failsafe import Failsafe
from auvftc.service.io.topics import truth_message
from auvftc.service.pose import Interval
from auvftc.service.step import LINK_OK, ControlStep, Fix, PoseTiming
from auvftc.sim_bridge.plant import heave_parameters
from auvftc.sim_bridge.sensors import PoseSampler
from auvftc.sim_bridge.vehicle import SimulatedVehicle, plant_thrusters

ZERO = np.zeros(3)
NO_JUMP = (0.0, 0.0, 0.0)  # Fix.jump: offline there are no relocations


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
    current: np.ndarray | None = None  # controller.current: the estimate (north, east, uncertainty) per tick
    current_true: np.ndarray | None = None  # and the plant's current (north, east) [m/s]
    # (dof 4 with controller.current.vertical: + (down [m/s], heave force, its uncertainty [N]) and the
    # truth's + (the heave force the model misses [N], the vertical current [m/s]), :func:`vertical_truth`)


def late_intervals(cfg: Config) -> tuple[int, int]:
    """When a position fix and a yaw are late [ns]: the service's rule (``pose.Interval``) on the
    configured sample rates (a rate of 0: one sample per control tick)."""
    timeout_ns = round(cfg.failsafe.pose_timeout_s * 1e9)
    dt_ns = 1e9 / cfg.controller.rate_hz
    out = []
    for rate in (cfg.sensors.gps.rate_hz, cfg.sensors.compass.rate_hz):
        iv = Interval(timeout_ns)
        iv.add(round(1e9 / rate) if rate else round(dt_ns))
        out.append(iv.late_ns)
    return out[0], out[1]


def run(cfg: Config, recorder: Any = None) -> SimulationResult:
    """Closed loop for simulation.duration_s at controller.rate_hz; pure apart from the recorder.

    Per tick the loop keeps references to the tick's own arrays (each tick and each plant step
    makes new ones) and stacks them once at the end; the true error is computed there too."""
    rate = cfg.controller.rate_hz
    dt = 1.0 / rate
    n = int(round(cfg.simulation.duration_s * rate))
    vehicle = SimulatedVehicle(cfg)
    dof = cfg.dof
    # sticks through thrusters (a thruster map on either side), or the wrench itself (the paper)
    stick_mode = cfg.actuation.map == "thrusters" or cfg.plant.thrusters is not None
    pilot = TrackingPilot(cfg, stick=stick_mode, record=recorder is not None)  # without a log: TickBrief
    thrusters = plant_thrusters(cfg) if stick_mode else None
    sampler = PoseSampler(cfg, vehicle.h, rate)
    sampler.poll(vehicle.x)
    act = cfg.actuation
    limits = (act.limits if cfg.dof == 3 else (*act.limits, act.limit_z)) if act.saturation else None
    tau, tau_cmd, nu_hat, eta_d, state, sat = [], [], [], [], [], []
    cur, cur_true = ([], []) if cfg.controller.current.enabled else (None, None)
    vertical = cur is not None and dof == 4 and cfg.controller.current.vertical
    late = deque([ZERO] * round(cfg.simulation.setpoint_delay_s * rate))  # wrenches sent, not yet in effect
    failsafe = Failsafe(cfg)
    step = ControlStep(cfg, pilot, failsafe)
    fix_late_ns, yaw_late_ns = late_intervals(cfg)

    def taken(gate_yaw: bool) -> tuple[float, float]:
        return sampler.taken

    velocity = None if sampler.velocity is None else sampler.velocity.latest
    advance = sampler.advance
    # the truth's [eta, nu]: 4-DOF state [x, y, psi, u, v, r, z, w] as [x, y, psi, z, u, v, r, w]
    order = None if dof == 3 else [0, 1, 2, 6, 3, 4, 5, 7]
    for k in range(n):
        t = k * dt
        now = round(t * 1e9)
        fix_s, yaw_s = sampler.arrived
        (mx, my), mpsi = sampler.xy, sampler.psi  # measured
        depth = None if dof == 3 else sampler.depth()  # 4-DOF: a pose without depth is stale (the step's rule)
        fix = Fix(round(fix_s * 1e9), mx, my, mpsi, 0, NO_JUMP, None if depth is None else depth[0])
        res = step(t, now, fix, LINK_OK,
                   timing=PoseTiming(fix_late_ns, yaw_late_ns, (mpsi, round(yaw_s * 1e9))), taken=taken,
                   velocity=None if velocity is None else velocity(now))
        out: TickOutput | TickBrief | None = res.out
        if out is None:  # (the first step tracks: the pose is fresh and the link fine offline)
            raise RuntimeError(f"the pilot did not tick at t = {t:g} s ({res.decision.reasons})")
        # [eta, nu] at the tick (3-DOF: the vehicle's state, a new array every plant step)
        x = vehicle.x if order is None else vehicle.x[order]
        tau.append(out.tau)
        tau_cmd.append(out.tau_cmd)
        nu_hat.append(out.nu_hat)
        eta_d.append(out.eta_d)
        state.append(x)
        sat.append(out.saturated)
        if cur is not None:
            cur.append(out.current)
            cur_true.append(vehicle.dist.current_ned(vehicle.t))
            if vertical:
                cur_true.append(vertical_truth(cfg, vehicle))
        if recorder is not None:
            # /tracking_error: the measured error (as the controller saw it) and the true one,
            # which the metrics below and the log's summary score
            t_ns = int(round(t * 1e9))
            recorder.write_tick(dataclasses.replace(out, e_true=true_error(x[:dof], out.eta_d)), t_ns, limits)
            recorder.write("/truth", t_ns, truth_message(t, x[:dof], x[dof:]))
        wrench = out.tau if thrusters is None else thrusters.wrench(res.stick)
        if late:
            late.append(wrench)
            wrench = late.popleft()
        advance(vehicle, dt, wrench)
    x = rows(state, 2 * dof)
    eta_true, eta_d_arr = x[:, :dof].copy(), rows(eta_d, dof)
    res = SimulationResult(t=np.arange(n) * dt, e=true_error(eta_true, eta_d_arr), tau=rows(tau, dof),
                           tau_cmd=rows(tau_cmd, dof), nu_hat=rows(nu_hat, dof), nu_true=x[:, dof:].copy(),
                           eta_true=eta_true, eta_d=eta_d_arr, saturated=np.array(sat, dtype=bool))
    if cur is not None:
        res.current = rows(cur, 6 if vertical else 3)
        res.current_true = np.array(cur_true).reshape(-1, 4 if vertical else 2)
    res.metrics = metrics(cfg, res)
    if "current" in res.metrics:  # the fixes the estimate took for a pose fault (current.py, jump_gate)
        res.metrics["current"].update(pilot.current_stats())
    if len(failsafe.transitions) > 1:  # beyond waiting -> tracking (absent from a run without holds)
        res.metrics["failsafe_events"] = {"count": len(failsafe.transitions), "events": [
            {"t_s": tr.t_ns / 1e9, "from": tr.from_state, "to": tr.to_state, "reason": tr.reason}
            for tr in failsafe.transitions]}
        res.metrics["coasting_ticks"] = step.coasting
    if sampler.velocity is not None:  # (absent with the default observer source)
        res.metrics["velocity"] = {"source": cfg.observer.velocity_source, "ticks": dict(pilot.velocity_ticks),
                                   "rejects": dict(sampler.velocity.rejects)}
    return res


def vertical_truth(cfg: Config, vehicle: SimulatedVehicle) -> tuple[float, float]:
    """What the vertical component is scored on: (the heave force the controller's model misses at the
    vehicle's heave velocity w [N, down], the vertical current [m/s, down]) now:
    D_model(w) - D_plant(w - w_c) + b_model - b_plant (the plant's buoyancy submerged)."""
    b, wc = vehicle.heave_disturbance()
    w = float(vehicle.x[7])
    _, zw, zww, _ = heave_parameters(cfg.plant)
    m, wr = cfg.model, w - wc
    return float(m.Zw) * w + float(m.Zww) * abs(w) * w - (zw * wr + zww * abs(wr) * wr) + float(m.buoyancy_n) - b, wc


def rows(vectors: list, width: int) -> np.ndarray:
    """The per-tick vectors (each of ``width`` floats: arrays, or a :class:`TickBrief`'s tuples) as
    the rows of one array: concatenated, or the tuples' floats read in one pass (a third of the
    time ``np.array`` takes to discover the list's shape, either way)."""
    if not vectors:
        return np.zeros((0, width))
    if type(vectors[0]) is np.ndarray:
        return np.concatenate(vectors).reshape(-1, width)
    return np.fromiter(chain.from_iterable(vectors), dtype=float).reshape(-1, width)


def true_error(eta_true: np.ndarray, eta_d: np.ndarray) -> np.ndarray:
    """Tracking error of the vehicle (not of the noisy measurement): e(t) of docs/control_law.md
    (rows of [x - x_d, y - y_d, wrap(psi - psi_d)], or one such row)."""
    e = eta_true - eta_d
    e[..., 2] = wrap(e[..., 2])
    return e


def metrics(cfg: Config, res: SimulationResult) -> dict:
    """The run's metrics (``tools.metrics.compute_metrics`` on the true error) and what ran."""
    from auvftc.tools.metrics import compute_metrics

    m = compute_metrics(res.t, res.e, res.tau, res.nu_hat, res.nu_true, steady_from_s=cfg.simulation.steady_from_s,
                        observer_from_s=cfg.simulation.observer_from_s, saturated=res.saturated,
                        error_source="true")
    m["controller"] = cfg.controller.kind
    m["rate_hz"] = cfg.controller.rate_hz
    m["config"] = cfg.source
    if res.current is not None:
        m["current"] = current_metrics(res.t, res.current, res.current_true, cfg.simulation.steady_from_s)
    return m


def current_metrics(t: np.ndarray, est: np.ndarray, true: np.ndarray, steady_from_s: float) -> dict:
    """The current estimate against the plant's: at the end (speed, where it flows to, the errors)
    and the RMS vector error over the steady window [m/s]."""
    err = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    win = t >= steady_from_s
    (n, e, unc), (tn, te) = est[-1, :3].tolist(), true[-1, :2].tolist()
    d = (np.degrees(np.arctan2(e, n) - np.arctan2(te, tn)) + 180.0) % 360.0 - 180.0
    return {"speed_mps": round(float(np.hypot(n, e)), 4), "direction_deg": round(float(np.degrees(np.arctan2(e, n)))
                                                                                   % 360.0, 2),
            "uncertainty_mps": round(unc, 4), "true_speed_mps": round(float(np.hypot(tn, te)), 4),
            "true_direction_deg": round(float(np.degrees(np.arctan2(te, tn))) % 360.0, 2),
            "direction_error_deg": round(float(d), 2),
            "error_rms_steady_mps": round(float(np.sqrt(np.mean(err[win] ** 2))), 4) if win.any() else None,
            **(vertical_metrics(est[:, 3:], true[:, 2:], win) if est.shape[1] > 3 else {})}


def vertical_metrics(est: np.ndarray, true: np.ndarray, win: np.ndarray) -> dict:
    """The vertical component against the truth (:func:`vertical_truth`): at the end, and the RMS of the
    force's error over the steady window."""
    (down, force, unc), (true_force, true_down) = est[-1].tolist(), true[-1].tolist()
    err = est[win, 1] - true[win, 0]
    return {"down_mps": round(down, 4), "true_down_mps": round(true_down, 4), "down_force_n": round(force, 4),
            "true_down_force_n": round(true_force, 4), "down_uncertainty_n": round(unc, 4),
            "down_force_error_rms_steady_n": round(float(np.sqrt(np.mean(err ** 2))), 4) if win.any() else None}


def format_metrics(m: dict) -> str:
    """The metrics as ``auvftc simulate`` prints them without ``--json``."""
    def g(v: float | None) -> str:  # a metric the window did not cover (a run shorter than it) is null
        return "n/a" if v is None else f"{v:.4g}"

    lines = [f"controller {m['controller']} at {m['rate_hz']:g} Hz, {m['duration_s']:g} s ({m['config']})"]
    for key in ("rmse", "rmse_steady", "max_abs_steady"):
        v = m[key]
        depth = f"   z {g(v['z'])} m" if "z" in v else ""
        lines.append(f"  {key:<15} x {g(v['x'])} m   y {g(v['y'])} m   psi {g(v['psi'])} rad{depth}")
    if m.get("observer_rmse"):
        o = m["observer_rmse"]
        lines.append(f"  {'observer_rmse':<15} u {g(o['u'])} m/s  v {g(o['v'])} m/s  r {g(o['r'])} rad/s")
    for key in ("tau_rms", "tau_peak", "tau_chatter"):
        if m.get(key):
            v = m[key]
            lines.append(f"  {key:<15} X {g(v['x'])} N   Y {g(v['y'])} N   N {g(v['n'])} N m")
    if m.get("current"):
        c = m["current"]
        lines.append(f"  {'current':<15} {g(c['speed_mps'])} m/s to {c['direction_deg']:.0f} deg "
                     f"+-{g(c['uncertainty_mps'])} (the plant's {g(c['true_speed_mps'])} m/s to "
                     f"{c['true_direction_deg']:.0f} deg)")
        if "down_force_n" in c:
            lines.append(f"  {'vertical':<15} {g(c['down_force_n'])} N down, as a current {g(c['down_mps'])} m/s down "
                         f"(the plant's {g(c['true_down_force_n'])} N, {g(c['true_down_mps'])} m/s)")
    return "\n".join(lines)
