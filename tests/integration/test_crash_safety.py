"""Crash safety of the flight log.

- SIGKILL of a real ``auvftc run`` (realtime, against the SITL plant over UDP) at random
  moments, 20 trials: the recorder process reads what the service handed off to its end and
  finishes the file, valid as it is (``auvftc log check``), and at most 1 s of data is missing.
- SIGKILL of the recorder process of a running service: the service keeps controlling to the
  end, and reports the death on stderr and in its stats (``recorder.error``).

  How "missing" is measured: the service's log time is its clock, ``time.monotonic_ns()``
  (CLOCK_MONOTONIC, one clock for every process on the machine). The test reads the same
  clock immediately before sending SIGKILL, so ``t_kill - (last log time recovered)`` is the
  span of data lost, on one clock, with no assumption about the service's internals.
- Unwritable log directory: a clear one-line error at start and a non-zero exit, for both
  ``auvftc run`` and ``auvftc simulate --out``.
- Log write failure during a run (file size limit hit, as on a full disk): the service keeps
  controlling (ticks continue, exit 0) and reports the failure.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import resource
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from helpers import wait_until

from auvftc import cli, procs
from auvftc.tools.logs import logread, logrepair
from auvftc.tools.robustness import faults as F

TRIALS = 20
FLUSH_S = 1.0  # recorder.flush_interval_s (the default)
LOST_S = 1.0  # the guarantee: a SIGKILL of the service loses at most this much log


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory):
    d = tmp_path_factory.mktemp("crash")
    # these tests judge the log, not the heartbeat failsafe: three services share one realtime
    # plant (1 Hz heartbeats) here, and on a loaded 2-core machine its beats can come > 3 s apart
    # (the default link.heartbeat_timeout_s, also the start-up's wait for the armed beat)
    cfg = F.write_yaml(d / "c.yaml", F.BASE, F.BASE_OVERRIDES, {"recorder": {"flush_interval_s": FLUSH_S},
                                                                 "link": {"heartbeat_timeout_s": 10.0}})
    plant = procs.Plant(cfg)
    yield cfg, plant, d
    plant.stop()


_REDIRECT = threading.Lock()  # sys.stdout is one per process: trials run on threads


def _recover_cli(src: Path, out: Path) -> tuple[int, dict | None, str]:
    """``auvftc log recover SRC OUT --json`` in-process (same code path as the command)."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with _REDIRECT, contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = cli.main(["log", "recover", str(src), str(out), "--json"])
    text = stdout.getvalue().strip()
    return rc, json.loads(text) if text else None, stderr.getvalue()


def _trial(i: int, cfg: Path, port: int, base: Path, delay_s: float) -> dict:
    d = base / f"trial{i:02d}"
    svc = procs.ServiceProc(cfg, port, d)
    svc.wait_tracking()
    time.sleep(delay_s)
    t_kill = time.monotonic_ns()
    rc = svc.kill()
    logs = svc.logs()
    assert rc == -9 and len(logs) == 1, (rc, logs)
    out = logs[0]  # finished by the recorder process (its child), moments after the kill
    wait_until(lambda: _finished(out), timeout=20.0, what="the recorder process to finish the file")
    chk = logrepair.check(out)
    s = logread.scan(out)
    off = s.control_offset_ns()  # log time is Unix time; t_kill is the service's monotonic clock
    last = max(t for msgs in s.messages.values() for t, _ in msgs) - off
    last_loop = max(t for t, _ in s.messages["/loop"]) - off if "/loop" in s.messages else None
    return {"trial": i, "delay_s": delay_s, "ok": chk["ok"], "messages": sum(len(m) for m in s.messages.values()),
            "missing_s": (t_kill - last) / 1e9,
            "missing_loop_s": None if last_loop is None else (t_kill - last_loop) / 1e9,
            "finished": s.finished}


