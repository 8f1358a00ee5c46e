"""``identify_logs``: the whole identification of the package docstring, step by step: read the
flights, decide per axis what can be fitted (excitation), choose the anchor, weigh the axes by
their noise, search the dead band and the transport delay, fit the final model, turn it into
physical parameters with uncertainties, and score it by a free-run simulation."""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvftc.errors import CommandError
from auvftc.schema import HEAVE_KEYS, REQUIRED_MODEL_KEYS, Config, ThrustersConfig
from auvftc.tools.identify.fit import (
    AXIS_PARAMS,
    BUOYANCY,
    AxisFit,
    Plan,
    cosine,
    cost,
    fit_all,
    physical,
    quality,
    ratios_of,
    round_sig,
)
from auvftc.tools.identify.flight import Flight, read_flight
from auvftc.tools.identify.windows import AXES, GRID_S, WINDOW_S, RowBuilder, Rows, make_grid, motor_outputs

UNITS = {"m11": "kg", "m22": "kg", "m33": "kg m^2", "Xu": "kg/s", "Yv": "kg/s", "Nr": "kg m^2/s",
         "Xuu": "kg/m", "Yvv": "kg/m", "Nrr": "kg m^2", "mz": "kg", "Zw": "kg/s", "Zww": "kg/m", BUOYANCY: "N",
         "deadband": "", "max_thrust_n": "N", "table_scale": "", "delay_s": "s"}
VEL_UNITS = ("m/s", "m/s", "rad/s", "m/s")
DELAYS_S = np.round(np.arange(-0.1, 0.41, GRID_S), 6)  # transport delays searched [s]
MIN_ACTIVE_S = 2.0  # an axis needs this long with a non-zero force ...
MIN_SPEED = (0.05, 0.05, 0.05, 0.05)  # ... and a speed (|nu| 95th percentile) above this [m/s, m/s, rad/s, m/s]
DAMPING_COSINE = 0.995  # linear/quadratic damping columns more alike than this: not separable
MAX_REL_UNC = 0.3  # an estimate less certain than this (relative) is not used
MAX_DEADBAND = 0.5

Warn = Callable[[str, str], None]


@dataclass
class Fitter:
    """What every fit of one identification shares: the plan, the config's values (``base``: m11
    the known mass under the mass anchor), the anchor and its scale, the Coriolis switch."""

    plan: Plan
    base: dict[str, float]
    anchor: str  # "mass" (m11 known) or "thrust" (max_thrust_n / the table known)
    K_cfg: float
    mass_kg: float | None
    coriolis: bool

    def fit(self, rows: Rows, notes: list[str] | None = None,
            bounds: dict[str, float] | None = None) -> tuple[dict[str, AxisFit | None], float]:
        return fit_all(rows, self.plan, self.base, self.anchor, self.K_cfg, self.mass_kg, self.coriolis, notes,
                       bounds)

    def cost(self, rows: Rows, sigma2: np.ndarray) -> float:
        return cost(rows, self.plan, self.base, self.anchor, self.K_cfg, self.mass_kg, self.coriolis, sigma2)


