"""`auvftc sitl`: a whole SITL mission, ``auvftc sim`` + ``auvftc run`` as two processes.

``auvftc sitl --config FILE --duration S [--lockstep [--speed F]] [--json] [--log-dir DIR] [--plots DIR]
[--model FILE] [--controller paper|dsc|pid] [--live [HOST:]PORT]``

The plant binds a free UDP port on 127.0.0.1, the service connects to it with
``udpout:127.0.0.1:PORT``; the service stops itself after ``--duration`` (sim seconds with
``--lockstep``, wall seconds otherwise), then the plant gets SIGTERM (SIGKILL after a
timeout). The recorded MCAP is summarised with ``tools.metrics.summarize``; ``--json`` prints
one object: ``mse``, ``rmse``, ``mse_steady``, ``rmse_steady``, ``observer_rmse``,
``tau_rms``, ``tau_peak``, ``loop``, ``failsafe_events``, ``log`` (and a few more).

Both children die with this process (``auvftc.procs.spawn``: a SIGKILLed ``sitl`` leaves no
plant holding its port). SIGINT/SIGTERM stop the mission early: the service stops gracefully
(neutral, log finished) and the summary of what ran is printed, with ``"interrupted": true``
and exit code 130. ``--live`` is passed to the service, whose stderr then goes straight through
so its address shows at once, and a ``--lockstep`` mission is paced to real time (``--speed F``:
F sim seconds per wall second; ``auvftc sim --speed``) so that it can be watched.
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO, Any

from auvftc import config as config_mod
from auvftc import extras, procs
from auvftc.errors import CommandError

START_TIMEOUT_S = 15.0
STOP_TIMEOUT_S = 15.0  # the service's own graceful stop has an 8 s deadline
KEYS = ("mse", "rmse", "mse_steady", "rmse_steady", "observer_rmse", "tau_rms", "tau_peak", "tau_limits", "loop",
        "failsafe_events", "ticks", "duration_s", "saturation_fraction", "error_source")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="mission length (sim seconds with --lockstep; default simulation.duration_s)")
    p.add_argument("--lockstep", action="store_true", help="plant and service in lockstep (sim time)")
    p.add_argument("--speed", type=float, metavar="F",
                   help="--lockstep: pace the mission to F sim seconds per wall second (default with --live: 1, "
                        "real time, so it can be watched; else as fast as it runs)")
    p.add_argument("--log-dir", metavar="DIR", help="where the service writes its MCAP (default recorder.directory)")
    p.add_argument("--plots", metavar="DIR", help="also write the log's plots (PNG) here")
    config_mod.add_model_argument(p)
    p.add_argument("--controller", choices=["paper", "dsc", "pid"],
                   help="override controller.kind (the service runs a resolved copy of the config)")
    from auvftc.service.io import live

    live.add_argument(p)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def run_mission(config: str, duration: float, lockstep: bool, log_dir: str | None,
                stderr: IO[str] | None = None, models: list[str] | None = None,
                live: str | None = None, speed: float | None = None) -> dict[str, Any]:
    """Run plant + service; returns the service's final stats (``log`` = the MCAP path;
    ``interrupted`` when SIGINT/SIGTERM ended it early). ``speed``: a paced lockstep plant."""
    port = free_udp_port()
    mode = "lockstep" if lockstep else "realtime"
    # the plant's stderr is copied to ours (or ``stderr``) once it listens, so its pipe never fills
    sim = procs.Plant(config, *(("--speed", f"{speed:g}") if speed else ()), mode=mode, port=port,
                      timeout=START_TIMEOUT_S, forward=stderr or sys.stderr)
    run: subprocess.Popen[str] | None = None
    try:
        extra = ["--connection", f"udpout:127.0.0.1:{port}", "--duration", f"{duration:g}", "--json"]
        if lockstep:
            extra.append("--lockstep")
        if log_dir:
            extra += ["--log-dir", log_dir]
        for model in models or ():
            extra += ["--model", model]
        if live is not None:
            extra += ["--live", live]
        run = procs.spawn(procs.auvftc_cmd("run", config, *extra), stdout=subprocess.PIPE,
                          stderr=None if live is not None else stderr, text=True)
        # lockstep runs faster than real time on an idle machine; allow slack for a loaded one
        limit = duration * (4.0 if lockstep else 1.0) / min(speed or 1.0, 1.0) + 60.0
        interrupted = False
        try:
            out, _ = run.communicate(timeout=limit)
        except subprocess.TimeoutExpired:
            procs.stop(run)
            raise CommandError(f"auvftc run did not finish within {limit:g} s", exit_code=1) from None
        except KeyboardInterrupt:  # SIGINT/SIGTERM to us: the service stops as it would (neutral, log)
            interrupted = True
            if run.poll() is None:
                run.send_signal(signal.SIGTERM)
            try:
                out, _ = run.communicate(timeout=STOP_TIMEOUT_S)  # resumes the interrupted read
            except subprocess.TimeoutExpired:
                procs.stop(run, 0.0)
                out = ""
        stats = procs.last_json(out)
        if stats is None or (run.returncode != 0 and not interrupted):
            raise CommandError(f"auvftc run failed (exit {run.returncode})", exit_code=1)
        stats["interrupted"] = interrupted or run.returncode != 0
        return stats
    finally:
        if run is not None:
            procs.stop(run, STOP_TIMEOUT_S)
        sim.stop(STOP_TIMEOUT_S)


def summary(log: str, steady_from_s: float, plots: str | None = None) -> dict[str, Any]:
    """the metrics (docs/control_law.md) of the recorded run (and its plots when asked)."""
    from auvftc.tools import metrics
    from auvftc.tools.logs import logread, runseries

    scan = logread.scan(log)
    m = metrics.summarize(scan, steady_from_s)
    if plots and extras.missing("plot"):  # the mission has flown: its summary, without the plots
        print(f"auvftc sitl: warning: {extras.message('plot', '--plots')}; plots skipped", file=sys.stderr)
    elif plots:
        from auvftc.tools.logs import plots as plots_mod

        m["plots"] = [str(p) for p in plots_mod.plot_run(runseries.run_series(scan), plots, Path(log).stem)]
    return m


def _format(m: dict[str, Any]) -> str:
    lines = [f"auvftc sitl: {m['ticks']} ticks over {m['duration_s']:.1f} s"
             f"{' (interrupted)' if m.get('interrupted') else ''}; log {m['log']}"]
    for key in ("rmse", "rmse_steady"):
        v = m[key]
        lines.append(f"  {key:<12} x {v['x']:.4g} m  y {v['y']:.4g} m  psi {v['psi']:.4g} rad")
    if m.get("observer_rmse"):
        o = m["observer_rmse"]
        lines.append(f"  {'observer':<12} u {o['u']:.4g} m/s  v {o['v']:.4g} m/s  r {o['r']:.4g} rad/s")
    for key in ("tau_rms", "tau_peak", "tau_limits"):
        if m.get(key):
            v = m[key]
            lines.append(f"  {key:<12} X {v['x']:.4g} N  Y {v['y']:.4g} N  N {v['n']:.4g} N m")
    if m.get("loop"):
        lp = m["loop"]
        lines.append(f"  {'loop':<12} lateness p50 {lp['lateness_ms']['p50']:.3f} ms  p99 "
                     f"{lp['lateness_ms']['p99']:.3f} ms  max {lp['lateness_ms']['max']:.3f} ms; compute p99 "
                     f"{lp['compute_us']['p99']:.0f} us; missed {lp['missed_deadlines']}")
    lines.append(f"  failsafe events {m['failsafe_events']['count']}")
    return "\n".join(lines)


def pacing(args: argparse.Namespace) -> float | None:
    """The lockstep plant's speed: ``--speed``, else 1 (real time) with ``--live``."""
    if args.speed is not None and not (args.lockstep and args.speed > 0):
        raise CommandError(f"--speed paces a --lockstep mission and must be > 0, got {args.speed:g}"
                           + ("" if args.lockstep else " without --lockstep"))
    return args.speed if args.speed is not None else (1.0 if args.lockstep and args.live is not None else None)


