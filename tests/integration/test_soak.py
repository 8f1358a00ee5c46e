"""Soak: a lockstep SITL run with noise, disturbances and a random sensor or link fault every
minute (``auvftc chaos``, tools/robustness/chaos.py), checked for crashes and slow failures.

CI version (``test_chaos_ten_minutes``): ``AUVFTC_SOAK_S`` simulated seconds (default 600, under a
minute of wall time: lockstep runs ~12x real time), log rotation every 200 s, eight faults (seed 1:
sensor and link faults both). The 2-hour version (``test_chaos_two_hours``, rotation every 10 min,
118 faults) runs only with ``--run-slow`` or ``AUVFTC_SOAK_LONG=1``; its figures are docs/chaos.md.

Every check of ``chaos.judge`` must hold: exit 0 and tracking at the end, every rotated file
valid, every tick logged once, nothing dropped, memory flat, NN weights bounded, loop timing
flat, and every fault's true error back in band within 30 s.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from auvftc.tools.robustness import cases, chaos


def _soak(tmp_path: Path, sim_s: float) -> dict:
    res = chaos.judge(chaos.run(cases.BASE, sim_s, 60.0, 1, tmp_path), sim_s)
    print({k: v for k, v in res.items() if k != "faults"})
    assert res["files"] >= 2
    failed = {k: v for k, v in res["checks"].items() if not v}
    assert not failed, (failed, res["faults"])
    return res


def test_chaos_ten_minutes(tmp_path: Path) -> None:
    res = _soak(tmp_path, float(os.environ.get("AUVFTC_SOAK_S", "600")))
    streams = {f["stream"] for f in res["faults"]}
    assert len(res["faults"]) >= 7 and "link" in streams and streams - {"link"}


def _slow_enabled(config: pytest.Config) -> bool:
    try:
        opt = bool(config.getoption("--run-slow"))
    except ValueError:  # the option is not registered
        opt = False
    return opt or os.environ.get("AUVFTC_SOAK_LONG") == "1"


@pytest.mark.slow
def test_chaos_two_hours(tmp_path: Path, request: pytest.FixtureRequest) -> None:
    if not _slow_enabled(request.config):
        pytest.skip("2-hour chaos soak: run with --run-slow or AUVFTC_SOAK_LONG=1")
    _soak(tmp_path, 7200.0)
