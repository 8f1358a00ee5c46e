"""A stock MAVProxy flies the SITL plant: arm, ``mode MANUAL`` by name, ``rc 5 1700``, parameters.

MAVProxy (the ``dev`` extra) runs as a real subprocess with its console on a pipe; the plant is
the real ``auvftc sim``; a pymavlink client beside MAVProxy watches the ground truth.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from auvftc import procs

MAVPROXY = shutil.which("mavproxy.py", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install -e '.[dev]')")


class MavProxy:
    """mavproxy.py as a subprocess: ``send(command)``, ``expect(regex)`` on its console output."""

    def __init__(self, port: int, home: Path):
        env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
        self.proc = procs.spawn(
            [sys.executable, MAVPROXY, "--master", f"udpout:127.0.0.1:{port}", "--source-system", "255",
             "--no-state"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=home, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout: float = 30.0) -> re.Match[str]:
        """The first console line (from now on) matching ``pattern``."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=max(0.01, end - time.monotonic()))
            except queue.Empty:
                break
            self.seen.append(line)
            if m := rx.search(line):
                return m
        raise AssertionError(f"MAVProxy never printed /{pattern}/; its output:\n" + "\n".join(self.seen[-40:]))

    def close(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.close()  # end of input: MAVProxy stops
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def test_mavproxy_arms_sets_manual_by_name_and_drives_with_rc(start_sim, clients, tmp_path):
    sim = start_sim("sim: {initial_mode: 0}")  # boots in STABILIZE: MAVProxy must switch by name
    mp = MavProxy(sim.port, tmp_path)
    try:
        mp.expect(r"online system 1")
        mp.expect(r"STABILIZE>")  # the prompt is the ArduSub mode name of custom_mode 0
        count = int(mp.expect(r"Received (\d+) parameters", 60.0).group(1))
        mp.send("param show SYSID_MYGCS")
        assert float(mp.expect(r"SYSID_MYGCS\s+(\S+)").group(1)) == 255
        watcher = clients(sim.port, sysid=254)  # a second peer: sees what the vehicle sends MAVProxy
        watcher.hello()
        mp.send("param set RC_OVERRIDE_TIME 2.5")
        watcher.wait("PARAM_VALUE", 20.0, lambda m: m.param_id == "RC_OVERRIDE_TIME" and m.param_value == 2.5)
        mp.send("arm throttle")
        mp.expect(r"AP: Armed")
        mp.send("mode MANUAL")
        mp.expect(r"AP: Mode MANUAL")
        x0 = watcher.wait("DEBUG_FLOAT_ARRAY").data[0]
        mp.send("rc 5 1700")  # forward 1700 µs = stick 500 = 50 N on this plant's linear map
        moved = watcher.wait("DEBUG_FLOAT_ARRAY", 20.0, lambda m: m.data[0] > x0 + 1.0)  # 1 m north
        assert moved.data[9] == 50.0 and moved.data[3] > 0.5  # tau_cmd_x [N], surge u [m/s]
        mp.send("rc 5 1500")
        watcher.wait("DEBUG_FLOAT_ARRAY", 10.0, lambda m: m.data[9] == 0.0)
    finally:
        mp.close()
    stats = sim.stop()
    assert stats["armed"] and stats["custom_mode"] == 19
    assert stats["manual_control"]["rc_override"] > 0 and stats["manual_control"]["wrong_sysid"] == 0
    assert count == len(stats["params"]) and stats["params"]["RC_OVERRIDE_TIME"] == 2.5
