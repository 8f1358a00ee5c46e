"""The metrics of docs/control_law.md: :func:`compute_metrics` is their single implementation;
the offline simulator calls it on in-memory arrays, ``auvftc log summary`` / ``compare`` on
arrays read back from a log (:func:`summarize`). :func:`rms` and :func:`percentiles` are the
statistics every tool reports with (fault matrix, plots, bench, yaw oscillation)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from auvftc.service.core.frames import wrap
from auvftc.tools.logs.logread import LogError, Scan, series
from auvftc.tools.logs.runseries import BODY, NED, WRENCH, run_series

STEADY_FROM_S = 20.0
OBSERVER_FROM_S = 10.0


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def rms(values: Any, empty: float | None = None) -> float | None:
    """Root mean square of the finite values; ``empty`` when there are none."""
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a**2))) if len(a) else empty


def percentiles(values: Any, qs: tuple[float, ...] = (50, 99), peak: bool = False) -> dict[str, float | None]:
    """``{"p50": ..., "p99": ...}`` of the values (``qs``), with ``"max"`` when ``peak``; non-finite
    results are None."""
    a = np.asarray(values, dtype=float)
    out = {f"p{q:g}": _num(np.percentile(a, q)) for q in qs}
    if peak:
        out["max"] = _num(np.max(a))
    return out


def _axes(keys: tuple[str, ...], vals: np.ndarray) -> dict[str, float | None]:
    return {k: _num(v) for k, v in zip(keys, vals)}


def compute_metrics(t: np.ndarray, e: np.ndarray, tau: np.ndarray,
                    nu_hat: np.ndarray | None = None, nu_true: np.ndarray | None = None,
                    steady_from_s: float = STEADY_FROM_S, *,
                    observer_from_s: float = OBSERVER_FROM_S,
                    saturated: np.ndarray | None = None,
                    lateness_ms: np.ndarray | None = None, compute_us: np.ndarray | None = None,
                    missed: np.ndarray | None = None,
                    failsafe_events: list[dict[str, Any]] | None = None,
                    error_source: str | None = None) -> dict[str, Any]:
    """the metrics (docs/control_law.md) from per-tick arrays (one row per control tick).

    ``t`` [s] (N,), ``e`` = [x - xd, y - yd, wrap(psi - psid)] (N, 3), ``tau`` applied (N, 3);
    4-DOF: (N, 4) each, the depth error z - zd, the heave force and w last (every per-axis result
    gains ``z``, ``observer_rmse`` ``w``);
    ``nu_hat``/``nu_true`` (N, 3) estimated and true body velocity (rows with NaN skipped;
    None -> ``observer_rmse`` null), scored once the observer's start-up transient is over
    (``t - t[0] >= observer_from_s``, default 10 s). The steady window is
    ``t - t[0] >= steady_from_s``.
    ``tau_chatter``: RMS of the per-tick change of the applied ``tau`` over the steady window
    [N, N, N m] (null with fewer than two steady ticks).
    Keyword extras fill ``saturation_fraction``, ``loop`` and ``failsafe_events`` (null /
    empty when not given) and ``error_source`` (``"true"``: e is the vehicle's true error;
    ``"measured"``: the measured pose's; omitted when not given). Non-finite results are null.
    """
    t = np.asarray(t, dtype=float)
    n = 4 if np.ndim(e) == 2 and np.shape(e)[1] == 4 else 3
    ned, body, wrench = (NED, BODY, WRENCH) if n == 3 else ((*NED, "z"), (*BODY, "w"), (*WRENCH, "z"))
    e = np.array(e, dtype=float).reshape(-1, n)
    tau = np.asarray(tau, dtype=float).reshape(-1, n)
    if len(t) == 0 or len(e) != len(t) or len(tau) != len(t):
        raise ValueError(f"need equal, non-empty t, e, tau (got {len(t)}, {len(e)}, {len(tau)})")
    e[:, 2] = wrap(e[:, 2])
    steady = (t - t[0]) >= steady_from_s
    mse = np.mean(e**2, axis=0)
    es = e[steady]
    none = np.full(n, np.nan)
    mse_s = np.mean(es**2, axis=0) if len(es) else none
    out: dict[str, Any] = {
        "ticks": len(t),
        "duration_s": float(t[-1] - t[0]),
        "steady_from_s": float(steady_from_s),
        "mse": _axes(ned, mse), "rmse": _axes(ned, np.sqrt(mse)),
        "mse_steady": _axes(ned, mse_s), "rmse_steady": _axes(ned, np.sqrt(mse_s)),
        "max_abs_steady": _axes(ned, np.max(np.abs(es), axis=0) if len(es) else none),
        "observer_rmse": None,
        "observer_from_s": float(observer_from_s),
        "tau_rms": _axes(wrench, np.sqrt(np.mean(tau**2, axis=0))),
        "tau_peak": _axes(wrench, np.max(np.abs(tau), axis=0)),
        "tau_chatter": _axes(wrench, np.sqrt(np.mean(np.diff(tau[steady], axis=0) ** 2, axis=0))
                             if np.count_nonzero(steady) > 1 else none),
        "saturation_fraction": None if saturated is None or not len(saturated)
        else float(np.mean(np.asarray(saturated, dtype=bool))),
        "loop": None,
        "failsafe_events": {"count": len(failsafe_events or ()),
                            "events": list(failsafe_events or ())},
    }
    if error_source is not None:
        out["error_source"] = error_source
    if nu_hat is not None and nu_true is not None:
        d = np.asarray(nu_hat, dtype=float).reshape(-1, n) - np.asarray(nu_true, dtype=float)
        d = d[np.all(np.isfinite(d), axis=1) & ((t - t[0]) >= observer_from_s)]
        if len(d):
            out["observer_rmse"] = _axes(body, np.sqrt(np.mean(d**2, axis=0)))
    if lateness_ms is not None and len(lateness_ms):
        lat = np.asarray(lateness_ms, dtype=float)
        cu = np.asarray(compute_us if compute_us is not None else [np.nan], dtype=float)
        out["loop"] = {
            "lateness_ms": percentiles(lat, peak=True),
            "compute_us": percentiles(cu),
            "missed_deadlines": int(np.sum(missed)) if missed is not None else 0,
        }
    return out


SETTLE_BAND_M = 0.25
SWING_FROM_S = 10.0


def transient_metrics(t: Any, e: Any, settle_band_m: float = SETTLE_BAND_M,
                      swing_from_s: float = SWING_FROM_S) -> dict[str, float | None]:
    """How a run got onto its reference, from the per-tick error ``e`` (N, 3), in 4-DOF (N, 4)
    (x, y, psi, z), at ``t`` [s]:

    - ``initial_offset_m``: the position error at the first tick; ``settling_s``: the time from
      the first tick until the position error is within ``settle_band_m`` for good (null: it never is);
    - ``max_pos_err_m``: the largest position error; ``corridor_m`` = 2 (initial offset + 1 m) and
      ``corridor_ratio`` = max / corridor (> 1: the run left the corridor);
    - ``heading_swing_deg``: the largest |heading error| from ``swing_from_s`` after the first tick on.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    e = e.reshape(-1, e.shape[-1] if e.ndim == 2 else 3)
    if not len(t):
        return {k: None for k in ("initial_offset_m", "settling_s", "max_pos_err_m", "corridor_m",
                                  "corridor_ratio", "heading_swing_deg")}
    pos = np.hypot(e[:, 0], e[:, 1])
    out_band = np.flatnonzero(~(pos <= settle_band_m))  # NaN counts as outside
    if not len(out_band):
        settling: float | None = 0.0
    elif out_band[-1] == len(t) - 1:
        settling = None
    else:
        settling = float(t[out_band[-1] + 1] - t[0])
    corridor = 2.0 * (float(pos[0]) + 1.0)
    late = (t - t[0]) >= swing_from_s
    worst = float(np.max(pos)) if np.all(np.isfinite(pos)) else math.inf
    return {"initial_offset_m": _num(pos[0]), "settling_s": settling, "max_pos_err_m": _num(worst),
            "corridor_m": _num(corridor), "corridor_ratio": _num(worst / corridor),
            "heading_swing_deg": _num(np.degrees(np.max(np.abs(wrap(e[late, 2]))))) if late.any() else None}


def summarize(scan_: Scan, steady_from_s: float | None = None) -> dict[str, Any]:
    """``auvftc log summary``: :func:`compute_metrics` of the arrays read back from a log,
    scored by the true tracking error where the log has ground truth (:class:`RunSeries`).

    The windows default to the recorded config's ``simulation.steady_from_s`` and
    ``simulation.observer_from_s`` (so a simulated run's log reproduces its printed metrics).
    """
    sim = (scan_.config() or {}).get("simulation", {})
    if steady_from_s is None:
        steady_from_s = float(sim.get("steady_from_s", STEADY_FROM_S))
    observer_from_s = float(sim.get("observer_from_s", OBSERVER_FROM_S))
    rs = run_series(scan_)
    if rs.tau is None:
        raise LogError(f"{scan_.path}: no /tau messages")
    loop = rs.loop
    has_loop = len(loop["log_time_ns"]) > 0
    m = compute_metrics(
        rs.t, rs.e, rs.tau, rs.nu_hat, rs.nu_true, steady_from_s, observer_from_s=observer_from_s,
        saturated=rs.saturated,
        lateness_ms=loop["lateness_ms"] if has_loop else None,
        compute_us=loop["compute_us"] if has_loop else None,
        missed=loop["missed"] if has_loop else None, failsafe_events=rs.failsafe, error_source=rs.e_source)
    m["tau_limits"] = tau_limits(rs, (scan_.config() or {}).get("actuation", {}).get("saturation"))
    cur = series(scan_, "/current")
    if len(cur["log_time_ns"]):  # (absent without controller.current)
        m["current"] = current_summary(cur, steady_from_s)
    return m


def current_summary(cur: dict[str, np.ndarray], steady_from_s: float) -> dict[str, Any]:
    """``/current`` in brief: the last estimate, the mean over the steady window (speed and where it
    flows to, of the mean vector), the largest speed."""
    def vec(n: float, e: float) -> dict[str, float]:
        return {"speed_mps": round(float(np.hypot(n, e)), 4),
                "direction_deg": round(float(np.degrees(np.arctan2(e, n))) % 360.0, 1)}

    n, e, unc, t = (np.asarray(cur[k], dtype=float) for k in ("north", "east", "uncertainty", "t"))
    win = t >= t[0] + steady_from_s
    out = {"last": {**vec(n[-1], e[-1]), "uncertainty_mps": round(float(unc[-1]), 4)},
           "max_speed_mps": round(float(np.nanmax(np.hypot(n, e))), 4)}
    out["steady_mean"] = vec(np.nanmean(n[win]), np.nanmean(e[win])) if win.any() else None
    if "down_force_n" in cur:  # dof 4: the vertical component (the heave force, and as a current)
        down, force = (np.asarray(cur[k], dtype=float) for k in ("down", "down_force_n"))
        out["last"].update(down_mps=round(float(down[-1]), 4), down_force_n=round(float(force[-1]), 4))
        out["max_abs_down_force_n"] = round(float(np.nanmax(np.abs(force))), 4)
        if win.any():
            out["steady_mean"].update(down_mps=round(float(np.nanmean(down[win])), 4),
                                      down_force_n=round(float(np.nanmean(force[win])), 4))
    return out


def tau_limits(rs: Any, saturation: bool | None) -> dict[str, float | None] | None:
    """The wrench limits the run was held to (the largest logged per axis; None where the run
    had no saturation), beside ``tau_peak``."""
    if not saturation or rs.limits is None or not np.isfinite(rs.limits).any():
        return None
    return _axes(WRENCH if rs.limits.shape[1] == 3 else (*WRENCH, "z"), np.nanmax(rs.limits, axis=0))


def run_label(scan_: Scan) -> str:
    """The controller kind from the recorded config, else the file stem."""
    cfg = scan_.config() or {}
    return str(cfg.get("controller", {}).get("kind") or scan_.path.stem)


def compare(scans: list[Scan], steady_from_s: float | None = None) -> dict[str, Any]:
    """Metrics of several runs, labelled (duplicate labels get the file stem)."""
    labels = [run_label(s) for s in scans]
    runs = []
    for s, label in zip(scans, labels):
        if labels.count(label) > 1:
            label = f"{label} ({s.path.stem})"
        runs.append({"file": str(s.path), "label": label, **summarize(s, steady_from_s)})
    return {"runs": runs}