def _readable(path: Path) -> int:
    """Messages readable from the file so far (0 while nothing is flushed)."""
    try:
        return sum(len(m) for m in logread.scan(path).messages.values())
    except Exception:  # a chunk is being written
        return 0


def _finished(path: Path) -> bool:
    try:
        return logread.scan(path).finished
    except Exception:  # the summary is being written
        return False


def test_sigkill_20_trials_leave_a_finished_file_with_at_most_a_second_missing(sitl) -> None:
    cfg, plant, d = sitl
    rng = random.Random(7)
    delays = [rng.uniform(0.0, 2.5) for _ in range(TRIALS)]
    with ThreadPoolExecutor(max_workers=3) as pool:  # start-up is mostly waiting: overlap trials
        futures = []
        for i, delay in enumerate(delays):
            futures.append(pool.submit(_trial, i, cfg, plant.port, d, delay))
            time.sleep(0.6)
        results = [f.result() for f in futures]
    print(json.dumps({"missing_s_max": max(r["missing_s"] for r in results),
                      "missing_s_mean": sum(r["missing_s"] for r in results) / TRIALS,
                      "trials": results}, indent=1))
    for r in results:
        assert r["ok"], r
        assert r["messages"] > 0 and r["finished"], r
        assert -0.05 <= r["missing_s"] <= LOST_S, r
        # the control loop's own record is no further behind (the kill came after tracking began)
        assert r["missing_loop_s"] is not None and r["missing_loop_s"] <= LOST_S + 0.05, r


def test_sigkill_during_startup_leaves_a_recoverable_or_clearly_empty_file(sitl) -> None:
    """SIGKILL of the service as soon as its log is opened and a moment later (still starting up
    on this machine: tracking comes >= 1 s after the log opens, waiting for the plant's 1 Hz
    heartbeat among other things): the recorder process finishes the file, valid as it is, and
    ``auvftc log recover`` gives back what it holds or says in one line that it holds nothing."""
    cfg, plant, d = sitl
    for i, delay in enumerate((0.0, 0.3)):
        svc = procs.ServiceProc(cfg, plant.port, d / f"startup{i}")
        wait_until(svc.logs, timeout=60.0, interval=0.002, what="the service to open its log")
        time.sleep(delay)
        assert svc.kill() == -9
        (log,) = svc.logs()
        wait_until(lambda log=log: _finished(log), timeout=20.0, what="the recorder process to finish the file")
        assert logrepair.check(log)["ok"], logrepair.check(log)
        rec_path = log.with_suffix(".rec.mcap")
        code, rec, err = _recover_cli(log, rec_path)
        if code == 0:
            assert rec["messages"] > 0 and logrepair.check(rec_path)["ok"], rec
        else:  # nothing complete yet: a one-line reason, not a traceback
            assert "no complete messages" in err and err.count("\n") == 1, err


