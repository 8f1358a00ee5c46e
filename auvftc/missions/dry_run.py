"""``auvftc calibrate --dry-run``: the plan flown offline, nothing sent.

The manoeuvre pilot (``service/calibration/manoeuvres.py``) is driven by the control step
(``service/step.py``) on the exact pose of the SITL plant (``sim_bridge.vehicle.SimulatedVehicle``:
RK4 of eq. (1) at ``plant.rate_hz``, with its thruster lag and limits, current and disturbance)
built on the config's ``model`` (the vehicle as the operator believes it, not the ``plant``
vessel) and the ``actuation`` map, at rest at the origin (4-DOF: at the surface, the pilot told the
exact depth). Two runs: the worst case (every segment held its full time, no radius stop; heave
keeps its depth ends, which are the plan's shape) and as the limits would fly it, each with
``COAST_S`` of neutral after the end.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from auvftc.schema import HEAVE_KEYS, VESSEL_KEYS, Config, InitialState
from auvftc.service.calibration.manoeuvres import ManoeuvrePilot
from auvftc.service.calibration.plan import Segment, plan_length_s
from auvftc.service.core.thrusters import plant_actuator
from auvftc.service.failsafe import Failsafe
from auvftc.service.step import LINK_OK, ControlStep, Fix
from auvftc.sim_bridge.vehicle import SimulatedVehicle

SAMPLE_S = 0.01  # the excursion's peaks are taken every this much of plant time
COAST_S = 5.0  # neutral simulated after the plan ends (the vehicle coasts on)


def dry_plant(cfg: Config) -> Config:
    """The config the dry run's plant simulates: ``plant``'s rate, lag, limits and ``disturbance``,
    with the vessel of ``model``, the ``actuation`` map as its thrusters, starting at rest at 0."""
    vessel = {k: getattr(cfg.model, k) for k in VESSEL_KEYS}
    plant = dataclasses.replace(cfg.plant, **vessel, mass_factor=1.0, damping_factor=1.0, thrusters=None,
                                initial=InitialState())
    return dataclasses.replace(cfg, plant=plant)


def simulate_plan(cfg: Config, plan: list[Segment], *, limits: bool) -> dict[str, Any]:
    """Fly ``plan`` offline (module docstring), the pilot ticking at ``controller.rate_hz``.

    Returns the excursion (max distance from the start, top horizontal speed, top yaw rate; the
    plan and ``COAST_S`` of neutral after it), the flown duration, the stop reason and each
    segment's result.
    """
    sim = dry_plant(cfg)
    vehicle = SimulatedVehicle(sim)
    thrusters = plant_actuator(sim)
    pilot = ManoeuvrePilot(cfg, plan, limits=limits)
    step = ControlStep(cfg, pilot, Failsafe(cfg))
    rate, plant_hz = cfg.controller.rate_hz, sim.plant.rate_hz
    chunk = max(1, round(SAMPLE_S * plant_hz))
    max_d2 = max_s2 = max_r = max_w = 0.0
    depth = [math.inf, -math.inf]  # shallowest after the plan started, deepest
    dof4 = sim.dof == 4
    max_ticks = round(plan_length_s(plan) * rate) + 2
    coast_ticks = round(COAST_S * rate)
    n = k = 0  # plant steps, ticks
    k_end: int | None = None  # the tick the plan ended; then COAST_S of neutral
    while k <= max_ticks + coast_ticks:
        if k_end is None and (pilot.finished or k > max_ticks):
            k_end = k
        if k_end is not None and k >= k_end + coast_ticks:
            break
        x, y, psi = vehicle.eta.tolist()
        now = round(k / rate * 1e9)
        fix = Fix(now, x, y, psi, z=float(vehicle.x[6]) if dof4 else None)
        wrench = thrusters.wrench(step(k / rate, now, fix, LINK_OK).stick)
        target = round((k + 1) * plant_hz / rate)  # whole plant steps, no drift
        while n < target:
            m = min(chunk, target - n)
            vehicle.step(m * vehicle.h, wrench)
            n += m
            x, y, _, u, v, r = vehicle.x[:6].tolist()
            max_d2, max_s2, max_r = max(max_d2, x * x + y * y), max(max_s2, u * u + v * v), max(max_r, abs(r))
            if dof4 and pilot.started:
                z, w = vehicle.x[6:].tolist()
                depth[0], depth[1], max_w = min(depth[0], z), max(depth[1], z), max(max_w, abs(w))
        k += 1
    out = {"max_distance_m": math.sqrt(max_d2), "max_speed_mps": math.sqrt(max_s2),
           "max_yaw_rate_dps": math.degrees(max_r), "duration_s": (k if k_end is None else k_end) / rate,
           "stopped": pilot.state.stop_reason, "stop_text": pilot.state.stop_text,
           "segments": [res.row() for res in pilot.state.results]}
    if dof4:
        out.update(depth_m=[depth[0], depth[1]] if depth[1] >= depth[0] else None, max_heave_speed_mps=max_w)
    return out


def dry_run(cfg: Config, plan: list[Segment]) -> dict[str, Any]:
    """The plan, its length, and the simulated excursion: worst case and with the limits."""
    worst = simulate_plan(cfg, plan, limits=False)
    limited = simulate_plan(cfg, plan, limits=True)
    m, p = cfg.model, cfg.plant
    return {
        "dry_run": True, "plan": [s.row() for s in plan], "duration_s": plan_length_s(plan),
        "excursion": {k: worst[k] for k in ("max_distance_m", "max_speed_mps", "max_yaw_rate_dps", "depth_m",
                                            "max_heave_speed_mps") if k in worst},
        "with_limits": limited,
        "limits": {"max_speed_mps": cfg.calibrate.max_speed_mps, "max_yaw_rate_dps": cfg.calibrate.max_yaw_rate_dps,
                   "radius_m": cfg.calibrate.radius_m,
                   **({"min_depth_m": cfg.calibrate.min_depth_m, "max_depth_m": cfg.calibrate.max_depth_m}
                      if cfg.dof == 4 else {})},
        "simulated_on": {"model": {k: getattr(m, k) for k in ("m11", "m22", "m33", "Xu", "Yv", "Nr", "Xuu", "Yvv",
                                                               "Nrr", *(HEAVE_KEYS if cfg.dof == 4 else ()))},
                         "actuation": cfg.actuation.map,
                         "plant": {"rate_hz": p.rate_hz, "thruster_lag_s": p.thruster_lag_s,
                                   "thrust_limits": None if p.thrust_limits is None else list(p.thrust_limits),
                                   "current_ned": list(cfg.disturbance.current_ned)}},
    }


def format_dry_run(d: dict[str, Any]) -> str:
    """The dry run as ``auvftc calibrate --dry-run`` prints it without ``--json``."""
    flown = {r["index"]: r for r in d["with_limits"]["segments"]}
    four = len(d["plan"][0]["stick"]) == 4 if d["plan"] else False
    head = "stick (x, y, r, z)" if four else "stick (x, y, r)"
    lines = [f"{'#':>3}  {'axis':<5}  {'kind':<6}  {head:<18}  {'hold [s]':>8}  simulated"]
    for row in d["plan"]:
        st = "(" + ", ".join(str(v) for v in row["stick"]) + ")"
        r = flown.get(row["index"])
        sim = "not reached" if r is None else f"{r['flown_s']:.2f} s" + ("" if r["end"] == "time" else f" {r['end']}")
        if r is not None and r.get("depth_m"):
            sim += f", {r['depth_m'][0]:.2f}-{r['depth_m'][1]:.2f} m deep"
            sim += f", braked {r['brake_s']:.2f} s" if r.get("brake_s") else ""
        lines.append(f"{row['index'] + 1:>3}  {row['axis']:<5}  {row['kind']:<6}  {st:<18}  "
                     f"{row['duration_s']:>8.2f}  {sim}")
    e, w, lim = d["excursion"], d["with_limits"], d["limits"]
    m, p = d["simulated_on"]["model"], d["simulated_on"]["plant"]
    lines += [
        f"plan: {len(d['plan'])} segments, {d['duration_s']:.1f} s",
        f"simulated on the model (m11 {m['m11']:g} kg, Xuu {m['Xuu']:g} kg/m, Nrr {m['Nrr']:g} kg m^2"
        + (f"; mz {m['mz']:g} kg, Zww {m['Zww']:g} kg/m, buoyancy {m['buoyancy_n']:g} N" if "mz" in m else "")
        + ") and the "
        f"{d['simulated_on']['actuation']} actuation map, in the plant at {p['rate_hz']:g} Hz (thruster lag "
        f"{p['thruster_lag_s']:g} s, current {p['current_ned'][0]:g}, {p['current_ned'][1]:g} m/s N, E):",
        f"  worst case (every segment held its full time, then {COAST_S:g} s coasting): "
        f"{e['max_distance_m']:.2f} m from the start, top speed "
        f"{e['max_speed_mps']:.2f} m/s, yaw rate {e['max_yaw_rate_dps']:.1f} deg/s",
        f"  with the limits ({lim['max_speed_mps']:g} m/s, {lim['max_yaw_rate_dps']:g} deg/s, radius "
        f"{lim['radius_m']:g} m): {w['max_distance_m']:.2f} m, {w['max_speed_mps']:.2f} m/s, "
        f"{w['max_yaw_rate_dps']:.1f} deg/s over {w['duration_s']:.1f} s"
        + ("" if w["stopped"] == "completed" else f"; STOPS EARLY: {w['stop_text']}"),
        "dry run: nothing was sent",
    ]
    if w.get("depth_m") and any(row["axis"] == "heave" for row in d["plan"]):
        lines.insert(-1, f"  depth (limits {lim['min_depth_m']:g}-{lim['max_depth_m']:g} m): "
                         f"{w['depth_m'][0]:.2f}-{w['depth_m'][1]:.2f} m after the start, vertical speed "
                         f"up to {w['max_heave_speed_mps']:.2f} m/s")
    return "\n".join(lines)
