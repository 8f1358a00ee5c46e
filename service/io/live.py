"""Live view: the recorder's topics served over the Foxglove WebSocket protocol (``--live``).

``auvftc run --live [HOST:]PORT`` starts a Foxglove SDK WebSocket server (the ``live`` extra,
PyPI ``foxglove-sdk``, imported only here and only when asked) with one channel per
``topics.TOPICS`` entry: the same topic names, schema names and JSON schemas as the MCAP file,
so one Foxglove layout (docs/foxglove_layout.json) works on a live run and on its log. The SDK
listens on 127.0.0.1 behind ``subprotocol.SubprotocolFront``, which listens where ``--live``
says and also takes clients that offer the protocol's original name, ``foxglove.websocket.v1``.

Where it sits: :meth:`LiveView.publish` is a recorder tap (``Recorder.add_tap``), called on the
recorder's reader thread with the JSON bytes the file gets (encoded in the recorder process)
and the same log time (Unix nanoseconds). The control loop's thread does nothing more than it
does without the live view (its one non-blocking hand-off per message). The tap keeps only topics some client subscribed
to (the server tells us) and appends them to a bounded queue; a sender thread hands the queue
to the SDK in one burst every 100 ms (each SDK call costs far more than the hand-off, and much
less in a burst than one at a time), and the SDK sends from its own threads with a bounded
per-client backlog (a slow client loses the oldest messages; nothing waits for it).

The static ``/tf`` (``map`` -> ``ned``) is re-published once a second so a client that
connects late still places NED data. Bind address: ``--live`` alone is 127.0.0.1:8765,
``--live PORT`` is 127.0.0.1:PORT; any other interface must be named (``--live 0.0.0.0:PORT``).
Port 0 picks a free port; the address is printed on stderr either way.
"""

from __future__ import annotations

import argparse
import collections
import json
import threading
import time
from typing import Any

from auvftc import extras
from auvftc.errors import CommandError
from auvftc.service.io.subprotocol import SubprotocolFront
from auvftc.service.io.topics import TOPICS, ned_frame_transform

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
SDK_HOST = "127.0.0.1"  # where the SDK's own server listens (any port): only the front reaches it
TF_REPEAT_NS = 1_000_000_000
BACKLOG = 1024  # messages buffered per client by the SDK (a slow client loses the oldest)
BATCH_S = 0.1  # the sender hands the queue to the SDK this often: a 10 Hz live view (each burst has
# a fixed cost of ~70 us in the SDK, each message ~3 us: fewer, larger bursts halve the cost per tick)
QUEUE_MAX = 20_000  # messages waiting for the sender (about 20 s of every topic at 50 Hz)
INSTALL_HINT = extras.install_hint("live")


def parse_address(text: str) -> tuple[str, int]:
    """``PORT``, ``HOST:PORT`` or ``[IPv6]:PORT`` -> (host, port); a bare port binds loopback."""
    text = text.strip()
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host, port_s = DEFAULT_HOST, text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host or not port_s.isdigit() or not 0 <= int(port_s) <= 65535:
        raise CommandError(f"--live: expected PORT or HOST:PORT (port 0-65535), got {text!r}")
    return host, int(port_s)


def add_argument(p: argparse.ArgumentParser) -> None:
    """The ``--live [HOST:]PORT`` option (``auvftc run``)."""
    p.add_argument("--live", nargs="?", const=DEFAULT, default=None, metavar="[HOST:]PORT",
                   help=f"also serve the recorded topics live over the Foxglove WebSocket protocol "
                        f"(alone: {DEFAULT}; PORT alone binds 127.0.0.1; another interface must be "
                        f"named, e.g. 0.0.0.0:9000; needs {INSTALL_HINT})")


def _sdk() -> Any:
    extras.require("live", "--live")
    import foxglove

    return foxglove


