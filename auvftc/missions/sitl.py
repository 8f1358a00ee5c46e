"""The SITL mission (``auvftc sitl``): ``auvftc sim`` + ``auvftc run`` as two processes, then the
recorded log summarised.

The plant binds a free UDP port on 127.0.0.1, the service connects to it with
``udpout:127.0.0.1:PORT``; the service stops itself after the duration (sim seconds with
lockstep, wall seconds otherwise), then the plant gets SIGTERM (SIGKILL after a timeout). Both
children die with this process (``auvftc.procs.spawn``: a SIGKILLed ``sitl`` leaves no plant
holding its port). A KeyboardInterrupt (SIGINT, or SIGTERM turned into one) stops the mission
early: the service stops gracefully (neutral, log finished) and its stats say ``interrupted``.
With a ``speed`` the lockstep plant keeps to the wall clock (``sim_bridge/pacing.py``): with
``--live`` real time by default, so that the mission can be watched.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import IO, Any

from auvftc import extras, procs
from auvftc.errors import CommandError

START_TIMEOUT_S = 15.0
STOP_TIMEOUT_S = 15.0  # the service's own graceful stop has an 8 s deadline


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def run_mission(config: str, duration: float, lockstep: bool, log_dir: str | None,
                stderr: IO[str] | None = None, models: list[str] | None = None,
                live: str | None = None, speed: float | None = None) -> dict[str, Any]:
    """Run plant + service; returns the service's final stats (``log`` = the MCAP path;
    ``interrupted`` when SIGINT/SIGTERM ended it early). ``speed``: a paced lockstep plant
    (``auvftc sim --speed``, :func:`pacing`)."""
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


def pacing(speed: float | None, lockstep: bool, live: str | None) -> float | None:
    """The lockstep plant's speed: ``--speed``, else 1 (real time) with ``--live``, so a live
    view shows the mission as it flies; None: as fast as it runs."""
    if speed is not None and not (lockstep and speed > 0):
        raise CommandError(f"--speed paces a --lockstep mission and must be > 0, got {speed:g}"
                           + ("" if lockstep else " without --lockstep"))
    return speed if speed is not None else (1.0 if lockstep and live is not None else None)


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


def format_summary(m: dict[str, Any]) -> str:
    """The mission's summary as ``auvftc sitl`` prints it without ``--json``."""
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
