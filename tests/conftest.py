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


@pytest.fixture(params=["compiled", "pure"])
def plant_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The test runs twice: on the compiled plant (numba, skipped when the accelerator is off)
    and on the same source as plain Python (every compiled function of sim_bridge/kernel.py
    swapped for its ``py_func``, and the plant's sequences as Python floats, as without numba)."""
    from helpers import pure_plant

    from auvftc import jit

    if request.param == "compiled":
        if not jit.ENABLED:
            pytest.skip(f"the accelerator is {jit.status()}")
    else:
        pure_plant(monkeypatch)
    return request.param
