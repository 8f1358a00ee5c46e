"""The recorder's hand-off: length-prefixed ``marshal`` frames of plain data on the pipes between
the service (``recorder.Recorder``) and the recorder process (``recorder_proc``), and a control
tick as plain values."""

from __future__ import annotations

import marshal
import operator
import struct
from types import SimpleNamespace
from typing import Any

import numpy as np

# Frames on the pipes: 4-byte little-endian length + ``marshal`` of plain data (str, int,
# float, bool, None, bytes, tuple, list, dict: no objects, no pickle). Caller -> process:
# ("w", topic, t_ns, payload), ("t", t_ns, tick fields, limits), ("r", topic, t_ns, raw tuple),
# ("f",) flush now, ("d", caller drops so far), ("tap",) forward encoded messages from now on;
# the first frame is ("init", {...}); end of input (EOF) = finish the file and exit.
# Process -> caller: ("file", path), ("ready", cpu_ns), ("fatal", reason), ("error", reason),
# ("n", messages, writer drops), ("tap", [(topic, log_ns, json), ...]), ("done", messages,
# writer drops, cpu_ns).
_LEN = struct.Struct("<I")
# the TickOutput fields ``topics.tick_messages`` reads, handed over as plain lists
_TICK_FIELDS = ("t", "eta", "eta_d", "eta_d_dot", "e", "eta_hat", "nu_hat", "alpha1", "x2c", "x2c_dot",
                "xi1", "xi2", "z1", "z2", "tau_cmd", "tau", "saturated", "theta_norm", "hold", "finite",
                "controller", "e_true", "current")
_TICK_VECTORS = operator.attrgetter(*_TICK_FIELDS[1:16])


def plain(obj: Any) -> Any:
    """numpy arrays and scalars (and containers of them) as Python lists and numbers."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(plain(v) for v in obj)
    if isinstance(obj, list):
        return [plain(v) for v in obj]
    return obj


def frame(item: tuple[Any, ...]) -> bytes:
    """One length-prefixed marshal frame."""
    try:
        body = marshal.dumps(item)
    except ValueError:  # a numpy value somewhere in a payload
        body = marshal.dumps(plain(item))
    return _LEN.pack(len(body)) + body


def unframe(buf: bytearray) -> list[Any]:
    """The complete frames at the start of ``buf`` (removed from it)."""
    items, pos, n = [], 0, len(buf)
    while n - pos >= 4:
        (size,) = _LEN.unpack_from(buf, pos)
        if n - pos - 4 < size:
            break
        items.append(marshal.loads(bytes(buf[pos + 4: pos + 4 + size])))
        pos += 4 + size
    del buf[:pos]
    return items


def tick_fields(tick: Any) -> tuple[Any, ...]:
    """A TickOutput as a tuple of plain values (order: ``_TICK_FIELDS``; ~3 us)."""
    e_true, current = getattr(tick, "e_true", None), getattr(tick, "current", None)
    vectors = [v.tolist() if type(v) is np.ndarray else plain(v) for v in _TICK_VECTORS(tick)]
    return (float(tick.t), *vectors, bool(tick.saturated), float(tick.theta_norm), bool(tick.hold),
            bool(getattr(tick, "finite", True)), str(tick.controller), None if e_true is None else plain(e_true),
            None if current is None else tuple(map(float, current)))


def tick_from_fields(fields: tuple[Any, ...]) -> SimpleNamespace:
    return SimpleNamespace(**dict(zip(_TICK_FIELDS, fields)))
