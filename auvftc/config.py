"""Configuration loading and validation: YAML -> the frozen dataclasses of :mod:`auvftc.schema`.

One schema serves every command: a YAML file overrides any subset of the defaults, so
``config/sitl_paper.yaml`` configures both the plant (``sim``) and the service (``run``).
Overlay files (``--model FILE``: a ``model`` section and optionally ``actuation``) are merged
key by key over the main file before validation. Every problem is reported at once, each with
its file, line and key path::

    config/bad.yaml:12: controller.r: expected a number with 0 < r < 1, got 1.5

:func:`replace` changes keys of a loaded config and validates the result the same way. The
conversion of YAML nodes to the dataclasses (types, bounds, unknown keys) is
:mod:`auvftc.config_build`; the checks that involve several keys are here.

What a file made of several (a campaign's scenario with its gains file and ``set`` keys) uses,
the steps :func:`load` takes: :func:`read_text`, :func:`compose` (any YAML) or :func:`sections`
(a config file's mapping), :func:`merge` (an overlay onto it), :func:`validate` (the whole as one
config, every problem at its own file's line).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from auvftc.config_build import Problems, build, describe, scalar
from auvftc.connection import connection_problem
from auvftc.schema import (
    LINK_FAULT_KINDS,
    REQUIRED_HEAVE_KEYS,
    REQUIRED_MODEL_KEYS,
    SENSOR_FAULT_KINDS,
    Config,
    ThrustersConfig,
)


# --------------------------------------------------------------------------- loading
class ConfigError(Exception):
    """Every problem found in one config file, each 'file:line: key: expected ..., got ...'."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


def _cross_checks(cfg: Config, probs: Problems) -> None:
    """Checks that involve more than one key."""
    c = cfg.controller
    if c.rate_hz > cfg.plant.rate_hz:
        probs.add_cross(("controller.rate_hz", "plant.rate_hz"),
                        f"expected <= plant.rate_hz ({cfg.plant.rate_hz:g}), got {c.rate_hz:g}")
    for name in ("u_grid", "v_grid", "r_grid", "w_grid"):
        lo, hi, n = getattr(cfg.observer.rbf, name)
        if not (hi > lo and n >= 1 and float(n).is_integer()):
            probs.add_cross((f"observer.rbf.{name}",),
                            f"expected [lo, hi, count] with hi > lo and an integer count >= 1, got {[lo, hi, n]}")
    if cfg.trajectory.kind == "waypoints" and len(cfg.trajectory.waypoints) < 2:
        probs.add_cross(("trajectory.waypoints", "trajectory.kind"),
                        f"expected at least 2 waypoints for kind: waypoints, got {len(cfg.trajectory.waypoints)}")
    if (cfg.link.origin_lat_deg is None) != (cfg.link.origin_lon_deg is None):
        probs.add_cross(("link.origin_lat_deg", "link.origin_lon_deg"),
                        "expected both origin_lat_deg and origin_lon_deg, or neither")
    if cfg.failsafe.stop_timeout_s <= cfg.failsafe.pose_timeout_s:
        probs.add_cross(("failsafe.stop_timeout_s", "failsafe.pose_timeout_s"),
                        f"expected > failsafe.pose_timeout_s ({cfg.failsafe.pose_timeout_s:g}), "
                        f"got {cfg.failsafe.stop_timeout_s:g}")
    for where, vessel in (("model", cfg.model), ("plant", cfg.plant)):
        if vessel.m22 * vessel.m33 - vessel.m23 * vessel.m32 <= 0:
            probs.add_cross((f"{where}.m23", f"{where}.m32", f"{where}.m22"),
                            "expected an invertible inertia: m22 m33 - m23 m32 > 0")
    _check_thrusters(cfg.actuation.thrusters, "actuation.thrusters", probs, cfg.dof)
    if cfg.plant.thrusters is not None:
        _check_thrusters(cfg.plant.thrusters, "plant.thrusters", probs, cfg.dof)
    if cfg.dof == 4:
        _check_heave(cfg, probs)
    _check_calibrate(cfg, probs)
    _check_sensor_faults(cfg, probs)
    for name in ("current_schedule", "heave_schedule"):
        times = [k.t_s for k in getattr(cfg.disturbance, name)]
        for i in range(1, len(times)):
            if times[i] < times[i - 1]:
                probs.add_cross((f"disturbance.{name}[{i}].t_s", f"disturbance.{name}"),
                                f"expected keyframe times in order (>= {times[i - 1]:g}), got {times[i]:g}")
    problem = connection_problem(cfg.link.connection)
    if problem:
        probs.add_cross(("link.connection",), problem)


