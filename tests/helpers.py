"""Shared test helpers (tests/ is on sys.path: ``from helpers import wait_until``): a deadline-polling
wait, a UDP relay between the service and the plant, the kernel's drop count of a UDP socket, and
the failsafe holds a service log explains by its own input, whether it logged a window as
controlled (a tracking band is judged on those), the plant as plain Python (``pure_plant``); a
datagram into a SITL plant that is not started and what it answered (``plant_datagram``); a
plausible control tick to record (``example_tick``); an offline run's current estimate against the plant's
(``current_errors``)."""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")
POSITION = {"global": "GLOBAL_POSITION_INT", "local": "LOCAL_POSITION_NED"}  # by link.position_source


def wait_until(predicate: Callable[[], T], timeout: float = 10.0, interval: float = 0.01,
               what: str = "condition") -> T:
    """Poll ``predicate`` until it returns something truthy (returned) or ``timeout`` seconds
    pass (AssertionError naming ``what``). Deadline polling instead of a guessed sleep."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def udp_drops(remote_port: int) -> int | None:
    """Datagrams the kernel dropped at the 127.0.0.1 UDP socket connected to ``remote_port`` (its
    receive buffer was full: the reader was descheduled), from /proc/net/udp; None if none is."""
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    for line in lines:
        f = line.split()
        if f[2] == f"0100007F:{remote_port:04X}":
            return int(f[-1])
    return None


class UdpRelay(threading.Thread):
    """service <-> relay <-> plant on 127.0.0.1, transparent: every datagram goes on unless
    :meth:`from_service` / :meth:`to_service` (subclass hooks, which may also record) say no;
    ``to_service`` may also return the bytes to send instead (a datagram with some frames taken
    out: the plant sends a step's frames in one datagram)."""

    def __init__(self, plant_port: int):
        super().__init__(daemon=True)
        self.down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the service
        self.down.bind(("127.0.0.1", 0))
        self.port = self.down.getsockname()[1]
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the plant
        self.up.connect(("127.0.0.1", plant_port))
        self.service: tuple[str, int] | None = None
        self.running = True

    def from_service(self, data: bytes) -> bool:
        return True

    def to_service(self, data: bytes) -> bool | bytes:
        return True

    def run(self) -> None:
        while self.running:
            ready, _, _ = select.select([self.down, self.up], [], [], 0.05)
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                if sock is self.down:
                    self.service = addr
                    if self.from_service(data):
                        self.up.send(data)
                elif self.service is not None:
                    out = self.to_service(data)
                    if out:
                        self.down.sendto(data if out is True else out, self.service)

    def inject(self, frame: bytes) -> None:
        """A datagram to the service from the plant's side (the only source it accepts)."""
        if self.service is not None:
            self.down.sendto(frame, self.service)

    def close(self) -> None:
        self.running = False
        self.join(2)
        self.down.close()
        self.up.close()


def received(scan: Any, names: set[str]) -> np.ndarray:
    """Log times [ns] of the vehicle's frames of these types the service received (its
    /mavlink/in; foreign frames are recorded there too and left out)."""
    link = scan.config()["link"]
    vehicle = (link["vehicle_system"], link["vehicle_component"])
    return np.array(sorted(t for t, p in scan.payloads("/mavlink/in")
                           if p["name"] in names and (p["sysid"], p["compid"]) == vehicle), dtype=np.int64)


def holds(scan: Any) -> list[tuple[int, str]]:
    """(log time, reason) of every failsafe transition to hold / stopped."""
    return [(t, p["reason"]) for t, p in scan.payloads("/failsafe") if p["to"] in ("hold", "stopped")]


def unexplained_holds(scan: Any, allowed: tuple[str, ...] = ()) -> list[tuple[float, str]]:
    """Holds the service's own input does not explain, as (seconds into the log, reason). A loaded
    2-core machine may starve the plant or the service: a hold is then the failsafe doing its job,
    and the log shows why: a silence of the position frames >= the pose timeout before a
    ``pose_stale`` hold, of the vehicle's HEARTBEATs >= the heartbeat timeout before a
    ``heartbeat_lost`` one. Any other reason not in ``allowed``, or a hold while the frames kept
    coming, is unexplained. The scan needs /mavlink/in, /failsafe and /loop."""
    cfg = scan.config()
    silent = {"pose_stale": (received(scan, {POSITION[cfg["link"]["position_source"]]}),
                             cfg["failsafe"]["pose_timeout_s"]),
              "heartbeat_lost": (received(scan, {"HEARTBEAT"}), cfg["link"]["heartbeat_timeout_s"])}
    t0 = min(t for t, _ in scan.payloads("/loop"))
    out = []
    for t, reason in holds(scan):
        for r in reason.split(","):
            if r in allowed:
                continue
            frames, timeout = silent.get(r, (None, 0.0))
            before = frames[frames < t] if frames is not None else np.zeros(0)
            if frames is None or (before.size and t - before.max() < 0.99 * timeout * 1e9):
                out.append((round((t - t0) / 1e9, 2), r))
    return out


def controlled(scan: Any, t0: int, t1: int) -> bool:
    """The service logged [t0, t1] (log times) as a window it controlled: no failsafe transition
    (a hold lets the vehicle drift in the current), <= 20 % of its periods missed (with two CPU
    hogs beside the tests 8-10 % are missed and the fault bands hold; the run that broke one had
    holds in the window and 28 % missed). Tracking bands of realtime runs are judged on such
    windows; on a starved one the behaviour checks still hold and the band is only reported."""
    loop = [p for t, p in scan.payloads("/loop") if t0 <= t <= t1]
    missed = sum(p["missed"] for p in loop)
    return bool(loop) and missed <= 0.2 * (len(loop) + missed) and not any(
        t0 <= t <= t1 for t, _ in scan.payloads("/failsafe"))


PLANT_PEER = ("127.0.0.1", 40000)


def plant_datagram(bridge: Any, data: bytes, peer: tuple[str, int] = PLANT_PEER) -> list[Any]:
    """One datagram into a ``SimBridge`` that is not started, through its endpoint's own entry
    point (``datagram_received``, what the socket calls: input impairment, parser, the simulated
    ArduSub), and the messages the plant sent back to ``peer`` since (what waits in the
    endpoint's output queue: there is no socket to send it on)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    bridge.endpoint.datagram_received(data, peer)
    parser = mavlink.MAVLink(None, 255, 190)
    out: list[Any] = []
    for buf, to in bridge.endpoint.impair_out.pop_due(math.inf):
        if to == peer:
            out += parser.parse_buffer(buf) or []
    return out


def example_tick(t: float, current: tuple[float, float, float] | None = None) -> Any:
    """A plausible control tick on a 5 m circle, with every field the recorder writes (recorder
    and log-tool tests; not a controller); ``current``: the estimate (north, east, uncertainty)."""
    from types import SimpleNamespace

    from auvftc.service.core.frames import wrap

    c, s = math.cos(0.1 * t), math.sin(0.1 * t)
    eta_d = np.array([5 * c, 5 * s, 0.1 * t + math.pi / 2])
    e = np.array([0.01 * s, -0.01 * c, 0.002])
    v3 = np.array([0.5, 0.01, 0.1])
    tau = np.array([12.0, -3.0, 0.5])
    eta = eta_d + e
    eta[2] = wrap(float(eta[2]))  # measured yaw is wrapped
    return SimpleNamespace(
        t=t, eta=eta, eta_d=eta_d, eta_d_dot=np.array([-0.5 * s, 0.5 * c, 0.1]), e=e,
        eta_hat=eta_d + e, nu_hat=v3, alpha1=v3, x2c=v3, x2c_dot=v3 * 0.1, xi1=e * 0.1,
        xi2=v3 * 0.01, z1=e, z2=v3 * 0.02, tau_cmd=tau, tau=tau, saturated=False,
        theta_norm=1.5, hold=False, controller="paper", current=current)


def pure_plant(monkeypatch: Any) -> None:
    """From here on (until the monkeypatch undoes it) the plant runs as it does without numba:
    every compiled function of sim_bridge/kernel.py swapped for its ``py_func``, the plant's
    sequences built as Python floats. A no-op when the accelerator is off anyway."""
    from auvftc import jit
    from auvftc.sim_bridge import kernel

    monkeypatch.setattr(jit, "ENABLED", False)
    for name, obj in vars(kernel).copy().items():
        if hasattr(obj, "py_func"):
            monkeypatch.setattr(kernel, name, obj.py_func)


def current_errors(res: Any, t0: float, t1: float) -> tuple[float, float]:
    """The largest speed [m/s] and direction [deg] error of an offline run's current estimate against the
    plant's current over [t0, t1)."""
    w = (res.t >= t0) & (res.t < t1)
    est, true = res.current[w], res.current_true[w]
    speed = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    d = np.degrees(np.arctan2(est[:, 1], est[:, 0]) - np.arctan2(true[:, 1], true[:, 0]))
    return float(speed.max()), float(np.abs((d + 180.0) % 360.0 - 180.0).max())
