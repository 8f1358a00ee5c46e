"""`auvftc simulate`: the offline closed loop (``auvftc.missions.offline``), its metrics printed.

``auvftc simulate [--config F] [--controller K] [--duration S] [--rate HZ] [--out FILE.mcap]
[--model FILE ...] [--json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.schema import Config


def add_arguments(p: argparse.ArgumentParser) -> None:
    from auvftc.service.core.tracking import KINDS

    p.add_argument("--controller", choices=KINDS, help="override controller.kind")
    p.add_argument("--duration", type=float, metavar="S", help="override simulation.duration_s")
    p.add_argument("--rate", type=float, metavar="HZ", help="override controller.rate_hz")
    p.add_argument("--out", metavar="FILE.mcap", help="record the run to this MCAP file")
    p.add_argument("--model", action="append", metavar="FILE",
                   help="merge a model file (the output of auvftc identify / calibrate) over the config: its "
                        "model and actuation sections win; repeatable")


def resolve(args: argparse.Namespace) -> Config:
    """The config with --controller, --duration and --rate applied."""
    cfg = config_mod.load_config(args)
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
    from auvftc.missions.offline import format_metrics, run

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
        print(format_metrics(m))
        if args.out:
            print(f"log: {args.out}")
    return 0