# the keys that belong to one fault kind (sensors.faults), with their defaults = "not given"
FAULT_KEYS = {"jump": ("north_m", "east_m", "yaw_deg"), "nan": ("value",), "time_step": ("time_step_ms",),
              "latency": ("latency_s",), "reorder": ("latency_s", "every_n"), "loss": ("loss",)}
FAULT_KEY_DEFAULTS = {"north_m": 0.0, "east_m": 0.0, "yaw_deg": 0.0, "value": "nan", "time_step_ms": 0,
                      "latency_s": 0.0, "every_n": 3, "loss": 0.0}


def _check_sensor_faults(cfg: Config, probs: Problems) -> None:
    """Each scheduled sensor fault has a kind, a window, and the keys its kind needs (no others)."""
    for i, f in enumerate(cfg.sensors.faults):
        item = f"sensors.faults[{i}]"
        # the line of a key of this item that is in the file (a missing key has none)
        here = tuple(f"{item}.{k}" for k in ("kind", "stream", "start_s", "duration_s", *FAULT_KEY_DEFAULTS))
        for key in ("kind", "start_s", "duration_s"):
            if getattr(f, key) is None:
                what = f"one of {', '.join(SENSOR_FAULT_KINDS)}" if key == "kind" else "a number"
                probs.add_cross((f"{item}.{key}", *here), f"missing (expected {what})")
        if f.kind is None:
            continue
        given = [k for k, d in FAULT_KEY_DEFAULTS.items() if getattr(f, k) != d]
        for k in given:
            if k not in FAULT_KEYS.get(f.kind, ()):
                owner = " or ".join(kind for kind, keys in FAULT_KEYS.items() if k in keys)
                probs.add_cross((f"{item}.{k}", *here), f"only for kind {owner}, not {f.kind}")
        if f.kind in ("time_step", "latency", "reorder", "loss") and not getattr(f, key := FAULT_KEYS[f.kind][0]):
            probs.add_cross((f"{item}.{key}", *here), f"missing: kind {f.kind} needs a non-zero {key}")
        if (f.stream == "link") != (f.kind == "loss") and f.kind not in ("dropout", "latency"):
            probs.add_cross((f"{item}.stream", f"{item}.kind", *here),
                            f"stream link takes kinds {', '.join(LINK_FAULT_KINDS)}; kind loss needs stream link")
        if f.kind == "jump":
            if not given:
                probs.add_cross((f"{item}.north_m", *here),
                                "missing: kind jump needs a non-zero north_m, east_m or yaw_deg")
            elif f.stream == "yaw" and (f.north_m or f.east_m):
                probs.add_cross((f"{item}.north_m", f"{item}.east_m", *here),
                                "stream yaw (ATTITUDE) has no position: north_m/east_m need stream position or pose")


AXES = ("surge", "sway", "yaw")


def _check_heave(cfg: Config, probs: Problems) -> None:
    """dof 4: the heave parameters in plant and model, a start between the surface and the floor."""
    for where in ("plant", "model"):
        missing = [k for k in REQUIRED_HEAVE_KEYS if getattr(getattr(cfg, where), k) is None]
        if missing:
            probs.add_cross((*(f"{where}.{k}" for k in missing), where, "dof"),
                            f"missing {', '.join(missing)}: dof 4 needs the heave parameters "
                            f"{', '.join(REQUIRED_HEAVE_KEYS)} in plant and model")
    levels = cfg.trajectory.depth.levels
    times = [t for t, _ in levels]
    if times != sorted(times) or any(t < 0 or z < 0 for t, z in levels):
        probs.add_cross(("trajectory.depth.levels",),
                        "expected (t, depth) pairs with t >= 0 ascending and depth >= 0, got "
                        f"{[list(v) for v in levels]}")
    limit = cfg.failsafe.max_depth_m
    if limit is not None and any(z > limit for _, z in levels):
        probs.add_cross(("trajectory.depth.levels", "failsafe.max_depth_m"),
                        f"expected depths within failsafe.max_depth_m ({limit:g}: deeper, the failsafe sends the "
                        f"vehicle up), got {max(z for _, z in levels):g}")
    p = cfg.plant
    deepest = p.floor_depth_m - 0.5 * p.height_m
    if not 0.0 <= p.initial.z <= deepest:
        probs.add_cross(("plant.initial.z", "plant.floor_depth_m"),
                        f"expected 0 <= z <= floor_depth_m - height_m / 2 ({deepest:g}: between the surface and "
                        f"the floor), got {p.initial.z:g}")


