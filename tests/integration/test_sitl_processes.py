"""`auvftc sitl` as a process tree: children die with it; a signal still gives a summary."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

from helpers import wait_until

from auvftc import procs


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] != "Z"


def _start(tmp_path: Path) -> procs.Child:
    # a mission far longer than the test: only a signal ends it
    return procs.Child(procs.auvftc_cmd("sitl", "sitl_paper", "--lockstep", "--duration", "100000",
                                        "--log-dir", str(tmp_path / "logs"), "--json"))


def _tracking(tmp_path: Path) -> bool:
    return any(p.stat().st_size > 20_000 for p in (tmp_path / "logs").glob("*.mcap"))


def test_sigkill_of_sitl_leaves_no_child(tmp_path: Path) -> None:
    proc = _start(tmp_path)
    try:
        assert wait_until(lambda: len(_children(proc.pid)) == 2 and _tracking(tmp_path), 120)
        kids = _children(proc.pid)
        proc.kill()
        assert wait_until(lambda: not any(_alive(k) for k in kids), 5.0), [k for k in kids if _alive(k)]
    finally:
        proc.kill()


def test_sigint_prints_the_summary_of_what_ran(tmp_path: Path) -> None:
    proc = _start(tmp_path)
    try:
        assert wait_until(lambda: _tracking(tmp_path), 120)
        rc, m = proc.stop(60, signal.SIGINT)
    finally:
        proc.kill()
    assert rc == 130, proc.stderr_text()
    assert m is not None
    assert m["interrupted"] is True and m["ticks"] > 0
    assert Path(m["log"]).exists() and m["rmse"]["x"] is not None
