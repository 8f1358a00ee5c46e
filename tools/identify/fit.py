"""The least-squares fits: per axis (:func:`fit_axis`), all axes with their coupling and the
thrust scale (:func:`fit_all`), the physical parameters with their uncertainties
(:func:`physical`) and the fit quality of the identified model (:func:`quality`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc.tools.identify.flight import Flight
from auvftc.tools.identify.windows import AXES, GRID_S, Grid, Rows, force_cells, unit_wrench

AXIS_PARAMS = {"surge": ("m11", "Xu", "Xuu"), "sway": ("m22", "Yv", "Yvv"), "yaw": ("m33", "Nr", "Nrr"),
               "heave": ("mz", "Zw", "Zww")}
BUOYANCY = "buoyancy_n"  # heave's fourth parameter: b = d mz


@dataclass
class AxisFit:
    """y = a Xf - b Xl - c Xq (+ Coriolis) (- d Xb, heave): a = K/m, b = lin/m, c = quad/m, d = the
    net buoyancy / m."""

    a: float
    b: float
    c: float
    cov: np.ndarray  # over the free ones, in order of ``free``
    free: tuple[str, ...]
    rss: float
    n: int
    r2_eq: float
    d: float = 0.0


def fit_axis(y: np.ndarray, Xf: np.ndarray, Xl: np.ndarray, Xq: np.ndarray, *,
             a: float | None = None, lin: float | None = None, quad: float | None = None,
             K: float | None = None, m: float | None = None, Xb: np.ndarray | None = None) -> AxisFit | None:
    """Least squares for one axis. Fixed quantities: ``a`` (K/m known), ``lin``/``quad`` (the
    physical damping, kept), which need ``m`` (when a is free only under a known K: b = lin a / K).
    ``Xb`` (heave): a constant force too, its coefficient d free."""
    cols: list[np.ndarray] = []
    free: list[str] = []
    rhs = y.copy()
    xa = Xf.copy()
    b = c = None
    if lin is not None:
        if a is not None or m is not None:
            b = lin / (m if m is not None else K / a)
            rhs += b * Xl
        else:  # b = lin a / K: folded into the a column
            xa -= (lin / K) * Xl
    if quad is not None:
        if a is not None or m is not None:
            c = quad / (m if m is not None else K / a)
            rhs += c * Xq
        else:
            xa -= (quad / K) * Xq
    if a is None:
        cols.append(xa)
        free.append("a")
    else:
        rhs -= a * xa
    if lin is None:
        cols.append(-Xl)
        free.append("b")
    if quad is None:
        cols.append(-Xq)
        free.append("c")
    if Xb is not None:
        cols.append(-Xb)
        free.append("d")
    n = len(y)
    if n <= len(cols) + 2:
        return None
    if cols:
        A = np.column_stack(cols)
        scale = np.linalg.norm(A, axis=0)
        scale[scale == 0] = 1.0
        sol, *_ = np.linalg.lstsq(A / scale, rhs, rcond=None)
        theta = sol / scale
        res = rhs - A @ theta
        dof = max(n - len(cols), 1)
        s2 = float(res @ res) / dof
        try:
            cov = np.linalg.inv((A / scale).T @ (A / scale)) * s2 / np.outer(scale, scale)
        except np.linalg.LinAlgError:
            cov = np.full((len(cols), len(cols)), np.inf)
    else:
        theta, res, cov = np.zeros(0), rhs, np.zeros((0, 0))
    vals = dict(zip(free, theta))
    a_v = vals.get("a", a)
    if lin is not None and b is None:
        b = lin * a_v / K
    if quad is not None and c is None:
        c = quad * a_v / K
    b_v = vals.get("b", b)
    c_v = vals.get("c", c)
    rss = float(res @ res)
    tss = float(((y - y.mean()) ** 2).sum()) or 1e-300
    return AxisFit(float(a_v), float(b_v), float(c_v), cov, tuple(free), rss, n, 1.0 - rss / tss,
                   float(vals.get("d", 0.0)))


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(abs(a @ b) / (na * nb)) if na > 0 and nb > 0 else 1.0


@dataclass
class Plan:
    """What is fitted per axis (decided from excitation) and the current estimates."""

    fitted: dict[str, bool]
    keep_lin: dict[str, bool]
    keep_m: dict[str, bool]


def _coriolis_y(rows: Rows, k: int, m: tuple[float, float, float]) -> np.ndarray:
    """Coriolis terms moved to the left-hand side, with the current inertia estimates (eq. (1))."""
    m11, m22, m33 = m
    if k == 0:
        return rows.y[0] - (m22 / m11) * rows.Xc[0]  # m11 du = ... + m22 v r
    if k == 1:
        return rows.y[1] + (m11 / m22) * rows.Xc[1]  # m22 dv = ... - m11 u r
    return rows.y[2] + ((m22 - m11) / m33) * rows.Xc[2]  # m33 dr = ... - (m22 - m11) u v


def fit_all(rows: Rows, plan: Plan, base: dict[str, float], anchor: str, K0: float, m11_known: float | None,
             coriolis: bool, notes: list[str] | None = None,
             bounds: dict[str, float] | None = None) -> tuple[dict[str, AxisFit | None], float]:
    """Fit every fitted axis; returns the fits and the thrust scale K. A negative damping estimate
    is set to 0 (``notes``; ``bounds``: its unconstrained standard uncertainty)."""
    fits: dict[str, AxisFit | None] = {}
    m_est = (base["m11"], base["m22"], base["m33"])
    K = K0
    for _ in range(3 if coriolis else 1):
        fits = {}
        K = K0
        for name in plan.fitted:  # surge first: under the mass anchor it sets K
            k = AXES.index(name)
            if not plan.fitted[name]:
                fits[name] = None
                continue
            mk, lk, qk = AXIS_PARAMS[name]
            y = _coriolis_y(rows, k, m_est) if coriolis else rows.y[k]
            lin = base[lk] if plan.keep_lin[name] else None
            mass_axis = anchor == "mass" and name == "surge"
            m_known = m11_known if mass_axis else None
            a_fix = None if mass_axis or not plan.keep_m[name] else K / base[mk]
            fit = None
            quad = None
            for _attempt in range(3):  # clip negative damping to 0
                fit = fit_axis(y, rows.Xf[k], rows.Xl[k], rows.Xq[k], a=a_fix, lin=lin, quad=quad,
                               K=None if mass_axis else K, m=m_known, Xb=rows.Xb[k] if name == "heave" else None)
                if fit is None:
                    break
                m_now = m_known if m_known is not None else (K / fit.a if fit.a > 0 else math.nan)
                clip = next(((key, coef) for key, coef, val, given in ((lk, "b", fit.b, lin), (qk, "c", fit.c, quad))
                             if given is None and val < 0), None)
                if clip is None:
                    break
                key, coef = clip
                std = math.sqrt(max(fit.cov[fit.free.index(coef)][fit.free.index(coef)], 0.0)) * m_now
                if notes is not None:
                    notes.append(f"{key}: estimate {getattr(fit, coef) * m_now:.3g} +- {std:.2g} < 0, set to 0")
                if bounds is not None:
                    bounds[key] = std
                if coef == "b":
                    lin = 0.0
                else:
                    quad = 0.0
            fits[name] = fit
            if mass_axis and fit is not None:
                K = fit.a * m11_known
        m_est = tuple(_phys_m(fits[n], K, base[AXIS_PARAMS[n][0]], n, anchor, m11_known) for n in AXES[:3])
    return fits, K


def _phys_m(fit: AxisFit | None, K: float, keep: float, name: str, anchor: str, m11: float | None) -> float:
    if fit is None:
        return keep
    if anchor == "mass" and name == "surge":
        return float(m11)
    return K / fit.a if fit.a > 0 else keep


def cost(rows: Rows, plan: Plan, base: dict[str, float], anchor: str, K0: float, m11: float | None,
          coriolis: bool, sigma2: np.ndarray) -> float:
    fits, _ = fit_all(rows, plan, base, anchor, K0, m11, coriolis)
    return sum(f.rss / sigma2[k] for k, f in enumerate(fits.values()) if f is not None)


def ratios_of(fits: dict[str, AxisFit | None]) -> dict[str, tuple[float, ...]]:
    """Per fitted axis (K/m, lin/m, quad/m[, buoyancy/m: heave]) for the reconstruction between samples."""
    return {n: (f.a, max(f.b, 0.0), max(f.c, 0.0), *((f.d,) if n == "heave" else ()))
            for n, f in fits.items() if f is not None and f.a > 0}


def physical(fits: dict[str, AxisFit | None], plan: Plan, base: dict[str, float], anchor: str, K: float,
              K_cfg: float, m11: float | None) -> tuple[dict[str, float], dict[str, float | None], dict[str, str]]:
    """Physical parameters, their standard uncertainties (delta method over the fits' free
    coefficients, K from the surge fit under the mass anchor) and where each comes from."""
    free: list[tuple[str, str]] = [(n, c) for n in fits if fits[n] is not None for c in fits[n].free]
    theta0 = np.array([getattr(fits[n], c) for n, c in free])
    blocks = [fits[n].cov for n in fits if fits[n] is not None]
    size = sum(b.shape[0] for b in blocks)
    cov = np.zeros((size, size))
    i = 0
    for b in blocks:
        cov[i:i + b.shape[0], i:i + b.shape[0]] = b
        i += b.shape[0]

    def phys(theta: np.ndarray) -> dict[str, float]:
        vals = {nc: float(v) for nc, v in zip(free, theta)}

        def get(n: str, c: str) -> float:
            return vals.get((n, c), getattr(fits[n], c))

        out: dict[str, float] = {}
        k_scale = get("surge", "a") * m11 if anchor == "mass" else K_cfg
        out["K"] = k_scale
        for n in fits:
            mk, lk, qk = AXIS_PARAMS[n]
            if fits[n] is None:
                out[mk], out[lk], out[qk] = base[mk], base[lk], base[qk]
                if n == "heave":
                    out[BUOYANCY] = base[BUOYANCY]
                continue
            if anchor == "mass" and n == "surge":
                m = float(m11)
            elif plan.keep_m[n]:
                m = base[mk]
            else:
                m = k_scale / get(n, "a")
            out[mk] = m
            out[lk] = base[lk] if plan.keep_lin[n] else get(n, "b") * m
            out[qk] = get(n, "c") * m
            if n == "heave":
                out[BUOYANCY] = get(n, "d") * m
        return out

    p0 = phys(theta0)
    Jm = np.zeros((len(p0), len(theta0)))
    keys = list(p0)
    for j in range(len(theta0)):
        h = 1e-6 * max(abs(theta0[j]), 1e-9)
        t1 = theta0.copy()
        t1[j] += h
        p1 = phys(t1)
        Jm[:, j] = [(p1[k] - p0[k]) / h for k in keys]
    var = np.einsum("ij,jk,ik->i", Jm, cov, Jm) if len(theta0) else np.zeros(len(keys))
    unc: dict[str, float | None] = {}
    source: dict[str, str] = {}
    for n in fits:
        for key in AXIS_PARAMS[n] + ((BUOYANCY,) if n == "heave" else ()):
            kept = (fits[n] is None or (key[0] == "m" and plan.keep_m[n])
                    or (key == AXIS_PARAMS[n][1] and plan.keep_lin[n]))
            if anchor == "mass" and key == "m11" and fits[n] is not None:
                source[key], unc[key] = "anchor", 0.0
            elif kept:
                source[key], unc[key] = "config", None
            else:
                source[key], unc[key] = "fitted", float(math.sqrt(max(var[keys.index(key)], 0.0)))
    params = {k: p0[k] for k in keys if k != "K"}
    if anchor == "mass":
        unc["K"] = float(math.sqrt(max(var[keys.index("K")], 0.0)))
    out_unc = {k: unc.get(k) for k in params}
    out_unc["K"] = unc.get("K")  # the thrust scale: the caller names it
    return params, out_unc, source


def quality(flights: Sequence[Flight], grids: Sequence[Grid | None], params: dict[str, Any],
             db: float, delay: float, K: float, coriolis: bool,
             fits: dict[str, AxisFit | None]) -> tuple[dict[str, float | None], dict[str, float | None],
                                                      dict[str, float | None]]:
    """Free-run simulation of eq. (1) with the identified model under the logged sticks (force held
    per grid cell, semi-implicit Euler in the damping: stable for the fast yaw; restarted from the
    measurement after every gap): per axis R^2 and residual RMS of the velocity."""
    m = (params["m11"], params["m22"], params["m33"])
    dl = (params["Xu"], params["Yv"], params["Nr"])
    dq = (params["Xuu"], params["Yvv"], params["Nrr"])
    meas: list[np.ndarray] = []
    sim: list[np.ndarray] = []
    sub = 2
    h = GRID_S / sub
    for f, g in zip(flights, grids):
        if g is None:
            continue
        F_all = K * force_cells(f, g, unit_wrench(f.sticks, f.form, db), delay)
        F = F_all[:, :3].tolist()
        nu_g = g.nu[:, :3]
        nu_sim = np.full_like(nu_g, np.nan)
        state: list[float] | None = None
        for i, ok in enumerate(g.valid.tolist()):
            if not ok:
                state = None
                continue
            if state is None:
                state = [float(v) for v in nu_g[i]]
                nu_sim[i] = state
            Fi = F[i]
            for _ in range(sub):
                u, v, r = state
                # C(nu) nu of eq. (1), diagonal M
                c = (-m[1] * v * r, m[0] * u * r, (m[1] - m[0]) * u * v) if coriolis else (0.0, 0.0, 0.0)
                state = [(m[k] * x + h * (Fi[k] - c[k])) / (m[k] + h * (dl[k] + dq[k] * abs(x)))
                         for k, x in enumerate(state)]
            if not all(math.isfinite(x) and abs(x) < 1e3 for x in state):
                state = None
                continue
            nu_sim[i + 1] = state
        ok = np.all(np.isfinite(nu_sim), axis=1)
        meas.append(nu_g[ok])
        sim.append(nu_sim[ok])
        if "heave" in fits and g.nu.shape[1] > 3:
            hm, hs = _heave_free_run(g, F_all[:, 3], params, h, sub)
            meas[-1], sim[-1] = (np.column_stack([a, np.full(len(a), np.nan)]) for a in (meas[-1], sim[-1]))
            meas.append(np.column_stack([np.full((len(hm), 3), np.nan), hm]))
            sim.append(np.column_stack([np.full((len(hs), 3), np.nan), hs]))
    width = 4 if "heave" in fits else 3
    m_all = np.vstack(meas) if meas else np.zeros((0, width))
    s_all = np.vstack(sim) if sim else np.zeros((0, width))
    r2: dict[str, float | None] = {}
    rms: dict[str, float | None] = {}
    eq: dict[str, float | None] = {}
    for k, name in enumerate(AXES[:width]):
        mk, sk = (m_all[:, k], s_all[:, k]) if width == 3 else (m_all[np.isfinite(m_all[:, k]), k],
                                                                s_all[np.isfinite(m_all[:, k]), k])
        if not len(mk):
            r2[name] = rms[name] = None
        else:
            e = mk - sk
            tss = float(((mk - mk.mean()) ** 2).sum())
            r2[name] = round_sig(1.0 - float(e @ e) / tss) if tss > 0 else None
            rms[name] = round_sig(float(np.sqrt(np.mean(e * e))))
        eq[name] = round_sig(fits[name].r2_eq) if fits[name] is not None else None
    return r2, rms, eq


def _heave_free_run(g: Grid, Fz: np.ndarray, params: dict[str, Any], h: float,
                    sub: int) -> tuple[np.ndarray, np.ndarray]:
    """The heave equation free-run as :func:`quality` runs the others, on the cells where w is
    measured at both ends (restarted after each gap): (measured, simulated) w."""
    mz, Zw, Zww, b = params["mz"], params["Zw"], params["Zww"], params[BUOYANCY]
    w_g = g.nu[:, 3]
    ok_cells = (g.valid & np.isfinite(w_g[:-1]) & np.isfinite(w_g[1:])).tolist()
    w_sim = np.full_like(w_g, np.nan)
    w: float | None = None
    for i, ok in enumerate(ok_cells):
        if not ok:
            w = None
            continue
        if w is None:
            w = float(w_g[i])
            w_sim[i] = w
        for _ in range(sub):
            w = (mz * w + h * (float(Fz[i]) - b)) / (mz + h * (Zw + Zww * abs(w)))
        if not (math.isfinite(w) and abs(w) < 1e3):
            w = None
            continue
        w_sim[i + 1] = w
    ok = np.isfinite(w_sim) & np.isfinite(w_g)
    return w_g[ok], w_sim[ok]


def round_sig(v: float | None, digits: int = 5) -> float | None:
    if v is None or not math.isfinite(v):
        return v
    return float(f"{v:.{digits}g}")
