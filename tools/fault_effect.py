"""What each scheduled sensor fault (``sensors.faults``) does to the *true* vehicle, offline.

``python -m auvftc.tools.fault_effect --config config/scenarios/pose_faults.yaml [--settle 15] [--controller K]``

Runs ``auvftc simulate`` on the config without its ``sensors.faults`` and once with each fault
alone (same seeds), and prints one JSON row per fault: over the fault's window plus ``--settle``
seconds after it, the largest distance between the two true positions (``max_true_shift_m``:
how far the fault moved the vehicle) and the largest true heading difference
(``max_true_heading_deg``), both during the window and after it (``after_*``: the resume
transient). Deterministic: the sensor noise is drawn whatever the faults.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from auvftc import config as config_mod
from auvftc.missions import offline as simulate
from auvftc.schema import Config
from auvftc.service.core.autopilot import KINDS
from auvftc.service.core.frames import wrap


def effects(cfg: Config, settle_s: float = 15.0) -> list[dict]:
    """Per fault of ``cfg.sensors.faults``: its effect on the true pose (module docstring)."""
    clean = simulate.run(config_mod.replace(cfg, **{"sensors.faults": ()}))
    rows = []
    for f in cfg.sensors.faults:
        faulty = simulate.run(config_mod.replace(cfg, **{"sensors.faults": (f,)}))
        shift = np.hypot(*(faulty.eta_true[:, :2] - clean.eta_true[:, :2]).T)
        dpsi = np.degrees(np.abs(wrap(faulty.eta_true[:, 2] - clean.eta_true[:, 2])))
        end = f.start_s + f.duration_s
        during = (faulty.t >= f.start_s) & (faulty.t < end)
        after = (faulty.t >= end) & (faulty.t < end + settle_s)
        rows.append({
            "kind": f.kind, "stream": f.stream, "start_s": f.start_s, "duration_s": f.duration_s,
            "max_true_shift_m": _max(shift, during), "max_true_heading_deg": _max(dpsi, during),
            "after_max_true_shift_m": _max(shift, after), "after_max_true_heading_deg": _max(dpsi, after),
        })
    return rows


def _max(v: np.ndarray, sel: np.ndarray) -> float | None:
    return round(float(v[sel].max()), 3) if sel.any() else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m auvftc.tools.fault_effect", description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="a config with sensors.faults (a file or a preset name)")
    p.add_argument("--settle", type=float, default=15.0, metavar="S", help="seconds after each fault scored")
    p.add_argument("--controller", choices=KINDS, help="override controller.kind")
    args = p.parse_args(argv)
    try:
        cfg = config_mod.load(config_mod.resolve_path(args.config))
        if args.controller:
            cfg = config_mod.replace(cfg, **{"controller.kind": args.controller})
    except config_mod.ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    if not cfg.sensors.faults:
        print(f"{args.config}: no sensors.faults to measure", file=sys.stderr)
        return 2
    for row in effects(cfg, args.settle):
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
