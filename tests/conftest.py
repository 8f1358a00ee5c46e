"""Shared pytest options: ``--run-slow`` enables the tests marked ``slow`` (long soaks)."""

import os

import pytest

# pymavlink picks its wire protocol when mavutil is first imported, by whichever module does it
# first: MAVLink 2 framing (and its extension fields) for every test, whatever the order
os.environ.setdefault("MAVLINK20", "1")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run tests marked slow (long soaks)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow") or os.environ.get("AUVFTC_SOAK_LONG") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
