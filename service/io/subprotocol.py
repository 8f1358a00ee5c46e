"""The live view's front door: a TCP listener before the Foxglove SDK's WebSocket server that
takes both names of its protocol.

The SDK (``foxglove-sdk``, the ``live`` extra; every release on PyPI up to 0.30.3) accepts only
the subprotocols ``foxglove.sdk.v1`` / ``foxglove.sdk.v1.1`` and answers HTTP 400 to a client
that offers only ``foxglove.websocket.v1``: the original name of the same protocol, the one
Foxglove's open ws-protocol clients send (``@foxglove/ws-protocol``'s ``FoxgloveClient``).

So the SDK listens on 127.0.0.1 (any free port) and :class:`SubprotocolFront` where ``--live``
says. For each connection it reads the client's HTTP upgrade request; when the client offers
``foxglove.websocket.v1`` and no SDK name, the request offers ``foxglove.sdk.v1`` in its place
and the SDK's answer names ``foxglove.websocket.v1`` again (``Sec-WebSocket-Accept`` depends on
the key alone, so the handshake stays valid). After the handshake it copies bytes both ways,
unchanged: the SDK's per-client backlog still decides what a slow client loses. A client that
offers an SDK name goes through untouched.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time

LEGACY = "foxglove.websocket.v1"
SDK_NAMES = ("foxglove.sdk.v1", "foxglove.sdk.v1.1")
HEADER = "sec-websocket-protocol"
MAX_HEAD = 16384  # an upgrade request is a few hundred bytes
HANDSHAKE_S = 10.0
CHUNK = 65536


def offered(head: bytes) -> list[str]:
    """The subprotocols an HTTP request head offers (every ``Sec-WebSocket-Protocol`` line)."""
    names = []
    for line in head.split(b"\r\n")[1:]:
        key, sep, value = line.partition(b":")
        if sep and key.strip().lower() == HEADER.encode():
            names += [p.strip() for p in value.decode("latin-1").split(",") if p.strip()]
    return names


def _replace_header(head: bytes, value: str) -> bytes:
    lines = head.split(b"\r\n")
    kept = [ln for ln in lines[1:] if ln.partition(b":")[0].strip().lower() != HEADER.encode()]
    return b"\r\n".join([lines[0], *kept[:-2], f"Sec-WebSocket-Protocol: {value}".encode(), *kept[-2:]])


def to_sdk(head: bytes) -> tuple[bytes, bool]:
    """The request the SDK accepts, and whether it was renamed (``foxglove.websocket.v1`` only)."""
    names = offered(head)
    if LEGACY not in names or any(n in SDK_NAMES for n in names):
        return head, False
    return _replace_header(head, SDK_NAMES[0]), True


def from_sdk(head: bytes) -> bytes:
    """The SDK's answer with the subprotocol the client asked for (only a 101 names one)."""
    return _replace_header(head, LEGACY) if offered(head) else head


def _read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    """An HTTP head (through the blank line) and what came after it; ValueError if none."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(4096)
        if not chunk or len(data) > MAX_HEAD:
            raise ValueError("no HTTP head")
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    return head + b"\r\n\r\n", rest


class SubprotocolFront:
    """Listens on ``host:port`` (0: any free port, see :attr:`port`) and passes each connection
    to ``backend`` (the SDK's server), renaming the legacy subprotocol (module docstring).

    :raises OSError: ``host:port`` cannot be bound.
    """

    def __init__(self, host: str, port: int, backend: tuple[str, int]):
        self.backend = backend
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.create_server((host, port), family=family, backlog=16)
        self.port: int = self._listener.getsockname()[1]
        self.connections = 0
        self.renamed = 0  # connections that offered foxglove.websocket.v1 only
        self.cpu_ns = 0  # CPU time of the copying threads (the live view's cost includes it)
        self._lock = threading.Lock()
        self._open: set[socket.socket] = set()
        self._closed = False
        threading.Thread(target=self._accept, name="live-front", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:  # closed
                return
            threading.Thread(target=self._serve, args=(client,), name="live-front-conn", daemon=True).start()

    def _track(self, *socks: socket.socket) -> bool:
        with self._lock:
            if self._closed:
                return False
            self._open.update(socks)
            return True

    def _serve(self, client: socket.socket) -> None:
        upstream = None
        try:
            if not self._track(client):
                return
            client.settimeout(HANDSHAKE_S)
            head, rest = _read_head(client)
            head, renamed = to_sdk(head)
            upstream = socket.create_connection(self.backend, timeout=HANDSHAKE_S)
            if not self._track(upstream):
                return
            upstream.sendall(head + rest)
            answer, rest = _read_head(upstream)
            client.sendall((from_sdk(answer) if renamed else answer) + rest)
            self.connections += 1
            self.renamed += renamed
            client.settimeout(None)
            upstream.settimeout(None)
            back = threading.Thread(target=self._pump, args=(upstream, client), name="live-front-out", daemon=True)
            back.start()
            self._pump(client, upstream)
            back.join()
        except (OSError, ValueError):
            pass  # a client that went away, or not HTTP: nothing to serve
        finally:
            for s in (client, upstream):
                if s is not None:
                    with self._lock:
                        self._open.discard(s)
                    with contextlib.suppress(OSError):
                        s.close()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        """Copy ``src`` to ``dst`` until ``src`` ends; then end ``dst``'s sending side."""
        c0 = time.thread_time_ns()
        with contextlib.suppress(OSError):
            while data := src.recv(CHUNK):
                dst.sendall(data)
                c1 = time.thread_time_ns()
                self.cpu_ns += c1 - c0
                c0 = c1
        with contextlib.suppress(OSError):
            dst.shutdown(socket.SHUT_WR)

    def close(self) -> None:
        """Stop listening and end every connection."""
        with self._lock:
            self._closed = True
            socks = list(self._open)
        with contextlib.suppress(OSError):
            self._listener.shutdown(socket.SHUT_RDWR)  # wakes the accept() (a close alone does not)
        with contextlib.suppress(OSError):
            self._listener.close()
        for s in socks:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
