"""What the service tells its operator: one line per event on stderr, on ``/log`` (with its
``codes.Code``) and, for what an operator at the ground station must see, as a STATUSTEXT.

:class:`EventLog` is given the recorder and the link once they are open (before that an event goes
to stderr only). ``quiet``: nothing on stderr (the log and STATUSTEXT stay).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.service.codes import Code
from auvftc.service.io import topics

SEVERITY = {"info": mavlink.MAV_SEVERITY_INFO, "warning": mavlink.MAV_SEVERITY_WARNING,
            "error": mavlink.MAV_SEVERITY_ERROR}
STATUSTEXT_LEN = 50  # STATUSTEXT.text is char[50]


class Sink(Protocol):
    def write(self, topic: str, t_ns: int, payload: dict[str, Any]) -> None: ...


class Sender(Protocol):
    def send(self, msg: Any) -> None: ...


class EventLog:
    """stderr, ``/log`` and STATUSTEXT (module docstring)."""

    def __init__(self, clock_ns: Callable[[], int], quiet: bool = False):
        self.clock_ns = clock_ns
        self.quiet = quiet
        self.recorder: Sink | None = None
        self.link: Sender | None = None

    def __call__(self, code: Code, text: str, level: str = "info", statustext: bool = True) -> None:
        """An operator-visible event: stderr, ``/log`` and (``statustext``) STATUSTEXT."""
        self.stderr(text)
        self.log(self.clock_ns(), code, text, level)
        if statustext and self.link is not None:
            self.link.send(mavlink.MAVLink_statustext_message(
                SEVERITY.get(level, mavlink.MAV_SEVERITY_INFO), f"auvftc: {text}"[:STATUSTEXT_LEN].encode()))

    def note(self, code: Code, text: str, level: str = "info") -> None:
        """A start-up step's report: stderr and ``/log``, no STATUSTEXT."""
        self(code, text, level, statustext=False)

    def startup(self, text: str, level: str = "info") -> None:
        """``note`` with the code ``startup`` (what ``preflight`` reports through)."""
        self.note(Code.STARTUP, text, level)

    def log(self, t_ns: int, code: Code, text: str, level: str, name: str = "auvftc") -> None:
        """``/log`` only."""
        if self.recorder is not None:
            self.recorder.write("/log", t_ns, topics.log_message(t_ns, text, level, name=name, code=code))

    def stderr(self, text: str) -> None:
        if not self.quiet:
            print(f"auvftc run: {text}", file=sys.stderr, flush=True)

    def recorder_error(self, msg: str) -> None:
        """A logging failure is reported (stderr); the controller keeps flying."""
        self.stderr(msg if msg.startswith("recorder") else f"recorder: {msg}")
