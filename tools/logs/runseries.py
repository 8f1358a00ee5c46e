"""A control run's per-tick series: the logged topics aligned to ``/tracking_error`` ticks,
and the true tracking error where the log has ground truth. A 4-DOF run's (its ticks carry ``z``)
has 4 columns everywhere, the heave one last (depth, w, heave force)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc.service.core.frames import geodetic_to_ned, ned_to_geodetic, wrap
from auvftc.tools.logs.logread import LogError, Scan, series

TRUTH_MATCH_S = 0.1  # a /truth sample farther than this from a tick is not used
NED, BODY, WRENCH = ("x", "y", "psi"), ("u", "v", "r"), ("x", "y", "n")
NED4, BODY4, WRENCH4 = (*NED, "z"), (*BODY, "w"), (*WRENCH, "z")


def stack(s: dict[str, np.ndarray], prefix: str, keys: tuple[str, ...]) -> np.ndarray:
    return np.column_stack([s[f"{prefix}{k}"] for k in keys])


def nearest(src_t: np.ndarray, dst_t: np.ndarray, max_gap_ns: float = math.inf) -> np.ndarray:
    """For each time in ``dst_t``, the index of the nearest ``src_t`` (sorted), -1 if too far."""
    if len(src_t) == 0:
        return np.full(len(dst_t), -1)
    hi = np.searchsorted(src_t, dst_t).clip(0, len(src_t) - 1)
    lo = (hi - 1).clip(0)
    pick = np.where(np.abs(src_t[lo] - dst_t) <= np.abs(src_t[hi] - dst_t), lo, hi)
    return np.where(np.abs(src_t[pick] - dst_t) <= max_gap_ns, pick, -1)


def aligned(s: dict[str, np.ndarray], prefix: str, keys: tuple[str, ...],
             tick_ns: np.ndarray, max_gap_ns: float = math.inf) -> np.ndarray | None:
    if not len(s.get("log_time_ns", ())):
        return None
    idx = nearest(s["log_time_ns"], tick_ns, max_gap_ns)
    vals = stack(s, prefix, keys)[np.maximum(idx, 0)]
    vals[idx < 0] = np.nan
    return vals


@dataclass
class RunSeries:
    """The series a control run is judged and plotted by (times: controller ``t`` [s])."""

    t: np.ndarray
    tick_ns: np.ndarray
    e: np.ndarray  # the error the run is scored by: e_true where the log has it, else e_measured
    e_measured: np.ndarray  # eta_measured - eta_d, the error the controller saw
    e_true: np.ndarray | None  # eta_true - eta_d (psi wrapped), None without ground truth
    eta: np.ndarray | None
    eta_d: np.ndarray | None
    tau: np.ndarray | None
    tau_cmd: np.ndarray | None
    limits: np.ndarray | None
    saturated: np.ndarray | None
    nu_hat: np.ndarray | None
    nu_true: np.ndarray | None
    loop: dict[str, np.ndarray]
    failsafe: list[dict[str, Any]]
    ref_offset: np.ndarray | None = None  # (x, y) per tick: the relocations' shift of the mission

    @property
    def e_source(self) -> str:
        """``"true"`` or ``"measured"``: which error :attr:`e` is."""
        return "measured" if self.e_true is None else "true"


def truth_in_service_frame(cfg: dict[str, Any] | None) -> bool:
    """Whether the plant's ground truth and the service's NED frame coincide: the service reads
    LOCAL_POSITION_NED (the plant's own frame), or its configured origin is the plant's. With
    GLOBAL_POSITION_INT and the origin at the first fix the two frames differ by that fix."""
    link, sensors = (cfg or {}).get("link", {}), (cfg or {}).get("sensors", {})
    if link.get("position_source") == "local":
        return True
    return (link.get("origin_lat_deg") is not None and link.get("origin_lat_deg") == sensors.get("origin_lat_deg")
            and link.get("origin_lon_deg") == sensors.get("origin_lon_deg"))


def truth_in_service(scan_: Scan, truth: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray] | None:
    """``/truth`` (the plant's frame) in the service's NED frame: as logged when the two coincide
    (:func:`truth_in_service_frame`), else moved from the plant's origin (``sensors.origin_*``) to
    the service's (``/origin``: its NED origin and re-anchor offset, the one in force at each
    sample, the first before it). None when neither is known."""
    truth = series(scan_, "/truth") if truth is None else truth
    cfg = scan_.config() or {}
    if truth_in_service_frame(cfg):
        return truth
    sensors = cfg.get("sensors", {})
    origin = series(scan_, "/origin")
    lat0, lon0 = sensors.get("origin_lat_deg"), sensors.get("origin_lon_deg")
    if not len(origin.get("log_time_ns", ())) or lat0 is None or lon0 is None:
        return None
    idx = (np.searchsorted(origin["log_time_ns"], truth["log_time_ns"], side="right") - 1).clip(0)
    x, y = truth["x"].astype(float).copy(), truth["y"].astype(float).copy()
    for k in np.unique(idx):
        svc = float(origin["lat_deg"][k]), float(origin["lon_deg"][k])
        # the projection is affine in north and in east separately: map 0 and 1 m, then scale
        (n0, e0), (n1, _), (_, e1) = (geodetic_to_ned(*ned_to_geodetic(n, e, lat0, lon0), *svc)
                                      for n, e in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))
        sel = idx == k
        x[sel] = n0 + (n1 - n0) * x[sel] + float(origin["north_m"][k])
        y[sel] = e0 + (e1 - e0) * y[sel] + float(origin["east_m"][k])
    return {**truth, "x": x, "y": y}


def reference_offset(scan_: Scan, tick_ns: np.ndarray, before: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Per tick, the (x, y) offset the pose gate's relocations added to the mission's reference
    (``/relocation``; ``before``: the offset in force when the log starts, for a rotated file).
    ``eta_d`` minus it is where the mission really is."""
    rel = series(scan_, "/relocation")
    off = np.tile(np.asarray(before, dtype=float), (len(tick_ns), 1))
    if len(rel.get("log_time_ns", ())):
        idx = np.searchsorted(rel["log_time_ns"], tick_ns, side="right") - 1
        vals = np.column_stack([rel["reference_offset.x"], rel["reference_offset.y"]])
        off[idx >= 0] = vals[idx[idx >= 0]]
    return off


def _true_error(te: dict[str, np.ndarray], truth: dict[str, np.ndarray] | None, ref: dict[str, np.ndarray],
                tick_ns: np.ndarray, ref_offset: np.ndarray | None = None, ned: tuple[str, ...] = NED
                ) -> np.ndarray | None:
    """The vehicle's tracking error per tick: ``/tracking_error.true`` where the recorder knew it
    (``auvftc simulate``), else ``/truth`` in the service's frame (:func:`truth_in_service`;
    nearest within TRUTH_MATCH_S) - ``/reference`` eta_d (less ``ref_offset``, the relocations'
    shift of the mission: see :func:`reference_offset`). None unless every tick has one (a log is
    scored by one kind of error)."""
    if "true.x" in te:
        e = stack(te, "true.", ned)
        if np.all(np.isfinite(e)):
            return e
    if truth is None or not len(truth.get("log_time_ns", ())) or not len(ref.get("log_time_ns", ())):
        return None
    eta = aligned(truth, "", ned, tick_ns, TRUTH_MATCH_S * 1e9)
    eta_d = aligned(ref, "eta_d.", ned, tick_ns)
    if ref_offset is not None:
        eta_d[:, :2] -= ref_offset
    e = eta - eta_d
    if not np.all(np.isfinite(e)):
        return None
    e[:, 2] = wrap(e[:, 2])
    return e


RUN_TOPICS = {"/tracking_error", "/pose", "/reference", "/tau", "/observer", "/truth", "/loop",
              "/failsafe", "/origin", "/relocation", "/current"}


def ticks(scan_: Scan) -> dict[str, np.ndarray]:
    """``/tracking_error`` as columns: one row per control tick (LogError if there is none)."""
    te = series(scan_, "/tracking_error")
    if not len(te["log_time_ns"]):
        raise LogError(f"{scan_.path}: no /tracking_error messages (not a control run?)")
    return te


def run_series(scan_: Scan, ref_offset0: tuple[float, float] = (0.0, 0.0)) -> RunSeries:
    """Align the per-tick topics to ``/tracking_error`` (nearest log time); ``ref_offset0``: the
    relocations' reference offset when the log starts (a rotated file)."""
    te = ticks(scan_)
    tick_ns = te["log_time_ns"]
    pose, ref, tau, obs, truth = (series(scan_, t) for t in
                                  ("/pose", "/reference", "/tau", "/observer", "/truth"))
    ned, body, wrench = (NED4, BODY4, WRENCH4) if "z" in te else (NED, BODY, WRENCH)
    lim = aligned(tau, "limits.", wrench, tick_ns) if "limits.x" in tau else None
    sat = None
    if len(tau["log_time_ns"]):
        sat = tau["saturated"][nearest(tau["log_time_ns"], tick_ns)].astype(bool)
    t0 = int(tick_ns[0])
    failsafe = [{"t_s": (t - t0) / 1e9, "from": p["from"], "to": p["to"], "reason": p["reason"]}
                for t, p in scan_.payloads("/failsafe")]
    e_measured = stack(te, "", ned)
    ref_off = reference_offset(scan_, tick_ns, ref_offset0)
    e_true = _true_error(te, truth_in_service(scan_, truth), ref, tick_ns, ref_off, ned)
    return RunSeries(
        t=te["t"], tick_ns=tick_ns, e=e_measured if e_true is None else e_true, e_measured=e_measured,
        e_true=e_true,
        eta=aligned(pose, "", ned, tick_ns), eta_d=aligned(ref, "eta_d.", ned, tick_ns),
        tau=aligned(tau, "applied.", wrench, tick_ns),
        tau_cmd=aligned(tau, "commanded.", wrench, tick_ns), limits=lim, saturated=sat,
        nu_hat=aligned(obs, "nu_hat.", body, tick_ns),
        nu_true=aligned(truth, "", body, tick_ns, TRUTH_MATCH_S * 1e9),
        loop=series(scan_, "/loop"), failsafe=failsafe, ref_offset=ref_off)
