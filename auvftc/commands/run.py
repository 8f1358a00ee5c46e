"""``auvftc run``: the companion service daemon.

``auvftc run --config FILE [--duration S] [--log-dir DIR] [--lockstep] [--connection URL]
[--model FILE ...] [--live [HOST:]PORT]`` parses the flags, loads the config, builds the
:class:`~auvftc.service.app.Service` (which checks every input before opening anything) and
runs it; what the service does is described in ``service/app.py``. Exit 0 after a graceful stop,
2 for a bad input, 1 for a start-up failure. At exit a summary line on stdout, or with ``--json``
one JSON object with ``Service.stats()``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

from auvftc import config as config_mod
from auvftc.missions.service import check, resolve  # check: what --check-config runs (cli.py)

__all__ = ["add_arguments", "check", "main"]

# the recorder's writer thread holds the GIL while encoding: hand it back quickly so the
# loop wakes on time (the default 5 ms switch interval shows up as lateness)
GIL_SWITCH_S = 0.0005


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds of tracking (sim seconds with --lockstep; default: until "
                        "signalled); a vehicle that sends no HEARTBEAT within S s (at least 2 s) ends the run")
    p.add_argument("--log-dir", metavar="DIR", help="override recorder.directory")
    p.add_argument("--lockstep", action="store_true",
                   help="tick on the vehicle's SYSTEM_TIME (SITL lockstep plant)")
    p.add_argument("--connection", metavar="URL", help="override link.connection")
    config_mod.add_model_argument(p)
    from auvftc.service.io import live  # the --live option; foxglove itself is imported only when used

    live.add_argument(p)


def main(args: argparse.Namespace) -> int:
    from auvftc.service.app import Service
    from auvftc.service.io.live import open_live

    cfg = resolve(args, args.duration)
    # --live: a recorder tap serving the same topics over the Foxglove WebSocket protocol
    live = open_live(getattr(args, "live", None))
    if live is not None:
        print(f"auvftc run: live view on {live.url} (Foxglove WebSocket)", file=sys.stderr, flush=True)
    service = Service(cfg, lockstep=args.lockstep, duration_s=args.duration,  # validates, opens nothing
                      taps=[live.publish] if live is not None else [])
    sys.setswitchinterval(GIL_SWITCH_S)
    try:
        stats = asyncio.run(service.run())
    finally:
        if live is not None:
            live.close()
    if live is not None:
        stats["live"] = live.stats()
    if args.json:
        print(json.dumps(stats), flush=True)
    else:
        print(f"auvftc run: stopped after {stats['ticks']} ticks, {stats['missed_deadlines']} missed deadlines, "
              f"{stats['failsafe_transitions']} failsafe transitions; log {stats['log']}", flush=True)
    return 0
