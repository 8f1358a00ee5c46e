"""Shared test helpers (tests/ is on sys.path: ``from helpers import wait_until``): a deadline-polling
wait and a UDP relay between the service and the plant."""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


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