def _check_calibrate(cfg: Config, probs: Problems) -> None:
    """A plan with something to fly, limits the pose checks let through."""
    c = cfg.calibrate
    if not c.axes or len(set(c.axes)) != len(c.axes):
        probs.add_cross(("calibrate.axes",),
                        f"expected one or more of surge, sway, yaw, heave, each once, got {list(c.axes)}")
    if "heave" in c.axes and cfg.dof != 4:
        probs.add_cross(("calibrate.axes", "dof"), "heave needs dof: 4 (a depth measurement and vertical motors)")
    if c.min_depth_m >= c.max_depth_m:
        probs.add_cross(("calibrate.min_depth_m", "calibrate.max_depth_m"),
                        f"expected < calibrate.max_depth_m ({c.max_depth_m:g}), got {c.min_depth_m:g}")
    if not c.levels and c.zigzag_cycles == 0:
        probs.add_cross(("calibrate.levels", "calibrate.zigzag_cycles"),
                        "expected at least one step level or zig-zag cycle, got none")
    if c.max_speed_mps >= cfg.failsafe.max_speed_mps:
        probs.add_cross(("calibrate.max_speed_mps", "failsafe.max_speed_mps"),
                        f"expected < failsafe.max_speed_mps ({cfg.failsafe.max_speed_mps:g}: faster fixes are "
                        f"rejected as implausible), got {c.max_speed_mps:g}")


def _check_thrusters(t: ThrustersConfig, path: str, probs: Problems, dof: int = 3) -> None:
    """A mixer that can produce every axis (heave too in dof 4); a thrust table that is monotonic and
    spans the output."""
    if not t.motors:
        probs.add_cross((f"{path}.motors",), "expected at least one motor")
    else:
        B = np.array(t.motors, dtype=float)
        for k, axis in enumerate(AXES):
            others = np.delete(B, k, axis=1)
            # axis k is producible alone iff its column is not in the span of the other two
            residual = B[:, k] - others @ np.linalg.lstsq(others, B[:, k], rcond=None)[0]
            if np.linalg.norm(residual) < 1e-9:
                probs.add_cross((f"{path}.motors",),
                                f"this mixer cannot produce {axis} on its own (its {axis} factors are "
                                "zero or a combination of the other axes)")
    if dof == 4 and not any(thr for thr, _ in t.vertical):
        probs.add_cross((f"{path}.vertical",), "expected a vertical motor with a non-zero throttle factor (dof 4: "
                                               "this mixer cannot produce heave)")
    c = t.curve
    if c.kind == "table":
        pts = np.array(c.table, dtype=float).reshape(-1, 2)
        if len(pts) < 2:
            probs.add_cross((f"{path}.curve.table", f"{path}.curve.kind"),
                            f"expected at least 2 (output, thrust) points for kind: table, got {len(pts)}")
        elif not (np.all(np.diff(pts[:, 0]) > 0) and np.all(np.diff(pts[:, 1]) >= 0)):
            probs.add_cross((f"{path}.curve.table",),
                            "expected a monotonic table: outputs strictly increasing, thrust never decreasing")
        elif pts[0, 0] > -1 or pts[-1, 0] < 1 or not pts[0, 1] < 0 < pts[-1, 1]:
            probs.add_cross((f"{path}.curve.table",),
                            "expected outputs spanning [-1, 1] with negative thrust at -1 and positive at +1")


def compose(text: str, source: str) -> yaml.Node | None:
    """The YAML node tree of ``text`` (None: an empty document); its marks name ``source`` (so
    problems say which file); ConfigError if it is not YAML."""
    stream = io.StringIO(text)
    stream.name = source
    try:
        return yaml.compose(stream)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark else ""
        raise ConfigError([f"{source}{line}: not valid YAML: {getattr(exc, 'problem', exc)}"]) from None


def sections(text: str, source: str) -> yaml.MappingNode | None:
    """A config file's node tree: a mapping of sections (None: an empty file); ConfigError if it
    is not YAML or not a mapping."""
    root = compose(text, source)
    if root is not None and not isinstance(root, yaml.MappingNode):
        raise ConfigError([f"{source}:1: <top>: expected a mapping of sections, got {describe(root)}"])
    return root


