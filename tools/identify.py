"""System identification from logged runs: ``auvftc identify LOG.mcap [LOG2 ...] --out model.yaml``.

Fits the controller's model of eq. (1) (diagonal M, linear + quadratic damping per axis, no
Coriolis unless ``--coriolis``) and the thrust curve (dead band, ``max_thrust_n``) from what a
log holds: the sticks sent (``/setpoint``, held between samples: ZOH) and the measured motion
(raw ``/mavlink/in`` frames: GLOBAL_POSITION_INT or LOCAL_POSITION_NED vx/vy, ATTITUDE
yaw/yawspeed; ``/pose`` differentiated when there are no frames). ``/truth`` is never read.

Force model: ArduSub's mixer and thrust curve (``service/core/thrusters.py``): per motor
o_i = clamp(B gain stick / 1000, -1, 1), thrust_i = K c(o_i) with c(o) = o|o| (or o) outside the
dead band and 0 inside it, wrench = A thrust. For a fixed dead band the wrench is K times a known
unit wrench phi(stick).

Equation error in integral form over short windows [t1, t2] (no differentiated velocity), per
axis, e.g. surge: m11 (u(t2) - u(t1)) = int (K phi_x - Xu u - Xuu |u| u) dt. Every signal is on a
uniform grid, force as exact cell averages of the held stick shifted by a transport delay, and
all terms are smoothed by one zero-phase kernel (a linear filter keeps the equation exact).
Divided by m the equation is linear in (K/m, Xu/m, Xuu/m): one least-squares fit per axis.
Motion alone fixes only ratios; one known quantity sets the scale (the *anchor*): m11
(``--mass`` or ``calibrate.mass_kg``) or else ``max_thrust_n`` of the thruster map.

The dead band and the delay enter nonlinearly: a 1-D search of the total weighted residual
(dead band: over the distinct motor outputs in the data, where the residual can change; delay:
a grid), with the linear fits inside, alternated twice. Uncertainties: the least-squares
covariance (non-overlapping windows), propagated to the physical parameters; the dead band's
from its residual profile. Fit quality: a free-run simulation of the identified model driven by
the logged sticks, per axis R^2 and residual RMS of the velocity.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from auvftc.contract import MODE_MANUAL, STICK_MAX
from auvftc.errors import CommandError
from auvftc.schema import REQUIRED_MODEL_KEYS, Config, ThrustersConfig

AXES = ("surge", "sway", "yaw")
AXIS_PARAMS = {"surge": ("m11", "Xu", "Xuu"), "sway": ("m22", "Yv", "Yvv"), "yaw": ("m33", "Nr", "Nrr")}
UNITS = {"m11": "kg", "m22": "kg", "m33": "kg m^2", "Xu": "kg/s", "Yv": "kg/s", "Nr": "kg m^2/s",
         "Xuu": "kg/m", "Yvv": "kg/m", "Nrr": "kg m^2", "deadband": "", "max_thrust_n": "N",
         "table_scale": "", "delay_s": "s"}
VEL_UNITS = ("m/s", "m/s", "rad/s")
GRID_S = 0.02  # resampling grid [s]
WINDOW_S = 0.5  # integration window [s]
SMOOTH_S = 0.1  # zero-phase smoothing kernel half-width [s]
MAX_GAP_S = 0.5  # a gap longer than this in setpoints or velocity samples invalidates the data around it
DELAYS_S = np.round(np.arange(-0.1, 0.41, GRID_S), 6)  # transport delays searched [s]
MIN_ACTIVE_S = 2.0  # an axis needs this long with a non-zero force ...
MIN_SPEED = (0.05, 0.05, 0.05)  # ... and a speed (|nu| 95th percentile) above this [m/s, m/s, rad/s]
DAMPING_COSINE = 0.995  # linear/quadratic damping columns more alike than this: not separable
MAX_REL_UNC = 0.3  # an estimate less certain than this (relative) is not used
MAX_DEADBAND = 0.5
_ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
_MSG = {"HEARTBEAT": 0, "ATTITUDE": 30, "LOCAL_POSITION_NED": 32, "GLOBAL_POSITION_INT": 33}


@dataclass
class Flight:
    """One log's series on its own clock [s]."""

    path: Path
    t_sp: np.ndarray  # setpoint times
    sticks: np.ndarray  # (n, 3) stick x, y, r
    t_nu: np.ndarray  # velocity sample times
    nu: np.ndarray  # (n, 3) body u, v, r
    hb_t: np.ndarray  # heartbeat times (empty: unknown, taken as active)
    hb_active: np.ndarray  # armed and MANUAL
    form: ThrustersConfig  # the thruster map the sticks went through (gain, mixer, curve kind)
    form_source: str
    velocity_source: str
    axis_t: list[np.ndarray] = field(default_factory=list)  # per axis: its own sample times ...
    axis_v: list[np.ndarray] = field(default_factory=list)  # ... and values (yaw: ATTITUDE's rate)


@dataclass
class Grid:
    """One flight resampled: cells [t_i, t_i+1) with their validity; window start indices."""

    t: np.ndarray
    nu: np.ndarray  # (n, 3) at grid points
    valid: np.ndarray  # (n - 1,) cells
    # delay -> (index of the setpoint held at each grid time, and its fraction in that sample) cache
    shift: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


