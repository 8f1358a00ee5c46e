"""The vehicle's position and attitude in, as the service takes them: the pose decoder
(``pose.PoseDecoder``: its gate's notes logged), the NED origin (configured, or the first fix the
vehicle stands by: before start-up is over a fix it does not stand by keeps no origin), the frame
anchor across origin resets (``origin.FrameAnchor``: while it waits to re-anchor a fix the gate
rejects re-anchors the decoder on the vehicle's new position) and ``/origin``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from auvftc.service.codes import Code
from auvftc.service.events import EventLog, Sink
from auvftc.service.io import topics
from auvftc.service.messages import PoseSample
from auvftc.service.origin import FrameAnchor
from auvftc.service.pose import GATE_REASONS, PoseDecoder
from auvftc.service.supervision import VehicleMonitor


class PositionInput:
    """Feed it position fixes (:meth:`on_fix`), the other pose messages (:meth:`on_message`) and
    origin resets (:meth:`origin_reset`); :meth:`pose` is what the control loop reads."""

    def __init__(self, origin_configured: bool, decoder: PoseDecoder, anchor: FrameAnchor,
                 monitor: VehicleMonitor, events: EventLog, clock_ns: Callable[[], int]):
        self.origin_configured = origin_configured
        self.decoder = decoder
        self.anchor = anchor
        self.monitor = monitor
        self.events = events
        self.clock_ns = clock_ns
        self.recorder: Sink | None = None
        self.ready = False  # start-up is over
        self.origin_ok = True  # the NED origin (configured, or the first fix) is one the vehicle stood by

    def pose(self) -> PoseSample | None:
        """The latest pose in the controller's frame (None while a reset is pending)."""
        return self.anchor.pose(self.decoder.latest)

    def on_fix(self, m: Any, t_ns: int) -> PoseSample | None:
        """A position fix: the decoder (its notes logged), then the frame anchor; the accepted sample."""
        d = self.decoder
        if not self.ready and not self.origin_configured:
            # the NED origin is the first fix the vehicle stands by: none is kept before
            if not self.monitor.position_ok:
                d.origin, self.origin_ok = None, False
            elif not self.origin_ok:
                d.origin, self.origin_ok = None, True
                d.reanchor()
        before = dict(d.rejects)
        sample = d.on_message(m, t_ns)
        self.notes()
        if sample is None:
            reason = next((r for r, n in d.rejects.items() if n != before.get(r, 0)), None)
            if self.anchor.state != "ok" and reason in GATE_REASONS:
                d.reanchor()  # waiting to re-anchor: take the vehicle's new position as it is
            return None
        if self.anchor.state != "ok":
            text = self.anchor.on_fix(sample, self.monitor.position_ok)
            if text is not None:
                self.monitor.clear_reset()
                self.events(Code.REANCHOR, text, "info")
                self.record_origin("re-anchor")
        return sample

    def on_message(self, m: Any, t_ns: int) -> None:
        """Any other message the decoder reads (ATTITUDE)."""
        self.decoder.on_message(m, t_ns)
        self.notes()

    def notes(self) -> None:
        """The pose gate's events (an outlier episode, its end, a relocation): logged, on stderr;
        a relocation also as STATUSTEXT."""
        for note in self.decoder.notes:
            self.events(note.kind, note.text, note.level, statustext=note.kind == Code.RELOCATION)
        self.decoder.notes.clear()

    def origin_reset(self, reason: str) -> None:
        text = self.anchor.on_reset(reason, self.decoder.latest)
        self.decoder.reanchor()  # the decoder's plausibility checks start again on the new frame
        self.events(Code.ORIGIN_RESET, text, "warning")

    def record_origin(self, reason: str) -> None:
        """``/origin``: what the logged positions are relative to (lets a log be scored against
        the simulator's truth, which is in the plant's own frame)."""
        if self.recorder is not None and self.decoder.origin is not None:
            self.recorder.write("/origin", self.clock_ns(),
                                topics.origin_message(*self.decoder.origin, self.anchor.offset, reason))
