"""The line ``auvftc sim`` prints on stderr once it listens, and how a parent process reads it.

``auvftc sim: listening on udp HOST:PORT (MODE, sysid N, GCS sysid M)``: a parent that started
the plant with ``--port 0`` learns the bound port from it (:func:`listening_port`;
``auvftc.procs.Plant`` waits for it).
"""

from __future__ import annotations

import re

LISTENING = "listening on udp "  # what a parent waits for on the plant's stderr
_LISTENING = re.compile(LISTENING + r"(\S+):(\d+)")


def listening_line(host: str, port: int, mode: str, system_id: int, gcs_sysid: int) -> str:
    """The announcement :func:`listening_port` recognises."""
    return f"auvftc sim: listening on udp {host}:{port} ({mode}, sysid {system_id}, GCS sysid {gcs_sysid})"


def listening_port(line: str) -> int | None:
    """The port announced by a :func:`listening_line` (None for any other line)."""
    m = _LISTENING.search(line)
    return int(m.group(2)) if m else None