class LiveView:
    """A Foxglove WebSocket server with one JSON channel per recorder topic.

    :meth:`publish` (the recorder tap) drops topics no client subscribes to and appends the
    rest to a bounded queue; a sender thread hands the queue to the SDK every ``batch_s``
    (one burst per batch: a live view at ``1 / batch_s`` Hz, each message with its log time).

    :param host: interface to bind (loopback unless the operator names another).
    :param port: TCP port (0 = any free port; see :attr:`port`).
    :raises CommandError: the SDK is missing or the server cannot bind.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, name: str = "auvftc",
                 backlog: int = BACKLOG, batch_s: float = BATCH_S):
        fg = _sdk()
        self.host = host
        self._ctx = fg.Context()
        self._lock = threading.Lock()
        self._subs: set[tuple[int, str]] = set()  # (client id, topic) pairs, from the server's callbacks
        self._wanted: frozenset[str] = frozenset()
        view = self

        class _Listener(fg.ServerListener):  # called on the SDK's threads
            def on_subscribe(self, client: Any, channel: Any) -> None:
                view._subscribed(client.id, channel.topic, True)

            def on_unsubscribe(self, client: Any, channel: Any) -> None:
                view._subscribed(client.id, channel.topic, False)

        try:  # the SDK on loopback, behind the front that also takes foxglove.websocket.v1
            self._server = fg.start_server(name=name, host=SDK_HOST, port=0, context=self._ctx,
                                           message_backlog_size=backlog, server_listener=_Listener())
        except Exception as exc:  # the SDK raises RuntimeError on bind failures
            raise CommandError(f"--live: cannot start the Foxglove server: {exc}") from None
        try:
            self._front = SubprotocolFront(host, port, (SDK_HOST, int(self._server.port)))
        except OSError as exc:
            self._server.stop()
            raise CommandError(f"--live: cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        self.port: int = self._front.port
        self._channels = {
            t.name: fg.Channel(t.name, schema=fg.Schema(name=t.schema_name, encoding="jsonschema",
                                                        data=json.dumps(t.schema).encode()),
                               message_encoding="json", context=self._ctx)
            for t in TOPICS.values()}
        # the SDK's own channel objects: Channel.log only type-checks bytes before calling them
        self._log = {name: getattr(ch, "base", ch).log for name, ch in self._channels.items()}
        self._queue: collections.deque[tuple[str, int, bytes]] = collections.deque(maxlen=QUEUE_MAX)
        self._batch_s = batch_s
        self._tf_next_ns = 0
        self._stop = threading.Event()
        self.queued = 0
        self.published = 0
        self.errors = 0
        self.publish_ns = 0  # wall time of the sender's SDK calls
        self.cpu_ns = 0  # CPU time: the tap (recorder reader thread) + the sender's SDK calls
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def _subscribed(self, client: int, topic: str, on: bool) -> None:
        with self._lock:
            (self._subs.add if on else self._subs.discard)((client, topic))
            self._wanted = frozenset(t for _, t in self._subs)

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """One encoded message (a recorder tap, on the recorder reader thread): queued if a client wants it."""
        if topic in self._wanted:
            c0 = time.thread_time_ns()
            self._queue.append((topic, log_time_ns, data))
            self.queued += 1
            self.cpu_ns += time.thread_time_ns() - c0

    def _run(self) -> None:
        while not self._stop.wait(self._batch_s):
            self._send()
        self._send()

    def _send(self) -> None:
        """Hand what is queued to the SDK (the sender thread)."""
        if not self._queue:
            return
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        pop, log = self._queue.popleft, self._log
        while self._queue:
            topic, t, data = pop()
            try:
                if t >= self._tf_next_ns and "/tf" in self._wanted:
                    self._tf_next_ns = t + TF_REPEAT_NS
                    log["/tf"](json.dumps(ned_frame_transform(t)).encode(), t, None)
                log[topic](data, t, None)
                self.published += 1
            except Exception:
                self.errors += 1
        self.cpu_ns += time.thread_time_ns() - c0
        self.publish_ns += time.perf_counter_ns() - t0

    def stats(self) -> dict[str, Any]:
        """Address, clients (``legacy_clients``: those that offered foxglove.websocket.v1 only),
        messages queued (wanted by a client) and sent, errors, cost (CPU: the tap, the sender's SDK
        calls and the front's copying; wall of the SDK calls)."""
        n, cpu = self.published, self.cpu_ns + self._front.cpu_ns
        return {"url": self.url, "queued": self.queued, "published": n, "errors": self.errors,
                "clients": self._front.connections, "legacy_clients": self._front.renamed,
                "dropped": self.queued - n - len(self._queue),
                "cpu_us_per_message": cpu / n / 1e3 if n else None,
                "cpu_ns_total": cpu, "front_cpu_ns_total": self._front.cpu_ns, "publish_ns_total": self.publish_ns}

    def close(self) -> None:
        """Send what is queued, stop the server (clients are disconnected)."""
        with self._lock:
            if self._stop.is_set():
                return
            self._stop.set()
        self._thread.join(5.0)
        # No Channel.close(): it takes the SDK's channel lock holding the GIL, and an SDK thread that
        # holds that lock while it waits for the GIL (a client going away) deadlocked it (seen once
        # in a test run). The channels are this view's own context's; stopping the server drops
        # every client, and they go with the context.
        self._front.close()
        self._server.stop()


def check(value: str | None) -> None:
    """What :func:`open_live` would refuse before serving: the address, the missing extra."""
    if value is not None:
        parse_address(value)
        extras.require("live", "--live")


def open_live(value: str | None) -> LiveView | None:
    """``--live`` value -> a running :class:`LiveView` (None when not asked for)."""
    if value is None:
        return None
    host, port = parse_address(value)
    return LiveView(host, port)
