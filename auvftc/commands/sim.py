"""``auvftc sim``: the SITL plant as a MAVLink 2 / UDP endpoint that behaves like ArduSub.

``auvftc sim [--mode realtime|lockstep] [--port N] [--duration S]`` binds ``sim.bind:sim.port``
and runs a :class:`~auvftc.sim_bridge.bridge.SimBridge` until SIGINT/SIGTERM (exit 0) or
``--duration`` seconds of wall time.

The plant runs as plain Python (``auvftc.jit.plain_by_default``; ``AUVFTC_NO_JIT=0`` compiles
it): in lockstep the pace is the processes' wake-ups, not the plant's arithmetic, and numba
would cost start-up and memory for nothing (measured in docs/performance.md).

Output: one line on stderr saying where it listens (``auvftc.contract.listening_line``;
``auvftc.procs.Plant`` reads it from a child process), and at exit a summary line on stdout, or with
``--json`` one JSON object with :meth:`SimBridge.stats` and ``accelerator`` (``auvftc.jit.status()``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from auvftc import jit
from auvftc.config import load_config, replace
from auvftc.contract import listening_line
from auvftc.errors import CommandError
from auvftc.schema import Config

if TYPE_CHECKING:  # (imported in serve: the plant's modules decide compiled or plain when imported)
    from auvftc.sim_bridge.bridge import SimBridge


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", choices=("realtime", "lockstep"), default=None,
                        help="clock mode (default: sim.mode)")
    parser.add_argument("--port", type=int, default=None, metavar="N",
                        help="UDP port to bind (default: sim.port; 0 = any free port)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds of wall time (default: until SIGINT/SIGTERM)")
    parser.add_argument("--speed", type=float, default=None, metavar="F",
                        help="lockstep: pace the plant to F sim seconds per wall second (1 = real time; "
                             "default: as fast as the controller answers)")


async def serve(cfg: Config, duration: float | None = None,
                on_listening: Callable[[SimBridge], None] | None = None, speed: float | None = None) -> dict[str, Any]:
    """Run a sim until SIGINT/SIGTERM or ``duration`` [s wall]; returns its stats."""
    from auvftc.sim_bridge.bridge import SimBridge

    sim = SimBridge(cfg, speed=speed)
    await sim.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        if on_listening is not None:
            on_listening(sim)
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stop.wait(), duration)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await sim.stop()
    return sim.stats()


def main(args: argparse.Namespace) -> int:
    jit.plain_by_default()  # before the plant's modules are imported (serve)
    cfg = load_config(args)
    if args.port is not None and not 0 <= args.port <= 65535:
        raise CommandError(f"--port: expected 0..65535, got {args.port}")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration: expected > 0, got {args.duration}")
    if args.speed is not None and not args.speed > 0:
        raise CommandError(f"--speed: expected > 0, got {args.speed}")
    changes: dict[str, Any] = {}
    if args.mode is not None:
        changes["sim.mode"] = args.mode
    if args.port is not None:
        changes["sim.port"] = args.port
    cfg = replace(cfg, **changes)
    if args.speed is not None and cfg.sim.mode != "lockstep":
        raise CommandError("--speed paces a lockstep plant: it needs --mode lockstep (sim.mode)")

    def listening(sim: SimBridge) -> None:
        host, port = sim.address
        sc = sim.cfg.sim
        print(listening_line(host, port, sc.mode, sc.system_id, sc.gcs_sysid), file=sys.stderr, flush=True)

    stats = asyncio.run(serve(cfg, args.duration, listening, args.speed))
    stats["accelerator"] = jit.status()
    if args.json:
        print(json.dumps(stats))
    else:
        mc = stats["manual_control"]
        print(f"auvftc sim: stopped at t = {stats['sim_time_s']:.3f} s; "
              + ", ".join(f"{k} {v}" for k, v in mc.items()))
    return 0
