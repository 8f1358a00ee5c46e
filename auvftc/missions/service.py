"""The companion service's flags as ``auvftc run`` and ``auvftc calibrate`` apply them."""

from __future__ import annotations

import argparse
from typing import Any

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.schema import Config


def resolve(args: argparse.Namespace, duration: float | None = None) -> Config:
    """The config with ``--log-dir`` / ``--connection`` applied (``args``: also ``--config``,
    ``--model``, ``--lockstep``), ``duration`` (``auvftc run --duration``) and the lockstep step
    checked."""
    cfg = config_mod.load_config(args)
    if duration is not None and not duration > 0:
        raise CommandError(f"--duration must be > 0, got {duration:g}")
    changes: dict[str, Any] = {}
    if args.log_dir:
        changes["recorder.directory"] = args.log_dir
    if args.connection:
        changes["link.connection"] = args.connection
    cfg = config_mod.replace(cfg, **changes) if changes else cfg
    if args.lockstep and abs(cfg.sim.lockstep_step_s * cfg.controller.rate_hz - 1.0) > 1e-9:
        raise config_mod.ConfigError([f"{config_mod.locate(cfg, 'sim.lockstep_step_s')}: sim.lockstep_step_s: "
                                      f"--lockstep needs 1 / controller.rate_hz ({1 / cfg.controller.rate_hz:g} s), "
                                      f"got {cfg.sim.lockstep_step_s:g} s"])
    return cfg


def check(args: argparse.Namespace) -> Config:
    """``auvftc run --check-config``: the config as ``run`` would run it, and everything ``run``
    would refuse before it connects (its inputs: ``service/inputs.py``; ``--live``)."""
    from auvftc.service.inputs import check_inputs
    from auvftc.service.io import live

    cfg = resolve(args, getattr(args, "duration", None))
    check_inputs(cfg)
    live.check(getattr(args, "live", None))
    return cfg