def identify_logs(paths: list[str | Path], cfg: Config, mass_kg: float | None = None,
                  coriolis: bool = False) -> dict[str, Any]:
    """Identify the model from logs (package docstring); returns the JSON object of ``auvftc identify``
    (``model`` and ``actuation`` sections for :func:`write_model`, ``parameters``, ``uncertainty``,
    ``r2``, ``residual_rms``, ``warnings``, ...). Raises CommandError on unusable input."""
    if not paths:
        raise CommandError("no logs given")
    warnings: list[dict[str, str]] = []

    def warn(name: str, message: str) -> None:
        warnings.append({"name": name, "message": message})

    flights = [read_flight(p, cfg, warn) for p in paths]
    form, form_source = thruster_form(flights, warn)
    table = form.curve.kind == "table"
    base: dict[str, float] = {k: float(getattr(cfg.model, k)) for k in REQUIRED_MODEL_KEYS}
    if cfg.dof == 4:  # heave: the config's values where it is not identified (dof 4 has them all)
        base.update({k: float(getattr(cfg.model, k)) for k in HEAVE_KEYS})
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
    plan = excitation(rows, base, warn)
    anchor, anchor_text = choose_anchor(plan, mass_kg, mass_src, table, K_name, K_cfg, form_source, warn)
    if anchor == "mass":
        base["m11"] = float(mass_kg)
    if not any(plan.fitted.values()):
        raise CommandError("no axis is excited enough to identify anything (see the warnings)")
    fitter = Fitter(plan, base, anchor, K_cfg, mass_kg, coriolis)

    ratios, sigma2 = noise(fitter, builder, rows, db0)
    db, db_unc, db_fit, delay = deadband_and_delay(fitter, builder, flights, ratios, sigma2, db0, not table, warn)
    fits, K, notes, bounds = final_fit(fitter, builder, db, delay, ratios, warn)

    params, unc, source = parameters(fitter, fits, K, bounds, (db, db_unc, db_fit), delay, K_name, table, warn)
    r2, rms, eq_r2 = quality(flights, grids, params, db, delay, K, coriolis, fits)
    names = list(fits)
    return {
        "parameters": {k: (None if v is None else round_sig(v)) for k, v in params.items()},
        "uncertainty": {k: (None if v is None else round_sig(v)) for k, v in unc.items()},
        "source": source,
        "units": {k: UNITS.get(k, "") for k in params},
        "r2": r2, "residual_rms": rms, "residual_units": dict(zip(names, VEL_UNITS)), "equation_r2": eq_r2,
        "windows": {name: (fits[name].n if fits[name] else 0) for name in names},
        "anchor": {"kind": anchor, "text": anchor_text},
        "thrusters_from": form_source,
        "velocity_from": sorted({f.velocity_source for f in flights}),
        "coriolis": bool(coriolis),
        "notes": notes,
        "warnings": warnings,
        "logs": [str(f.path) for f in flights],
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        **model_sections(params, form, db, K, table, coriolis, flights[0].full_scale),
        "out": None,
    }


def thruster_form(flights: list[Flight], warn: Warn) -> tuple[ThrustersConfig, str]:
    """The thruster map form of the first flight (the model file gets it); a warning for each
    other flight flown through another one (each is fitted with its own)."""
    form, form_source = flights[0].form, flights[0].form_source
    for f in flights[1:]:
        if (f.form.gain, tuple(f.form.motors), f.form.yaw_arm_m, f.form.curve.kind, f.form.vertical,
                f.form.throttle_gain) != (form.gain, tuple(form.motors), form.yaw_arm_m, form.curve.kind,
                                          form.vertical, form.throttle_gain):
            warn("thruster_map_differs", f"{f.path}: another thruster map than {flights[0].path}: each log "
                                         f"is fitted with its own; the model file gets the first one's")
    return form, form_source


def excitation(rows: Rows, base: dict[str, float], warn: Warn) -> Plan:
    """Per axis: fitted if it was excited (time with force, speed, windows); its linear damping
    kept from the config when the speed range cannot separate it from the quadratic one."""
    plan = Plan({}, {}, {})
    for k, name in enumerate(AXES[:len(rows.y)]):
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
        elif cosine(rows.Xl[k], rows.Xq[k]) > DAMPING_COSINE:
            plan.keep_lin[name] = True
            warn(f"{name}_linear_damping_not_identifiable",
                 f"{name}: speed range too small to separate linear from quadratic damping: keeping the "
                 f"config's {lk} = {base[lk]:g}")
    return plan


def choose_anchor(plan: Plan, mass_kg: float | None, mass_src: str, table: bool, K_name: str, K_cfg: float,
                  form_source: str, warn: Warn) -> tuple[str, str]:
    """The one known quantity that sets the force scale: the mass m11 when it is given and surge
    was excited, else the thruster map's scale (``max_thrust_n`` or the thrust table); with the
    text the model file states."""
    anchor = "mass" if mass_kg is not None else "thrust"
    if anchor == "mass" and not plan.fitted["surge"]:
        warn("mass_anchor_unusable", f"surge is not excited, so the mass m11 cannot set the force scale: "
                                     f"{K_name} is taken as known instead")
        anchor = "thrust"
    if anchor == "thrust" and table:
        return anchor, f"thrust table of {form_source} taken as known"
    if anchor == "thrust":
        return anchor, f"max_thrust_n = {K_cfg:g} N taken as known ({form_source})"
    return anchor, f"m11 = {mass_kg:g} kg taken as known ({mass_src})"


