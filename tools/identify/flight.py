"""One identification log read back: the sticks sent, the body velocities measured and the
vehicle's armed/MANUAL state (raw ``/mavlink/in`` frames; ``/pose`` differentiated when there are
none). ``/truth`` is never read. With ``dof: 4`` also the z stick and the heave velocity (the
velocity source's vz, down positive), not used where the depth (its z / relative_alt) is
shallower than half of ``calibrate.min_depth_m`` (the vehicle may be breaking the surface, where
its buoyancy is not the submerged one)."""

from __future__ import annotations

import base64
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from auvftc.contract import STICK_MAX, Z_NEUTRAL
from auvftc.errors import CommandError
from auvftc.schema import Config, ThrustCurve, ThrustersConfig
from auvftc.service import decode
from auvftc.service.core.thrusters import actuator

_MSG = {name: decode.msg_id(name) for name in ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")}


@dataclass
class Flight:
    """One log's series on its own clock [s]."""

    path: Path
    t_sp: np.ndarray  # setpoint times
    sticks: np.ndarray  # (n, 3) stick x, y, r; 4-DOF (n, 4): and z
    t_nu: np.ndarray  # velocity sample times
    nu: np.ndarray  # (n, 3) body u, v, r; 4-DOF (n, 4): and w (nan near the surface)
    hb_t: np.ndarray  # heartbeat times (empty: unknown, taken as active)
    hb_active: np.ndarray  # armed and MANUAL
    form: ThrustersConfig  # the thruster map the sticks went through (gain, mixer, curve kind)
    form_source: str
    velocity_source: str
    axis_t: list[np.ndarray] = field(default_factory=list)  # per axis: its own sample times ...
    axis_v: list[np.ndarray] = field(default_factory=list)  # ... and values (yaw: ATTITUDE's rate)
    full_scale: tuple[float, ...] | None = None  # a linear map's (form: its equivalent); None: thrusters


def _retime(log_s: np.ndarray, boot_ms: np.ndarray) -> np.ndarray:
    """Sample times on the log clock from the vehicle's ``time_boot_ms`` (no receive jitter): the
    median log - boot offset per stretch of one continuous vehicle clock, split where the
    service's rule sees a reboot or a clock step (``decode.discontinuity``, on the log clock);
    the uint32 wrap is unwrapped."""
    if len(boot_ms) == 0 or not np.any(boot_ms):
        return log_s
    boot = np.empty(len(boot_ms))
    starts = []
    newest, t_newest, unwrap = int(boot_ms[0]), float(log_s[0]), 0
    for i, raw in enumerate(boot_ms.astype(np.int64).tolist()):
        gap = decode.stamp_gap(newest, raw)
        if i and decode.discontinuity(gap, raw, max(0.0, log_s[i] - t_newest) * 1e3) is not None:
            starts.append(i)
            newest, t_newest, unwrap = raw, float(log_s[i]), 0
        elif gap > 0:
            if raw < newest:
                unwrap += decode.BOOT_WRAP_MS  # (the wrap: the gap is positive across it)
            newest, t_newest = raw, float(log_s[i])
        boot[i] = (raw + unwrap) / 1e3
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


def linear_form(full_scale: tuple[float, ...]) -> ThrustersConfig:
    """The thruster map form that turns sticks into exactly the linear map's wrench (``actuation.map:
    linear``, ``LinearMap``): one motor per axis, linear curve, no dead band, thrust scale K0 = the
    largest force full scale (no motor output past 1; a motor factor enters the mixer twice, hence
    the square roots; the yaw arm carries the moment's scale; a vertical factor once); K / K0 scales
    ``full_scale``."""
    fx, fy, fr = (float(v) for v in full_scale[:3])
    k0 = max(fx, fy, *(float(v) for v in full_scale[3:]))
    vertical = ((-float(full_scale[3]) / k0, 0.0),) if len(full_scale) > 3 else ()
    return ThrustersConfig(gain=1.0, motors=((np.sqrt(fx / k0), 0.0, 0.0), (0.0, np.sqrt(fy / k0), 0.0),
                                             (0.0, 0.0, 1.0)),
                           yaw_arm_m=fr / k0, curve=ThrustCurve(kind="linear", deadband=0.0, max_thrust_n=k0),
                           vertical=vertical or ((0.0, 0.0),), throttle_gain=1.0)


def _full_scale(act: Any, dof: int) -> tuple[float, ...]:
    """The linear map's wrench at full stick (``thrusters.actuator``'s, with heave in 4-DOF)."""
    return tuple(float(v) for v in actuator(act, dof).full)


def _form_from(recorded: dict[str, Any] | None, cfg: Config
               ) -> tuple[ThrustersConfig, str, str | None, tuple[float, ...] | None]:
    """The thruster map form: the log's recorded config when present (validated), else ``cfg``'s;
    a linear map (``actuation.map: linear``) as its equivalent form, with its full scale, unless
    ``plant.thrusters`` says the vehicle has thrusters all the same (bluerov2_naive: a linear map on
    ArduSub's thrusters; the SITL plant's rule, ``sim_bridge.ardusub._pilot_map``)."""
    from auvftc import config as config_mod

    if recorded:
        act = recorded.get("actuation") or {}
        thr = act.get("thrusters")
        if isinstance(thr, dict) or act.get("map") == "linear":
            try:
                keys = {k: act[k] for k in ("map", "full_scale", "full_scale_z", "thrusters") if k in act}
                loaded = config_mod.loads(yaml.safe_dump({"actuation": keys}), "recorded config").actuation
                if loaded.map == "linear" and not (recorded.get("plant") or {}).get("thrusters"):
                    full = _full_scale(loaded, cfg.dof)
                    return linear_form(full), "the log's recorded config (linear map)", None, full
                return loaded.thrusters, "the log's recorded config", None, None
            except config_mod.ConfigError as exc:
                form, source, _, full = _form_from(None, cfg)
                return form, source, f"the log's recorded thruster map is not usable ({exc.problems[0]})", full
    if cfg.actuation.map == "linear" and cfg.plant.thrusters is None:
        full = _full_scale(cfg.actuation, cfg.dof)
        return linear_form(full), f"{cfg.source} (actuation: linear map)", None, full
    return cfg.actuation.thrusters, f"{cfg.source} (actuation.thrusters)", None, None


def read_flight(path: str | Path, cfg: Config, warn: Callable[[str, str], None]) -> Flight:
    """Sticks, body velocities and vehicle state of one MCAP log (CommandError on bad input)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from auvftc.tools.logs.logread import LogError, scan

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
    heave = cfg.dof == 4
    cols_sp = [[d.get("x") or 0, d.get("y") or 0, d.get("r") or 0] + ([d.get("z", Z_NEUTRAL)] if heave else [])
               for _, d in sp]
    sticks = np.array(cols_sp, dtype=float)
    t_sp, sticks = _sorted_unique(t_sp, sticks)
    sticks[:, :3] = np.clip(sticks[:, :3], -STICK_MAX, STICK_MAX)
    if heave:
        sticks[:, 3] = np.clip(sticks[:, 3], 0, 2 * Z_NEUTRAL)
    form, form_source, problem, full_scale = _form_from(sc.config(), cfg)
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
    lpn = cols(_MSG["LOCAL_POSITION_NED"], "vx", "vy", "vz", "z")
    gpi = cols(_MSG["GLOBAL_POSITION_INT"], "vx", "vy", "hdg", "vz", "relative_alt")
    velocity_source = ""
    w = depth = None
    if len(lpn[0]) >= 20 and len(lpn[0]) >= 0.5 * len(gpi[0]):
        t_nu, vn, ve, w, depth = lpn
        velocity_source = "LOCAL_POSITION_NED vx/vy" + ("/vz, z" if heave else "")
    elif len(gpi[0]) >= 20:
        t_nu, vn, ve = gpi[0], gpi[1] / 100.0, gpi[2] / 100.0
        w, depth = gpi[4] / 100.0, -gpi[5] / 1000.0
        velocity_source = "GLOBAL_POSITION_INT vx/vy" + ("/vz, relative_alt" if heave else "")
    if velocity_source and len(att_t) >= 20:
        psi = np.interp(t_nu, att_t, np.unwrap(yaw))
        r = np.interp(t_nu, att_t, yawspeed)
        velocity_source += ", ATTITUDE yaw/yawspeed"
    elif velocity_source and len(gpi[0]) >= 20:
        hdg = np.where(gpi[3] == decode.HDG_UNKNOWN, np.nan, np.radians(gpi[3] / 100.0))
        ok = np.isfinite(hdg)
        psi = np.interp(t_nu, gpi[0][ok], np.unwrap(hdg[ok]))
        r = np.gradient(_smooth_irregular(t_nu, psi), t_nu)
        velocity_source += ", GLOBAL_POSITION_INT hdg (yaw rate differentiated)"
        warn("no_attitude", f"{p}: no ATTITUDE frames: yaw rate differentiated from the heading")
    if velocity_source:
        c, s = np.cos(psi), np.sin(psi)
        nu = np.column_stack([c * vn + s * ve, -s * vn + c * ve, r])
        if heave:  # the heave velocity where the vehicle is submerged
            nu = np.column_stack([nu, np.where(depth >= 0.5 * cfg.calibrate.min_depth_m, w, np.nan)])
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
        if heave:
            nu = np.column_stack([nu, np.full(len(nu), np.nan)])
            warn("no_heave_frames", f"{p}: no LOCAL_POSITION_NED / GLOBAL_POSITION_INT frames: heave not measured")
    hb = msgs[_MSG["HEARTBEAT"]]
    hb_t = np.array([t for t, _ in hb], dtype=float)
    hb_active = np.array([decode.heartbeat(m).active for _, m in hb], dtype=bool)
    hb_t, hb_active = _sorted_unique(hb_t, hb_active)
    axis_t = [t_nu] * nu.shape[1]
    axis_v = [nu[:, k] for k in range(nu.shape[1])]
    if "ATTITUDE yaw/yawspeed" in velocity_source:
        axis_t[2], axis_v[2] = att_t, yawspeed
    return Flight(p, t_sp, sticks, t_nu, nu, hb_t, hb_active, form, form_source, velocity_source, axis_t, axis_v,
                  full_scale)


def _smooth_irregular(t: np.ndarray, x: np.ndarray, half_s: float = 0.15) -> np.ndarray:
    """Centred moving average over +-half_s (irregular samples, via cumulative sums)."""
    cs = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - half_s)
    hi = np.searchsorted(t, t + half_s, side="right")
    return (cs[hi] - cs[lo]) / np.maximum(hi - lo, 1)

