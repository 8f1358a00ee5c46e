"""Live view: the recorder's topics served over the Foxglove WebSocket protocol (``--live``).

``auvftc run --live [HOST:]PORT`` starts a Foxglove SDK WebSocket server (the ``live`` extra,
PyPI ``foxglove-sdk``, imported only here and only when asked) with one channel per
``topics.TOPICS`` entry: the same topic names, schema names and JSON schemas as the MCAP file,
so one Foxglove layout works on a live run and on its log.

Where it sits: :meth:`LiveView.publish` is a recorder tap (``Recorder.add_tap``), called on the
recorder's writer thread with the JSON bytes the file gets and the same log time (Unix
nanoseconds). The control loop's thread does nothing more than it does without the live view
(its one non-blocking queue put per tick); the SDK sends from its own threads, with a bounded
per-client backlog (a slow client loses the oldest messages, the loop never waits).

The static ``/tf`` (``map`` -> ``ned``) is re-published once a second so a client that
connects late still places NED data. Bind address: ``--live`` alone is 127.0.0.1:8765,
``--live PORT`` is 127.0.0.1:PORT; any other interface must be named (``--live 0.0.0.0:PORT``).
Port 0 picks a free port; the address is printed on stderr either way.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from typing import Any

from auvftc.errors import CommandError
from auvftc.service.io.topics import TOPICS, ned_frame_transform

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
TF_REPEAT_NS = 1_000_000_000
BACKLOG = 1024  # messages buffered per client (about 5 s of a 50 Hz run without raw frames)
INSTALL_HINT = "pip install 'auvftc[live]'"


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
    try:
        import foxglove
    except ImportError:
        raise CommandError(f"--live needs the Foxglove SDK: {INSTALL_HINT}") from None
    return foxglove


class LiveView:
    """A Foxglove WebSocket server with one JSON channel per recorder topic.

    :param host: interface to bind (loopback unless the operator names another).
    :param port: TCP port (0 = any free port; see :attr:`port`).
    :raises CommandError: the SDK is missing or the server cannot bind.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, name: str = "auvftc",
                 backlog: int = BACKLOG):
        fg = _sdk()
        self.host = host
        self._ctx = fg.Context()
        try:
            self._server = fg.start_server(name=name, host=host, port=port, context=self._ctx,
                                           message_backlog_size=backlog)
        except Exception as exc:  # the SDK raises RuntimeError on bind failures
            raise CommandError(f"--live: cannot serve on {host}:{port}: {exc}") from None
        self.port: int = int(self._server.port)
        self._channels = {
            t.name: fg.Channel(t.name, schema=fg.Schema(name=t.schema_name, encoding="jsonschema",
                                                        data=json.dumps(t.schema).encode()),
                               message_encoding="json", context=self._ctx)
            for t in TOPICS.values()}
        self._tf_next_ns = 0
        self._lock = threading.Lock()
        self.published = 0
        self.errors = 0
        self.publish_ns = 0  # wall time spent in publish, on the writer thread
        self.publish_cpu_ns = 0  # the writer thread's CPU time in publish (GIL waits excluded)
        self._closed = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """One encoded message (a recorder tap; the writer thread). Never raises."""
        if self._closed:
            return
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        try:
            channel = self._channels.get(topic)
            if channel is not None:
                if log_time_ns >= self._tf_next_ns and topic != "/tf":
                    self._tf_next_ns = log_time_ns + TF_REPEAT_NS
                    self._channels["/tf"].log(json.dumps(ned_frame_transform(log_time_ns)).encode(),
                                              log_time=log_time_ns)
                channel.log(data, log_time=log_time_ns)
                self.published += 1
        except Exception:
            self.errors += 1
        self.publish_cpu_ns += time.thread_time_ns() - c0
        self.publish_ns += time.perf_counter_ns() - t0

    def stats(self) -> dict[str, Any]:
        """Address, messages handed to the server, errors, publish cost (wall and CPU)."""
        n = self.published
        return {"url": self.url, "published": n, "errors": self.errors,
                "publish_us": self.publish_ns / n / 1e3 if n else None,
                "publish_cpu_us": self.publish_cpu_ns / n / 1e3 if n else None,
                "publish_ns_total": self.publish_ns, "publish_cpu_ns_total": self.publish_cpu_ns}

    def close(self) -> None:
        """Stop the server (clients are disconnected)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for ch in self._channels.values():
            ch.close()
        self._server.stop()


def open_live(value: str | None) -> LiveView | None:
    """``--live`` value -> a running :class:`LiveView` (None when not asked for)."""
    if value is None:
        return None
    host, port = parse_address(value)
    return LiveView(host, port)