def merge(base: yaml.MappingNode | None, over: yaml.MappingNode) -> yaml.MappingNode:
    """``over`` overlaid onto ``base`` (in place; None: ``over`` alone): mappings merge key by
    key, anything else replaces. Each node keeps its own file's marks."""
    if base is None:
        return over
    index = {k.value: i for i, (k, _) in enumerate(base.value) if isinstance(k, yaml.ScalarNode)}
    for key, val in over.value:
        i = index.get(key.value) if isinstance(key, yaml.ScalarNode) else None
        if i is None:
            base.value.append((key, val))
        elif isinstance(val, yaml.MappingNode) and isinstance(base.value[i][1], yaml.MappingNode):
            merge(base.value[i][1], val)
        else:
            base.value[i] = (key, val)
    return base


def validate(root: yaml.MappingNode | None, source: str, lines: bool = True) -> Config:
    """The :class:`Config` a node tree of sections gives (from :func:`sections`, with overlays
    merged in by :func:`merge`; None: the defaults): every key, type and bound, then the checks
    across keys; ConfigError listing every problem (each at its node's own file and line;
    ``lines`` False: keys only, for generated text)."""
    probs = Problems(source, lines=lines)
    cfg = Config() if root is None else build(Config, root, "", probs)
    if cfg is not None:
        _cross_checks(cfg, probs)
    if probs.items:
        raise ConfigError(probs.items)
    return dataclasses.replace(cfg, source=source)


OVERLAY_SECTIONS = ("model", "actuation")


def _check_overlay(node: yaml.Node | None, source: str) -> yaml.MappingNode:
    """A model file (``--model``): a ``model`` section with every required key, optionally
    ``actuation``; nothing else."""
    if not isinstance(node, yaml.MappingNode):
        raise ConfigError([f"{source}:1: <top>: expected a model file (a mapping with a model section)"])
    probs = Problems(source)
    found = {}
    for key, val in node.value:
        name = key.value if isinstance(key, yaml.ScalarNode) else None
        if name not in OVERLAY_SECTIONS:
            probs.add(key, str(name), f"unknown section in a model file (expected {' or '.join(OVERLAY_SECTIONS)})")
        found[name] = (key, val)
    if "model" not in found:
        probs.add(node, "model", "missing: a model file needs a model section")
    else:
        key, val = found["model"]
        have = {k.value for k, _ in val.value} if isinstance(val, yaml.MappingNode) else set()
        missing = [k for k in REQUIRED_MODEL_KEYS if k not in have]
        if missing:
            probs.add(key, "model", f"missing {', '.join(missing)} (a model file gives every one of "
                                    f"{', '.join(REQUIRED_MODEL_KEYS)})")
    if probs.items:
        raise ConfigError(probs.items)
    return node


def loads(text: str, source: str = "<string>", overlays: Sequence[tuple[str, str]] = ()) -> Config:
    """Parse and validate YAML text (with ``overlays``: (text, source) model files merged over
    it, in order); raise ConfigError listing every problem."""
    root = sections(text, source)
    for over_text, over_source in overlays:
        root = merge(root, _check_overlay(compose(over_text, over_source), over_source))
    return validate(root, source)


def read_text(path: str | Path, what: str = "config file") -> str:
    """The text of a file a config is made of; ConfigError naming ``what`` it is if unreadable."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read {what}: {exc.strerror or exc}"]) from None


def load(path: str | Path, overlays: Sequence[str | Path] = ()) -> Config:
    """Load and validate a YAML config file, with model files merged over it (module docstring)."""
    return loads(read_text(path), str(path), [(read_text(o), str(o)) for o in overlays])


def to_dict(cfg: Any) -> Any:
    """The resolved config as plain JSON-able data (for logs and `--check-config`)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [to_dict(v) for v in cfg]
    return cfg


