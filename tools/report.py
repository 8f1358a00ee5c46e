"""Pure log analysis: MCAP -> per-topic numpy series -> the metrics (docs/control_law.md). No plotting, no CLI.

Files are read front to back (``mcap.stream_reader.StreamReader``, the machinery behind
``NonSeekingReader(...).iter_messages(log_time_order=False)``), so a file whose writer was
killed reads up to its last complete chunk; :class:`Scan` says whether the file was finished
and where reading stopped.

:func:`compute_metrics` is the single implementation of the metric formulas of docs/control_law.md; the offline
simulator calls it on in-memory arrays, ``auvftc log summary`` on arrays read back here.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from auvftc.service.core.frames import wrap

STEADY_FROM_S = 20.0
OBSERVER_FROM_S = 10.0
TRUTH_MATCH_S = 0.1  # a /truth sample farther than this from a tick is not used
NED, BODY, WRENCH = ("x", "y", "psi"), ("u", "v", "r"), ("x", "y", "n")


class LogError(Exception):
    """The file cannot be read as an MCAP log, or lacks what a command needs."""


# ----------------------------------------------------------------------------- reading
class _Records:
    """Streams the records of one file and notes how reading ended."""

    def __init__(self, path: str | Path, validate_crcs: bool = False,
                 progress: Callable[[float], None] | None = None):
        self.path = Path(path)
        self.validate_crcs = validate_crcs
        self.progress = progress
        self.finished = False  # footer and closing magic read
        self.data_end = False  # the data section was closed (summary may follow)
        self.truncated: str | None = None  # why reading stopped early
        self.good_bytes = 0  # end of the last complete record
        self.chunks = 0
        try:
            self.size = self.path.stat().st_size
        except OSError as exc:
            raise LogError(f"cannot open {self.path}: {exc.strerror or exc}") from None

    def __iter__(self) -> Iterator[Any]:
        try:
            f: BinaryIO = open(self.path, "rb")  # noqa: SIM115 (closed below)
        except OSError as exc:
            raise LogError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        with f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise LogError(f"{self.path}: not an MCAP file")
            f.seek(0)
            reader = StreamReader(f, emit_chunks=True, validate_crcs=self.validate_crcs)
            records = reader.records
            next_tick = 0.0
            while True:
                try:
                    record = next(records)
                    inner = (breakup_chunk(record, validate_crc=self.validate_crcs)
                             if isinstance(record, Chunk) else None)
                except StopIteration:
                    self.finished = True
                    self.good_bytes = f.tell()
                    return
                except EndOfFile:
                    self.truncated = (f"file ends inside a record after byte {self.good_bytes} "
                                      "(writer stopped before finish)")
                    return
                except (McapError, struct.error, ValueError, OSError) as exc:
                    self.truncated = f"unreadable after byte {self.good_bytes}: {exc}"
                    return
                self.good_bytes = f.tell()
                if inner is None:
                    if isinstance(record, DataEnd):
                        self.data_end = True
                    if not isinstance(record, Footer):
                        yield record
                else:
                    self.chunks += 1
                    yield from inner
                if self.progress and self.good_bytes / max(self.size, 1) >= next_tick:
                    self.progress(self.good_bytes / max(self.size, 1))
                    next_tick += 0.05


@dataclass
class Scan:
    """Everything read from one file: records by kind, messages by topic (raw JSON bytes)."""

    path: Path
    size: int
    finished: bool
    truncated: str | None
    good_bytes: int
    chunks: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics: Statistics | None = None
    summary_present: bool = False
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)

    def count(self, topic: str) -> int:
        return len(self.messages.get(topic, ()))

    def payloads(self, topic: str) -> list[tuple[int, dict[str, Any]]]:
        """``(log_time_ns, payload)`` of one topic in log-time order."""
        items = sorted(self.messages.get(topic, ()), key=lambda m: m[0])
        return [(t, json.loads(data)) for t, data in items]

    def config(self) -> dict[str, Any] | None:
        """The resolved config from the ``config`` metadata, if recorded."""
        text = self.metadata.get("config", {}).get("config")
        return json.loads(text) if text else None

    def unix_offset_ns(self) -> int | None:
        text = self.metadata.get("run", {}).get("unix_offset_ns", "")
        return int(text) if text else None

    def control_offset_ns(self) -> int:
        """Log time - the control clock [ns] (the Unix offset of the run; 0 for logs written
        before log time was Unix time)."""
        text = self.metadata.get("run", {}).get("control_offset_ns", "")
        return int(text) if text else 0


def scan(path: str | Path, topics: set[str] | None = None, validate_crcs: bool = False,
         progress: Callable[[float], None] | None = None) -> Scan:
    """Read a (possibly unfinished) MCAP file; keep messages of ``topics`` (None = all)."""
    records = _Records(path, validate_crcs, progress)
    out = Scan(records.path, records.size, False, None, 0, 0)
    for rec in records:
        if isinstance(rec, Message):
            ch = out.channels.get(rec.channel_id)
            if ch is None:
                raise LogError(f"{out.path}: message on unknown channel {rec.channel_id}")
            if topics is None or ch.topic in topics:
                out.messages.setdefault(ch.topic, []).append((rec.log_time, rec.data))
        elif isinstance(rec, Schema):
            out.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            out.channels[rec.id] = rec
        elif isinstance(rec, Metadata):
            out.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Statistics):
            out.statistics = rec
        if records.data_end and not isinstance(rec, DataEnd):
            out.summary_present = True
    out.finished, out.truncated = records.finished, records.truncated
    out.good_bytes, out.chunks = records.good_bytes, records.chunks
    return out


def _flatten(obj: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(obj, dict):
        if not obj and prefix:
            out[prefix] = None
        for k, v in obj.items():
            _flatten(v, f"{prefix}.{k}" if prefix else k, out)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _flatten(v, f"{prefix}[{i}]", out)
    else:
        out[prefix] = obj


def _column(values: list[Any]) -> np.ndarray:
    kinds = {type(v) for v in values if v is not None}
    if kinds and kinds <= {bool}:
        return np.array([bool(v) for v in values])
    if kinds <= {int, float, bool}:
        return np.array([math.nan if v is None else v for v in values], dtype=float)
    return np.array(values, dtype=object)


def flat_rows(scan_: Scan, topic: str) -> tuple[list[str], list[dict[str, Any]]]:
    """Column names (``log_time_ns`` first, nested keys dotted) and flattened rows."""
    rows: list[dict[str, Any]] = []
    keys: dict[str, None] = {"log_time_ns": None}
    for t, payload in scan_.payloads(topic):
        row: dict[str, Any] = {"log_time_ns": t}
        _flatten(payload, "", row)
        keys.update(dict.fromkeys(row))
        rows.append(row)
    return list(keys), rows


def series(scan_: Scan, topic: str) -> dict[str, np.ndarray]:
    """One topic as columns: ``log_time_ns`` (int64) and every (dotted) payload field."""
    keys, rows = flat_rows(scan_, topic)
    out = {k: _column([r.get(k) for r in rows]) for k in keys[1:]}
    out["log_time_ns"] = np.array([r["log_time_ns"] for r in rows], dtype=np.int64)
    return out


def _stack(s: dict[str, np.ndarray], prefix: str, keys: tuple[str, str, str]) -> np.ndarray:
    return np.column_stack([s[f"{prefix}{k}"] for k in keys])


def _nearest(src_t: np.ndarray, dst_t: np.ndarray, max_gap_ns: float = math.inf) -> np.ndarray:
    """For each time in ``dst_t``, the index of the nearest ``src_t`` (sorted), -1 if too far."""
    if len(src_t) == 0:
        return np.full(len(dst_t), -1)
    hi = np.searchsorted(src_t, dst_t).clip(0, len(src_t) - 1)
    lo = (hi - 1).clip(0)
    pick = np.where(np.abs(src_t[lo] - dst_t) <= np.abs(src_t[hi] - dst_t), lo, hi)
    return np.where(np.abs(src_t[pick] - dst_t) <= max_gap_ns, pick, -1)


def _aligned(s: dict[str, np.ndarray], prefix: str, keys: tuple[str, str, str],
             tick_ns: np.ndarray, max_gap_ns: float = math.inf) -> np.ndarray | None:
    if not len(s.get("log_time_ns", ())):
        return None
    idx = _nearest(s["log_time_ns"], tick_ns, max_gap_ns)
    vals = _stack(s, prefix, keys)[np.maximum(idx, 0)]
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


def _true_error(te: dict[str, np.ndarray], truth: dict[str, np.ndarray], ref: dict[str, np.ndarray],
                tick_ns: np.ndarray, same_frame: bool = True) -> np.ndarray | None:
    """The vehicle's tracking error per tick: ``/tracking_error.true`` where the recorder knew it
    (``auvftc simulate``), else ``/truth`` (nearest within TRUTH_MATCH_S) - ``/reference``
    eta_d when both are in one frame (``same_frame``). None unless every tick has one (a log is
    scored by one kind of error)."""
    if "true.x" in te:
        e = _stack(te, "true.", NED)
        if np.all(np.isfinite(e)):
            return e
    if not same_frame or not len(truth.get("log_time_ns", ())) or not len(ref.get("log_time_ns", ())):
        return None
    eta = _aligned(truth, "", NED, tick_ns, TRUTH_MATCH_S * 1e9)
    eta_d = _aligned(ref, "eta_d.", NED, tick_ns)
    e = eta - eta_d
    if not np.all(np.isfinite(e)):
        return None
    e[:, 2] = wrap(e[:, 2])
    return e


RUN_TOPICS = {"/tracking_error", "/pose", "/reference", "/tau", "/observer", "/truth", "/loop",
              "/failsafe"}


def run_series(scan_: Scan) -> RunSeries:
    """Align the per-tick topics to ``/tracking_error`` (nearest log time)."""
    te = series(scan_, "/tracking_error")
    if not len(te["log_time_ns"]):
        raise LogError(f"{scan_.path}: no /tracking_error messages (not a control run?)")
    tick_ns = te["log_time_ns"]
    pose, ref, tau, obs, truth = (series(scan_, t) for t in
                                  ("/pose", "/reference", "/tau", "/observer", "/truth"))
    lim = _aligned(tau, "limits.", WRENCH, tick_ns) if "limits.x" in tau else None
    sat = None
    if len(tau["log_time_ns"]):
        sat = tau["saturated"][_nearest(tau["log_time_ns"], tick_ns)].astype(bool)
    t0 = int(tick_ns[0])
    failsafe = [{"t_s": (t - t0) / 1e9, "from": p["from"], "to": p["to"], "reason": p["reason"]}
                for t, p in scan_.payloads("/failsafe")]
    e_measured = _stack(te, "", NED)
    e_true = _true_error(te, truth, ref, tick_ns, truth_in_service_frame(scan_.config()))
    return RunSeries(
        t=te["t"], tick_ns=tick_ns, e=e_measured if e_true is None else e_true, e_measured=e_measured,
        e_true=e_true,
        eta=_aligned(pose, "", NED, tick_ns), eta_d=_aligned(ref, "eta_d.", NED, tick_ns),
        tau=_aligned(tau, "applied.", WRENCH, tick_ns),
        tau_cmd=_aligned(tau, "commanded.", WRENCH, tick_ns), limits=lim, saturated=sat,
        nu_hat=_aligned(obs, "nu_hat.", BODY, tick_ns),
        nu_true=_aligned(truth, "", BODY, tick_ns, TRUTH_MATCH_S * 1e9),
        loop=series(scan_, "/loop"), failsafe=failsafe)


# ----------------------------------------------------------------------------- metrics
def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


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
    e = np.array(e, dtype=float).reshape(-1, 3)
    tau = np.asarray(tau, dtype=float).reshape(-1, 3)
    if len(t) == 0 or len(e) != len(t) or len(tau) != len(t):
        raise ValueError(f"need equal, non-empty t, e, tau (got {len(t)}, {len(e)}, {len(tau)})")
    e[:, 2] = wrap(e[:, 2])
    steady = (t - t[0]) >= steady_from_s
    mse = np.mean(e**2, axis=0)
    es = e[steady]
    none = np.full(3, np.nan)
    mse_s = np.mean(es**2, axis=0) if len(es) else none
    out: dict[str, Any] = {
        "ticks": len(t),
        "duration_s": float(t[-1] - t[0]),
        "steady_from_s": float(steady_from_s),
        "mse": _axes(NED, mse), "rmse": _axes(NED, np.sqrt(mse)),
        "mse_steady": _axes(NED, mse_s), "rmse_steady": _axes(NED, np.sqrt(mse_s)),
        "max_abs_steady": _axes(NED, np.max(np.abs(es), axis=0) if len(es) else none),
        "observer_rmse": None,
        "observer_from_s": float(observer_from_s),
        "tau_rms": _axes(WRENCH, np.sqrt(np.mean(tau**2, axis=0))),
        "tau_peak": _axes(WRENCH, np.max(np.abs(tau), axis=0)),
        "tau_chatter": _axes(WRENCH, np.sqrt(np.mean(np.diff(tau[steady], axis=0) ** 2, axis=0))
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
        d = np.asarray(nu_hat, dtype=float).reshape(-1, 3) - np.asarray(nu_true, dtype=float)
        d = d[np.all(np.isfinite(d), axis=1) & ((t - t[0]) >= observer_from_s)]
        if len(d):
            out["observer_rmse"] = _axes(BODY, np.sqrt(np.mean(d**2, axis=0)))
    if lateness_ms is not None and len(lateness_ms):
        lat = np.asarray(lateness_ms, dtype=float)
        cu = np.asarray(compute_us if compute_us is not None else [np.nan], dtype=float)
        out["loop"] = {
            "lateness_ms": {"p50": _num(np.percentile(lat, 50)), "p99": _num(np.percentile(lat, 99)),
                            "max": _num(np.max(lat))},
            "compute_us": {"p50": _num(np.percentile(cu, 50)), "p99": _num(np.percentile(cu, 99))},
            "missed_deadlines": int(np.sum(missed)) if missed is not None else 0,
        }
    return out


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
    return compute_metrics(
        rs.t, rs.e, rs.tau, rs.nu_hat, rs.nu_true, steady_from_s, observer_from_s=observer_from_s,
        saturated=rs.saturated,
        lateness_ms=loop["lateness_ms"] if has_loop else None,
        compute_us=loop["compute_us"] if has_loop else None,
        missed=loop["missed"] if has_loop else None, failsafe_events=rs.failsafe, error_source=rs.e_source)


# ----------------------------------------------------------------------------- inspection
def info(scan_: Scan) -> dict[str, Any]:
    """Duration, channels (count, rate, gaps), metadata (config shown by hash)."""
    channels = []
    all_t = [t for msgs in scan_.messages.values() for t, _ in msgs]
    for ch in sorted(scan_.channels.values(), key=lambda c: c.topic):
        times = np.sort(np.array([t for t, _ in scan_.messages.get(ch.topic, ())], dtype=np.int64))
        row: dict[str, Any] = {"topic": ch.topic, "schema": scan_.schemas[ch.schema_id].name
                               if ch.schema_id in scan_.schemas else None,
                               "encoding": ch.message_encoding, "count": len(times),
                               "rate_hz": None, "max_gap_s": None, "gaps": 0}
        if len(times) > 1:
            dt = np.diff(times) / 1e9
            span = (times[-1] - times[0]) / 1e9
            row["rate_hz"] = (len(times) - 1) / span if span > 0 else None
            row["max_gap_s"] = float(dt.max())
            row["gaps"] = int(np.sum(dt > max(3 * float(np.median(dt)), 0.05)))
        channels.append(row)
    meta = {name: {k: (v if k != "config" else f"<{len(v)} bytes of JSON>") for k, v in d.items()}
            for name, d in scan_.metadata.items()}
    return {"file": str(scan_.path), "bytes": scan_.size, "finished": scan_.finished,
            "truncated": scan_.truncated,
            "messages": sum(len(m) for m in scan_.messages.values()),
            "start_ns": min(all_t) if all_t else None, "end_ns": max(all_t) if all_t else None,
            "duration_s": (max(all_t) - min(all_t)) / 1e9 if all_t else 0.0,
            "channels": channels, "metadata": meta}


def check(path: str | Path) -> dict[str, Any]:
    """Integrity: finished? readable to the end? summary and statistics consistent?"""
    s = scan(path, validate_crcs=True)
    counted = {ch_id: 0 for ch_id in s.channels}
    by_topic = {ch.topic: ch.id for ch in s.channels.values()}
    for topic, msgs in s.messages.items():
        counted[by_topic[topic]] = len(msgs)
    problems = []
    if not s.finished:
        problems.append(s.truncated or "no footer")
    if s.finished and not s.summary_present:
        problems.append("no summary section")
    stats_match = None
    if s.statistics is not None:
        recorded = {k: v for k, v in s.statistics.channel_message_counts.items() if v}
        stats_match = recorded == {k: v for k, v in counted.items() if v}
        if not stats_match:
            problems.append("statistics message counts differ from the messages read")
    return {"file": str(s.path), "ok": not problems, "finished": s.finished,
            "summary_present": s.summary_present, "statistics_match": stats_match,
            "chunks": s.chunks, "messages": sum(counted.values()), "channels": len(s.channels),
            "bytes": s.size, "readable_bytes": s.good_bytes,
            "unreadable_tail_bytes": s.size - s.good_bytes, "problems": problems}


def recover(src: str | Path, out: str | Path, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Copy every readable record of ``src`` into a new finished MCAP ``out`` (streaming)."""
    src, out = Path(src), Path(out)
    if src.resolve() == out.resolve():
        raise LogError("recover: OUT must differ from FILE")
    records = _Records(src, progress=progress)
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    n = 0
    first = last = None
    with open(out, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="auvftc log recover")
        for rec in records:
            if records.data_end:
                break  # the summary section repeats what we already copied
            if isinstance(rec, Schema) and rec.id not in schema_map:
                schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channel_map:
                channel_map[rec.id] = w.register_channel(
                    rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0),
                    dict(rec.metadata))
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in channel_map:
                w.add_message(channel_map[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                n += 1
                first = rec.log_time if first is None else min(first, rec.log_time)
                last = rec.log_time if last is None else max(last, rec.log_time)
        w.finish()
    return {"file": str(src), "out": str(out), "source_finished": records.data_end,
            "truncated": records.truncated, "messages": n, "channels": len(channel_map),
            "start_ns": first, "end_ns": last,
            "span_s": (last - first) / 1e9 if first is not None else 0.0}


# ----------------------------------------------------------------------------- exports
def export_rows(scan_: Scan, topic: str, fmt: str, out: Any) -> int:
    """Write one topic as ``csv`` (flattened columns) or ``ndjson`` to a text stream."""
    if topic not in {ch.topic for ch in scan_.channels.values()}:
        known = ", ".join(sorted({ch.topic for ch in scan_.channels.values()}))
        raise LogError(f"no topic {topic!r} in {scan_.path} (topics: {known})")
    if fmt == "ndjson":
        rows = scan_.payloads(topic)
        for t, payload in rows:
            out.write(json.dumps({"log_time_ns": t, **payload}) + "\n")
        return len(rows)
    import csv

    keys, flat = flat_rows(scan_, topic)
    w = csv.DictWriter(out, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(flat)
    return len(flat)


def write_tlog(scan_: Scan, out: str | Path, direction: str = "both") -> dict[str, Any]:
    """Raw MAVLink frames as a ``.tlog``: per frame a big-endian uint64 Unix time [us] (log
    time when the clock offset is unknown) followed by the frame's bytes."""
    import base64

    topics = {"in": ["/mavlink/in"], "out": ["/mavlink/out"],
              "both": ["/mavlink/in", "/mavlink/out"]}[direction]
    frames = sorted(((t, p["data"]) for topic in topics for t, p in scan_.payloads(topic)),
                    key=lambda f: f[0])
    if not frames:
        raise LogError(f"{scan_.path}: no raw MAVLink frames ({', '.join(topics)})")
    offset = scan_.unix_offset_ns() or 0
    with open(out, "wb") as f:
        for t, data in frames:
            f.write(struct.pack(">Q", max(t + offset, 0) // 1000) + base64.b64decode(data))
    return {"file": str(scan_.path), "out": str(out), "frames": len(frames),
            "unix_time": scan_.unix_offset_ns() is not None}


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
