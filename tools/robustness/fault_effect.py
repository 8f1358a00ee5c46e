"""What each scheduled sensor fault (``sensors.faults``) does to the *true* vehicle, offline.

``auvftc fault-effect [--config config/scenarios/pose_faults.yaml] [--settle 15] [--controller K] [--json]``

Runs ``auvftc simulate`` on the config without its ``sensors.faults`` and once with each fault
alone (same seeds), and gives one row per fault (``--json``: ``{"config", "settle_s",
"faults": [rows]}``): over the fault's window plus ``--settle`` seconds after it, the largest
distance between the two true positions (``max_true_shift_m``: how far the fault moved the
vehicle) and the largest true heading difference
(``max_true_heading_deg``), both during the window and after it (``after_*``: the resume
transient). Deterministic: the sensor noise is drawn whatever the faults.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from auvftc import config as config_mod
from auvftc.errors import CommandError
from auvftc.missions import offline as simulate
from auvftc.schema import Config
from auvftc.service.core.frames import wrap
from auvftc.service.core.tracking import KINDS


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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--settle", type=float, default=15.0, metavar="S", help="seconds after each fault scored")
    p.add_argument("--controller", choices=KINDS, help="override controller.kind")


def main(args: argparse.Namespace) -> int:
    cfg = config_mod.load_config(args)
    if args.controller:
        cfg = config_mod.replace(cfg, **{"controller.kind": args.controller})
    if not cfg.sensors.faults:
        raise CommandError(f"{cfg.source}: no sensors.faults to measure")
    rows = effects(cfg, args.settle)
    if args.json:
        print(json.dumps({"config": cfg.source, "settle_s": args.settle, "faults": rows}))
        return 0
    for r in rows:
        print(f"{r['kind']} ({r['stream']}) at {r['start_s']:g} s for {r['duration_s']:g} s: true shift "
              f"{_fmt(r['max_true_shift_m'])} m, heading {_fmt(r['max_true_heading_deg'])} deg; in the "
              f"{args.settle:g} s after: {_fmt(r['after_max_true_shift_m'])} m, "
              f"{_fmt(r['after_max_true_heading_deg'])} deg")
    return 0


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:g}"
