"""SdNotifier against a real AF_UNIX datagram socket (path and abstract names)."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from auvftc.service.io.sdnotify import SdNotifier


@pytest.fixture
def server(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def test_disabled_without_socket() -> None:
    n = SdNotifier(env={})
    assert not n.enabled
    assert n.notify("READY=1") is False
    assert n.watchdog_interval_s() is None


def test_sends_to_path_socket(server: tuple[socket.socket, str]) -> None:
    sock, path = server
    n = SdNotifier(env={"NOTIFY_SOCKET": path})
    assert n.enabled
    assert n.notify("READY=1")
    assert n.notify("WATCHDOG=1")
    assert n.notify("STOPPING=1\nSTATUS=bye")
    assert [sock.recv(4096) for _ in range(3)] == [b"READY=1", b"WATCHDOG=1", b"STOPPING=1\nSTATUS=bye"]
    n.close()


def test_sends_to_abstract_socket() -> None:
    name = f"auvftc-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        n = SdNotifier(env={"NOTIFY_SOCKET": "@" + name})
        assert n.notify("READY=1")
        assert sock.recv(4096) == b"READY=1"
    finally:
        sock.close()


def test_never_raises_when_socket_is_gone(tmp_path: Path) -> None:
    n = SdNotifier(env={"NOTIFY_SOCKET": str(tmp_path / "missing.sock")})
    assert n.enabled
    assert n.notify("READY=1") is False


def test_never_raises_after_server_closes(server: tuple[socket.socket, str]) -> None:
    sock, path = server
    n = SdNotifier(env={"NOTIFY_SOCKET": path})
    assert n.notify("READY=1")
    sock.close()
    os.unlink(path)
    assert n.notify("WATCHDOG=1") is False


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"WATCHDOG_USEC": "2000000"}, 2.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}, 2.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "x"}, None),
        ({}, None),
    ],
)
def test_watchdog_interval(env: dict[str, str], expected: float | None) -> None:
    assert SdNotifier(env=env).watchdog_interval_s() == expected
