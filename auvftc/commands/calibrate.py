"""`auvftc calibrate`: fly the system-identification manoeuvres on a live vehicle, then identify it.

``auvftc calibrate --config F --out model.yaml [--dry-run] [--json] [--lockstep] [--connection URL]
[--log-dir DIR] [--mass KG] [--coriolis]``

The plan comes from the ``calibrate`` section (``service/calibration/plan.py``), the limits that
end a segment or the plan early are the manoeuvre pilot's (``service/calibration/manoeuvres.py``),
the flight and the identification are ``auvftc.missions.calibrate``'s. ``--dry-run`` sends
nothing: it prints the plan and the excursion simulated offline (``auvftc.missions.dry_run``).

Exit status: 0 plan completed and model written; 1 the plan stopped early or there was not enough
data (the log is kept and, where enough, identified); 2 bad input (nothing sent).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
from pathlib import Path

from auvftc.errors import CommandError
from auvftc.missions.service import resolve


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="FILE", help="where to write the identified model (YAML; merge it with "
                                                  "--model FILE into run/simulate)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan and its simulated excursion on the config's model; send nothing")
    p.add_argument("--lockstep", action="store_true", help="tick on the vehicle's SYSTEM_TIME (SITL lockstep plant)")
    p.add_argument("--connection", metavar="URL", help="override link.connection")
    p.add_argument("--log-dir", metavar="DIR", help="override recorder.directory")
    p.add_argument("--mass", type=float, metavar="KG", help="override calibrate.mass_kg (m11, fixes the force scale)")
    p.add_argument("--coriolis", action="store_true",
                   help="identify with the Coriolis term C(nu) nu of eq. (1), as auvftc identify --coriolis")


def check_out(out: str | None) -> Path:
    if not out:
        raise CommandError("--out FILE is required (where the identified model goes), or use --dry-run")
    p = Path(out)
    if p.is_dir():
        raise CommandError(f"--out {out}: is a directory")
    if not p.parent.is_dir():
        raise CommandError(f"--out {out}: directory {p.parent} does not exist")
    return p


def main(args: argparse.Namespace) -> int:
    from auvftc.service.calibration.plan import build_plan, plan_length_s

    cfg = resolve(args)
    if args.mass is not None and not (math.isfinite(args.mass) and args.mass > 0):
        raise CommandError(f"--mass: expected a number > 0, got {args.mass:g}")
    plan = build_plan(cfg.calibrate, cfg.dof)
    if args.dry_run:
        from auvftc.missions.dry_run import dry_run, format_dry_run

        d = dry_run(cfg, plan)
        print(json.dumps(d) if args.json else format_dry_run(d), flush=True)
        return 0
    from auvftc.missions.calibrate import fly, json_default, report

    out = check_out(args.out)
    lc = cfg.link
    print(f"auvftc calibrate: {len(plan)} segments, {plan_length_s(plan):g} s of manoeuvres, radius "
          f"{cfg.calibrate.radius_m:g} m; " + ("the service arms and selects MANUAL" if lc.arm_on_start
                                              and lc.set_manual_on_start else
                                              "waiting for the operator to arm in MANUAL")
          + "; Ctrl-C (SIGINT) or SIGUSR1 stops", file=sys.stderr, flush=True)
    stats, pilot = asyncio.run(fly(cfg, plan, args.lockstep))
    summary, lines, ok = report(cfg, plan, stats, pilot, args.mass, out, args.coriolis)
    if args.json:
        print(json.dumps(summary, default=json_default), flush=True)
    else:
        print("\n".join(lines), flush=True)
    return 0 if ok else 1
