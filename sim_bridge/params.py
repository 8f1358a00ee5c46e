"""The parameter protocol of the simulated autopilot: PARAM_REQUEST_LIST / _READ / PARAM_SET.

A :class:`ParamTable` holds the few parameters the plant models (``ardusub.py`` builds it), each
read through a getter and, if settable, written through a setter after a range check. Values go
as ArduPilot sends them: a float carrying the value (integers cast, not bit-copied) with the
parameter's MAV_PARAM_TYPE. Every answer is a PARAM_VALUE with ``param_count`` and
``param_index``, so a ground station's download completes and missing indices can be re-read.
A refused PARAM_SET (read-only, out of range, not an integer where one is needed, not finite) is
answered with the unchanged value, like ArduPilot; an unknown name gets no answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

INT_TYPES = (mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT32,
             mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_UINT32)


@dataclass
class Param:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE, getter; setter and range if settable."""

    name: str
    ptype: int
    get: Callable[[], float]
    set: Callable[[float], None] | None = None
    lo: float = -math.inf
    hi: float = math.inf
    allowed: tuple[float, ...] = ()  # if given, only these values

    def check(self, value: float) -> str | None:
        """Why ``value`` cannot be set (None = it can)."""
        if self.set is None:
            return "read-only"
        if not math.isfinite(value):
            return "not a finite number"
        if self.ptype in INT_TYPES and value != round(value):
            return "not an integer"
        if self.allowed and value not in self.allowed:
            return f"not one of {', '.join(f'{v:g}' for v in self.allowed)}"
        if not self.lo <= value <= self.hi:
            return f"outside {self.lo:g}..{self.hi:g}"
        return None


def param_name(raw: str | bytes) -> str:
    """A param_id field as text (pymavlink gives str or bytes, NUL-padded)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class ParamTable:
    """Answers the parameter messages for a fixed list of :class:`Param`."""

    def __init__(self, params: list[Param]):
        self.params = params
        self.index = {p.name: i for i, p in enumerate(params)}
        self.sets = 0  # PARAM_SETs applied
        self.refused = 0  # PARAM_SETs refused (read-only, out of range, unknown name, ...)

    def values(self) -> dict[str, float]:
        return {p.name: float(p.get()) for p in self.params}

    def value_message(self, i: int) -> mavlink.MAVLink_param_value_message:
        p = self.params[i]
        return mavlink.MAVLink_param_value_message(p.name.encode(), float(p.get()), p.ptype,
                                                   len(self.params), i)

    def all_messages(self) -> list[mavlink.MAVLink_param_value_message]:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        return [self.value_message(i) for i in range(len(self.params))]

    def read(self, name: str, index: int) -> mavlink.MAVLink_param_value_message | None:
        """PARAM_REQUEST_READ: by index when index >= 0, else by name; None if there is none."""
        i = index if 0 <= index < len(self.params) else None if index >= 0 else self.index.get(name)
        return None if i is None else self.value_message(i)

    def write(self, name: str, value: float) -> tuple[mavlink.MAVLink_param_value_message | None, str | None]:
        """PARAM_SET: (the PARAM_VALUE answer or None for an unknown name, why it was refused or None)."""
        i = self.index.get(name)
        if i is None:
            self.refused += 1
            return None, "unknown parameter"
        p = self.params[i]
        why = p.check(value)
        if why is None:
            assert p.set is not None
            p.set(float(round(value)) if p.ptype in INT_TYPES else float(value))
            self.sets += 1
        else:
            self.refused += 1
        return self.value_message(i), why
