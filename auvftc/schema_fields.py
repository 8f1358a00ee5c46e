"""The schema's field helpers, shared by :mod:`auvftc.schema` and its section modules."""

from __future__ import annotations

from dataclasses import field
from typing import Any

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]


def key(default: Any, doc: str = "", **bounds: float) -> Any:
    """A dataclass field with a default, bounds and a one-line doc."""
    meta = dict(bounds, doc=doc)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)
