"""`auvftc sitl`: a whole SITL mission, ``auvftc sim`` + ``auvftc run`` as two processes.

``auvftc sitl --config FILE --duration S [--lockstep [--speed F]] [--json] [--log-dir DIR] [--plots DIR]
[--model FILE] [--controller paper|dsc|pid] [--live [HOST:]PORT]``

The mission is ``auvftc.missions.sitl``'s (the plant and the service as processes on 127.0.0.1,
both dying with this one); the recorded MCAP is summarised with ``tools.metrics.summarize``;
``--json`` prints one object: ``mse``, ``rmse``, ``mse_steady``, ``rmse_steady``,
``observer_rmse``, ``tau_rms``, ``tau_peak``, ``loop``, ``failsafe_events``, ``log`` (and a few
more). SIGINT/SIGTERM stop the mission early: the service stops gracefully
(neutral, log finished) and the summary of what ran is printed, with ``"interrupted": true``
and exit code 130. ``--live`` is passed to the service, whose stderr then goes straight through
so its address shows at once, and a ``--lockstep`` mission is paced to real time (``--speed F``:
F sim seconds per wall second; ``auvftc sim --speed``) so that it can be watched.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

from auvftc import config as config_mod
from auvftc import extras
from auvftc.errors import CommandError
from auvftc.missions.sitl import format_summary, pacing, run_mission, summary

KEYS = ("mse", "rmse", "mse_steady", "rmse_steady", "observer_rmse", "tau_rms", "tau_peak", "tau_limits", "loop",
        "failsafe_events", "ticks", "duration_s", "saturation_fraction", "error_source")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from auvftc.service.core.tracking import KINDS

    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="mission length (sim seconds with --lockstep; default simulation.duration_s)")
    p.add_argument("--lockstep", action="store_true", help="plant and service in lockstep (sim time)")
    p.add_argument("--speed", type=float, metavar="F",
                   help="--lockstep: pace the mission to F sim seconds per wall second (default with --live: 1, "
                        "real time, so it can be watched; else as fast as it runs)")
    p.add_argument("--log-dir", metavar="DIR", help="where the service writes its MCAP (default recorder.directory)")
    p.add_argument("--plots", metavar="DIR", help="also write the log's plots (PNG) here")
    config_mod.add_model_argument(p)
    p.add_argument("--controller", choices=KINDS,
                   help="override controller.kind (the service runs a resolved copy of the config)")
    from auvftc.service.io import live

    live.add_argument(p)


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
    speed = pacing(args.speed, args.lockstep, args.live)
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
                                                    "tracking_wall_s", "live", "vehicle_time", "schedule", "gc",
                                                    "current")}
    m["interrupted"] = stats["interrupted"]
    print(json.dumps(m) if args.json else format_summary(m), flush=True)
    return 130 if stats["interrupted"] else 0
