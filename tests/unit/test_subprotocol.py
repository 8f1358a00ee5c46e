"""The live view's front (service/io/subprotocol.py): the handshake rewrite on its own, and on a
real LiveView over TCP on 127.0.0.1 (the SDK's own answers passed through)."""

from __future__ import annotations

import base64
import os
import socket

import pytest

from auvftc.service.io.subprotocol import from_sdk, offered, to_sdk


def _request(*protocol_lines: str) -> bytes:
    key = base64.b64encode(os.urandom(16)).decode()
    lines = ["GET / HTTP/1.1", "Host: 127.0.0.1", "Upgrade: websocket", "Connection: Upgrade",
             f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13", *protocol_lines]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def test_only_a_legacy_only_offer_is_renamed() -> None:
    legacy = _request("sec-websocket-protocol: foxglove.websocket.v1")
    head, renamed = to_sdk(legacy)
    assert renamed and offered(head) == ["foxglove.sdk.v1"] and head.endswith(b"\r\n\r\n")
    assert head.replace(b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n", b"") == \
        legacy.replace(b"sec-websocket-protocol: foxglove.websocket.v1\r\n", b"")  # nothing else changed
    for req in (_request("Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1"),
                _request("Sec-WebSocket-Protocol: foxglove.websocket.v1", "Sec-WebSocket-Protocol: foxglove.sdk.v1.1"),
                _request("Sec-WebSocket-Protocol: chat"), _request()):
        assert to_sdk(req) == (req, False)
    answer = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert offered(from_sdk(answer)) == ["foxglove.websocket.v1"]
    refusal = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n"
    assert from_sdk(refusal) == refusal


@pytest.mark.parametrize("protocols,status", [
    ("foxglove.websocket.v1", b"HTTP/1.1 101"), ("foxglove.sdk.v1", b"HTTP/1.1 101"), (None, b"HTTP/1.1 400")])
def test_the_front_answers_as_the_sdk_would(protocols: str | None, status: bytes) -> None:
    pytest.importorskip("foxglove")
    from auvftc.service.io.live import LiveView

    view = LiveView("127.0.0.1", 0)
    try:
        with socket.create_connection(("127.0.0.1", view.port), timeout=5) as s:
            s.sendall(_request(*([f"Sec-WebSocket-Protocol: {protocols}"] if protocols else [])))
            data = b""
            while b"\r\n\r\n" not in data:
                chunk = s.recv(4096)
                assert chunk, data
                data += chunk
        assert data.startswith(status), data
        if protocols:
            assert offered(data.partition(b"\r\n\r\n")[0] + b"\r\n\r\n") == [protocols]
    finally:
        view.close()