def noise(fitter: Fitter, builder: RowBuilder, rows: Rows,
          db0: float) -> tuple[dict[str, tuple[float, float, float]], np.ndarray]:
    """The model between samples (per axis K/m, lin/m, quad/m) from a first fit, and each axis's
    residual variance (for weighting the axes in the nonlinear searches)."""
    fits, _ = fitter.fit(rows)
    ratios = ratios_of(fits)  # the model between samples, from here on
    fits, _ = fitter.fit(builder.rows(db0, 0.0, ratios, fitter.coriolis))
    ratios = ratios_of(fits)
    sigma2 = np.array([max(f.rss / max(f.n - 3, 1), 1e-18) if f else 1.0 for f in fits.values()])
    return ratios, sigma2


def deadband_and_delay(fitter: Fitter, builder: RowBuilder, flights: list[Flight],
                       ratios: dict[str, tuple[float, float, float]], sigma2: np.ndarray, db0: float,
                       db_fit: bool, warn: Warn) -> tuple[float, float | None, bool, float]:
    """The dead band (a 1-D search over the midpoints between the distinct motor outputs in the
    data, when ``db_fit``) and the transport delay (a grid), alternated twice; the dead band's
    uncertainty from its residual profile (delta chi^2 = 1). A dead band the data do not bracket
    keeps the config's. Returns (dead band, its uncertainty, fitted?, delay)."""
    levels = np.unique(np.round(np.concatenate([motor_outputs(f.sticks, f.form).ravel() for f in flights]), 6))
    levels = levels[(levels > 0) & (levels < MAX_DEADBAND)]
    if len(levels) > 200:
        levels = np.unique(np.quantile(levels, np.linspace(0, 1, 200)))
    edges = np.concatenate([[0.0], levels])
    cands = 0.5 * (edges[:-1] + edges[1:]) if len(levels) else np.array([db0])
    coriolis = fitter.coriolis

    def delay_search(db: float) -> float:
        """Coarse grid (every other delay), then the neighbours of the best."""
        costs: dict[float, float] = {}

        def cost_at(d: float) -> float:
            if d not in costs:
                costs[d] = fitter.cost(builder.rows(db, d, ratios, coriolis), sigma2)
            return costs[d]

        coarse = DELAYS_S[::2]
        best = int(np.argmin([cost_at(float(d)) for d in coarse]))
        i = int(np.flatnonzero(np.isclose(DELAYS_S, coarse[best]))[0])
        near = [float(DELAYS_S[j]) for j in (i - 1, i, i + 1) if 0 <= j < len(DELAYS_S)]
        return min(near, key=cost_at)

    def db_search(delay: float) -> np.ndarray:
        return np.array([fitter.cost(builder.rows(c, delay, ratios, coriolis), sigma2) for c in cands])

    db = db0
    delay = delay_search(db)
    db_costs = None
    for _ in range(2):
        if not db_fit:
            break
        db_costs = db_search(delay)
        db = float(cands[int(np.argmin(db_costs))])
        new_delay = delay_search(db)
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
            delay = delay_search(db)
    return db, db_unc, db_fit, delay


