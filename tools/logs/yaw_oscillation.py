"""Steady-window tracking and yaw-rate oscillation of a control run, from its MCAP log.

``auvftc log yaw LOG.mcap [--steady-from S] [--json]``

Works on the logs of ``auvftc simulate --out`` and of ``auvftc sitl`` / ``auvftc run`` against the
SITL plant (both record ``/reference``, ``/observer``, ``/tau``, ``/truth``; the service also
``/setpoint``). Over the steady window (t - t0 >= S, default the logged
``simulation.steady_from_s``) it prints:

- ``position_rmse_m``: sqrt(mean((x - x_d)^2 + (y - y_d)^2)) = sqrt(rmse_x^2 + rmse_y^2), the RMS
  of the horizontal distance to the reference, and ``heading_rmse_deg``, both of the true pose
  (``/truth``) when the log has it, and ``measured`` the same of the pose the controller saw
  (``/tracking_error``: includes the sensor noise), and ``max_position_error_m`` (true);
- ``yaw_rate``: r - r_d with r the true yaw rate (``/truth``; ``observer``: the observer's r_hat)
  and r_d = d(psi_d)/dt (``/reference``): RMS, peak-to-peak, and the frequency of the largest
  spectral peak [Hz] (a limit cycle shows as a large peak-to-peak at one frequency);
- ``saturation_fraction``: ticks whose produced wrench missed the request (``/tau`` saturated),
  and ``stick_at_limit_fraction``: ticks with a MANUAL_CONTROL axis at +-1000 (``/setpoint``).
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from auvftc.service.core.frames import wrap
from auvftc.tools.logs.logread import scan, series
from auvftc.tools.logs.runseries import TRUTH_MATCH_S, aligned, nearest, ticks
from auvftc.tools.metrics import rms

TOPICS = {"/tracking_error", "/reference", "/observer", "/truth", "/tau", "/setpoint"}


def _oscillation(d: np.ndarray, dt: float) -> dict[str, float | None]:
    """RMS, peak-to-peak and dominant frequency of a (roughly uniformly sampled) signal."""
    d = d[np.isfinite(d)]
    if len(d) < 4:
        return {"rms": None, "peak_to_peak": None, "dominant_hz": None}
    spec = np.abs(np.fft.rfft(d - d.mean()))
    freqs = np.fft.rfftfreq(len(d), dt)
    k = int(np.argmax(spec[1:]) + 1)
    return {"rms": rms(d), "peak_to_peak": float(d.max() - d.min()), "dominant_hz": float(freqs[k])}


def analyse(path: str, steady_from_s: float | None = None) -> dict[str, Any]:
    """The module docstring's figures for one log."""
    sc = scan(path, TOPICS)
    if steady_from_s is None:
        steady_from_s = float((sc.config() or {}).get("simulation", {}).get("steady_from_s", 20.0))
    te = ticks(sc)
    tick = te["log_time_ns"]
    t = (tick - tick[0]) / 1e9
    steady = t >= steady_from_s
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    ref = series(sc, "/reference")
    eta_d = aligned(ref, "eta_d.", ("x", "y", "psi"), tick)
    r_d = aligned(ref, "eta_d_dot.", ("x", "y", "psi"), tick)[:, 2]
    e_meas = np.column_stack([te["x"], te["y"], wrap(te["psi"])])[steady]
    out: dict[str, Any] = {
        "log": str(path), "steady_from_s": steady_from_s, "ticks_steady": int(steady.sum()),
        "measured": {"position_rmse_m": rms(np.hypot(e_meas[:, 0], e_meas[:, 1])),
                     "heading_rmse_deg": _deg(rms(e_meas[:, 2]))},
    }
    truth = series(sc, "/truth")
    if len(truth["log_time_ns"]):
        idx = nearest(truth["log_time_ns"], tick, TRUTH_MATCH_S * 1e9)
        ok = idx >= 0
        true = np.column_stack([truth[k] for k in ("x", "y", "psi", "r")])[np.maximum(idx, 0)]
        true[~ok] = np.nan
        e = true[:, :3] - eta_d
        e[:, 2] = wrap(e[:, 2])
        e = e[steady]
        dist = np.hypot(e[:, 0], e[:, 1])
        out["position_rmse_m"] = rms(dist)
        out["max_position_error_m"] = float(np.nanmax(dist)) if np.isfinite(dist).any() else None
        out["rmse_m"] = {"x": rms(e[:, 0]), "y": rms(e[:, 1])}
        out["heading_rmse_deg"] = _deg(rms(e[:, 2]))
        out["yaw_rate"] = _oscillation((true[:, 3] - r_d)[steady], dt)
    obs = series(sc, "/observer")
    if len(obs["log_time_ns"]):
        r_hat = aligned(obs, "nu_hat.", ("u", "v", "r"), tick)[:, 2]
        out["yaw_rate_observer"] = _oscillation((r_hat - r_d)[steady], dt)
    tau = series(sc, "/tau")
    if len(tau["log_time_ns"]):
        sat = tau["saturated"][nearest(tau["log_time_ns"], tick)].astype(bool)
        out["saturation_fraction"] = float(np.mean(sat))
        out["saturation_fraction_steady"] = float(np.mean(sat[steady]))
    sp = series(sc, "/setpoint")
    if len(sp["log_time_ns"]):
        sticks = np.column_stack([sp[k] for k in ("x", "y", "r")])
        at_limit = np.any(np.abs(sticks) >= 1000, axis=1)
        out["stick_at_limit_fraction"] = float(np.mean(at_limit))
    return out


def _deg(v: float | None) -> float | None:
    return None if v is None else math.degrees(v)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``auvftc log yaw``'s flags (the log is the action's FILE)."""
    p.add_argument("--steady-from", type=float, metavar="S",
                   help="start of the steady window [s] (default: the logged simulation.steady_from_s, else 20)")


def main(args: argparse.Namespace) -> int:
    """``auvftc log yaw FILE``: :func:`analyse`, as JSON (``--json``) or as text."""
    res = analyse(args.file, args.steady_from)
    print(json.dumps(res) if args.json else text(res))
    return 0


def text(res: dict[str, Any]) -> str:
    y = res.get("yaw_rate") or {}
    lines = [f"{res['log']}: steady from {res['steady_from_s']:g} s, {res['ticks_steady']} ticks"]
    if "position_rmse_m" in res:
        lines.append(f"  true      position RMSE {res['position_rmse_m']:.4f} m, heading RMSE "
                     f"{res['heading_rmse_deg']:.3f} deg")
        lines.append(f"  r - r_d   RMS {y['rms']:.4g} rad/s, peak-to-peak {y['peak_to_peak']:.4g} rad/s, "
                     f"dominant {y['dominant_hz']:.3g} Hz")
    m = res["measured"]
    lines.append(f"  measured  position RMSE {m['position_rmse_m']:.4f} m, heading RMSE "
                 f"{m['heading_rmse_deg']:.3f} deg")
    if "saturation_fraction" in res:
        lines.append(f"  saturated {res['saturation_fraction']:.4f} of ticks "
                     f"({res['saturation_fraction_steady']:.4f} steady)")
    if "stick_at_limit_fraction" in res:
        lines.append(f"  a stick at +-1000 on {res['stick_at_limit_fraction']:.4f} of ticks")
    return "\n".join(lines)
