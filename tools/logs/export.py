"""Exports of a log: one topic as CSV / NDJSON, the raw MAVLink frames as a ``.tlog``."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

from auvftc.tools.logs.logread import LogError, Scan, flat_rows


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
