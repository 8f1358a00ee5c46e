"""Fault matrix (issue 7): the service against the SITL plant under link impairments and faults.

``python -m auvftc.tools.faults [--quick] [--out docs/robustness.md] [--json] [--only NAME ...]``

Every case is a real ``auvftc sitl``-style mission: ``auvftc sim`` (the plant) and
``auvftc run`` (the service) as two processes over UDP on 127.0.0.1, the plant's
``sim.impair_in`` (service -> plant) / ``sim.impair_out`` (plant -> service) impairments set
from the case, and faults injected from outside on the wall clock (``SIGSTOP``/``SIGCONT`` of the
plant = pose and heartbeat dropout, plant killed and restarted on the same port = vehicle
reboot). Each case runs in three phases: ``pre`` (nominal), ``fault``, ``post`` (fault
cleared). From the service's MCAP log it records: did the service crash (exit code, and the
log must be readable), did it go neutral (a failsafe transition to ``hold``/``stopped``) and
when it should have, did it recover (back to ``tracking``), the steady tracking error after
recovery compared with the pre-fault band, and the failsafe events with their reasons.

Not injectable with the current plant (no option for it; see docs/robustness.md): a GPS jump,
a yaw jump or NaN fields *inside* the pose stream; the decoder's handling of those is covered by
``tests/unit/test_fuzz_decode.py`` instead.

The library part (:class:`Plant`, :class:`ServiceProc`, :func:`run_case`, :func:`write_yaml`) is
used by the crash-safety, fault and soak tests.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "config"
START_TIMEOUT_S = 20.0

# A realistic vehicle under the service's own failsafe: gentle gains, saturation, noise.
BASE = "vehicle_realistic.yaml"
BASE_OVERRIDES: dict[str, Any] = {
    "link": {"heartbeat_wait_s": 10, "param_check_timeout_s": 0.2, "arm_on_start": True,
             "set_manual_on_start": True, "heartbeat_timeout_s": 2.0},
    "failsafe": {"pose_timeout_s": 0.5, "stop_timeout_s": 30, "stop_action": "neutral",
                 "conflict_action": "report"},
    "sim": {"bind": "127.0.0.1", "port": 0, "mode": "realtime", "pilot_timeout_s": 3.0},
}


# ---------------------------------------------------------------------- config files
def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Deep merge of two mappings (b wins)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
    return out


def write_yaml(path: Path, base: str | Path = BASE, *overrides: dict[str, Any]) -> Path:
    """``base`` (a file in config/ or a path) deep-merged with ``overrides`` -> ``path``."""
    src = Path(base) if Path(base).is_absolute() else CONFIG_DIR / base
    data = yaml.safe_load(src.read_text()) or {}
    for o in overrides:
        data = merge(data, o)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _cmd(name: str, config: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "auvftc", name, "--config", str(config), *extra]


# ---------------------------------------------------------------------- processes
class _Lines:
    """Collects a pipe's lines on a thread, each with its ``time.monotonic()``."""

    def __init__(self, pipe: Any):
        self.lines: list[tuple[float, str]] = []
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe: Any) -> None:
        for line in pipe:
            with self._cv:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
                self._cv.notify_all()
        with self._cv:
            self.lines.append((time.monotonic(), "\0EOF"))
            self._cv.notify_all()

    def wait_for(self, text: str, timeout: float) -> float | None:
        """Monotonic time of the first line containing ``text`` (None on timeout/EOF)."""
        end = time.monotonic() + timeout
        with self._cv:
            while True:
                for t, line in self.lines:
                    if text in line:
                        return t
                    if line == "\0EOF":
                        return None
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(left)

    def text(self) -> str:
        with self._cv:
            return "\n".join(line for _, line in self.lines if line != "\0EOF")

    def join(self, timeout: float = 5.0) -> None:
        self._thread.join(timeout)


class Plant:
    """``auvftc sim --json`` as a subprocess; ``port`` from its ``listening`` line."""

    def __init__(self, config: Path, *, mode: str = "realtime", port: int = 0):
        self.config = config
        self.mode = mode
        self.proc = subprocess.Popen(_cmd("sim", config, "--mode", mode, "--port", str(port), "--json"),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], START_TIMEOUT_S)
        line = self.proc.stdout.readline() if ready else ""
        try:
            info = json.loads(line)
        except json.JSONDecodeError:
            self.kill()
            raise RuntimeError(f"the plant did not start: {line!r} {self.proc.stderr.read()[-2000:]}") from None
        self.port: int = info["port"]
        self.stopped_at: float | None = None

    def pause(self) -> None:
        self.proc.send_signal(signal.SIGSTOP)

    def resume(self) -> None:
        self.proc.send_signal(signal.SIGCONT)

    def stop(self, timeout: float = 10.0) -> dict[str, Any] | None:
        """SIGTERM; the final ``--json`` stats (None if it did not print them)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return None
        for line in reversed(out.strip().splitlines()):
            with contextlib.suppress(json.JSONDecodeError):
                return json.loads(line)
        return None

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(Exception):
            self.proc.communicate(timeout=10)


class ServiceProc:
    """``auvftc run`` as a subprocess; its stderr lines are collected with their times."""

    def __init__(self, config: Path, port: int, log_dir: Path, *extra: str,
                 preexec_fn: Callable[[], None] | None = None):
        args = ["--connection", f"udpout:127.0.0.1:{port}", "--log-dir", str(log_dir), "--json", *extra]
        self.t_start = time.monotonic()
        self.proc = subprocess.Popen(_cmd("run", config, *args), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, preexec_fn=preexec_fn)
        self.err = _Lines(self.proc.stderr)
        self.log_dir = log_dir

    def wait_tracking(self, timeout: float = START_TIMEOUT_S) -> float:
        t = self.err.wait_for("tracking at", timeout)
        if t is None:
            self.kill()
            raise RuntimeError(f"the service did not start tracking:\n{self.err.text()[-3000:]}")
        return t

    def rss_kb(self) -> int | None:
        """Resident set size of the service process [kB] (Linux /proc)."""
        try:
            for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        except OSError:
            return None
        return None

    def kill(self) -> int:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        self.err.join()
        return self.proc.returncode

    def stop(self, timeout: float = 15.0) -> tuple[int, dict[str, Any] | None]:
        """SIGTERM (clean shutdown); exit code and the ``--json`` stats."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.wait(timeout)

    def wait(self, timeout: float) -> tuple[int, dict[str, Any] | None]:
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            return -9, None
        self.err.join()
        stats = None
        for line in reversed((out or "").strip().splitlines()):
            with contextlib.suppress(json.JSONDecodeError):
                stats = json.loads(line)
                break
        return self.proc.returncode, stats

    def logs(self) -> list[Path]:
        return sorted(self.log_dir.glob("*.mcap"), key=lambda p: p.stat().st_mtime)
