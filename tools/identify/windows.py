"""The equation-error rows of the fit: the force model (ArduSub's stick -> unit wrench), each
flight on a uniform grid with its valid cells, and per axis the window rows
(:class:`RowBuilder`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from auvftc.contract import STICK_MAX, Z_NEUTRAL
from auvftc.schema import ThrustersConfig
from auvftc.tools.identify.flight import Flight

AXES = ("surge", "sway", "yaw", "heave")  # heave: 4-DOF flights only
GRID_S = 0.02  # resampling grid [s]
WINDOW_S = 0.5  # integration window [s]
MAX_GAP_S = 0.5  # a gap longer than this in setpoints or velocity samples invalidates the data around it


@dataclass
class Grid:
    """One flight resampled: cells [t_i, t_i+1) with their validity."""

    t: np.ndarray
    nu: np.ndarray  # (n, 3) at grid points; 4-DOF (n, 4), w nan where it is not measured
    valid: np.ndarray  # (n - 1,) cells (of the horizontal axes: heave has its nan)


def unit_wrench(sticks: np.ndarray, form: ThrustersConfig, deadband: float) -> np.ndarray:
    """ArduSub's stick -> wrench for thrust scale 1 (``ThrusterMap.wrench`` with max_thrust_n = 1,
    or the table as is), vectorised over rows of (x, y, r) sticks; rows of (x, y, r, z): and the
    heave force Z of the vertical motors (roll neutral)."""
    sticks = np.asarray(sticks, dtype=float)
    B = np.asarray(form.motors, dtype=float)
    pilot = np.clip(sticks[:, :3], -STICK_MAX, STICK_MAX) * (form.gain / STICK_MAX)
    w = _thrust(np.clip(pilot @ B.T, -1.0, 1.0), form, deadband) @ B
    w[:, 2] *= form.yaw_arm_m
    if sticks.shape[1] < 4:
        return w
    return np.column_stack([w, _thrust(_vertical_outputs(sticks, form), form, deadband).sum(axis=1)])


def _thrust(o: np.ndarray, form: ThrustersConfig, deadband: float) -> np.ndarray:
    """The thrust curve at unit scale of motor outputs o."""
    kind = form.curve.kind
    if kind == "table":
        pts = np.asarray(form.curve.table, dtype=float)
        return np.interp(o, pts[:, 0], pts[:, 1])
    thrust = o * np.abs(o) if kind == "deadband_quadratic" else o
    return np.where(np.abs(o) < deadband, 0.0, thrust)


def _vertical_outputs(sticks: np.ndarray, form: ThrustersConfig) -> np.ndarray:
    """Vertical motor outputs per (x, y, r, z) row: throttle t = gain JS_THR_GAIN (z - 500) / 500
    (clipped to [-1, 1]) through the throttle factors."""
    t = np.clip((np.clip(sticks[:, 3], 0, 2 * Z_NEUTRAL) - Z_NEUTRAL) * (form.gain * form.throttle_gain / Z_NEUTRAL),
                -1.0, 1.0)
    thr = np.array([v[0] for v in form.vertical], dtype=float)
    return np.clip(t[:, None] * thr[None, :], -1.0, 1.0)


def motor_outputs(sticks: np.ndarray, form: ThrustersConfig) -> np.ndarray:
    """|motor output| per stick row and motor (4-DOF rows: the vertical motors after the others)."""
    sticks = np.asarray(sticks, dtype=float)
    B = np.asarray(form.motors, dtype=float)
    pilot = np.clip(sticks[:, :3], -STICK_MAX, STICK_MAX) * (form.gain / STICK_MAX)
    out = np.abs(np.clip(pilot @ B.T, -1.0, 1.0))
    return out if sticks.shape[1] < 4 else np.column_stack([out, np.abs(_vertical_outputs(sticks, form))])


def make_grid(f: Flight) -> Grid | None:
    t0 = max(f.t_sp[0], f.t_nu[0])
    t1 = min(f.t_sp[-1], f.t_nu[-1])
    if t1 - t0 < 10 * WINDOW_S:
        return None
    t = t0 + GRID_S * np.arange(int((t1 - t0) / GRID_S) + 1)
    nu = np.column_stack([np.interp(t, f.t_nu, f.nu[:, k]) for k in range(f.nu.shape[1])])
    mid = 0.5 * (t[:-1] + t[1:])

    def gap_ok(ts: np.ndarray, tq: np.ndarray, lag: float = 0.0) -> np.ndarray:
        i = np.searchsorted(ts, tq - lag).clip(1, len(ts) - 1)
        return (ts[i] - ts[i - 1]) <= MAX_GAP_S

    valid = gap_ok(f.t_nu, mid) & gap_ok(f.t_sp, mid)
    valid &= np.all(np.isfinite(nu[:-1, :3]), axis=1) & np.all(np.isfinite(nu[1:, :3]), axis=1)
    if len(f.hb_t):
        j = np.searchsorted(f.hb_t, mid, side="right") - 1
        valid &= np.where(j >= 0, f.hb_active[np.maximum(j, 0)], True)
    return Grid(t, nu, valid)


def force_cells(f: Flight, g: Grid, phi_sp: np.ndarray, delay: float) -> np.ndarray:
    """Exact average over each grid cell of the held (ZOH) unit wrench, delayed by ``delay``."""
    dt_sp = np.diff(f.t_sp, append=f.t_sp[-1])
    cum = np.vstack([np.zeros(phi_sp.shape[1]), np.cumsum(phi_sp[:-1] * dt_sp[:-1, None], axis=0)])
    tq = g.t - delay
    j = (np.searchsorted(f.t_sp, tq, side="right") - 1).clip(0, len(f.t_sp) - 1)
    before = tq < f.t_sp[0]
    C = cum[j] + phi_sp[j] * np.maximum(tq - f.t_sp[j], 0.0)[:, None]
    C[before] = 0.0
    return np.diff(C, axis=0) / GRID_S


@dataclass
class Rows:
    """Per axis window rows: y = dnu (smoothed), Xf = int phi, Xl = int nu, Xq = int |nu| nu, Xc coriolis,
    Xb = int 1 dt (the window's length: heave's buoyancy column)."""

    y: list[np.ndarray]
    Xf: list[np.ndarray]
    Xl: list[np.ndarray]
    Xq: list[np.ndarray]
    Xc: list[np.ndarray]  # int v r, int u r, int u v (surge, sway, yaw Coriolis products)
    Xb: list[np.ndarray]
    active_s: np.ndarray  # per axis: seconds with a non-zero force
    speed95: np.ndarray


class RowBuilder:
    """Window rows per axis on that axis's own velocity samples: y = nu(t_b) - nu(t_a) between
    samples (exact, no smoothing), Xf = the exact integral of the held unit wrench, and the
    damping integrals over a reconstruction of nu between samples: linear interpolation, or (given
    the current estimates) the model integrated forward from each sample with the held force,
    corrected linearly onto the next sample. The motion terms that do not depend on the force
    are computed once. Heave (4-DOF flights) is a fourth axis, its model with the buoyancy."""

    SUB = 5  # sub-steps per sample interval

    def __init__(self, flights: Sequence[Flight], grids: Sequence[Grid | None]):
        n_win = WINDOW_S
        self.n = max(len(f.axis_t) for f in flights)  # axes: 3, or 4 with heave
        self.items: list[list[tuple[Flight, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = [
            [] for _ in range(self.n)]
        speeds: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        for f, g in zip(flights, grids):
            if g is None:
                continue
            for k in range(len(f.axis_t)):
                t, v = f.axis_t[k], f.axis_v[k]
                if len(t) < 4:
                    continue
                mid = 0.5 * (t[:-1] + t[1:])
                ok = (np.diff(t) <= MAX_GAP_S) & np.isfinite(v[:-1]) & np.isfinite(v[1:])
                ok &= (mid >= g.t[0]) & (mid <= g.t[-1])
                j = np.clip(np.searchsorted(g.t, mid) - 1, 0, len(g.valid) - 1)
                ok &= g.valid[j]
                # disjoint windows of consecutive valid intervals spanning about WINDOW_S
                per = max(1, round(n_win / max(float(np.median(np.diff(t))), 1e-3)))
                bad = np.concatenate([[0], np.cumsum(~ok)])
                a = np.arange(0, len(ok) - per, per + 1)
                a = a[bad[a + per] - bad[a] == 0]
                if not len(a):
                    continue
                # sub-step nodes of every interval of every window: (windows, per, SUB + 1)
                iv = a[:, None] + np.arange(per)[None, :]
                frac = np.linspace(0.0, 1.0, self.SUB + 1)
                tn = t[iv][..., None] + np.diff(t)[iv][..., None] * frac
                self.items[k].append((f, a, iv, tn, v))
                speeds[k].append(np.abs(v[:-1][ok]))
        self.speed95 = np.array([np.percentile(np.concatenate(sp), 95) if sp else 0.0 for sp in speeds])

    def rows(self, deadband: float, delay: float, model: dict[str, tuple[float, ...]] | None = None,
             coriolis: bool = False) -> Rows:
        n = self.n
        out: dict[str, list[list[np.ndarray]]] = {key: [[] for _ in range(n)] for key in ("y", "Xf", "Xl", "Xq", "Xc",
                                                                                          "Xb")}
        active = np.zeros(n)
        phis: dict[int, np.ndarray] = {}
        for k in range(n):
            abc = None if model is None else model.get(AXES[k])
            for f, a, iv, tn, v in self.items[k]:
                if id(f) not in phis:
                    phis[id(f)] = unit_wrench(f.sticks, f.form, deadband)
                phi = phis[id(f)][:, k]
                C = _cum_force(f, phi, tn - delay)  # integral of the held unit force up to each node
                h = np.diff(tn, axis=-1)
                Fc = np.diff(C, axis=-1) / np.where(h > 0, h, 1.0)  # average force per sub-step
                v0, v1 = v[iv], v[iv + 1]
                frac = np.linspace(0.0, 1.0, self.SUB + 1)
                if abc is None:
                    nu = v0[..., None] + (v1 - v0)[..., None] * frac
                else:
                    ak, bk, ck = abc[:3]
                    dk = abc[3] if len(abc) > 3 else 0.0  # heave: the buoyancy / mz
                    nu = np.empty_like(tn)
                    x = v0.copy()
                    nu[..., 0] = x
                    for i in range(self.SUB):  # Heun steps of nu_dot = a phi - b nu - c |nu| nu (- d)
                        hi = h[..., i]
                        d1 = ak * Fc[..., i] - bk * x - ck * np.abs(x) * x - dk
                        xp = x + hi * d1
                        d2 = ak * Fc[..., i] - bk * xp - ck * np.abs(xp) * xp - dk
                        x = x + 0.5 * hi * (d1 + d2)
                        nu[..., i + 1] = x
                    nu += (v1 - x)[..., None] * frac  # onto the next sample
                q = np.abs(nu) * nu
                trap = 0.5 * h
                out["y"][k].append(v[a + iv.shape[1]] - v[a])
                out["Xf"][k].append((C[..., -1] - C[..., 0]).sum(axis=1))
                out["Xl"][k].append(((nu[..., :-1] + nu[..., 1:]) * trap).sum(axis=(1, 2)))
                out["Xq"][k].append(((q[..., :-1] + q[..., 1:]) * trap).sum(axis=(1, 2)))
                if coriolis and k < 3:
                    others = [nu if j == k else np.interp(tn, f.t_nu, f.nu[:, j]) for j in range(3)]
                    pair = {0: (1, 2), 1: (0, 2), 2: (0, 1)}[k]
                    prod = others[pair[0]] * others[pair[1]]
                    out["Xc"][k].append(((prod[..., :-1] + prod[..., 1:]) * trap).sum(axis=(1, 2)))
                else:
                    out["Xc"][k].append(np.zeros(len(a)))
                out["Xb"][k].append(h.sum(axis=(1, 2)))
                active[k] += float(np.sum((np.abs(Fc) > 1e-12) * h))
        cat = {key: [np.concatenate(val[k]) if val[k] else np.zeros(0) for k in range(n)] for key, val in out.items()}
        return Rows(cat["y"], cat["Xf"], cat["Xl"], cat["Xq"], cat["Xc"], cat["Xb"], active, self.speed95)


def _cum_force(f: Flight, phi_sp: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Integral from the first setpoint to each time in ``tq`` of the held (ZOH) per-setpoint value."""
    dt_sp = np.diff(f.t_sp)
    cum = np.concatenate([[0.0], np.cumsum(phi_sp[:-1] * dt_sp)])
    j = (np.searchsorted(f.t_sp, tq, side="right") - 1).clip(0, len(f.t_sp) - 1)
    C = cum[j] + phi_sp[j] * np.maximum(tq - f.t_sp[j], 0.0)
    return np.where(tq < f.t_sp[0], 0.0, C)
