"""The model file ``auvftc identify`` writes: ``model`` and ``actuation`` sections (a ``--model``
overlay) under a comment header with the estimates, their uncertainties and the fit quality."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from auvftc.errors import CommandError


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def header_lines(result: dict[str, Any]) -> list[str]:
    """The comment header of a model file: estimates, uncertainties, fit quality, anchor, logs, date."""
    p, u, src, units = result["parameters"], result["uncertainty"], result["source"], result["units"]
    lines = [f"auvftc identify, {result['date']}",
             "logs: " + ", ".join(result["logs"]),
             f"anchor: {result['anchor']['text']}",
             f"thruster map form (gain, mixer, curve kind) from {result['thrusters_from']}",
             "velocities from " + "; ".join(result["velocity_from"]),
             "model: eq. (1), diagonal M, " + ("with" if result["coriolis"] else "without") + " Coriolis",
             "parameter      estimate +- standard uncertainty   (source)"]
    for k, v in p.items():
        if v is None:
            continue
        unit = units.get(k, "")
        s = src.get(k, "")
        tail = {"anchor": "(anchor: known)", "config": "(not identified: config value kept)"}.get(s, f"({s})")
        pm = "" if u.get(k) is None or s in ("anchor", "config") else f" +- {_fmt(u.get(k))}"
        lines.append(f"  {k:<12} {_fmt(v)}{pm} {unit}  {tail}".rstrip())
    lines.append("fit quality (free-run simulation of the logged sticks):")
    for name in result["r2"]:
        lines.append(f"  {name:<6} R2 {_fmt(result['r2'][name])}, residual RMS {_fmt(result['residual_rms'][name])}"
                     f" {result['residual_units'][name]}, windows {result['windows'][name]}")
    for n in result["notes"]:
        lines.append(f"note: {n}")
    for w in result["warnings"]:
        lines.append(f"warning: {w['name']}: {w['message']}")
    return lines


def write_model(result: dict[str, Any], out: str | Path) -> None:
    """Write the model file (``model`` + ``actuation`` sections, loadable as a ``--model`` overlay)
    with a comment header; sets ``result["out"]``."""
    path = Path(out)
    body = (yaml.safe_dump({"model": result["model"]}, sort_keys=False, default_flow_style=False)
            + yaml.safe_dump({"actuation": result["actuation"]}, sort_keys=False, default_flow_style=None))
    text = "".join(f"# {line}\n" for line in header_lines(result)) + body
    try:
        if path.parent and not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CommandError(f"cannot write {path}: {exc.strerror or exc}") from None
    result["out"] = str(path)
