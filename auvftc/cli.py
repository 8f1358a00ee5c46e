"""The single entry point ``auvftc`` (SPEC §6). Subcommand modules are imported on use.

Each subcommand module provides ``add_arguments(parser)`` and ``main(args) -> int``.
Common options added here: ``--config FILE`` (default in ``config/``), ``--json``,
``--check-config``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from auvftc import __version__
from auvftc.errors import CommandError

# name: (module, default config file, help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "simulate": ("auvftc.commands.simulate", "paper_example.yaml",
                 "offline closed loop: plant + observer + controller, no network"),
    "sim": ("auvftc.sim_bridge.bridge", "sim.yaml", "the SITL plant as a MAVLink/UDP endpoint"),
    "run": ("auvftc.service.app", "default.yaml", "the companion service daemon"),
    "sitl": ("auvftc.commands.sitl", "sitl_paper.yaml",
             "a whole SITL mission: sim + run as processes over UDP on 127.0.0.1"),
    "log": ("auvftc.tools.logtool", "default.yaml", "offline inspection of MCAP logs"),
    "bench": ("auvftc.tools.bench", "vehicle_realistic.yaml", "performance figures"),
    "paper": ("auvftc.tools.paper_report", "paper_table3.yaml",
              "regenerate docs/paper_reproduction.md (Figures 2-8, Table 3) from offline runs"),
    "identify": ("auvftc.tools.identify", "bluerov2.yaml",
                 "system identification from logged runs: inertia, damping, thrust curve -> a model file"),
    "calibrate": ("auvftc.commands.calibrate", "bluerov2.yaml",
                  "fly the identification manoeuvres on a live vehicle, then identify its model"),
    "campaign": ("auvftc.tools.campaign", "vehicle_realistic.yaml",
                 "Monte Carlo campaigns over scenarios, controllers and seeds on Dask"),
    "tune": ("auvftc.tools.tune", "vehicle_realistic.yaml", "gain tuning with Optuna over a scenario suite"),
    "faults": ("auvftc.tools.faults", "vehicle_realistic.yaml",
               "test a config against the fault matrix (plant + service over UDP)"),
    "presets": ("auvftc.commands.presets", "default.yaml", "list the shipped configuration presets"),
}


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="auvftc", description="AUV finite-time tracking control")
    parser.add_argument("--version", action="version", version=f"auvftc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, default_cfg, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--config", metavar="FILE", default=None,
                       help=f"YAML configuration (default: config/{default_cfg})")
        p.add_argument("--json", action="store_true", help="print the result as one JSON object")
        p.add_argument("--check-config", action="store_true",
                       help="validate the configuration, print it resolved, and exit")
        p.set_defaults(_module=module, _default_cfg=default_cfg)
        if argv and argv[0] == name:
            importlib.import_module(module).add_arguments(p)
    return parser


def load_config(args: argparse.Namespace):
    """:func:`auvftc.config.load_config` (kept here for callers of the old name; imported on use)."""
    from auvftc import config

    return config.load_config(args)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    from auvftc.config import ConfigError, to_dict

    try:
        if args.check_config:
            cfg = load_config(args)
            if args.json:
                print(json.dumps(to_dict(cfg)))
            else:
                print(f"{cfg.source}: OK")
            return 0
        module = importlib.import_module(args._module)
        return int(module.main(args) or 0)
    except ConfigError as exc:
        n = len(exc.problems)
        print(f"auvftc {args.command}: invalid configuration ({n} problem{'s' * (n != 1)}):",
              file=sys.stderr)
        for line in exc.problems:
            print(f"  {line}", file=sys.stderr)
        return 2
    except CommandError as exc:
        print(f"auvftc {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
