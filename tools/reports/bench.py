"""`auvftc bench [--quick] [--json]`: performance figures of the hot path, measured in one run.

What is measured (docs/performance.md explains each figure and the targets):

- ``control_step_us``: one controller + observer step (``compute`` + ``advance``, with the
  config's ``controller.substeps``) of the paper controller in closed loop with the plant;
  ``baselines`` the same for ``dsc`` and ``pid``. The RBF size is stated.
- ``control_step_dof``: the paper step in 4-DOF against 3-DOF on the BlueROV2 preset (bench_dof).
- ``control_step_by_rbf``: the paper controller's step with RBF grids of 27, 125, 343 and 729
  centres (3-9 per axis over the config's ranges).
- ``load_start``, ``load_end``: ``os.getloadavg()`` when the bench began and ended.
- ``tick_us``: a full service tick built from the real pieces: a pymavlink-encoded
  GLOBAL_POSITION_INT + ATTITUDE datagram parsed with ``MAVLink.parse_buffer`` -> NED ->
  ``TrackingPilot.tick`` -> ``manual_control_encode`` + pack -> ``Recorder.write_tick`` (the
  recorder process writing a temporary MCAP, as in the service: the tick pays only the
  non-blocking hand-off), ticks back to back (the process may fall behind and drop then).
  ``tick_us_paced``: the same with a 2 ms idle (not timed) between ticks, as the real loop idles
  for most of its period.
- ``loop_lateness_ms``, ``missed_deadlines``, ``latency_ms``: ``auvftc sitl`` (realtime, 60 s;
  5 s with ``--quick``) at 50 Hz and 200 Hz against the SITL plant, with
  ``config/sitl_paper.yaml`` (the rate overridden, its pose streams requested at that rate);
  latency = pose frame arrival -> next MANUAL_CONTROL
  sent, from the raw frames in the service's MCAP (so it includes the wait for the next tick;
  ``schedule`` is the service's own account: pose-started ticks, pose -> setpoint p50 / p99;
  ``gc`` its garbage collections).
  Top-level keys are the 50 Hz run; ``realtime`` holds both.
- ``simulate_speedup``: simulated seconds per wall second of ``missions.offline.run`` for the
  bench config and for ``paper_table3.yaml`` (1 kHz control).
- ``lockstep_speedup``: ``auvftc sitl --lockstep`` simulated seconds per wall second of the
  control loop (the service's ``tracking_wall_s``); ``lockstep_speedup_with_startup`` over the
  whole command (two process start-ups, start-up handshake and the final log summary included).
- ``recorder_us_per_tick``, ``recorder_writer_us_per_tick``, ``log_bytes_per_sim_hour``:
  ``bench_recorder`` (the recorder alone: the caller's hand-off, the recorder process's CPU).
- ``peak_rss_mb``: VmHWM of the ``auvftc run`` child process (polled from /proc).
- ``live_us_per_tick``: ``bench_live``, a realtime 50 Hz SITL run with ``--live`` and a WebSocket
  client subscribed to every channel: the live tap's CPU time per tick on the recorder's reader
  thread (target <= 50 us) and the run's missed deadlines (target 0).
- ``campaign_runs_per_s``, ``campaign_scaling_2w``, ``campaign_overhead``,
  ``campaign_engine_cpu``: ``bench_campaign``, short offline runs through the campaign's Dask
  path on 1 and 2 local workers, medians of :data:`CAMPAIGN_REPS` repetitions
  (``campaign_repetitions``).

Figures that need the SITL processes are null with a ``reason`` when those fail. ``--report FILE``
writes the figures against the performance targets as a Markdown table (:func:`report_markdown`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.schema import Config
from auvftc.service.core.tracking import KINDS
from auvftc.tools.metrics import percentiles
from auvftc.tools.reports.bench_campaign import bench_campaign
from auvftc.tools.reports.bench_dof import bench_dof
from auvftc.tools.reports.bench_dof import fmt_line as dof_line
from auvftc.tools.reports.bench_dof import report_cells as dof_cells
from auvftc.tools.reports.bench_sitl import bench_live, bench_realtime, run_sitl, sitl_config

REPORT_BEGIN, REPORT_END = "<!-- bench:begin -->", "<!-- bench:end -->"
TICK_PAUSE_S = 0.002  # idle between timed ticks in bench_tick (the 50 Hz loop idles ~19.5 ms)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="short runs (< 60 s in all), for CI smoke tests")
    p.add_argument("--skip-sitl", action="store_true", help="skip the SITL process runs (report them as null)")
    p.add_argument("--report", metavar="FILE.md",
                   help="also write the figures against their targets as a Markdown table into FILE.md, "
                        f"between the lines {REPORT_BEGIN!r} and {REPORT_END!r} if it has them (else the whole file)")


# ---------------------------------------------------------------------- helpers
def pct(samples_ns: list[int] | np.ndarray, scale: float = 1e3) -> dict[str, float]:
    """p50 / p99 / max of nanosecond samples, in µs (scale 1e3) or ms (1e6)."""
    return percentiles(np.asarray(samples_ns, dtype=float) / scale, peak=True)


def _closed_loop(cfg: Config, n: int) -> tuple[list[np.ndarray], list[Any]]:
    """Measured poses and the ticks of a closed-loop run (so the benchmark sees realistic,
    moving states)."""
    from auvftc.service.core.tracking import TrackingPilot
    from auvftc.sim_bridge.vehicle import SimulatedVehicle

    ap, veh = TrackingPilot(cfg), SimulatedVehicle(cfg)
    poses, ticks = [], []
    for k in range(n):
        eta = veh.eta.copy()
        poses.append(eta)
        ticks.append(ap.tick(k * ap.dt, eta))
        veh.step(ap.dt, ticks[-1].tau)
    return poses, ticks


def bench_control_step(cfg: Config, kind: str, poses: list[np.ndarray]) -> dict[str, Any]:
    """compute + advance of one controller on a replayed pose sequence."""
    from auvftc.service.core.tracking import TrackingPilot

    ap = TrackingPilot(cfg, kind)
    ap.start(0.0, poses[0])
    ctrl, ref = ap.ctrl, ap.reference
    samples = []
    clock = time.perf_counter_ns
    for k, eta in enumerate(poses):
        r = ref.sample(k * ap.dt)
        t0 = clock()
        terms = ctrl.compute(eta, r)
        ctrl.advance(ap.dt, eta, r, terms, terms.tau_cmd)
        samples.append(clock() - t0)
    out = pct(samples)
    out["n"] = len(samples)
    return out


RBF_GRIDS = (3, 5, 7, 9)  # centres per axis: N = 27, 125, 343, 729


def bench_rbf_sizes(cfg: Config, poses: list[np.ndarray]) -> dict[str, Any]:
    """``control_step_by_rbf``: the paper controller's step (as ``control_step_us``) with
    ``observer.rbf`` grids of :data:`RBF_GRIDS` centres per axis (same ranges), keyed by N."""
    out = {}
    for k in RBF_GRIDS:
        rbf = cfg.observer.rbf
        c = config_mod.replace(cfg, **{"observer.rbf.u_grid": (rbf.u_grid[0], rbf.u_grid[1], float(k)),
                                       "observer.rbf.v_grid": (rbf.v_grid[0], rbf.v_grid[1], float(k)),
                                       "observer.rbf.r_grid": (rbf.r_grid[0], rbf.r_grid[1], float(k))})
        out[str(k ** 3)] = bench_control_step(c, "paper", poses)
    return out


def bench_tick(cfg: Config, poses: list[np.ndarray], pause_s: float = 0.0) -> dict[str, Any]:
    """decode -> control -> encode -> record, one service tick from the real pieces.

    ``pause_s`` > 0 idles that long between ticks (outside the timing), as the real loop does
    for most of its period: the recorder process then drains the hand-off between ticks.
    ``pause_s`` = 0: ticks back to back.
    """
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from auvftc.service.core.frames import geodetic_to_ned, ned_to_geodetic
    from auvftc.service.core.tracking import TrackingPilot
    from auvftc.service.io.recorder import Recorder
    from auvftc.service.io.topics import loop_message

    lat0, lon0 = 47.0, 8.0
    vehicle = mavlink.MAVLink(None, 1, 1)
    datagrams = []
    for k, eta in enumerate(poses):
        lat, lon = ned_to_geodetic(eta[0], eta[1], lat0, lon0)
        hdg = int(round(math.degrees(eta[2]) % 360 * 100))
        g = vehicle.global_position_int_encode(k * 20, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
                                               0, 0, 0, hdg)
        a = vehicle.attitude_encode(k * 20, 0.0, 0.0, float(eta[2]), 0.0, 0.0, 0.0)
        datagrams.append(g.pack(vehicle) + a.pack(vehicle))
    service = mavlink.MAVLink(None, 255, 191)
    full_scale = np.array(cfg.actuation.full_scale, dtype=float)
    limits = np.array(cfg.actuation.limits) if cfg.actuation.saturation else None
    ap = TrackingPilot(cfg)
    samples = []
    clock = time.perf_counter_ns
    with tempfile.TemporaryDirectory() as d:
        rcfg = dataclasses.replace(cfg.recorder, directory=d, keep_files=0, rotate_mb=0)
        rec = Recorder(rcfg, cfg, run_name="bench")
        try:
            for k, data in enumerate(datagrams):
                t_ns = k * round(1e9 / cfg.controller.rate_hz)
                t0 = clock()
                parser = mavlink.MAVLink(None, 255, 191)  # the service parses each datagram afresh
                msgs = parser.parse_buffer(data)
                gpi = next(m for m in msgs if m.get_msgId() == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
                att = next(m for m in msgs if m.get_msgId() == mavlink.MAVLINK_MSG_ID_ATTITUDE)
                x, y = geodetic_to_ned(gpi.lat * 1e-7, gpi.lon * 1e-7, lat0, lon0)
                out = ap.tick(t_ns / 1e9, np.array([x, y, att.yaw]), taken=(t_ns / 1e9, t_ns / 1e9))  # as the loop
                stick = np.clip(np.rint(out.tau / full_scale * 1000), -1000, 1000)
                msg = service.manual_control_encode(1, int(stick[0]), int(stick[1]), 500, int(stick[2]), 0)
                msg.pack(service)
                rec.write_tick(out, t_ns, limits)
                rec.write("/loop", t_ns, loop_message(k, t_ns, 0.0, (clock() - t0) / 1e3))
                samples.append(clock() - t0)
                if pause_s > 0.0:
                    time.sleep(pause_s)
        finally:
            rec.close()
    out = pct(samples)
    out["n"] = len(samples)
    return out


def bench_simulate(cfg: Config, duration_s: float) -> dict[str, Any]:
    from auvftc.missions.offline import run

    c = config_mod.replace(cfg, **{"simulation.duration_s": duration_s})
    t0 = time.perf_counter()
    run(c)
    wall = time.perf_counter() - t0
    return {"sim_s": duration_s, "wall_s": wall, "speedup": duration_s / wall,
            "rate_hz": cfg.controller.rate_hz, "config": cfg.source}


def bench_recorder(cfg: Config, ticks: int = 3000) -> dict[str, Any]:
    """The recorder alone, as the service runs it (the recorder process), fed the ticks of a
    closed-loop run of ``cfg`` in simulated seconds: ``controller.rate_hz`` ticks and their
    ``/loop`` handed off back to back, a flush, then a wait until the process has written them
    (as the real loop idles between ticks).

    ``caller_us_per_tick``: wall time of the hand-off on the caller's thread (``write_tick`` +
    ``write`` of ``/loop``, what the loop's thread pays); ``writer_us_per_tick``: the recorder
    process's CPU time per tick after its start-up (encoding, compression, writing: none of it
    on the service's GIL); ``writer_wall_us_per_tick``: wall time from the first hand-off to the
    finished file, waits included; file size per simulated hour. No raw MAVLink frames."""
    from auvftc.schema import RecorderConfig
    from auvftc.service.io.recorder import Recorder
    from auvftc.service.io.topics import loop_message

    sample = _closed_loop(cfg, ticks)[1]
    rate_hz = cfg.controller.rate_hz
    dt_ns = round(1e9 / rate_hz)
    per_s = max(1, round(rate_hz))
    with tempfile.TemporaryDirectory() as d:
        cfg = RecorderConfig(directory=d, rotate_mb=0, keep_files=0, flush_interval_s=10.0)
        rec = Recorder(cfg, run_name="bench")
        caller_ns = 0
        t_start = time.perf_counter_ns()
        for i, tick in enumerate(sample):
            t0 = time.perf_counter_ns()
            rec.write_tick(tick, i * dt_ns)
            rec.write("/loop", i * dt_ns, loop_message(i, i * dt_ns, 0.1, 800.0))
            caller_ns += time.perf_counter_ns() - t0
            if (i + 1) % per_s == 0:
                rec.flush()
                deadline = time.monotonic() + 30.0
                while rec.messages + rec.dropped < (i + 1) * 10 and time.monotonic() < deadline:
                    time.sleep(0.001)
        stats = rec.close()
        total_ns = time.perf_counter_ns() - t_start
    per_tick = stats["bytes"] / ticks
    return {"ticks": ticks, "messages": stats["messages"], "dropped": stats["dropped"],
            "caller_us_per_tick": caller_ns / ticks / 1e3,
            "writer_us_per_tick": stats["writer_cpu_ns"] / ticks / 1e3,
            "writer_wall_us_per_tick": total_ns / ticks / 1e3,
            "bytes_per_tick": per_tick,
            "mb_per_hour": per_tick * rate_hz * 3600 / 1e6}


# ---------------------------------------------------------------------- main
def run_bench(cfg: Config, quick: bool, skip_sitl: bool = False) -> dict[str, Any]:
    """Every figure (module docstring), with the machine's load average at the start and the end."""
    res = _run_bench(cfg, quick, skip_sitl)
    res["load_end"] = list(os.getloadavg())
    return res


