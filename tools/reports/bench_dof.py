"""``auvftc bench``'s ``control_step_dof``: the paper controller's step (``compute`` + ``advance``) in
4-DOF next to the same controller in 3-DOF, on the BlueROV2 preset (config/bluerov2.yaml, dof 4;
its dof-3 twin is the same file with ``dof: 3``, which ignores the heave keys), each on the poses
of its own closed loop. The two are timed in alternating rounds (``ROUNDS``) so that a change in
the machine's load hits both; the figure is the ratio of the medians of the rounds' p50s.
Issue 27's target: the 4-DOF step costs at most 1.5x the 3-DOF one."""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from auvftc import config as config_mod
from auvftc.schema import Config

ROUNDS = 5
TARGET_RATIO = 1.5


def _poses(cfg: Config, n: int) -> list[np.ndarray]:
    """The measured poses of a closed loop with the plant (4-DOF: [x, y, psi, z])."""
    from auvftc.service.core.tracking import TrackingPilot
    from auvftc.sim_bridge.vehicle import SimulatedVehicle

    pilot, veh = TrackingPilot(cfg), SimulatedVehicle(cfg)
    poses = []
    for k in range(n):
        x = veh.x
        eta = x[:3].copy() if cfg.dof == 3 else np.array([x[0], x[1], x[2], x[6]])
        poses.append(eta)
        veh.step(pilot.dt, pilot.tick(k * pilot.dt, eta).tau)
    return poses


def bench_dof(n: int) -> dict[str, Any]:
    """{"3": p50/p99 of the 3-DOF step, "4": the 4-DOF one, "ratio": 4-DOF p50 / 3-DOF p50, ...}."""
    from auvftc.tools.reports.bench import bench_control_step

    four = config_mod.load(str(config_mod.preset_dir() / "bluerov2.yaml"))
    cfgs = {"3": config_mod.replace(four, dof=3), "4": four}
    poses = {k: _poses(c, n) for k, c in cfgs.items()}
    rounds: dict[str, list[dict[str, Any]]] = {"3": [], "4": []}
    for _ in range(ROUNDS):
        for k, c in cfgs.items():
            rounds[k].append(bench_control_step(c, "paper", poses[k]))
    out: dict[str, Any] = {"config": four.source, "rounds": ROUNDS}
    for k, rs in rounds.items():
        out[k] = {q: statistics.median(r[q] for r in rs) for q in ("p50", "p99")}
    out["ratio"] = out["4"]["p50"] / out["3"]["p50"]
    out["target_ratio"] = TARGET_RATIO
    return out


def fmt_line(d: dict[str, Any]) -> str:
    """The ``auvftc bench`` text line."""
    return (f"  control step 3 / 4-DOF {d['3']['p50']:.1f} / {d['4']['p50']:.1f} us p50 (bluerov2): "
            f"{d['ratio']:.2f}x")


def report_cells(d: dict[str, Any]) -> tuple[str, str, str, bool]:
    """The Markdown row's cells: name, measured, target, met."""
    return ("control step, 4-DOF against 3-DOF (bluerov2, paper) p50",
            f"{d['4']['p50']:.1f} / {d['3']['p50']:.1f} µs = {d['ratio']:.2f}×", f"≤ {TARGET_RATIO}×",
            d["ratio"] <= TARGET_RATIO)
