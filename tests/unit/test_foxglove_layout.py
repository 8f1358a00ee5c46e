"""docs/foxglove_layout.json: every topic and field it shows is one the recorder writes (the
same topics and schemas live and in the file), and it is what its generator makes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from auvftc.service.io.topics import TOPICS

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "docs" / "foxglove_layout.json"


def _references(node: Any) -> list[str]:
    """Message paths (``value``), rendered topics (``topicToRender``) and 3D topics (``topics`` keys)."""
    out: list[str] = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("value", "topicToRender") and isinstance(value, str):
                out.append(value)
            elif key == "topics" and isinstance(value, dict):
                out += list(value)
            else:
                out += _references(value)
    elif isinstance(node, list):
        for item in node:
            out += _references(item)
    return out


def _field(schema: dict[str, Any], name: str) -> dict[str, Any] | None:
    """The sub-schema of property ``name`` (through a nullable ``oneOf``)."""
    for option in [schema, *schema.get("oneOf", [])]:
        if name in option.get("properties", {}):
            return option["properties"][name]
    return None


def resolve(path: str) -> dict[str, Any]:
    """The schema of what a Foxglove message path names (AssertionError if nothing)."""
    topic = max((t for t in TOPICS if path == t or path.startswith(t + ".")), key=len, default=None)
    assert topic is not None, f"{path}: no such topic"
    schema = TOPICS[topic].schema
    for name in path[len(topic) + 1:].split(".") if path != topic else []:
        sub = _field(schema, name)
        assert sub is not None, f"{path}: {TOPICS[topic].schema_name} has no field {name!r}"
        schema = sub
    return schema


def test_the_layout_shows_only_recorded_topics_and_fields() -> None:
    refs = _references(json.loads(LAYOUT.read_text()))
    for ref in refs:
        resolve(ref)
    shown = {r.split(".")[0] for r in refs}
    # the 3D pose on the mission path, tracking error, forces, failsafe state
    assert {"/pose_foxglove", "/reference_path", "/tracking_error", "/tau", "/failsafe"} <= shown
    assert resolve("/failsafe.to") == {"type": "string"}
    with pytest.raises(AssertionError, match="no field 'nope'"):
        resolve("/tau.applied.nope")


def test_the_layout_file_is_its_generators_output(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("foxglove.layouts")
    from auvftc.service.io import foxglove_layout

    assert foxglove_layout.main() == 0
    assert capsys.readouterr().out == LAYOUT.read_text(), \
        "regenerate: python -m auvftc.service.io.foxglove_layout > docs/foxglove_layout.json"