def _terminate(signum: int, frame: Any) -> None:
    """SIGTERM to the orchestrator: unwind, so both children are stopped in ``finally``."""
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config, replace, write_resolved

    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGINT, _terminate)
    cfg = load_config(args)
    if args.live is not None:
        extras.require("live", "--live")
    config, models = args.config or cfg.source, args.model
    duration = cfg.simulation.duration_s if args.duration is None else args.duration
    if not duration > 0:
        raise CommandError(f"--duration must be > 0, got {duration:g}")
    speed = pacing(args)
    with tempfile.TemporaryFile("w+") as err, tempfile.TemporaryDirectory(prefix="auvftc-sitl-") as tmp:
        if args.controller:  # both children run the same resolved config (model files included)
            cfg = replace(cfg, **{"controller.kind": args.controller})
            config, models = str(write_resolved(cfg, Path(tmp) / "config.yaml")), None
        try:
            stats = run_mission(config, duration, args.lockstep, args.log_dir, stderr=err, models=models,
                                live=args.live, speed=speed)
        except CommandError:
            err.seek(0)
            sys.stderr.write(err.read())
            raise
        if not args.json:
            err.seek(0)
            sys.stderr.write(err.read())
    if not stats.get("log"):
        raise CommandError("the service wrote no log", exit_code=1)
    recorder_error = (stats.get("recorder") or {}).get("error")
    if recorder_error:  # a summary of a log the writer did not finish would describe part of the run
        raise CommandError(f"the service's log {stats['log']} is incomplete: {recorder_error}", exit_code=1)
    m = {k: v for k, v in summary(stats["log"], cfg.simulation.steady_from_s, args.plots).items()
         if k in KEYS or k == "plots"}
    m["log"] = stats["log"]
    m["controller"] = cfg.controller.kind
    m["service"] = {k: stats.get(k) for k in ("ticks", "missed_deadlines", "pose", "link", "rates_hz",
                                                    "tracking_wall_s", "live", "vehicle_time", "schedule", "gc")}
    m["interrupted"] = stats["interrupted"]
    print(json.dumps(m) if args.json else _format(m), flush=True)
    return 130 if stats["interrupted"] else 0
