"""Log integrity: :func:`check` (finished? readable to the end? statistics consistent?) and
:func:`recover` (every readable record of an unfinished file copied into a finished one)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.records import Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from auvftc.tools.logs.logread import LogError, Records, scan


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
    records = Records(src, progress=progress)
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
