"""A campaign's results: the derived per-run figures, one CSV row per run (meta, drawn
parameters, results, every metric), and the CSV under ``--out`` read back for resume and
appended as runs finish."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvftc.tools.campaign.draws import RunSpec

RESULTS_FILE = "runs.csv"
# derived per-run figures the report and the tuner use (name, unit label)
FIGURES = (
    ("pos_rmse", "steady position RMSE sqrt(rmse_x^2 + rmse_y^2) [m]"),
    ("heading_rmse", "steady heading RMSE [rad]"),
    ("chatter_x", "surge force chatter, RMS of per-tick change [N]"),
    ("chatter_y", "sway force chatter, RMS of per-tick change [N]"),
    ("chatter_n", "yaw moment chatter, RMS of per-tick change [N m]"),
    ("saturation", "saturated ticks [fraction]"),
)
META_COLUMNS = ("run_id", "scenario", "controller", "seed", "draw", "disturbance_seed", "sensors_seed", "gains")
RESULT_COLUMNS = ("error", "wall_s", "worker", "log", *(f for f, _ in FIGURES), "chatter_force")


def figures(m: dict[str, Any] | None) -> dict[str, float | None]:
    """The derived per-run figures of :data:`FIGURES` (and ``chatter_force``) from the metrics."""
    m = m or {}

    def g(sec: str, axis: str) -> float | None:
        v = (m.get(sec) or {}).get(axis)
        return float(v) if v is not None else None

    rx, ry = g("rmse_steady", "x"), g("rmse_steady", "y")
    cx, cy = g("tau_chatter", "x"), g("tau_chatter", "y")
    sat = m.get("saturation_fraction")
    return {"pos_rmse": math.hypot(rx, ry) if rx is not None and ry is not None else None,
            "heading_rmse": g("rmse_steady", "psi"),
            "chatter_x": cx, "chatter_y": cy, "chatter_n": g("tau_chatter", "n"),
            "saturation": float(sat) if sat is not None else None,
            "chatter_force": math.hypot(cx, cy) if cx is not None and cy is not None else None}


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested metrics -> ``{"rmse_steady.x": ...}``; lists are skipped (event lists)."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif not isinstance(d, list):
        out[prefix[:-1]] = d
    return out


def metric_columns() -> list[str]:
    """Every flattened metric simulate reports (from compute_metrics on a tiny run)."""
    from auvftc.tools.metrics import compute_metrics, transient_metrics

    t = np.arange(4) * 0.1
    z = np.zeros((4, 3))
    m = compute_metrics(t, z, z, z, z, 0.0, observer_from_s=0.0, saturated=np.zeros(4, bool))
    m["transient"] = transient_metrics(t, z)  # the campaign's own (execute_run)
    m.update(controller="", rate_hz=0.0, config="")
    skip = {"controller", "config"}
    return [k for k in flatten(m) if k.split(".")[0] not in skip]


def result_row(spec: RunSpec, result: dict[str, Any], mcols: Sequence[str]) -> dict[str, Any]:
    row = spec.meta()
    flat = flatten(result.get("metrics") or {})
    row.update({k: flat.get(k) for k in mcols})
    row.update(figures(result.get("metrics")))
    row.update(error=result.get("error", ""), wall_s=result.get("wall_s"), worker=result.get("worker", ""),
               log=result.get("log", ""))
    return row


def row_columns(specs: Sequence[RunSpec]) -> list[str]:
    """The CSV columns of these runs: meta, every drawn parameter, results, every metric."""
    params = []
    for s in specs:
        for k in s.params:
            if f"p.{k}" not in params:
                params.append(f"p.{k}")
    return [*META_COLUMNS, *params, *RESULT_COLUMNS, *metric_columns()]



class Results:
    """The CSV of rows under DIR: read back for resume, appended and flushed per row."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.path = path
        self.rows: list[dict[str, str]] = []
        cols = list(columns)
        if path.is_file():
            self._repair_tail()
            with open(path, newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                old = list(reader.fieldnames or [])
                self.rows = [r for r in reader if r.get("run_id") and None not in r.values()
                             and r.get("worker") is not None]
            if old != cols and old:
                cols = old + [c for c in cols if c not in old]
                self._rewrite(cols)
        self.columns = cols
        new = not path.is_file() or path.stat().st_size == 0
        self.f = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115 (closed in close())
        self.writer = csv.DictWriter(self.f, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        if new:
            self.writer.writeheader()
            self.f.flush()

    def _repair_tail(self) -> None:
        """Drop a half-written last line (a killed writer) so appending starts on a new line."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            self.path.write_bytes(data[: data.rfind(b"\n") + 1])

    def _rewrite(self, cols: list[str]) -> None:
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
            w.writeheader()
            w.writerows(self.rows)
        os.replace(tmp, self.path)

    def done_ids(self, retry_failed: bool = False) -> set[str]:
        return {r["run_id"] for r in self.rows if not (retry_failed and r.get("error"))}

    def append(self, row: dict[str, Any]) -> None:
        self.writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
        self.f.flush()
        self.rows.append({k: ("" if v is None else str(v)) for k, v in row.items()})

    def close(self) -> None:
        self.f.close()
