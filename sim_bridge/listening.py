"""The line ``auvftc sim`` prints on stderr once it listens, and how a parent process reads it.

``auvftc sim: listening on udp HOST:PORT (MODE, sysid N, GCS sysid M)``: a parent that started
the plant with ``--port 0`` learns the bound port from it (:func:`wait_listening`).
"""

from __future__ import annotations

import re
import select
import time
from typing import IO

_LISTENING = re.compile(r"listening on udp (\S+):(\d+)")


def listening_line(host: str, port: int, mode: str, system_id: int, gcs_sysid: int) -> str:
    """The announcement :func:`wait_listening` recognises."""
    return f"auvftc sim: listening on udp {host}:{port} ({mode}, sysid {system_id}, GCS sysid {gcs_sysid})"


def wait_listening(pipe: IO[str], timeout: float) -> int | None:
    """The port a child ``auvftc sim`` announces on its stderr ``pipe`` (None on exit/timeout)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        ready, _, _ = select.select([pipe], [], [], left)
        line = pipe.readline() if ready else ""
        if not line:
            return None
        m = _LISTENING.search(line)
        if m:
            return int(m.group(2))
    return None