# ----------------------------------------------------------------------------- reading
def _retime(log_s: np.ndarray, boot_ms: np.ndarray) -> np.ndarray:
    """Sample times on the log clock from the vehicle's ``time_boot_ms`` (no receive jitter):
    per boot (``time_boot_ms`` going back = a reboot) the median log - boot offset."""
    if len(boot_ms) == 0 or not np.any(boot_ms):
        return log_s
    boot = boot_ms / 1e3
    starts = np.flatnonzero(np.diff(boot) < -1.0) + 1
    out = np.empty_like(log_s)
    for seg in np.split(np.arange(len(boot)), starts):
        out[seg] = boot[seg] + np.median(log_s[seg] - boot[seg])
    return out


def _sorted_unique(t: np.ndarray, *cols: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sorted by time; of samples with the same time the last one received (a lockstep log stamps
    everything that arrived during one step with that step's time: the newest state wins)."""
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([np.diff(t) > 0, [True]]) if len(t) else np.zeros(0, bool)
    return (t[keep], *(c[order][keep] for c in cols))


def _form_from(recorded: dict[str, Any] | None, cfg: Config) -> tuple[ThrustersConfig, str, str | None]:
    """The thruster map form: the log's recorded config when present (validated), else ``cfg``'s."""
    from auvftc import config as config_mod

    if recorded:
        thr = (recorded.get("actuation") or {}).get("thrusters")
        if isinstance(thr, dict):
            try:
                loaded = config_mod.loads(yaml.safe_dump({"actuation": {"thrusters": thr}}), "recorded config")
                return loaded.actuation.thrusters, "the log's recorded config", None
            except config_mod.ConfigError as exc:
                return (cfg.actuation.thrusters, f"{cfg.source} (actuation.thrusters)",
                        f"the log's recorded thruster map is not usable ({exc.problems[0]})")
    return cfg.actuation.thrusters, f"{cfg.source} (actuation.thrusters)", None


def read_flight(path: str | Path, cfg: Config, warn: Callable[[str, str], None]) -> Flight:
    """Sticks, body velocities and vehicle state of one MCAP log (CommandError on bad input)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from auvftc.tools.logread import LogError, scan

    p = Path(path)
    try:
        sc = scan(p, topics={"/setpoint", "/pose", "/mavlink/in"})
    except LogError as exc:
        raise CommandError(str(exc)) from None
    if sc.truncated:
        warn("log_truncated", f"{p}: {sc.truncated}; using what was read")
    sp = sc.payloads("/setpoint")
    if not sp:
        raise CommandError(f"{p}: no /setpoint messages (the sticks sent): nothing to identify from")
    t_sp = np.array([t for t, _ in sp], dtype=float) / 1e9
    sticks = np.array([[d.get("x") or 0, d.get("y") or 0, d.get("r") or 0] for _, d in sp], dtype=float)
    t_sp, sticks = _sorted_unique(t_sp, sticks)
    sticks = np.clip(sticks, -STICK_MAX, STICK_MAX)
    form, form_source, problem = _form_from(sc.config(), cfg)
    if problem:
        warn("recorded_thrusters_unusable", f"{p}: {problem}; using {form_source}")

    # raw frames from the vehicle: the system sending the most position/attitude frames
    frames = sc.payloads("/mavlink/in")
    wanted = set(_MSG.values())
    frames = [(t, d) for t, d in frames if d.get("msg_id") in wanted and d.get("direction", "in") == "in"]
    by_sys: dict[int, int] = {}
    for _, d in frames:
        if d["msg_id"] != 0:
            by_sys[d.get("sysid", 0)] = by_sys.get(d.get("sysid", 0), 0) + 1
    vehicle = max(by_sys, key=by_sys.get) if by_sys else None
    decoder = mavlink.MAVLink(None)
    msgs: dict[int, list[tuple[float, Any]]] = {i: [] for i in wanted}
    bad = 0
    import base64

    for t, d in frames:
        if d.get("sysid") != vehicle:
            continue
        try:
            m = decoder.decode(bytearray(base64.b64decode(d["data"])))
        except Exception:
            bad += 1
            continue
        msgs[m.get_msgId()].append((t / 1e9, m))
    if bad:
        warn("bad_frames", f"{p}: {bad} raw frames could not be decoded and were skipped")

    def cols(msg_id: int, *names: str) -> tuple[np.ndarray, ...]:
        items = msgs[msg_id]
        t = np.array([a for a, _ in items], dtype=float)
        boot = np.array([getattr(m, "time_boot_ms", 0) for _, m in items], dtype=float)
        vals = [np.array([float(getattr(m, n)) for _, m in items]) for n in names]
        return _sorted_unique(_retime(t, boot), *vals)

    att_t, yaw, yawspeed = cols(_MSG["ATTITUDE"], "yaw", "yawspeed")
    lpn = cols(_MSG["LOCAL_POSITION_NED"], "vx", "vy")
    gpi = cols(_MSG["GLOBAL_POSITION_INT"], "vx", "vy", "hdg")
    velocity_source = ""
    if len(lpn[0]) >= 20 and len(lpn[0]) >= 0.5 * len(gpi[0]):
        t_nu, vn, ve = lpn
        velocity_source = "LOCAL_POSITION_NED vx/vy"
    elif len(gpi[0]) >= 20:
        t_nu, vn, ve = gpi[0], gpi[1] / 100.0, gpi[2] / 100.0
        velocity_source = "GLOBAL_POSITION_INT vx/vy"
    if velocity_source and len(att_t) >= 20:
        psi = np.interp(t_nu, att_t, np.unwrap(yaw))
        r = np.interp(t_nu, att_t, yawspeed)
        velocity_source += ", ATTITUDE yaw/yawspeed"
    elif velocity_source and len(gpi[0]) >= 20:
        hdg = np.where(gpi[3] == 65535, np.nan, np.radians(gpi[3] / 100.0))
        ok = np.isfinite(hdg)
        psi = np.interp(t_nu, gpi[0][ok], np.unwrap(hdg[ok]))
        r = np.gradient(_smooth_irregular(t_nu, psi), t_nu)
        velocity_source += ", GLOBAL_POSITION_INT hdg (yaw rate differentiated)"
        warn("no_attitude", f"{p}: no ATTITUDE frames: yaw rate differentiated from the heading")
    if velocity_source:
        c, s = np.cos(psi), np.sin(psi)
        nu = np.column_stack([c * vn + s * ve, -s * vn + c * ve, r])
    else:
        pose = [(t, d) for t, d in sc.payloads("/pose")
                if all(isinstance(d.get(k), (int, float)) for k in ("x", "y", "psi"))]
        if len(pose) < 20:
            raise CommandError(f"{p}: no pose: neither position/attitude frames on /mavlink/in nor /pose")
        t_nu = np.array([t for t, _ in pose], dtype=float) / 1e9
        xyz = np.array([[d["x"], d["y"], d["psi"]] for _, d in pose], dtype=float)
        t_nu, xyz = _sorted_unique(t_nu, xyz)
        x, y, psi = (_smooth_irregular(t_nu, v) for v in (xyz[:, 0], xyz[:, 1], np.unwrap(xyz[:, 2])))
        vn, ve, r = (np.gradient(v, t_nu) for v in (x, y, psi))
        c, s = np.cos(psi), np.sin(psi)
        nu = np.column_stack([c * vn + s * ve, -s * vn + c * ve, r])
        velocity_source = "/pose differentiated"
        warn("velocity_from_pose", f"{p}: no velocity frames on /mavlink/in: velocities differentiated from "
                                   "/pose (noisier)")
    hb = msgs[_MSG["HEARTBEAT"]]
    hb_t = np.array([t for t, _ in hb], dtype=float)
    hb_active = np.array([bool(m.base_mode & _ARMED) and m.custom_mode == MODE_MANUAL for _, m in hb], dtype=bool)
    hb_t, hb_active = _sorted_unique(hb_t, hb_active)
    axis_t = [t_nu, t_nu, t_nu]
    axis_v = [nu[:, 0], nu[:, 1], nu[:, 2]]
    if "ATTITUDE yaw/yawspeed" in velocity_source:
        axis_t[2], axis_v[2] = att_t, yawspeed
    return Flight(p, t_sp, sticks, t_nu, nu, hb_t, hb_active, form, form_source, velocity_source, axis_t, axis_v)


def _smooth_irregular(t: np.ndarray, x: np.ndarray, half_s: float = 0.15) -> np.ndarray:
    """Centred moving average over +-half_s (irregular samples, via cumulative sums)."""
    cs = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - half_s)
    hi = np.searchsorted(t, t + half_s, side="right")
    return (cs[hi] - cs[lo]) / np.maximum(hi - lo, 1)


# ----------------------------------------------------------------------------- the force model
def unit_wrench(sticks: np.ndarray, form: ThrustersConfig, deadband: float) -> np.ndarray:
    """ArduSub's stick -> wrench for thrust scale 1 (``ThrusterMap.wrench`` with max_thrust_n = 1,
    or the table as is), vectorised over rows of (x, y, r) sticks."""
    B = np.asarray(form.motors, dtype=float)
    pilot = np.clip(np.asarray(sticks, dtype=float), -STICK_MAX, STICK_MAX) * (form.gain / STICK_MAX)
    o = np.clip(pilot @ B.T, -1.0, 1.0)
    kind = form.curve.kind
    if kind == "table":
        pts = np.asarray(form.curve.table, dtype=float)
        thrust = np.interp(o, pts[:, 0], pts[:, 1])
    else:
        thrust = o * np.abs(o) if kind == "deadband_quadratic" else o
        thrust = np.where(np.abs(o) < deadband, 0.0, thrust)
    w = thrust @ B
    w[:, 2] *= form.yaw_arm_m
    return w


def motor_outputs(sticks: np.ndarray, form: ThrustersConfig) -> np.ndarray:
    """|motor output| per stick row and motor."""
    B = np.asarray(form.motors, dtype=float)
    pilot = np.clip(np.asarray(sticks, dtype=float), -STICK_MAX, STICK_MAX) * (form.gain / STICK_MAX)
    return np.abs(np.clip(pilot @ B.T, -1.0, 1.0))


# ----------------------------------------------------------------------------- windows
def _kernel() -> np.ndarray:
    n = max(1, round(SMOOTH_S / GRID_S))
    k = np.hanning(2 * n + 3)[1:-1]
    return k / k.sum()


def _smooth(x: np.ndarray) -> np.ndarray:
    k = _kernel()
    if x.ndim == 1:
        return np.convolve(x, k, mode="same")
    return np.column_stack([np.convolve(x[:, j], k, mode="same") for j in range(x.shape[1])])


def make_grid(f: Flight) -> Grid | None:
    t0 = max(f.t_sp[0], f.t_nu[0])
    t1 = min(f.t_sp[-1], f.t_nu[-1])
    if t1 - t0 < 10 * WINDOW_S:
        return None
    t = t0 + GRID_S * np.arange(int((t1 - t0) / GRID_S) + 1)
    nu = np.column_stack([np.interp(t, f.t_nu, f.nu[:, k]) for k in range(3)])
    mid = 0.5 * (t[:-1] + t[1:])

    def gap_ok(ts: np.ndarray, tq: np.ndarray, lag: float = 0.0) -> np.ndarray:
        i = np.searchsorted(ts, tq - lag).clip(1, len(ts) - 1)
        return (ts[i] - ts[i - 1]) <= MAX_GAP_S

    valid = gap_ok(f.t_nu, mid) & gap_ok(f.t_sp, mid)
    valid &= np.all(np.isfinite(nu[:-1]), axis=1) & np.all(np.isfinite(nu[1:]), axis=1)
    if len(f.hb_t):
        j = np.searchsorted(f.hb_t, mid, side="right") - 1
        valid &= np.where(j >= 0, f.hb_active[np.maximum(j, 0)], True)
    return Grid(t, nu, valid)


def force_cells(f: Flight, g: Grid, phi_sp: np.ndarray, delay: float) -> np.ndarray:
    """Exact average over each grid cell of the held (ZOH) unit wrench, delayed by ``delay``."""
    dt_sp = np.diff(f.t_sp, append=f.t_sp[-1])
    cum = np.vstack([np.zeros(3), np.cumsum(phi_sp[:-1] * dt_sp[:-1, None], axis=0)])
    tq = g.t - delay
    j = (np.searchsorted(f.t_sp, tq, side="right") - 1).clip(0, len(f.t_sp) - 1)
    before = tq < f.t_sp[0]
    C = cum[j] + phi_sp[j] * np.maximum(tq - f.t_sp[j], 0.0)[:, None]
    C[before] = 0.0
    return np.diff(C, axis=0) / GRID_S


@dataclass
class Rows:
    """Per axis window rows: y = dnu (smoothed), Xf = int phi, Xl = int nu, Xq = int |nu| nu, Xc coriolis."""

    y: list[np.ndarray]
    Xf: list[np.ndarray]
    Xl: list[np.ndarray]
    Xq: list[np.ndarray]
    Xc: list[np.ndarray]  # int v r, int u r, int u v (surge, sway, yaw Coriolis products)
    active_s: np.ndarray  # per axis: seconds with a non-zero force
    speed95: np.ndarray


def _windows(valid: np.ndarray) -> np.ndarray:
    """Start indices of non-overlapping windows whose cells (and kernel margin) are all valid."""
    n = round(WINDOW_S / GRID_S)
    margin = len(_kernel()) // 2 + 1
    bad = np.concatenate([[0], np.cumsum(~valid)])
    starts = np.arange(margin, len(valid) - n - margin, n)
    ok = bad[starts + n + margin] - bad[starts - margin] == 0
    return starts[ok]


class RowBuilder:
    """Window rows per axis on that axis's own velocity samples: y = nu(t_b) - nu(t_a) between
    samples (exact, no smoothing), Xf = the exact integral of the held unit wrench, and the
    damping integrals over a reconstruction of nu between samples: linear interpolation, or (given
    the current estimates) the model integrated forward from each sample with the held force,
    corrected linearly onto the next sample. The motion terms that do not depend on the force
    are computed once."""

    SUB = 5  # sub-steps per sample interval

    def __init__(self, flights: Sequence[Flight], grids: Sequence[Grid | None]):
        n_win = WINDOW_S
        self.items: list[list[tuple[Flight, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = [[], [], []]
        speeds: list[list[np.ndarray]] = [[], [], []]
        for f, g in zip(flights, grids):
            if g is None:
                continue
            for k in range(3):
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

    def rows(self, deadband: float, delay: float, model: dict[str, tuple[float, float, float]] | None = None,
             coriolis: bool = False) -> Rows:
        out: dict[str, list[list[np.ndarray]]] = {key: [[], [], []] for key in ("y", "Xf", "Xl", "Xq", "Xc")}
        active = np.zeros(3)
        phis: dict[int, np.ndarray] = {}
        for k in range(3):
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
                    ak, bk, ck = abc
                    nu = np.empty_like(tn)
                    x = v0.copy()
                    nu[..., 0] = x
                    for i in range(self.SUB):  # Heun steps of nu_dot = a phi - b nu - c |nu| nu
                        hi = h[..., i]
                        d1 = ak * Fc[..., i] - bk * x - ck * np.abs(x) * x
                        xp = x + hi * d1
                        d2 = ak * Fc[..., i] - bk * xp - ck * np.abs(xp) * xp
                        x = x + 0.5 * hi * (d1 + d2)
                        nu[..., i + 1] = x
                    nu += (v1 - x)[..., None] * frac  # onto the next sample
                q = np.abs(nu) * nu
                trap = 0.5 * h
                out["y"][k].append(v[a + iv.shape[1]] - v[a])
                out["Xf"][k].append((C[..., -1] - C[..., 0]).sum(axis=1))
                out["Xl"][k].append(((nu[..., :-1] + nu[..., 1:]) * trap).sum(axis=(1, 2)))
                out["Xq"][k].append(((q[..., :-1] + q[..., 1:]) * trap).sum(axis=(1, 2)))
                if coriolis:
                    others = [nu if j == k else np.interp(tn, f.t_nu, f.nu[:, j]) for j in range(3)]
                    pair = {0: (1, 2), 1: (0, 2), 2: (0, 1)}[k]
                    prod = others[pair[0]] * others[pair[1]]
                    out["Xc"][k].append(((prod[..., :-1] + prod[..., 1:]) * trap).sum(axis=(1, 2)))
                else:
                    out["Xc"][k].append(np.zeros(len(a)))
                active[k] += float(np.sum((np.abs(Fc) > 1e-12) * h))
        cat = {key: [np.concatenate(val[k]) if val[k] else np.zeros(0) for k in range(3)] for key, val in out.items()}
        return Rows(cat["y"], cat["Xf"], cat["Xl"], cat["Xq"], cat["Xc"], active, self.speed95)


def _cum_force(f: Flight, phi_sp: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Integral from the first setpoint to each time in ``tq`` of the held (ZOH) per-setpoint value."""
    dt_sp = np.diff(f.t_sp)
    cum = np.concatenate([[0.0], np.cumsum(phi_sp[:-1] * dt_sp)])
    j = (np.searchsorted(f.t_sp, tq, side="right") - 1).clip(0, len(f.t_sp) - 1)
    C = cum[j] + phi_sp[j] * np.maximum(tq - f.t_sp[j], 0.0)
    return np.where(tq < f.t_sp[0], 0.0, C)


# ----------------------------------------------------------------------------- per-axis fit
@dataclass
class AxisFit:
    """y = a Xf - b Xl - c Xq (+ Coriolis): a = K/m, b = lin/m, c = quad/m."""

    a: float
    b: float
    c: float
    cov: np.ndarray  # over the free ones, in order of ``free``
    free: tuple[str, ...]
    rss: float
    n: int
    r2_eq: float


def fit_axis(y: np.ndarray, Xf: np.ndarray, Xl: np.ndarray, Xq: np.ndarray, *,
             a: float | None = None, lin: float | None = None, quad: float | None = None,
             K: float | None = None, m: float | None = None) -> AxisFit | None:
    """Least squares for one axis. Fixed quantities: ``a`` (K/m known), ``lin``/``quad`` (the
    physical damping, kept), which need ``m`` (when a is free only under a known K: b = lin a / K)."""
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
    return AxisFit(float(a_v), float(b_v), float(c_v), cov, tuple(free), rss, n, 1.0 - rss / tss)


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(abs(a @ b) / (na * nb)) if na > 0 and nb > 0 else 1.0


# ----------------------------------------------------------------------------- the whole fit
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


def _fit_all(rows: Rows, plan: Plan, base: dict[str, float], anchor: str, K0: float, m11_known: float | None,
             coriolis: bool, notes: list[str] | None = None,
             bounds: dict[str, float] | None = None) -> tuple[dict[str, AxisFit | None], float]:
    """Fit every fitted axis; returns the fits and the thrust scale K. A negative damping estimate
    is set to 0 (``notes``; ``bounds``: its unconstrained standard uncertainty)."""
    fits: dict[str, AxisFit | None] = {}
    m_est = (base["m11"], base["m22"], base["m33"])
    K = K0
    for _ in range(3 if coriolis else 1):
        fits = {}
        order = ["surge", "sway", "yaw"]
        K = K0
        for name in order:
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
                               K=None if mass_axis else K, m=m_known)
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
        m_est = tuple(_phys_m(fits[n], K, base[AXIS_PARAMS[n][0]], n, anchor, m11_known) for n in AXES)
    return fits, K


