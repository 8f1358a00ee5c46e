"""`auvftc run` under a real NOTIFY_SOCKET, against `auvftc sim` over UDP on 127.0.0.1.

We play systemd: bind the AF_UNIX datagram socket, start the service with NOTIFY_SOCKET and
WATCHDOG_USEC set, and check the sd_notify protocol of systemd/auvftc.service:

- READY=1 once the link is up and a valid pose has arrived, and no WATCHDOG=1 before it;
- WATCHDOG=1 repeatedly (gaps < 3/4 of WATCHDOG_USEC) while the loop is healthy;
- a pose outage is the service's own failsafe, not a hang: with the plant frozen (SIGSTOP) the
  loop keeps ticking on time (sending neutral) and keeps petting, so systemd does not kill
  and restart a service that is doing the right thing (a restart would lose its state);
- nothing at all while the service's loop itself stalls (process frozen): systemd's
  watchdog then fires, which is what it is for;
- STOPPING=1 on SIGTERM, then a clean exit, and no WATCHDOG=1 after it.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import wait_until

from auvftc import procs

WATCHDOG_S = 2.0
POSE_TIMEOUT_S = 0.3

SERVICE_YAML = """
link:
  connection: udpout:127.0.0.1:{port}
  heartbeat_wait_s: 10
  arm_on_start: true
  set_manual_on_start: true
failsafe:
  pose_timeout_s: {pose_timeout}
  stop_timeout_s: 30
  stop_action: neutral
disturbance: {{sine_amplitude: 0.0}}
trajectory: {{kind: hold}}
"""


class NotifySocket:
    """A systemd-like NOTIFY_SOCKET: every state line received, with its arrival time."""

    def __init__(self, path: Path):
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.05)
        self.events: list[tuple[float, str]] = []
        self.lock = threading.Lock()
        self.running = True
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while self.running:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic()
            with self.lock:
                self.events += [(now, line) for line in data.decode(errors="replace").splitlines() if line]

    def snapshot(self) -> list[tuple[float, str]]:
        with self.lock:
            return list(self.events)

    def times(self, state: str, since: float = 0.0, until: float = float("inf")) -> list[float]:
        return [t for t, s in self.snapshot() if s == state and since <= t <= until]

    def wait_for(self, state: str, timeout: float, since: float = 0.0, count: int = 1) -> list[float]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = self.times(state, since)
            if len(found) >= count:
                return found
            time.sleep(0.02)
        raise AssertionError(f"{count} x {state} not received within {timeout} s; got {self.snapshot()}")

    def mark(self, timeout: float = 10.0) -> float:
        """A line of our own through the socket; returns when the reader has it, so every line
        sent before this call has been read (a datagram socket keeps its order). Its arrival
        time divides "sent before" from "sent after" without trusting a scheduling margin."""
        self.marks = getattr(self, "marks", 0) + 1
        line = f"X-TEST-MARK={self.marks}"
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as tx:
            tx.sendto(line.encode(), self.path)
        (t,) = self.wait_for(line, timeout)
        return t

    def close(self) -> None:
        self.running = False
        self.thread.join(1.0)
        self.sock.close()


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[NotifySocket]:
    n = NotifySocket(tmp_path / "notify.sock")
    yield n
    n.close()


def _state(pid: int) -> str:
    """The process state letter from /proc (T: stopped)."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def start_service(tmp_path: Path, port: int, notify: NotifySocket) -> procs.Child:
    cfg = tmp_path / "service.yaml"
    cfg.write_text(SERVICE_YAML.format(port=port, pose_timeout=POSE_TIMEOUT_S))
    env = dict(os.environ, NOTIFY_SOCKET=notify.path, WATCHDOG_USEC=str(int(WATCHDOG_S * 1e6)))
    env.pop("WATCHDOG_PID", None)
    return procs.Child(procs.auvftc_cmd("run", cfg, "--log-dir", str(tmp_path / "logs"), "--duration", "60"),
                       env=env)


def assert_pets_regularly(notify: NotifySocket, since: float, n: int = 4) -> None:
    pets = notify.wait_for("WATCHDOG=1", timeout=WATCHDOG_S * n, since=since, count=n)
    gaps = [b - a for a, b in zip(pets, pets[1:])]
    # systemd's advice is to pet at half the interval; allow scheduling slack on a loaded CI box
    assert max(gaps) < WATCHDOG_S * 0.75, f"watchdog petted too rarely: gaps {gaps}"


def test_ready_watchdog_stall_and_stopping(tmp_path: Path, start_sim, notify: NotifySocket) -> None:
    sim = start_sim()
    svc = start_service(tmp_path, sim.port, notify)
    try:
        (ready,) = notify.wait_for("READY=1", timeout=20.0)
        assert not notify.times("WATCHDOG=1", until=ready), "WATCHDOG=1 before READY=1"
        assert_pets_regularly(notify, since=ready)

        # 1. the plant freezes: no fresh pose; the loop goes neutral but keeps ticking and petting
        os.kill(sim.proc.pid, signal.SIGSTOP)
        frozen = time.monotonic()
        try:
            time.sleep(POSE_TIMEOUT_S + WATCHDOG_S)
            assert_pets_regularly(notify, since=frozen + POSE_TIMEOUT_S, n=2)
            assert svc.proc.poll() is None, "the service must ride out a pose outage, not exit"
        finally:
            os.kill(sim.proc.pid, signal.SIGCONT)
        thawed = time.monotonic()
        assert_pets_regularly(notify, since=thawed, n=3)

        # 2. the service itself freezes: a stalled process sends nothing at all (what it sent
        # before the stop is read before our mark)
        os.kill(svc.pid, signal.SIGSTOP)
        try:
            wait_until(lambda: _state(svc.pid) == "T", 10.0, what="the service to be stopped")
            stopped = notify.mark()
            time.sleep(1.5)
            notify.mark()
            assert not [s for t, s in notify.snapshot() if t > stopped and not s.startswith("X-TEST")]
        finally:
            os.kill(svc.pid, signal.SIGCONT)
        assert_pets_regularly(notify, since=time.monotonic(), n=3)

        # 3. SIGTERM: STOPPING=1, clean exit, no pets afterwards (all it sent is read before our mark)
        rc, _ = svc.stop(15.0)
        assert rc == 0, svc.stderr_text()
        notify.mark()
        states = [s for _, s in notify.snapshot() if not s.startswith("X-TEST")]
        assert states.count("READY=1") == 1 and states.count("STOPPING=1") == 1, states
        assert "WATCHDOG=1" not in states[states.index("STOPPING=1"):], "WATCHDOG=1 after STOPPING=1"
    finally:
        svc.kill()
