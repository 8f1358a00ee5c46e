"""Fixtures for the SITL plant tests: the sim as a real subprocess and a pymavlink client."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil  # (MAVLink 2: tests/conftest.py)

from auvftc import procs

mavlink = mavutil.mavlink

# A plant without disturbance and sensor noise: tests override what they measure.
BASE_YAML = """
disturbance: {sine_amplitude: 0.0}
sensors:
  gps: {rate_hz: 10, noise_std_m: 0.0}
  compass: {rate_hz: 20, noise_std_deg: 0.0}
sim:
  bind: 127.0.0.1
  port: 0
  truth_rate_hz: 50
"""


class SimProcess(procs.Plant):
    """``python -m auvftc sim --json`` as a child (``procs.Plant``); :meth:`stop` checks the
    clean exit and returns the final ``--json`` stats."""

    def __init__(self, config: Path, *args: str):
        super().__init__(config, *args, timeout=15.0)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> dict[str, Any]:  # type: ignore[override]
        rc, stats = super().stop(timeout, sig)
        assert rc == 0, self.stderr_text()
        assert stats is not None, "no --json stats on stdout"
        return stats


class Client:
    """A GCS-like pymavlink client (``udpout``) with small helpers for the tests."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 191):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                               source_component=compid)
        self.mav = self.conn.mav
        self.marker_ms = -1

    def recv(self, timeout: float = 2.0) -> Any:
        return self.conn.recv_match(blocking=True, timeout=timeout)

    def wait(self, kind: str, timeout: float = 5.0, cond: Callable[[Any], bool] | None = None) -> Any:
        """The next message of type ``kind`` (satisfying ``cond``); fails after ``timeout``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv(max(0.01, end - time.monotonic()))
            if m is not None and m.get_type() == kind and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {kind} within {timeout} s")

    def hello(self) -> Any:
        """Announce ourselves (the sim learns peers from datagrams) and wait for a HEARTBEAT."""
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return self.wait("HEARTBEAT")

    def command(self, cmd: int, *params: float, timeout: float = 5.0) -> Any:
        """COMMAND_LONG to sysid 1 / compid 1; returns its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", timeout, lambda m: m.command == cmd)

    def arm_manual(self) -> None:
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 19).result == 0

    def manual(self, x: int = 0, y: int = 0, r: int = 0, target: int = 1, z: int = 500) -> None:
        self.mav.manual_control_send(target, x, y, z, r, 0)

    def step(self, x: int = 0, y: int = 0, r: int = 0, target: int = 1,
             timeout: float = 5.0, z: int = 500) -> list[Any]:
        """Lockstep: send one setpoint, return the messages up to the next *new* marker."""
        self.manual(x, y, r, target, z)
        return self.until_marker(timeout)

    def until_marker(self, timeout: float = 5.0) -> list[Any]:
        """Lockstep: the messages up to the next *new* step-done marker."""
        out = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.recv(max(0.01, end - time.monotonic()))
            if m is None:
                continue
            out.append(m)
            if m.get_type() == "SYSTEM_TIME" and m.time_boot_ms > self.marker_ms:
                self.marker_ms = m.time_boot_ms
                return out
        raise AssertionError("no step-done marker")

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def start_sim(tmp_path: Path) -> Iterator[Callable[..., SimProcess]]:
    """``start_sim(yaml_text, *cli_args)`` -> a running :class:`SimProcess` (stopped after)."""
    started: list[SimProcess] = []

    def start(extra_yaml: str = "", *args: str) -> SimProcess:
        cfg = tmp_path / f"sim{len(started)}.yaml"
        cfg.write_text(merge_yaml(BASE_YAML, extra_yaml))
        started.append(SimProcess(cfg, *args))
        return started[-1]

    yield start
    for p in started:
        p.kill()


@pytest.fixture
def clients() -> Iterator[Callable[..., Client]]:
    """``clients(port, sysid=255)`` -> a connected :class:`Client` (closed after)."""
    made: list[Client] = []

    def make(port: int, sysid: int = 255) -> Client:
        made.append(Client(port, sysid))
        return made[-1]

    yield make
    for c in made:
        c.close()


def merge_yaml(base: str, extra: str) -> str:
    """Deep-merge two YAML mappings (extra wins) into YAML text."""
    import yaml

    def merge(a: dict, b: dict) -> dict:
        out = dict(a)
        for k, v in b.items():
            out[k] = merge(a[k], v) if isinstance(v, dict) and isinstance(a.get(k), dict) else v
        return out

    return yaml.safe_dump(merge(yaml.safe_load(base) or {}, yaml.safe_load(extra) or {}))