def config_digest(resolved: dict[str, Any]) -> str:
    """sha256 of a resolved config dict (as ``to_dict`` gives it), excluding its source path."""
    d = dict(resolved)
    d.pop("source", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def config_hash(cfg: Config) -> str:
    """sha256 of the resolved config (excluding its source path)."""
    return config_digest(to_dict(cfg))


def replace(cfg: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` with dotted paths, ``replace(cfg, **{"controller.kind": "pid"})``;
    a whole :class:`Config` is validated again (ConfigError naming the keys)."""
    new = _replace(cfg, **changes)
    if isinstance(new, Config) and changes:
        d = to_dict(new)
        d.pop("source")
        source = f"{new.source} (with {', '.join(changes)})"
        checked = validate(compose(yaml.safe_dump(d), source), source, lines=False)
        new = dataclasses.replace(checked, source=new.source)
    return new


def _replace(cfg: Any, **changes: Any) -> Any:
    nested: dict[str, dict[str, Any]] = {}
    flat: dict[str, Any] = {}
    for key, value in changes.items():
        head, _, rest = key.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            flat[head] = value
    for head, sub in nested.items():
        flat[head] = _replace(getattr(cfg, head), **sub)
    return dataclasses.replace(cfg, **flat)


def preset_dir() -> Path:
    """Where the shipped presets are: ``auvftc/presets`` in an installed wheel, the checkout's
    ``config/`` in an editable install."""
    here = Path(__file__).resolve().parent
    installed = here / "presets"
    return installed if installed.is_dir() else here.parent / "config"


def presets() -> list[str]:
    """Names of the shipped configuration presets (``--config NAME``), scenarios as
    ``scenarios/NAME`` (the campaign files under ``campaigns/`` are not configs)."""
    root = preset_dir()
    return sorted(str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.yaml")
                  if p.relative_to(root).parts[0] != "campaigns")


def resolve_path(name: str) -> Path:
    """``--config`` value -> file: an existing path, else a preset of that name (``.yaml`` and a
    leading ``config/`` optional)."""
    p = Path(name)
    if p.is_file():
        return p
    stem = name.removeprefix("config/")
    for cand in (preset_dir() / stem, preset_dir() / f"{stem}.yaml"):
        if cand.is_file():
            return cand
    return p


def write_resolved(cfg: Config, path: str | Path) -> Path:
    """``cfg`` as one self-contained YAML file (what ``--check-config`` prints), for a child
    process that must run exactly this config (overrides and model files already applied)."""
    d = to_dict(cfg)
    d.pop("source", None)
    path = Path(path)
    path.write_text(f"# resolved from {cfg.source}\n" + yaml.safe_dump(d, sort_keys=False))
    return path


MODEL_HELP = ("merge a model file (the output of auvftc identify / calibrate) over the config: its "
              "model and actuation sections win; repeatable")


def add_model_argument(parser: Any) -> None:
    """The ``--model FILE`` option (repeatable) that :func:`load_config` reads."""
    parser.add_argument("--model", action="append", metavar="FILE", help=MODEL_HELP)


def load_config(args: Any) -> Config:
    """The validated config a command's parsed arguments name: ``--config`` (a file or a preset
    name; default: the command's preset ``args._default_cfg``), with the ``--model`` files (where
    the command has the flag) merged over it."""
    path = resolve_path(args.config) if args.config else preset_dir() / args._default_cfg
    if args.config and not path.exists():
        raise ConfigError([f"{path}: cannot read config file: no such file, nor a preset of that name "
                           f"({_did_you_mean(args.config)}`auvftc presets` lists them)"])
    return load(path, getattr(args, "model", None) or ())


def _did_you_mean(name: str) -> str:
    """``did you mean NAME? `` for the preset closest to ``name`` ('' if none is close)."""
    stem = Path(name.removeprefix("config/")).with_suffix("").as_posix()
    close = difflib.get_close_matches(stem, presets(), n=1, cutoff=0.6)
    return f"did you mean {close[0]}? " if close else ""


def _get(obj: Any, path: str) -> Any:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def locate(cfg: Config, path: str) -> str:
    """Where the value of key ``path`` (dotted) came from: ``FILE:LINE`` of the key in the file
    ``cfg`` was loaded from; the file alone when the key is not in it and has its default;
    ``FILE (set on the command line)`` when the value is neither the file's nor the default
    (``--log-dir``, ``--connection``)."""
    source = cfg.source
    try:
        node: yaml.Node | None = compose(Path(source).read_text(encoding="utf-8"), source)
    except (OSError, ConfigError):
        return source
    key = None
    for part in path.split("."):
        key, node = next(((k, v) for k, v in getattr(node, "value", ()) if isinstance(node, yaml.MappingNode)
                          and isinstance(k, yaml.ScalarNode) and k.value == part), (None, None))
        if key is None:
            break
    value = _get(cfg, path)
    if key is None or node is None:
        return source if value == _get(Config(), path) else f"{source} (set on the command line)"
    if isinstance(node, yaml.ScalarNode) and scalar(node) != value:
        return f"{source} (set on the command line)"
    return f"{source}:{key.start_mark.line + 1}"
