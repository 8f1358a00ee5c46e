"""Reading MCAP logs: records streamed front to back, messages by topic, topics as columns.

Files are read front to back (``mcap.stream_reader.StreamReader``, the machinery behind
``NonSeekingReader(...).iter_messages(log_time_order=False)``), so a file whose writer was
killed reads up to its last complete chunk; :class:`Scan` says whether the file was finished
and where reading stopped. :func:`info` describes a file (``auvftc log info``).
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
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk


class LogError(Exception):
    """The file cannot be read as an MCAP log, or lacks what a command needs."""


class Records:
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
    records = Records(path, validate_crcs, progress)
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
