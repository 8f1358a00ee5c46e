"""auvftc.procs: a child started with ``spawn`` dies with its parent; ``stop`` escalates.

Real processes: a small ``python -c`` parent spawns a long-sleeping child through the helper,
prints the child's pid, and is SIGKILLed; the child must be gone within 5 s.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from auvftc import procs

pytestmark = pytest.mark.skipif(not procs.PDEATHSIG_SUPPORTED, reason="needs Linux prctl")

PARENT = textwrap.dedent("""
    import sys, time
    from auvftc import procs
    child = procs.spawn([sys.executable, "-c", "import time; time.sleep(300)"], death_signal=int(sys.argv[1]))
    print(child.pid, flush=True)
    time.sleep(300)
""")


def _wait_gone(pid: int, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not procs.alive(pid):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_child_dies_when_its_parent_is_killed(sig: int) -> None:
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(int(sig))], stdout=subprocess.PIPE, text=True)
    child_pid = None
    try:
        child_pid = int(parent.stdout.readline())
        assert procs.alive(child_pid)
        parent.kill()  # SIGKILL: no handler, no cleanup in the parent
        parent.wait(timeout=10)
        assert _wait_gone(child_pid, 5.0), "child outlived its SIGKILLed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if child_pid is not None and procs.alive(child_pid):
            os.kill(child_pid, signal.SIGKILL)


def test_control_without_the_helper_the_child_survives() -> None:
    """The test can fail: a plain Popen child outlives its SIGKILLed parent."""
    script = PARENT.replace('procs.spawn([sys.executable, "-c", "import time; time.sleep(300)"], '
                            'death_signal=int(sys.argv[1]))',
                            '__import__("subprocess").Popen([sys.executable, "-c", "import time; time.sleep(300)"])')
    parent = subprocess.Popen([sys.executable, "-c", script, "15"], stdout=subprocess.PIPE, text=True)
    child_pid = int(parent.stdout.readline())
    try:
        parent.kill()
        parent.wait(timeout=10)
        assert not _wait_gone(child_pid, 1.0)
    finally:
        os.kill(child_pid, signal.SIGKILL)


def test_stop_terminates_then_kills() -> None:
    polite = procs.spawn([sys.executable, "-c", "import time; time.sleep(300)"])
    assert procs.stop(polite, timeout=10) == -signal.SIGTERM
    stubborn = procs.spawn([sys.executable, "-c",
                            "import signal, sys, time\n"
                            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                            "print('ready', flush=True)\n"
                            "time.sleep(300)"], stdout=subprocess.PIPE, text=True)
    assert stubborn.stdout.readline().strip() == "ready"
    assert procs.stop(stubborn, timeout=0.5) == -signal.SIGKILL
    stubborn.stdout.close()
    assert procs.stop(stubborn) == -signal.SIGKILL  # already reaped: just the code


CHATTY = textwrap.dedent("""
    import json, signal, sys, time
    def bye(*_):
        print("not json"); print(json.dumps({"stopped": True, "n": 3})); print("trailing text"); sys.exit(0)
    signal.signal(signal.SIGTERM, bye)
    for i in range(3):
        print(f"line {i}", file=sys.stderr, flush=True)
    print("ready", file=sys.stderr, flush=True)
    time.sleep(300)
""")


def test_child_drains_both_pipes_and_returns_its_last_json_line() -> None:
    child = procs.Child([sys.executable, "-c", CHATTY])
    try:
        assert child.err is not None
        t = child.err.expect("ready", 30)
        assert t <= time.monotonic()
        assert child.err.wait_for("line 1", 0) is not None  # already read: no wait
        rc, stats = child.stop(10)
    finally:
        child.kill()
    assert (rc, stats) == (0, {"stopped": True, "n": 3})
    assert child.stderr_text().splitlines() == ["line 0", "line 1", "line 2", "ready"]
    assert child.err.closed


def test_lines_wait_ends_at_eof_not_at_the_timeout() -> None:
    child = procs.Child([sys.executable, "-c", "import sys; print('only', file=sys.stderr)"])
    assert child.err is not None
    t0 = time.monotonic()
    assert child.err.wait_for("never printed", 300) is None  # returns once the pipe closes
    assert time.monotonic() - t0 < 300
    with pytest.raises(TimeoutError, match="only"):
        child.err.expect("never printed", 1)
    assert child.wait(10) == (0, None)


def test_plant_that_cannot_start_names_why(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim: {port: -5}\n")
    why = r"(?s)the SITL plant did not start \(exit 2\): .*sim.port: expected an integer"
    with pytest.raises(procs.CommandError, match=why):
        procs.Plant(bad, timeout=60)


def test_last_json_and_the_auvftc_argv() -> None:
    assert procs.last_json('{"a": 1}\n[1, 2]\nnot json\n') == {"a": 1}
    assert procs.last_json("") is None
    assert procs.auvftc_cmd("sim", "x.yaml", "--json") == [sys.executable, "-m", "auvftc", "sim", "--config",
                                                           "x.yaml", "--json"]