def _phys_m(fit: AxisFit | None, K: float, keep: float, name: str, anchor: str, m11: float | None) -> float:
    if fit is None:
        return keep
    if anchor == "mass" and name == "surge":
        return float(m11)
    return K / fit.a if fit.a > 0 else keep


def _cost(rows: Rows, plan: Plan, base: dict[str, float], anchor: str, K0: float, m11: float | None,
          coriolis: bool, sigma2: np.ndarray) -> float:
    fits, _ = _fit_all(rows, plan, base, anchor, K0, m11, coriolis)
    return sum(f.rss / sigma2[k] for k, f in enumerate(fits.values()) if f is not None)


def _ratios(fits: dict[str, AxisFit | None]) -> dict[str, tuple[float, float, float]]:
    """Per fitted axis (K/m, lin/m, quad/m) for the reconstruction between samples."""
    return {n: (f.a, max(f.b, 0.0), max(f.c, 0.0)) for n, f in fits.items() if f is not None and f.a > 0}


def identify_logs(paths: list[str | Path], cfg: Config, mass_kg: float | None = None,
                  coriolis: bool = False) -> dict[str, Any]:
    """Identify the model from logs (module docstring); returns the JSON object of ``auvftc identify``
    (``model`` and ``actuation`` sections for :func:`write_model`, ``parameters``, ``uncertainty``,
    ``r2``, ``residual_rms``, ``warnings``, ...). Raises CommandError on unusable input."""
    if not paths:
        raise CommandError("no logs given")
    warnings: list[dict[str, str]] = []

    def warn(name: str, message: str) -> None:
        warnings.append({"name": name, "message": message})

    flights = [read_flight(p, cfg, warn) for p in paths]
    form, form_source = flights[0].form, flights[0].form_source
    for f in flights[1:]:
        if (f.form.gain, tuple(f.form.motors), f.form.yaw_arm_m, f.form.curve.kind) != (
                form.gain, tuple(form.motors), form.yaw_arm_m, form.curve.kind):
            warn("thruster_map_differs", f"{f.path}: another thruster map than {flights[0].path}: each log "
                                         f"is fitted with its own; the model file gets the first one's")
    table = form.curve.kind == "table"
    base: dict[str, float] = {k: float(getattr(cfg.model, k)) for k in REQUIRED_MODEL_KEYS}
    db0 = float(form.curve.deadband)
    if mass_kg is None and cfg.calibrate.mass_kg is not None:
        mass_kg, mass_src = float(cfg.calibrate.mass_kg), f"{cfg.source} (calibrate.mass_kg)"
    else:
        mass_src = "--mass"
    K_name = "table_scale" if table else "max_thrust_n"
    K_cfg = 1.0 if table else float(form.curve.max_thrust_n)

    grids = [make_grid(f) for f in flights]
    if all(g is None for g in grids):
        raise CommandError(f"too little overlapping setpoint and velocity data (need {10 * WINDOW_S:g} s) "
                           f"in {', '.join(str(p) for p in paths)}")

    # excitation per axis, from the rows at the configured dead band and no delay
    builder = RowBuilder(flights, grids)
    rows = builder.rows(db0, 0.0, None, coriolis)
    plan = Plan({}, {}, {})
    for k, name in enumerate(AXES):
        mk, lk, qk = AXIS_PARAMS[name]
        excited = rows.active_s[k] >= MIN_ACTIVE_S and rows.speed95[k] >= MIN_SPEED[k] and len(rows.y[k]) > 10
        plan.fitted[name] = bool(excited)
        plan.keep_m[name] = False
        plan.keep_lin[name] = False
        if not excited:
            warn(f"{name}_not_excited",
                 f"{name}: not excited enough ({rows.active_s[k]:.1f} s with force, speed {rows.speed95[k]:.3g} "
                 f"{VEL_UNITS[k]}; need {MIN_ACTIVE_S:g} s and {MIN_SPEED[k]:g}): keeping the config's "
                 f"{mk}, {lk}, {qk}")
        elif _cosine(rows.Xl[k], rows.Xq[k]) > DAMPING_COSINE:
            plan.keep_lin[name] = True
            warn(f"{name}_linear_damping_not_identifiable",
                 f"{name}: speed range too small to separate linear from quadratic damping: keeping the "
                 f"config's {lk} = {base[lk]:g}")
    anchor = "mass" if mass_kg is not None else "thrust"
    if anchor == "mass" and not plan.fitted["surge"]:
        warn("mass_anchor_unusable", f"surge is not excited, so the mass m11 cannot set the force scale: "
                                     f"{K_name} is taken as known instead")
        anchor = "thrust"
    if anchor == "thrust" and table:
        anchor_text = f"thrust table of {form_source} taken as known"
    elif anchor == "thrust":
        anchor_text = f"max_thrust_n = {K_cfg:g} N taken as known ({form_source})"
    else:
        anchor_text = f"m11 = {mass_kg:g} kg taken as known ({mass_src})"
    if anchor == "mass":
        base["m11"] = float(mass_kg)
    if not any(plan.fitted.values()):
        raise CommandError("no axis is excited enough to identify anything (see the warnings)")

    # noise level per axis (for weighting the axes in the nonlinear searches)
    fits, _ = _fit_all(rows, plan, base, anchor, K_cfg, mass_kg, coriolis)
    ratios = _ratios(fits)  # the model between samples, from here on
    fits, _ = _fit_all(builder.rows(db0, 0.0, ratios, coriolis), plan, base, anchor, K_cfg, mass_kg, coriolis)
    ratios = _ratios(fits)
    sigma2 = np.array([max(f.rss / max(f.n - 3, 1), 1e-18) if f else 1.0 for f in fits.values()])

    # dead band candidates: midpoints between the distinct motor outputs that occur
    levels = np.unique(np.round(np.concatenate([motor_outputs(f.sticks, f.form).ravel() for f in flights]), 6))
    levels = levels[(levels > 0) & (levels < MAX_DEADBAND)]
    if len(levels) > 200:
        levels = np.unique(np.quantile(levels, np.linspace(0, 1, 200)))
    edges = np.concatenate([[0.0], levels])
    cands = 0.5 * (edges[:-1] + edges[1:]) if len(levels) else np.array([db0])

    def delay_search(db: float) -> tuple[float, None]:
        """Coarse grid (every other delay), then the neighbours of the best."""
        costs: dict[float, float] = {}

        def cost(d: float) -> float:
            if d not in costs:
                costs[d] = _cost(builder.rows(db, d, ratios, coriolis), plan, base, anchor, K_cfg, mass_kg,
                                 coriolis, sigma2)
            return costs[d]

        coarse = DELAYS_S[::2]
        best = int(np.argmin([cost(float(d)) for d in coarse]))
        i = int(np.flatnonzero(np.isclose(DELAYS_S, coarse[best]))[0])
        near = [float(DELAYS_S[j]) for j in (i - 1, i, i + 1) if 0 <= j < len(DELAYS_S)]
        return min(near, key=cost), None

    def db_search(delay: float) -> np.ndarray:
        return np.array([_cost(builder.rows(c, delay, ratios, coriolis), plan, base, anchor, K_cfg, mass_kg,
                               coriolis, sigma2) for c in cands])

    db = db0
    db_fit = not table
    delay, _ = delay_search(db)
    db_costs = None
    for _ in range(2):
        if not db_fit:
            break
        db_costs = db_search(delay)
        db = float(cands[int(np.argmin(db_costs))])
        new_delay, _ = delay_search(db)
        if new_delay == delay:
            break
        delay = new_delay
    db_unc = None
    if db_fit and db_costs is not None:
        i = int(np.argmin(db_costs))
        ok = db_costs <= db_costs[i] + 1.0  # delta chi^2 = 1
        lo_i, hi_i = i, i
        while lo_i > 0 and ok[lo_i - 1]:
            lo_i -= 1
        while hi_i < len(cands) - 1 and ok[hi_i + 1]:
            hi_i += 1
        lo, hi = edges[lo_i], (edges[hi_i + 1] if hi_i + 1 < len(edges) else MAX_DEADBAND)
        db = 0.5 * (lo + hi)
        db_unc = (hi - lo) / math.sqrt(12.0)
        inside = lo > 0.0  # some level with a non-zero output produced no thrust
        above = hi_i + 1 < len(edges)  # some level above it did
        if not (inside and above) or db_unc > MAX_REL_UNC * max(db, 1e-9):
            warn("deadband_not_excited",
                 f"the dead band lies between motor outputs {lo:.4g} and {hi:.4g}: no stick levels close enough "
                 f"to it on both sides (fly small steps near the dead band): keeping the config's "
                 f"deadband = {db0:g}")
            db, db_unc, db_fit = db0, None, False
            delay, _ = delay_search(db)

    # final fit: the reconstruction between samples iterated with the estimates
    for _ in range(2):
        rows = builder.rows(db, delay, ratios, coriolis)
        notes: list[str] = []
        bounds: dict[str, float] = {}
        fits, K = _fit_all(rows, plan, base, anchor, K_cfg, mass_kg, coriolis, notes, bounds)
        ratios = _ratios(fits)
    for name in AXES:  # an inertia that the data do not pin down: keep the config's
        fit = fits[name]
        if fit is not None and "a" in fit.free and not (anchor == "mass" and name == "surge"):
            ia = fit.free.index("a")
            if fit.a <= 0 or math.sqrt(fit.cov[ia, ia]) > MAX_REL_UNC * abs(fit.a):
                plan.keep_m[name] = True
                mk = AXIS_PARAMS[name][0]
                warn(f"{name}_inertia_ill_conditioned",
                     f"{name}: too few transients to identify {mk} (ill-conditioned): keeping the config's "
                     f"{mk} = {base[mk]:g}")
    if any(plan.keep_m.values()):
        notes, bounds = [], {}
        fits, K = _fit_all(rows, plan, base, anchor, K_cfg, mass_kg, coriolis, notes, bounds)

    params, unc, source = _physical(fits, plan, base, anchor, K, K_cfg, mass_kg)
    for key, std in bounds.items():
        if source.get(key) == "fitted":
            unc[key], source[key] = std, "fitted, at its bound 0"
    if anchor == "mass" and not (K > 0):
        raise CommandError("the surge fit gave a non-positive thrust scale: the log does not fit the thruster map")
    for name in AXES:
        for key in AXIS_PARAMS[name]:
            v = params[key]
            bad = not math.isfinite(v) or v < 0 or (key[0] == "m" and v <= 0)
            if bad:
                warn(f"{name}_fit_failed", f"{name}: {key} = {v:g} is not physical: keeping the config's "
                                           f"{base[key]:g}")
                params[key], unc[key], source[key] = base[key], None, "config"
    K_unc = unc.pop("K")
    params["deadband"] = db if not table else None
    unc["deadband"] = db_unc
    source["deadband"] = "fitted" if db_fit else ("config" if not table else "n/a")
    params[K_name] = K
    source[K_name] = "anchor" if anchor == "thrust" else "fitted"
    unc[K_name] = 0.0 if anchor == "thrust" else K_unc
    params["delay_s"] = delay
    unc["delay_s"] = GRID_S / math.sqrt(12.0)
    source["delay_s"] = "fitted"
    if table:
        params.pop("deadband")
        unc.pop("deadband")
        source.pop("deadband")

    r2, rms, eq_r2 = _quality(flights, grids, params, db, delay, K, coriolis, fits)
    curve: dict[str, Any] = {"kind": form.curve.kind}
    if table:
        curve["table"] = [[float(o), _round(float(t) * K)] for o, t in form.curve.table]
    else:
        curve["deadband"] = _round(db)
        curve["max_thrust_n"] = _round(K)
    model = {k: _round(params[k]) for k in REQUIRED_MODEL_KEYS}
    model.update({"m23": 0.0, "m32": 0.0, "Yr": 0.0, "Nv": 0.0, "coriolis": bool(coriolis)})
    actuation = {"map": "thrusters", "thrusters": {
        "gain": float(form.gain), "motors": [[float(v) for v in m] for m in form.motors],
        "yaw_arm_m": float(form.yaw_arm_m), "curve": curve}}
    return {
        "parameters": {k: (None if v is None else _round(v)) for k, v in params.items()},
        "uncertainty": {k: (None if v is None else _round(v)) for k, v in unc.items()},
        "source": source,
        "units": {k: UNITS.get(k, "") for k in params},
        "r2": r2, "residual_rms": rms, "residual_units": dict(zip(AXES, VEL_UNITS)), "equation_r2": eq_r2,
        "windows": {name: (fits[name].n if fits[name] else 0) for name in AXES},
        "anchor": {"kind": anchor, "text": anchor_text},
        "thrusters_from": form_source,
        "velocity_from": sorted({f.velocity_source for f in flights}),
        "coriolis": bool(coriolis),
        "notes": notes,
        "warnings": warnings,
        "logs": [str(f.path) for f in flights],
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "model": model,
        "actuation": actuation,
        "out": None,
    }


