"""The MCAP topic registry (docs/mavlink.md): topic name -> JSON schema, and payload builders.

Every payload is plain JSON data. Vectors are objects with named components, in the frame
their name says: NED pose-like vectors ``{x, y, psi}`` [m, m, rad], body velocities
``{u, v, r}`` [m/s, m/s, rad/s], body wrenches ``{x, y, n}`` [N, N, N m]; with ``dof: 4`` each has
a 4th component, the heave one: ``z`` (depth, down) [m], ``w`` [m/s], ``z`` (heave force, down) [N]
(absent in 3-DOF logs). A number that was
not finite is written as ``null`` (JSON has no NaN). ``t`` is the controller's time [s].

Foxglove well-known schemas (``foxglove.PoseInFrame``, ``foxglove.FrameTransform``,
``foxglove.LocationFix``, ``foxglove.Log``) follow github.com/foxglove/schemas
(schemas/jsonschema). Frames: ``ned`` (x north, y east, z down) hangs off Foxglove's
``map`` through the static transform of :func:`ned_frame_transform`.

Builders run on the caller's (control loop's) side and only turn numpy data into Python
floats; JSON encoding happens on the recorder's writer thread.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvftc.service.codes import FAILSAFE_CONDITIONS, Code
from auvftc.service.core.record import TickOutput

NED_FRAME = "ned"
MAP_FRAME = "map"


@dataclass(frozen=True)
class Topic:
    """One channel: its topic, schema name and JSON schema (draft 2020-12)."""

    name: str
    schema_name: str
    schema: dict[str, Any]


# ----------------------------------------------------------------------------- schema pieces
_NUM = {"type": ["number", "null"]}  # null = non-finite
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_TIME = {
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
}


def _obj(description: str, **props: dict[str, Any]) -> dict[str, Any]:
    """A closed object schema whose every property is required."""
    return {
        "type": "object",
        "description": description,
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
    }


def _vec(keys: str, description: str) -> dict[str, Any]:
    """The 3-DOF components (required) and the 4th, heave one (dof 4 only)."""
    *names, heave = keys.split()
    out = _obj(description, **{k: _NUM for k in names})
    out["properties"][heave] = _NUM
    return out


_NED = "x y psi z"
_BODY = "u v r w"
_WRENCH = "x y n z"


def _vec3_schema(description: str) -> dict[str, Any]:
    return _obj(description, x=_NUM, y=_NUM, z=_NUM)


_QUAT = _obj("unit quaternion", x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_LOG_LEVELS = {"oneOf": [{"title": n, "const": i} for i, n in enumerate(
    ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))]}


def _schema(title: str, body: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, **body}


def _t(description: str, **props: dict[str, Any]) -> dict[str, Any]:
    """An auvftc record: controller time ``t`` plus ``props``."""
    return _obj(description, t={"type": "number", "description": "controller time [s]"}, **props)


def _heave(schema: dict[str, Any], *more: str) -> dict[str, Any]:
    """``schema`` with the optional heave component ``z`` (dof 4), and ``more``."""
    for k in ("z", *more):
        schema["properties"][k] = _NUM
    return schema


def _vertical(schema: dict[str, Any]) -> dict[str, Any]:
    """``/current`` with the optional vertical component (dof 4, ``controller.current.vertical``)."""
    schema["properties"].update(
        down={"type": ["number", "null"], "description": "the vertical current that explains down_force_n at "
                                                         "the vehicle's heave velocity, + down [m/s]"},
        down_force_n={"type": ["number", "null"], "description": "the heave force the model misses (a buoyancy "
                                                                 "change, a vertical current), + down [N]"},
        down_uncertainty_n={"type": ["number", "null"], "description": "the RMS wander of down_force_n about its "
                                                                       "running mean [N]"})
    return schema


_RAW = _obj(
    "one raw MAVLink frame",
    data={"type": "string", "contentEncoding": "base64", "description": "the frame's bytes"},
    len=_INT, msg_id=_INT, name=_STR, sysid=_INT, compid=_INT,
    direction={"enum": ["in", "out"]},
)

_SPECS: list[tuple[str, str, dict[str, Any]]] = [
    ("/pose", "auvftc.Pose", _heave(_t("measured pose used by the controller, NED [m, m, rad]; z: the depth "
                                       "[m, down] (dof 4)", **{k: _NUM for k in _NED.split()[:3]}))),
    ("/pose_foxglove", "foxglove.PoseInFrame", _obj(
        "the pose as used, for Foxglove's 3D panel",
        timestamp=_TIME, frame_id=_STR,
        pose=_obj("pose", position=_vec3_schema("position [m]"), orientation=_QUAT))),
    ("/reference", "auvftc.Reference", _t(
        "reference eta_d (psi unwrapped) and its derivative",
        eta_d=_vec(_NED, "reference [m, m, rad]"),
        eta_d_dot=_vec(_NED, "reference rate [m/s, m/s, rad/s]"))),
    ("/observer", "auvftc.Observer", _t(
        "NN state observer (6)",
        eta_hat=_vec(_NED, "estimated pose (psi unwrapped)"),
        nu_hat=_vec(_BODY, "estimated body velocity"))),
    ("/command_filter", "auvftc.CommandFilter", _t(
        "finite-time command filter (15)-(17)",
        alpha1=_vec(_BODY, "virtual control (21)"),
        x2c=_vec(_BODY, "filtered virtual control X_2c"),
        x2c_dot=_vec(_BODY, "its derivative"))),
    ("/compensation", "auvftc.Compensation", _t(
        "compensation signals (19), (20) and errors (14), (18)",
        xi1=_vec(_NED, "xi1"), xi2=_vec(_BODY, "xi2"),
        z1=_vec(_NED, "z1"), z2=_vec(_BODY, "z2"))),
    ("/tracking_error", "auvftc.TrackingError", _heave(_t(
        "x, y, psi: measured tracking error e = [x - xd, y - yd, wrap(psi - psid)] of the pose the "
        "controller used; true: the same for the vehicle's true pose where the recorder knows it "
        "(offline simulation), else null (SITL logs carry the truth on /truth); z: the depth's (dof 4)",
        **{k: _NUM for k in _NED.split()[:3]},
        true={"oneOf": [_vec(_NED, "true tracking error [m, m, rad]"), {"type": "null"}]}))),
    ("/tau", "auvftc.Tau", _t(
        "body wrench before and after saturation",
        commanded=_vec(_WRENCH, "controller output [N, N, N m]"),
        applied=_vec(_WRENCH, "after saturation / failsafe [N, N, N m]"),
        limits={"oneOf": [_vec(_WRENCH, "saturation limits"), {"type": "null"}]},
        saturated=_BOOL)),
    ("/nn", "auvftc.NN", _t("RBF network and controller state", theta_norm=_NUM, hold=_BOOL,
                            finite=_BOOL, controller=_STR)),
    ("/current", "auvftc.Current", _vertical(_t(
        "the estimated water current (controller.current), earth frame: where it flows to; every tick "
        "while the estimate is on",
        north={"type": ["number", "null"], "description": "north component [m/s]"},
        east={"type": ["number", "null"], "description": "east component [m/s]"},
        speed={"type": ["number", "null"], "description": "[m/s]"},
        direction_deg={"type": ["number", "null"], "description": "where it flows to, from north clockwise, "
                                                                  "0..360 [deg]"},
        uncertainty={"type": ["number", "null"], "description": "the RMS wander of the estimate about its running "
                                                                "mean (controller.current.uncertainty_s) [m/s]"}))),
    ("/loop", "auvftc.Loop", _obj(
        "control loop timing",
        tick=_INT, t_sched_ns=_INT,
        lateness_ms={"type": "number", "description": "tick start - scheduled start [ms]"},
        compute_us={"type": "number", "description": "tick compute time [us]"},
        missed={"type": "integer", "minimum": 0, "description": "deadlines skipped before"},
        trigger={"type": "string", "enum": ["deadline", "pose"],
                 "description": "what started the tick: its deadline, or a fresh pose (controller.schedule: pose); "
                                "t_sched_ns and lateness_ms are against it"})),
    ("/setpoint", "auvftc.Setpoint", _obj(
        "the MANUAL_CONTROL sent to the vehicle (stick units, -1000..1000; z 0..1000)",
        t={"type": "number", "description": "service clock [s]"}, x=_INT, y=_INT, z=_INT, r=_INT,
        tracking={"type": "boolean", "description": "the controller's output (false: neutral)"})),
    ("/failsafe", "auvftc.Failsafe", _obj(
        "failsafe state transition",
        **{"from": _STR}, to=_STR,
        reason={"type": "string", "description": "the active conditions, comma separated (clear: none)"},
        code={"enum": [c.value for c in (*FAILSAFE_CONDITIONS, Code.CLEAR)],
              "description": "the first active condition in the failsafe's order, or clear (docs/mavlink.md)"},
        codes={"type": "array", "items": {"enum": [c.value for c in FAILSAFE_CONDITIONS]},
               "description": "every active condition, in the failsafe's order"})),
    ("/mavlink/in", "auvftc.MavlinkFrame", _RAW),
    ("/mavlink/out", "auvftc.MavlinkFrame", _RAW),
    ("/truth", "auvftc.Truth", _heave(_t(
        "simulator ground truth (observer scoring only); z, w: depth [m] and heave velocity [m/s] (dof 4)",
        **{k: _NUM for k in (*_NED.split()[:3], *_BODY.split()[:3])}), "w")),
    ("/origin", "auvftc.Origin", _obj(
        "the service's NED frame: the controller's (x, y) = NED of the fix about (lat_deg, lon_deg) "
        "+ (north_m, east_m); written when tracking starts and at every re-anchor",
        lat_deg=_NUM, lon_deg=_NUM,
        north_m={"type": "number", "description": "offset added after an origin reset [m]"},
        east_m={"type": "number", "description": "offset added after an origin reset [m]"},
        reason=_STR)),
    ("/relocation", "auvftc.Relocation", _obj(
        "a relocation the pose gate accepted: the fixes' step off the prediction, and the offset the "
        "reference (the mission) carries from then on (relative frame; zero in an absolute one)",
        step=_vec(_NED, "[m, m, rad]"), reference_offset=_vec(_NED, "added to the mission's eta_d [m, m, rad]"),
        shifted=_BOOL)),
    ("/vehicle_time", "auvftc.VehicleTime", _obj(
        "the vehicle clock against the service's, after each TIMESYNC reply: a sample stamped "
        "time_boot_ms was taken at service time time_boot_ms - offset",
        offset_ms=_NUM, uncertainty_ms=_NUM, drift_ppm=_NUM, rtt_ms=_NUM, source=_STR,
        samples=_INT)),
    ("/location", "foxglove.LocationFix", _obj(
        "GLOBAL_POSITION_INT as a fix",
        timestamp=_TIME, frame_id=_STR, latitude=_NUM, longitude=_NUM, altitude=_NUM,
        position_covariance={"type": "array", "items": {"type": "number"},
                             "minItems": 9, "maxItems": 9},
        position_covariance_type={"enum": [0, 1, 2, 3]})),
    ("/log", "foxglove.Log", _obj(
        "text: events, STATUSTEXT",
        timestamp=_TIME, level=_LOG_LEVELS, message=_STR, name=_STR, file=_STR,
        line={"type": "integer", "minimum": 0},
        code={"enum": [*(c.value for c in Code), None],
              "description": "what the line reports, stable (docs/mavlink.md; null: no code); the "
                             "message is for people"})),
    ("/reference_path", "foxglove.PosesInFrame", _obj(
        "the mission's path around now (x_d, y_d; 30 s back, 60 s ahead, one pose a second), for "
        "Foxglove's 3D panel (as a line); written once a second while tracking",
        timestamp=_TIME, frame_id=_STR,
        poses={"type": "array", "items": _obj("pose", position=_vec3_schema("position [m]"),
                                               orientation=_QUAT)})),
    ("/tf", "foxglove.FrameTransform", _obj(
        "static transform map -> ned",
        timestamp=_TIME, parent_frame_id=_STR, child_frame_id=_STR,
        translation=_vec3_schema("translation [m]"), rotation=_QUAT)),
]

TOPICS: dict[str, Topic] = {
    name: Topic(name, schema_name, _schema(schema_name, body)) for name, schema_name, body in _SPECS
}


# ----------------------------------------------------------------------------- builders
def _f(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _named(keys: tuple[str, ...], vec: Any) -> dict[str, float | None]:
    """A 3-vector (4-DOF: a 4-vector) as an object with the components ``keys`` names."""
    v = vec.tolist() if isinstance(vec, np.ndarray) else [float(c) for c in vec]
    fin = math.isfinite
    return {k: c if fin(c) else None for k, c in zip(keys, v)}


_NED_K = ("x", "y", "psi", "z")
_BODY_K = ("u", "v", "r", "w")
_WRENCH_K = ("x", "y", "n", "z")


def stamp(t_ns: int) -> dict[str, int]:
    """Foxglove ``time`` from integer nanoseconds."""
    sec, nsec = divmod(max(int(t_ns), 0), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(psi: float) -> dict[str, float | None]:
    """Rotation by ``psi`` about the NED z (down) axis, as a Foxglove quaternion."""
    half = 0.5 * float(psi)
    return {"x": 0.0, "y": 0.0, "z": _f(math.sin(half)), "w": _f(math.cos(half))}


# the topics of one control tick, as tick_messages writes them (and /current with the estimate on)
TICK_TOPICS = ("/pose", "/pose_foxglove", "/reference", "/observer", "/command_filter", "/compensation",
               "/tracking_error", "/tau", "/nn")


def current_message(t: float, north: float, east: float, uncertainty: float,
                    *vertical: float) -> dict[str, Any]:
    """``/current``: the estimate (north, east [m/s]) as components, speed and direction; dof 4 with the
    vertical component (``vertical`` = down [m/s], its heave force and that force's uncertainty [N])."""
    out = {"t": float(t), "north": _f(north), "east": _f(east), "speed": _f(math.hypot(north, east)),
           "direction_deg": _f(math.degrees(math.atan2(east, north)) % 360.0), "uncertainty": _f(uncertainty)}
    if vertical:
        out.update(zip(("down", "down_force_n", "down_uncertainty_n"), map(_f, vertical)))
    return out


def tick_messages(tick: TickOutput, t_ns: int | None = None,
                  limits: Any = None) -> list[tuple[str, dict[str, Any]]]:
    """One control tick as ``(topic, payload)`` pairs.

    ``t_ns`` (service clock) stamps the Foxglove pose, default ``tick.t``; ``limits`` are the
    saturation limits [N, N, N m] (None when saturation is off or unknown).
    """
    t = float(tick.t)
    e_true = getattr(tick, "e_true", None)
    if t_ns is None:
        t_ns = round(t * 1e9)
    pose = _named(_NED_K, tick.eta)
    x, y, psi, z = pose["x"], pose["y"], pose["psi"], pose.get("z", 0.0)
    current = getattr(tick, "current", None)
    extra = [] if current is None else [("/current", current_message(t, *current))]
    return [
        ("/pose", {"t": t, **pose}),
        ("/pose_foxglove", {
            "timestamp": stamp(t_ns), "frame_id": NED_FRAME,
            "pose": {"position": {"x": x, "y": y, "z": z},
                     "orientation": yaw_quaternion(psi if psi is not None else 0.0)}}),
        ("/reference", {"t": t, "eta_d": _named(_NED_K, tick.eta_d),
                        "eta_d_dot": _named(_NED_K, tick.eta_d_dot)}),
        ("/observer", {"t": t, "eta_hat": _named(_NED_K, tick.eta_hat),
                       "nu_hat": _named(_BODY_K, tick.nu_hat)}),
        ("/command_filter", {"t": t, "alpha1": _named(_BODY_K, tick.alpha1),
                             "x2c": _named(_BODY_K, tick.x2c),
                             "x2c_dot": _named(_BODY_K, tick.x2c_dot)}),
        ("/compensation", {"t": t, "xi1": _named(_NED_K, tick.xi1),
                           "xi2": _named(_BODY_K, tick.xi2),
                           "z1": _named(_NED_K, tick.z1), "z2": _named(_BODY_K, tick.z2)}),
        ("/tracking_error", {"t": t, **_named(_NED_K, tick.e),
                             "true": None if e_true is None else _named(_NED_K, e_true)}),
        ("/tau", {"t": t, "commanded": _named(_WRENCH_K, tick.tau_cmd),
                  "applied": _named(_WRENCH_K, tick.tau),
                  "limits": None if limits is None else _named(_WRENCH_K, limits),
                  "saturated": bool(tick.saturated)}),
        ("/nn", {"t": t, "theta_norm": _f(tick.theta_norm), "hold": bool(tick.hold),
                 "finite": bool(getattr(tick, "finite", True)),
                 "controller": str(tick.controller)}),
        *extra,
    ]


def reference_path_message(t_ns: int, points: list[tuple[float, float]]) -> dict[str, Any]:
    """``/reference_path``: (x, y) points [m] as a Foxglove pose array in the ``ned`` frame."""
    heading = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    return {"timestamp": stamp(t_ns), "frame_id": NED_FRAME,
            "poses": [{"position": {"x": _f(x), "y": _f(y), "z": 0.0}, "orientation": heading} for x, y in points]}


def loop_message(tick: int, t_sched_ns: int, lateness_ms: float, compute_us: float,
                 missed: int = 0, trigger: str = "deadline") -> dict[str, Any]:
    """``/loop``: tick index, scheduled start, lateness, compute time, deadlines skipped, trigger."""
    return {"tick": int(tick), "t_sched_ns": int(t_sched_ns),
            "lateness_ms": float(lateness_ms), "compute_us": float(compute_us),
            "missed": int(missed), "trigger": trigger}


def setpoint_message(t: float, msg: Any, tracking: bool) -> dict[str, Any]:
    """``/setpoint``: one MANUAL_CONTROL as sent."""
    return {"t": float(t), "x": int(msg.x), "y": int(msg.y), "z": int(msg.z), "r": int(msg.r),
            "tracking": bool(tracking)}


def failsafe_message(from_state: str, to_state: str, reason: str,
                     codes: tuple[str, ...] = ()) -> dict[str, Any]:
    """``/failsafe``: one state transition, its conditions as codes (``codes.Code``)."""
    codes = [str(c) for c in codes]
    return {"from": str(from_state), "to": str(to_state), "reason": str(reason),
            "code": codes[0] if codes else Code.CLEAR.value, "codes": codes}


def truth_message(t: float, eta: Any, nu: Any) -> dict[str, Any]:
    """``/truth``: simulator ground truth pose [x, y, psi] and body velocity [u, v, r] (4-DOF: with z, w)."""
    return {"t": float(t), **_named(_NED_K, eta), **_named(_BODY_K, nu)}


def origin_message(lat_deg: float, lon_deg: float, offset: tuple[float, float],
                   reason: str) -> dict[str, Any]:
    """``/origin``: the NED origin and offset the controller's positions are relative to."""
    return {"lat_deg": float(lat_deg), "lon_deg": float(lon_deg), "north_m": float(offset[0]),
            "east_m": float(offset[1]), "reason": reason}


def relocation_message(step: Any, reference_offset: Any, shifted: bool) -> dict[str, Any]:
    """``/relocation``: the step and the reference's offset after it."""
    return {"step": _named(_NED_K, step), "reference_offset": _named(_NED_K, reference_offset),
            "shifted": bool(shifted)}


def vehicle_time_message(est: Any, rtt_ns: int) -> dict[str, Any]:
    """``/vehicle_time``: a ``timesync.TimeEstimate`` and the round trip that updated it."""
    return {"offset_ms": est.offset_ns / 1e6, "uncertainty_ms": est.uncertainty_ns / 1e6,
            "drift_ppm": est.drift_ppm, "rtt_ms": rtt_ns / 1e6, "source": est.source,
            "samples": est.samples}


def location_message(t_ns: int, lat_e7: int, lon_e7: int, alt_mm: int) -> dict[str, Any]:
    """``/location``: a ``foxglove.LocationFix`` from GLOBAL_POSITION_INT fields."""
    return {"timestamp": stamp(t_ns), "frame_id": NED_FRAME,
            "latitude": lat_e7 * 1e-7, "longitude": lon_e7 * 1e-7, "altitude": alt_mm * 1e-3,
            "position_covariance": [0.0] * 9, "position_covariance_type": 0}


LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def log_message(t_ns: int, text: str, level: str = "info", name: str = "auvftc",
                code: str | None = None) -> dict[str, Any]:
    """``/log``: a ``foxglove.Log`` line (events, STATUSTEXT) with its ``code`` (``codes.Code``)."""
    return {"timestamp": stamp(t_ns), "level": LOG_LEVELS.get(level, 0), "message": str(text),
            "name": name, "file": "", "line": 0, "code": None if code is None else str(code)}


def raw_frame_message(direction: str, data: bytes, msg_id: int, sysid: int, compid: int,
                      name: str) -> dict[str, Any]:
    """``/mavlink/in`` or ``/mavlink/out``: one frame as base64."""
    return {"data": base64.b64encode(data).decode("ascii"), "len": len(data),
            "msg_id": int(msg_id), "name": name, "sysid": int(sysid), "compid": int(compid),
            "direction": direction}


def ned_frame_transform(t_ns: int) -> dict[str, Any]:
    """``/tf``: ``map`` -> ``ned``. A half turn about (1, 1, 0)/sqrt 2 maps N, E, D onto
    Foxglove's y, x, -z (ENU), so NED data shows the right way up."""
    h = math.sqrt(0.5)
    return {"timestamp": stamp(t_ns), "parent_frame_id": MAP_FRAME, "child_frame_id": NED_FRAME,
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": {"x": h, "y": h, "z": 0.0, "w": 0.0}}