def final_fit(fitter: Fitter, builder: RowBuilder, db: float, delay: float,
              ratios: dict[str, tuple[float, float, float]],
              warn: Warn) -> tuple[dict[str, AxisFit | None], float, list[str], dict[str, float]]:
    """The fit at the found dead band and delay, the reconstruction between samples iterated with
    the estimates; an inertia the data do not pin down keeps the config's (and the axes are fitted
    again). Returns the fits, the thrust scale K, the notes and the clipped damping's
    uncertainties."""
    plan, base = fitter.plan, fitter.base
    names = list(plan.fitted)
    for _ in range(2):
        rows = builder.rows(db, delay, ratios, fitter.coriolis)
        notes: list[str] = []
        bounds: dict[str, float] = {}
        fits, K = fitter.fit(rows, notes, bounds)
        ratios = ratios_of(fits)
    for name in names:  # an inertia that the data do not pin down: keep the config's
        fit = fits[name]
        if fit is not None and "a" in fit.free and not (fitter.anchor == "mass" and name == "surge"):
            ia = fit.free.index("a")
            if fit.a <= 0 or math.sqrt(fit.cov[ia, ia]) > MAX_REL_UNC * abs(fit.a):
                plan.keep_m[name] = True
                mk = AXIS_PARAMS[name][0]
                warn(f"{name}_inertia_ill_conditioned",
                     f"{name}: too few transients to identify {mk} (ill-conditioned): keeping the config's "
                     f"{mk} = {base[mk]:g}")
    if any(plan.keep_m.values()):
        notes, bounds = [], {}
        fits, K = fitter.fit(rows, notes, bounds)
    return fits, K, notes, bounds


def parameters(fitter: Fitter, fits: dict[str, AxisFit | None], K: float, bounds: dict[str, float],
               deadband: tuple[float, float | None, bool], delay: float, K_name: str, table: bool,
               warn: Warn) -> tuple[dict[str, Any], dict[str, float | None], dict[str, str]]:
    """The physical parameters with their uncertainties and where each comes from ("fitted",
    "anchor", "config", ...); a value that is not physical keeps the config's. Raises
    CommandError when the surge fit gives no positive thrust scale under the mass anchor."""
    base, anchor = fitter.base, fitter.anchor
    db, db_unc, db_fit = deadband
    params, unc, source = physical(fits, fitter.plan, base, anchor, K, fitter.K_cfg, fitter.mass_kg)
    for key, std in bounds.items():
        if source.get(key) == "fitted":
            unc[key], source[key] = std, "fitted, at its bound 0"
    if anchor == "mass" and not (K > 0):
        raise CommandError("the surge fit gave a non-positive thrust scale: the log does not fit the thruster map")
    for name in fitter.plan.fitted:
        for key in AXIS_PARAMS[name] + ((BUOYANCY,) if name == "heave" else ()):
            v = params[key]
            bad = not math.isfinite(v) or (key != BUOYANCY and v < 0) or (key[0] == "m" and v <= 0)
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
    return params, unc, source


def model_sections(params: dict[str, Any], form: ThrustersConfig, db: float, K: float, table: bool,
                   coriolis: bool, full_scale: tuple[float, ...] | None = None) -> dict[str, Any]:
    """The model file's ``model`` and ``actuation`` sections (the identified thrust curve in the
    first flight's thruster map form; a linear map's flight: its full scale times K / K0)."""
    curve: dict[str, Any] = {"kind": form.curve.kind}
    if table:
        curve["table"] = [[float(o), round_sig(float(t) * K)] for o, t in form.curve.table]
    else:
        curve["deadband"] = round_sig(db)
        curve["max_thrust_n"] = round_sig(K)
    model = {k: round_sig(params[k]) for k in REQUIRED_MODEL_KEYS}
    model.update({"m23": 0.0, "m32": 0.0, "Yr": 0.0, "Nv": 0.0, "coriolis": bool(coriolis)})
    heave = "mz" in params  # (4-DOF)
    if heave:
        model.update({k: round_sig(params[k]) for k in HEAVE_KEYS})
    if full_scale is not None:
        scale = K / float(form.curve.max_thrust_n)
        full = [round_sig(float(v) * scale) for v in full_scale]
        return {"model": model, "actuation": {"map": "linear", "full_scale": full[:3],
                                              **({"full_scale_z": full[3]} if len(full) > 3 else {})}}
    actuation = {"map": "thrusters", "thrusters": {
        "gain": float(form.gain), "motors": [[float(v) for v in m] for m in form.motors],
        "yaw_arm_m": float(form.yaw_arm_m), "curve": curve}}
    if heave:
        actuation["thrusters"].update(vertical=[[float(v) for v in m] for m in form.vertical],
                                      throttle_gain=float(form.throttle_gain))
    return {"model": model, "actuation": actuation}
