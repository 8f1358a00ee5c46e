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
  bench config and for ``paper_table3.yaml`` (1 kHz control), with the accelerator when this
  process has it (the compiled plant loaded first; ``speedup_cpu``: per CPU second of the run's
  thread, what the code costs however loaded the machine is; both also per tick); ``simulate_plain`` the same in a child
  process without it (``AUVFTC_NO_JIT=1``); ``accelerator``: ``auvftc.jit.start_times()`` (the
  compile with a cold cache, the load from a warm one, numba's import) (``bench_offline``).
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
  ``campaign_engine_cpu``: ``bench_campaign``, the comparison suite's runs shortened to 20 s
  through the campaign's Dask path on 1 and 2 local workers, medians of three repetitions
  (``campaign_repetitions``); ``campaign_plain`` the same on workers without the accelerator.

Figures that need the SITL processes are null with a ``reason`` when those fail. ``--report FILE``
writes the figures against the performance targets as a Markdown table (``bench_report``).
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
from auvftc.tools.reports.bench_offline import offline_figures
from auvftc.tools.reports.bench_report import REPORT_BEGIN, REPORT_END, fmt, write_report
from auvftc.tools.reports.bench_sitl import bench_live, bench_realtime, run_sitl, sitl_config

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

    res.update(offline_figures(cfg, quick))

    rb = bench_recorder(cfg, ticks=1000 if quick else 5000)
    res["recorder"] = rb
    res["recorder_us_per_tick"] = rb["caller_us_per_tick"]
    res["recorder_writer_us_per_tick"] = rb["writer_us_per_tick"]
    res["log_bytes_per_sim_hour"] = rb["bytes_per_tick"] * cfg.controller.rate_hz * 3600
    res.update(bench_campaign(quick))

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


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    res = run_bench(cfg, args.quick, getattr(args, "skip_sitl", False))
    if getattr(args, "report", None):
        write_report(args.report, res)
    print(json.dumps(res) if args.json else fmt(res), flush=True)
    return 0
