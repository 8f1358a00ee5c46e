"""docs/security.md lists the hostile-traffic tests: each one it names exists, and every test of
tests/integration/test_security.py is listed (the table stays true when tests move or are added)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "security.md"


def _tests(path: Path) -> set[str]:
    return {n.name for n in ast.parse(path.read_text()).body
            if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


def test_every_test_the_doc_names_exists_and_every_security_test_is_named() -> None:
    named = re.findall(r"`(tests/[\w/]+\.py)(?:::(\w+))?`", DOC.read_text())
    assert named
    for path, name in named:
        assert (ROOT / path).is_file(), path
        if name:
            assert name in _tests(ROOT / path), f"{path}::{name}"
    listed = {name for path, name in named if path == "tests/integration/test_security.py"}
    assert _tests(ROOT / "tests" / "integration" / "test_security.py") == listed
