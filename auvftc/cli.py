"""The single entry point ``auvftc``. Subcommand modules are imported on use.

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
    "sim": ("auvftc.commands.sim", "sim.yaml", "the SITL plant as a MAVLink/UDP endpoint"),
    "run": ("auvftc.commands.run", "default.yaml", "the companion service daemon"),
    "sitl": ("auvftc.commands.sitl", "sitl_paper.yaml",
             "a whole SITL mission: sim + run as processes over UDP on 127.0.0.1"),
    "log": ("auvftc.tools.logs.logtool", "default.yaml", "offline inspection of MCAP logs"),
    "bench": ("auvftc.tools.reports.bench", "vehicle_realistic.yaml", "performance figures"),
    "paper": ("auvftc.tools.reports.paper_report", "paper_table3.yaml",
              "regenerate docs/paper_reproduction.md (Figures 2-8, Table 3) from offline runs"),
    "identify": ("auvftc.tools.identify.command", "bluerov2.yaml",
                 "system identification from logged runs: inertia, damping, thrust curve -> a model file"),
    "calibrate": ("auvftc.commands.calibrate", "bluerov2.yaml",
                  "fly the identification manoeuvres on a live vehicle, then identify its model"),
    "campaign": ("auvftc.tools.campaign.command", "vehicle_realistic.yaml",
                 "Monte Carlo campaigns over scenarios, controllers and seeds on Dask"),
    "tune": ("auvftc.tools.campaign.tune", "vehicle_realistic.yaml", "gain tuning with Optuna over a scenario suite"),
    "faults": ("auvftc.tools.robustness.faults", "vehicle_realistic.yaml",
               "test a config against the fault matrix (plant + service over UDP)"),
    "chaos": ("auvftc.tools.robustness.chaos", "vehicle_realistic.yaml",
              "a seeded lockstep soak with a random sensor or link fault every minute (docs/chaos.md)"),
    "fault-effect": ("auvftc.tools.robustness.fault_effect", "scenarios/pose_faults.yaml",
                     "what each scheduled sensor fault does to the true vehicle, offline (with and without it)"),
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


def _check_config(args: argparse.Namespace) -> int:
    """``--check-config``: the resolved config on stdout (YAML, or JSON with ``--json``),
    ``FILE: OK`` on stderr. A command module's ``check(args) -> Config`` (if it has one) replaces
    the plain load: its flags applied and everything it would refuse before it starts checked."""
    from auvftc.config import to_dict

    module = importlib.import_module(args._module)  # a command may check more than the file (run: its inputs)
    cfg = module.check(args) if hasattr(module, "check") else load_config(args)
    d = to_dict(cfg)
    if args.json:
        print(json.dumps(d), flush=True)
    else:
        import yaml

        d.pop("source", None)
        sys.stdout.write(f"# resolved configuration of {cfg.source}\n")
        sys.stdout.write(yaml.safe_dump(d, sort_keys=False, default_flow_style=False))
        sys.stdout.flush()
        print(f"{cfg.source}: OK", file=sys.stderr)
    return 0


def _fail(args: argparse.Namespace, text: str, details: list[str], code: int) -> int:
    """An error: human text on stderr; with ``--json`` also ``{"error", "exit"}`` on stdout."""
    print(f"auvftc {args.command}: {text}", file=sys.stderr)
    for line in details:
        print(f"  {line}", file=sys.stderr)
    if getattr(args, "json", False):
        error = f"{text.rstrip(':')}: {'; '.join(details)}" if details else text
        obj: dict[str, object] = {"error": error, "exit": code}
        if details:
            obj["problems"] = details
        try:
            print(json.dumps(obj), flush=True)
        except BrokenPipeError:
            _quiet_broken_pipe()  # nobody reads stdout; the error code still says what happened
    return code


def _quiet_broken_pipe() -> int:
    """The reader of stdout went away (``| head``): stop quietly, as a shell tool would.

    stdout is pointed at /dev/null so the interpreter's final flush cannot complain either.
    """
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return BROKEN_PIPE_EXIT


BROKEN_PIPE_EXIT = 141  # 128 + SIGPIPE: what a shell reports for a tool stopped by a closed pipe


def _innermost(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The deepest subcommand parser ``args`` went through (``auvftc log summary``: summary's)."""
    while True:
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        name = None if sub is None else getattr(args, sub.dest, None)
        if name is None or name not in sub.choices:
            return parser
        parser = sub.choices[name]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # the usage of the (sub)command that was given them, not the top level's
        _innermost(parser, args).error(f"unrecognized arguments: {' '.join(unknown)}")
    from auvftc.config import ConfigError

    try:
        try:
            if args.check_config:
                code = _check_config(args)
            else:
                code = int(importlib.import_module(args._module).main(args) or 0)
        except ConfigError as exc:
            n = len(exc.problems)
            code = _fail(args, f"invalid configuration ({n} problem{'s' * (n != 1)}):", list(exc.problems), 2)
        except CommandError as exc:
            code = _fail(args, str(exc), [], exc.exit_code)
        except KeyboardInterrupt:
            code = 130
        sys.stdout.flush()  # here, not at interpreter exit, so a closed pipe is caught below
    except BrokenPipeError:
        return _quiet_broken_pipe()
    return code


if __name__ == "__main__":
    sys.exit(main())