def _run_bench(cfg: Config, quick: bool, skip_sitl: bool) -> dict[str, Any]:
    n = 500 if quick else 3000
    res: dict[str, Any] = {"quick": quick, "config": cfg.source, "rate_hz": cfg.controller.rate_hz,
                           "substeps": cfg.controller.substeps, "cpu_count": os.cpu_count(),
                           "load_start": list(os.getloadavg())}
    poses = _closed_loop(cfg, n)[0]
    step = {kind: bench_control_step(cfg, kind, poses) for kind in KINDS}
    from auvftc.service.core.controller import PaperController

    res["rbf_size"] = PaperController(cfg).rbf.size
    res["control_step_us"] = {**step["paper"], "baselines": {k: step[k] for k in KINDS if k != "paper"}}
    res["control_step_by_rbf"] = bench_rbf_sizes(cfg, poses[: n // 3])
    res["control_step_dof"] = bench_dof(n // 2)
    res["tick_us"] = bench_tick(cfg, poses)  # back to back (the figure the targets refer to)
    res["tick_us_paced"] = bench_tick(cfg, poses, pause_s=TICK_PAUSE_S)  # idle between ticks

    paper = config_mod.load(str(config_mod.preset_dir() / "paper_table3.yaml"))
    sim = {"config": bench_simulate(cfg, 20.0 if quick else 120.0),
           "paper_table3": bench_simulate(paper, 2.0 if quick else 10.0)}
    res["simulate"] = sim
    res["simulate_speedup"] = sim["config"]["speedup"]
    res["simulate_speedup_paper"] = sim["paper_table3"]["speedup"]

    rb = bench_recorder(cfg, ticks=1000 if quick else 5000)
    res["recorder"] = rb
    res["recorder_us_per_tick"] = rb["caller_us_per_tick"]
    res["recorder_writer_us_per_tick"] = rb["writer_us_per_tick"]
    res["log_bytes_per_sim_hour"] = rb["bytes_per_tick"] * cfg.controller.rate_hz * 3600
    res.update(bench_campaign(cfg, quick))

    null_keys = ("loop_lateness_ms", "missed_deadlines", "latency_ms", "lockstep_speedup", "peak_rss_mb",
                 "live_us_per_tick")
    if skip_sitl:
        res.update(dict.fromkeys(null_keys))
        res["reason"] = "--skip-sitl"
        return res
    rt_s = 5.0 if quick else 60.0
    # the SITL figures use the SITL mission config (noise-free paper example): what is timed is
    # the loop, the link and the processes, not the tuning
    scfg = config_mod.load(str(config_mod.preset_dir() / "sitl_paper.yaml"))
    res["sitl_config"] = scfg.source
    with tempfile.TemporaryDirectory() as tmp:
        try:
            rt = {f"{int(hz)}hz": bench_realtime(scfg, hz, rt_s, tmp) for hz in (50.0, 200.0)}
            res["realtime"] = rt
            first = rt["50hz"]
            res["loop_lateness_ms"] = first["loop_lateness_ms"]
            res["missed_deadlines"] = first["missed_deadlines"]
            res["latency_ms"] = first["latency_ms"]
            rss = [r["peak_rss_mb"].get("run") for r in rt.values() if r["peak_rss_mb"].get("run")]
            res["peak_rss_mb"] = max(rss) if rss else None
            ls_s = 20.0 if quick else 120.0
            summary, wall = run_sitl(sitl_config(scfg, scfg.controller.rate_hz, tmp), ls_s, True,
                                  str(Path(tmp) / "logs_lockstep"))
            loop_wall = summary["service"]["tracking_wall_s"]
            res["lockstep"] = {"sim_s": ls_s, "wall_s": wall, "loop_wall_s": loop_wall, "ticks": summary.get("ticks")}
            res["lockstep_speedup"] = ls_s / loop_wall
            res["lockstep_speedup_with_startup"] = ls_s / wall
            lv = bench_live(sitl_config(scfg, 50.0, tmp), rt_s, str(Path(tmp) / "logs_live"))
            res["live"] = lv
            res["live_us_per_tick"] = lv["live_us_per_tick"]
        except (RuntimeError, CommandError, subprocess.TimeoutExpired, KeyError, ValueError) as exc:
            for k in null_keys:
                res.setdefault(k, None)
            res["reason"] = f"SITL run failed: {exc}"
    return res


def _fmt(res: dict[str, Any]) -> str:
    def q(d: dict[str, Any] | None, unit: str) -> str:
        if not d:
            return "n/a"
        return "  ".join(f"{k} {d[k]:.3g} {unit}" for k in ("p50", "p99", "max") if k in d)

    cs = res["control_step_us"]
    lines = [f"auvftc bench ({res['config']}, {res['rate_hz']:g} Hz, substeps {res['substeps']}, "
             f"RBF N = {res['rbf_size']}{', quick' if res['quick'] else ''})",
             f"  control step paper   {q(cs, 'us')}"]
    for k, v in cs["baselines"].items():
        lines.append(f"  control step {k:<7} {q(v, 'us')}")
    for size, v in (res.get("control_step_by_rbf") or {}).items():
        lines.append(f"  control step N={size:<4}  {q(v, 'us')}")
    lines.append(dof_line(res["control_step_dof"]))
    lines.append(f"  full tick            {q(res['tick_us'], 'us')}")
    if res.get("tick_us_paced"):
        lines.append(f"  full tick, paced     {q(res['tick_us_paced'], 'us')}")
    lines.append(f"  simulate             {res['simulate_speedup']:.1f}x real time (paper 1 kHz: "
                 f"{res['simulate_speedup_paper']:.1f}x)")
    lines.append(f"  recorder             {res['recorder_us_per_tick']:.0f} us/tick caller, "
                 f"{res['recorder_writer_us_per_tick']:.0f} us/tick recorder process CPU, "
                 f"{res['log_bytes_per_sim_hour'] / 1e6:.1f} MB per simulated hour")
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(f"  campaign             {rps['1']:.2f} / {rps['2']:.2f} runs/s on 1 / 2 workers "
                     f"({res['campaign_scaling_2w']:.2f}x); overhead {ovh['1']:.1%} / {ovh['2']:.1%}")
    for name, r in (res.get("realtime") or {}).items():
        lines.append(f"  realtime {name:<6}      lateness {q(r['loop_lateness_ms'], 'ms')}; missed "
                     f"{r['missed_deadlines']}; latency {q(r['latency_ms'], 'ms')}")
    if res.get("lockstep_speedup"):
        lines.append(f"  lockstep SITL        {res['lockstep_speedup']:.1f}x real time "
                     f"({res['lockstep_speedup_with_startup']:.1f}x with process start-up)")
    if res.get("live"):
        lv = res["live"]
        lines.append(f"  live view 50 Hz      {lv.get('live_us_per_tick') or 0:.3g} us/tick (reader thread); missed "
                     f"{lv.get('missed_deadlines')}; lateness {q(lv.get('loop_lateness_ms'), 'ms')}; client got "
                     f"{lv.get('received')} messages" if lv.get("live_us_per_tick") is not None
                     else f"  live view            n/a: {lv.get('reason')}")
    if res.get("peak_rss_mb"):
        lines.append(f"  service peak RSS     {res['peak_rss_mb']:.0f} MB")
    if res.get("reason"):
        lines.append(f"  (not measured: {res['reason']})")
    return "\n".join(lines)


def _get(res: dict[str, Any], *path: str) -> Any:
    for k in path:
        if not isinstance(res, dict) or res.get(k) is None:
            return None
        res = res[k]
    return res


def report_markdown(res: dict[str, Any]) -> str:
    """The figures of one bench result against the targets of the performance issue, as a
    Markdown table (``--report``): every number comes from ``res``; "met?" is computed."""
    def row(name: str, measured: str, target: str, ok: bool | None) -> str:
        return f"| {name} | {measured} | {target} | {'n/a' if ok is None else 'yes' if ok else 'no'} |"

    def within(v: Any, limit: float) -> bool | None:
        return None if v is None else v <= limit

    def both(*oks: bool | None) -> bool | None:
        return None if any(o is None for o in oks) else all(oks)

    cs, tick = res["control_step_us"], res["tick_us"]
    rt50, rt200 = _get(res, "realtime", "50hz"), _get(res, "realtime", "200hz")
    load0, load1 = res["load_start"][0], res["load_end"][0]
    quick = " --quick" if res["quick"] else ""
    lines = [f"`auvftc bench{quick}` on {Path(res['config']).name} ({res['rate_hz']:g} Hz, "
             f"substeps {res['substeps']}, RBF N = {res['rbf_size']}), {res['cpu_count']} CPUs, load average "
             f"(1 min) {load0:.2f} at the start, {load1:.2f} at the end. Generated by `--report`: no number "
             "here is copied by hand.", "",
             "| figure | measured | target | met? |", "|---|---|---|---|"]
    others = ", ".join(f"{k} p50 {b['p50']:.1f}" for k, b in cs["baselines"].items())
    lines.append(row("control step paper p50 / p99", f"{cs['p50']:.1f} / {cs['p99']:.1f} µs ({others})",
                     "25 / 60 µs", both(within(cs["p50"], 25), within(cs["p99"], 60))))
    lines.append(row(*dof_cells(res["control_step_dof"])))
    paced = res.get("tick_us_paced")
    lines.append(row("full tick (parse → tick → encode → record) p50 / p99",
                     f"{tick['p50']:.0f} / {tick['p99']:.0f} µs"
                     + (f" (paced: {paced['p50']:.0f} / {paced['p99']:.0f} µs)" if paced else ""),
                     "p50 150 µs, p99 1 ms", both(within(tick["p50"], 150), within(tick["p99"], 1000))))
    lines.append(row(f"offline simulate, {Path(res['config']).name}", f"{res['simulate_speedup']:.1f}× real time",
                     "300×", res["simulate_speedup"] >= 300))
    lines.append(row("offline simulate, paper_table3 at 1 kHz", f"{res['simulate_speedup_paper']:.1f}×", "30×",
                     res["simulate_speedup_paper"] >= 30))
    ls = res.get("lockstep_speedup")
    lines.append(row("lockstep SITL over UDP (control loop)",
                     "n/a" if ls is None else f"{ls:.1f}× ({res['lockstep_speedup_with_startup']:.1f}× with both "
                     "start-ups and the summary)", "40×", None if ls is None else ls >= 40))
    for name, r, p99 in (("50 Hz", rt50, 1.0), ("200 Hz", rt200, None)):
        late, missed = _get(r, "loop_lateness_ms"), _get(r, "missed_deadlines")
        dur, compute = _get(r, "duration_s"), _get(r, "compute_us", "p50")
        measured = ("n/a" if late is None else f"lateness p50 / p99 / max {late['p50']:.2f} / {late['p99']:.2f} / "
                    f"{late['max']:.1f} ms; missed {missed} in {dur:g} s; compute p50 "
                    + ("n/a" if compute is None else f"{compute:.0f} µs"))
        target = ("p99 1 ms, 0 missed in 60 s" if p99 else "0 missed in 60 s")
        ok = None if late is None else (missed == 0 and dur >= 60 and (p99 is None or late["p99"] <= p99))
        lines.append(row(f"realtime {name} SITL", measured, target, ok))
    for name, r in (("50 Hz", rt50), ("200 Hz", rt200)):
        lat, sched = _get(r, "latency_ms"), _get(r, "schedule")
        measured = "n/a" if lat is None else (
            f"{lat['p50']:.2f} / {lat['p99']:.2f} ms from the log's raw frames"
            + (f"; {sched['pose_ticks']} of {r['ticks']} ticks started by a pose" if sched else ""))
        lines.append(row(f"pose arrival → setpoint sent, {name} p50 / p99", measured, "p50 2 ms",
                         None if lat is None else lat["p50"] <= 2.0))
    lines.append(row("recorder on the loop's thread", f"{res['recorder_us_per_tick']:.1f} µs per tick (the recorder "
                     f"process: {res['recorder_writer_us_per_tick']:.0f} µs of CPU per tick)",
                     "a non-blocking hand-off", None))
    lv = res.get("live")
    if lv and lv.get("live_us_per_tick") is not None:
        lines.append(row("live view, a client on a typical layout", f"{lv['live_us_per_tick']:.1f} µs per tick, "
                         f"{lv.get('missed_deadlines')} missed deadlines, {lv.get('received')} messages received",
                         "≤ 50 µs, 0 missed", both(within(lv["live_us_per_tick"], 50),
                                                   lv.get("missed_deadlines") == 0)))
    if res.get("campaign_runs_per_s"):
        rps, ovh = res["campaign_runs_per_s"], res["campaign_overhead"]
        lines.append(row("campaign runs per second, 1 / 2 workers", f"{rps['1']:.2f} / {rps['2']:.2f} "
                         f"({res['campaign_scaling_2w']:.2f}×); overhead {ovh['1']:.1%} / {ovh['2']:.1%}",
                         "≥ 1.7×, ≤ 5 %", both(res["campaign_scaling_2w"] >= 1.7, max(ovh.values()) <= 0.05)))
    lines.append(row("log size per simulated hour (no raw frames)", f"{res['log_bytes_per_sim_hour'] / 1e6:.0f} MB",
                     "", None))
    if res.get("peak_rss_mb"):
        lines.append(row("service peak RSS", f"{res['peak_rss_mb']:.0f} MB", "", None))
    lines += ["", "Control step against the RBF size (paper controller):", "",
              "| RBF centres N | p50 | p99 |", "|---|---|---|"]
    lines += [f"| {n} | {v['p50']:.1f} µs | {v['p99']:.1f} µs |" for n, v in res["control_step_by_rbf"].items()]
    if res.get("reason"):
        lines += ["", f"Not measured: {res['reason']}."]
    return "\n".join(lines) + "\n"


def write_report(path: str | Path, res: dict[str, Any]) -> None:
    """``report_markdown`` into ``path``: between its markers if it has them, else the whole file."""
    p = Path(path)
    table = report_markdown(res)
    text = p.read_text(encoding="utf-8") if p.exists() else ""
    head, sep, rest = text.partition(REPORT_BEGIN + "\n")
    _, sep2, tail = rest.partition(REPORT_END)
    if sep and sep2:
        p.write_text(f"{head}{REPORT_BEGIN}\n{table}{REPORT_END}{tail}", encoding="utf-8")
    else:
        p.write_text(table, encoding="utf-8")


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    res = run_bench(cfg, args.quick, getattr(args, "skip_sitl", False))
    if getattr(args, "report", None):
        write_report(args.report, res)
    print(json.dumps(res) if args.json else _fmt(res), flush=True)
    return 0