def _physical(fits: dict[str, AxisFit | None], plan: Plan, base: dict[str, float], anchor: str, K: float,
              K_cfg: float, m11: float | None) -> tuple[dict[str, float], dict[str, float | None], dict[str, str]]:
    """Physical parameters, their standard uncertainties (delta method over the fits' free
    coefficients, K from the surge fit under the mass anchor) and where each comes from."""
    free: list[tuple[str, str]] = [(n, c) for n in AXES if fits[n] is not None for c in fits[n].free]
    theta0 = np.array([getattr(fits[n], c) for n, c in free])
    blocks = [fits[n].cov for n in AXES if fits[n] is not None]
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
        for n in AXES:
            mk, lk, qk = AXIS_PARAMS[n]
            if fits[n] is None:
                out[mk], out[lk], out[qk] = base[mk], base[lk], base[qk]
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
    for n in AXES:
        for key in AXIS_PARAMS[n]:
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


def _quality(flights: Sequence[Flight], grids: Sequence[Grid | None], params: dict[str, Any],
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
        F = (K * force_cells(f, g, unit_wrench(f.sticks, f.form, db), delay)).tolist()
        nu_sim = np.full_like(g.nu, np.nan)
        state: list[float] | None = None
        for i, ok in enumerate(g.valid.tolist()):
            if not ok:
                state = None
                continue
            if state is None:
                state = [float(v) for v in g.nu[i]]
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
        meas.append(g.nu[ok])
        sim.append(nu_sim[ok])
    m_all = np.vstack(meas) if meas else np.zeros((0, 3))
    s_all = np.vstack(sim) if sim else np.zeros((0, 3))
    r2: dict[str, float | None] = {}
    rms: dict[str, float | None] = {}
    eq: dict[str, float | None] = {}
    for k, name in enumerate(AXES):
        if not len(m_all):
            r2[name] = rms[name] = None
        else:
            e = m_all[:, k] - s_all[:, k]
            tss = float(((m_all[:, k] - m_all[:, k].mean()) ** 2).sum())
            r2[name] = _round(1.0 - float(e @ e) / tss) if tss > 0 else None
            rms[name] = _round(float(np.sqrt(np.mean(e * e))))
        eq[name] = _round(fits[name].r2_eq) if fits[name] is not None else None
    return r2, rms, eq


def _round(v: float | None, digits: int = 5) -> float | None:
    if v is None or not math.isfinite(v):
        return v
    return float(f"{v:.{digits}g}")


# ----------------------------------------------------------------------------- output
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
    for name in AXES:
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


# ----------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG.mcap", help="logs of identification runs (several: one fit)")
    p.add_argument("--out", required=True, metavar="FILE", help="model file to write (a --model overlay)")
    p.add_argument("--mass", type=float, default=None, metavar="KG",
                   help="known surge inertia m11 [kg] fixing the force scale (default: calibrate.mass_kg, else "
                        "the thruster map's max_thrust_n is taken as known)")
    p.add_argument("--coriolis", action="store_true",
                   help="fit with the Coriolis term of eq. (1) (off: ArduSub has none)")


def main(args: argparse.Namespace) -> int:
    from auvftc.config import load_config

    cfg = load_config(args)
    if args.mass is not None and not (math.isfinite(args.mass) and args.mass > 0):
        raise CommandError(f"--mass: expected a positive mass [kg], got {args.mass:g}")
    result = identify_logs(list(args.logs), cfg, mass_kg=args.mass, coriolis=args.coriolis)
    write_model(result, args.out)
    for w in result["warnings"]:
        print(f"auvftc identify: warning: {w['name']}: {w['message']}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        for line in header_lines(result):
            if not line.startswith("warning:"):
                print(line)
        print(f"model file: {result['out']}")
    return 0


__all__ = ["identify_logs", "write_model", "unit_wrench", "add_arguments", "main"]
