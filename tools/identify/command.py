"""``auvftc identify LOG.mcap [LOG2 ...] --out model.yaml [--mass KG] [--coriolis]``."""

from __future__ import annotations

import argparse
import json
import math
import sys

from auvftc.errors import CommandError
from auvftc.tools.identify.estimate import identify_logs
from auvftc.tools.identify.model_file import header_lines, write_model


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG.mcap", help="logs of identification runs (several: one fit)")
    p.add_argument("--out", required=True, metavar="FILE", help="model file to write (a --model overlay)")
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="known surge inertia m11 [kg] fixing the force scale (default: calibrate.mass_kg, else "
                        "the thruster map's max_thrust_n is taken as known)")
    p.add_argument("--coriolis", action="store_true",
                   help="fit with the Coriolis term of eq. (1) (off: ArduSub has none)")


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    if args.mass is not None and not (math.isfinite(args.mass) and args.mass > 0):
        raise CommandError(f"--mass: expected a positive mass [kg], got {args.mass:g}")
    result = identify_logs(list(args.logs), cfg, mass_kg=args.mass, coriolis=args.coriolis)
    write_model(result, args.out)
    for w in result["warnings"]:
        print(f"auvftc identify: warning: {w['name']}: {w['message']}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        for line in header_lines(result):
            if not line.startswith("warning:"):
                print(line)
        print(f"model file: {result['out']}")
    return 0