def _not_a_dir(tmp_path: Path) -> Path:
    """A log directory that cannot be created even by root (a path component is a file)."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    return blocker / "logs"


def test_unwritable_log_dir_run_fails_at_start(tmp_path: Path) -> None:
    cfg = F.write_yaml(tmp_path / "c.yaml", F.BASE, F.BASE_OVERRIDES)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:  # where the link would talk
        vehicle.bind(("127.0.0.1", 0))
        p = subprocess.run([sys.executable, "-m", "auvftc", "run", "--config", str(cfg), "--log-dir",
                            str(_not_a_dir(tmp_path)), "--connection",
                            f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", "--duration", "5"],
                           capture_output=True, text=True, timeout=60)
        vehicle.setblocking(False)
        with contextlib.suppress(BlockingIOError):
            got = vehicle.recv(65536)
            raise AssertionError(f"the service talked to the vehicle before failing: {got!r}")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert "Traceback" not in p.stderr, p.stderr
    assert lines == ["auvftc run: invalid configuration (1 problem):",
                     f"  {cfg} (set on the command line): recorder.directory: cannot write logs to "
                     f"{_not_a_dir(tmp_path)}: Not a directory"], lines


def test_unwritable_log_dir_simulate_fails_at_start(tmp_path: Path) -> None:
    out = _not_a_dir(tmp_path) / "x.mcap"
    p = subprocess.run([sys.executable, "-m", "auvftc", "simulate", "--duration", "1", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write logs" in lines[0], p.stderr


def _limit_file_size() -> None:
    # 300 kB: the log hits the limit after a few seconds; Python ignores SIGXFSZ, so the
    # write fails with EFBIG exactly as on a full disk (ENOSPC) would.
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))


def test_log_write_failure_during_run_keeps_controlling(sitl) -> None:
    cfg, plant, d = sitl
    svc = procs.ServiceProc(cfg, plant.port, d / "fsize", "--duration", "8", preexec_fn=_limit_file_size)
    rc, stats = svc.wait(60)
    err = svc.err.text()
    assert rc == 0 and stats is not None, err
    assert stats["recorder"]["error"], stats["recorder"]  # reported in the stats ...
    assert "recorder:" in err  # ... and on stderr
    assert stats["ticks"] >= 0.5 * 8 * 50  # the loop kept controlling to the end (not a timing check)
    assert stats["failsafe_state"] == "tracking"  # no neutral for a logging failure
    log = Path(stats["log"])
    code, rec, _ = _recover_cli(log, d / "fsize.rec.mcap")
    assert code == 0 and rec["messages"] > 0  # what was written before the failure is readable


def test_sitl_refuses_to_summarise_a_log_its_writer_could_not_finish(tmp_path: Path) -> None:
    """`auvftc sitl` whose service's log fails mid-run (the file-size limit, as a full disk):
    exit 1 with the reason, no summary of part of the run."""
    cfg = Path(__file__).resolve().parents[2] / "config" / "sitl_paper.yaml"
    proc = subprocess.run([sys.executable, "-m", "auvftc", "sitl", "--config", str(cfg), "--lockstep", "--json",
                           "--duration", "60", "--log-dir", str(tmp_path)], capture_output=True, text=True,
                          timeout=300, preexec_fn=_limit_file_size)
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert "is incomplete" in proc.stderr and "recorder" in proc.stderr.lower(), proc.stderr[-2000:]
    out = json.loads(proc.stdout)  # (--json: the error as the one line of output, no metrics)
    assert out["exit"] == 1 and "is incomplete" in out["error"] and "rmse" not in out


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:  # spawned from the main thread
        return [int(p) for p in f.read().split()]


def test_sigkill_of_the_recorder_process_keeps_controlling(sitl) -> None:
    cfg, plant, d = sitl
    svc = procs.ServiceProc(cfg, plant.port, d / "reckill", "--duration", "6")
    svc.wait_tracking()
    # a chunk is flushed (every flush_interval_s of the recorder's wall time; later on a loaded
    # machine): that much must stay readable after the kill
    wait_until(lambda: svc.logs() and _readable(svc.logs()[0]) > 0, 30.0, what="a flushed chunk in the log")
    (rec_pid,) = _children(svc.pid)
    os.kill(rec_pid, signal.SIGKILL)
    rc, stats = svc.wait(60)
    err = svc.err.text()
    assert rc == 0 and stats is not None, err
    assert "recorder process died (signal 9)" in stats["recorder"]["error"], stats["recorder"]
    assert "recorder process died" in err  # reported on stderr
    assert stats["recorder"]["dropped"] > 0  # what came after is counted, not lost silently
    assert stats["ticks"] >= 0.5 * 6 * 50  # the loop kept controlling to the end (not a timing check)
    assert stats["failsafe_state"] == "tracking"  # no neutral for a logging failure
    code, rec, _ = _recover_cli(Path(stats["log"]), d / "reckill.rec.mcap")
    assert code == 0 and rec["messages"] > 0  # what was flushed before the kill is readable
