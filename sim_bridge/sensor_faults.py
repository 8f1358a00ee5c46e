"""Scheduled sensor faults (``sensors.faults``) on the message streams of ``sensors.py``.

Pure, on whole plant steps like the stream scheduler: a fault with window
``[start_s, start_s + duration_s)`` is active at the plant steps ``round(start_s / h) <= n <
round((start_s + duration_s) / h)``; simulation time since the plant started, so lockstep and
the offline simulation see the same steps, realtime the same times since plant start. Faults act on
the messages *sent* in the window, except ``latency`` and ``reorder``, which act on the samples
*taken* in it:

==========  =========================================================================
dropout     not sent (the heartbeat and the other streams go on)
jump        position + (north_m, east_m), heading + yaw_deg (wrapped)
nan         every field of the payload = ``value`` (NaN, +Inf or -Inf); the integer fields of
            GLOBAL_POSITION_INT / GPS_RAW_INT get what ``sensors.py``'s encoders give a
            non-finite number (signed: the type's minimum, unsigned: its maximum = unknown)
freeze      the payload of the stream's last message sent before the window, repeated (fresh
            time stamps)
time_step   time_boot_ms + time_step_ms (GPS_RAW_INT time_usec + 1000 time_step_ms),
            modulo 2^32; the step is undone when the window ends
latency     sent latency_s later; the queue stays in order (a message never overtakes an
            older one), so when the window ends the backlog leaves at once
reorder     one sample in ``every_n`` (the first, then every n-th taken in the window) is held
            up latency_s and stamped when it was due, as a datagram delayed on the link: the
            newer ones overtake it (:meth:`StreamFaults.held_up`)
==========  =========================================================================

Several faults active at once apply in the order listed in the config. The samples are drawn
whatever the faults (a fault never changes the noise of another message); the ground truth
(the bridge's own stream) is never affected.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.schema import SensorFault
from auvftc.service.core.frames import wrap

POSITION_IDS = (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
YAW_IDS = (mavlink.MAVLINK_MSG_ID_ATTITUDE,)
STREAM_IDS = {"position": POSITION_IDS, "yaw": YAW_IDS, "pose": POSITION_IDS + YAW_IDS}
# where a payload (sensors.SensorModel) keeps its heading: GLOBAL_POSITION_INT (n, e, vn, ve, yaw),
# ATTITUDE (yaw, rate); GPS_RAW_INT and LOCAL_POSITION_NED (n, e, vn, ve) carry none
HEADING_INDEX = {mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 4, mavlink.MAVLINK_MSG_ID_ATTITUDE: 0}
NON_FINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


class StreamFaults:
    """The faults of one stream (message id ``msg_id``) on plant steps of length h [s]."""

    def __init__(self, faults: tuple[SensorFault, ...], msg_id: int, h: float):
        self.msg_id = msg_id
        self.h = h
        self.windows = [(round(f.start_s / h), round((f.start_s + f.duration_s) / h), f)
                        for f in faults if msg_id in STREAM_IDS[f.stream]]
        self._last: Any = None  # payload of the last message sent outside a freeze
        self._taken: dict[int, int] = {}  # reorder: samples taken in each fault's window so far
        self.held: list[tuple[int, int, int, Any]] = []  # reorder: heap of (send, seq, stamp step, payload)

    def __bool__(self) -> bool:
        return bool(self.windows)

    def active(self, n: int, kind: str | None = None) -> list[SensorFault]:
        """The faults (of this kind) active at plant step n."""
        return [f for n0, n1, f in self.windows if n0 <= n < n1 and kind in (None, f.kind)]

    def send_step(self, n_sample: int, send: int, last_queued: int | None) -> int:
        """When a sample taken at ``n_sample`` due at ``send`` leaves: + the extra latency of the
        latency faults active at ``n_sample``, never before the message queued before it."""
        send += sum(round(f.latency_s / self.h) for f in self.active(n_sample, "latency"))
        return send if last_queued is None else max(send, last_queued)

    def held_up(self, n_sample: int, send: int, p: Any) -> bool:
        """reorder: True if the sample taken at ``n_sample`` (due at ``send``) is held up (then it
        waits in :attr:`held`, stamped with ``send``, and :meth:`release` gives it back)."""
        late = 0
        for i, (n0, n1, f) in enumerate(self.windows):
            if f.kind == "reorder" and n0 <= n_sample < n1:
                k = self._taken.get(i, 0)
                self._taken[i] = k + 1
                if k % f.every_n == 0:
                    late += round(f.latency_s / self.h)
        if not late:
            return False
        heapq.heappush(self.held, (send + late, n_sample, send, p))
        return True

    def release(self, n: int) -> list[tuple[int, Any]]:
        """The held-up samples due by step n: (stamp step, payload), oldest due first."""
        out = []
        while self.held and self.held[0][0] <= n:
            _, _, stamp, p = heapq.heappop(self.held)
            out.append((stamp, p))
        return out

    def next_release(self) -> int | None:
        return self.held[0][0] if self.held else None

    def payload(self, p: Any, n: int) -> Any:
        """The payload sent at step n (None: dropped)."""
        faults = self.active(n)
        for f in faults:
            if f.kind == "dropout":
                return None
            if f.kind == "freeze" and self._last is not None:
                p = self._last
            elif f.kind == "jump":
                p = self._jump(p, f)
            elif f.kind == "nan":
                p = tuple(NON_FINITE[f.value] for _ in p)
        if not any(f.kind == "freeze" for f in faults):
            self._last = p
        return p

    def _jump(self, p: tuple, f: SensorFault) -> tuple:
        q = list(p)
        if self.msg_id in POSITION_IDS:
            q[0] += f.north_m
            q[1] += f.east_m
        k = HEADING_INDEX.get(self.msg_id)
        if k is not None:
            q[k] = float(wrap(q[k] + math.radians(f.yaw_deg)))
        return tuple(q)

    def stamp(self, msg: Any, n: int) -> Any:
        """The message with the time_step faults active at step n applied to its time stamp."""
        step_ms = sum(f.time_step_ms for f in self.active(n, "time_step"))
        if step_ms and hasattr(msg, "time_boot_ms"):
            msg.time_boot_ms = (msg.time_boot_ms + step_ms) % 2**32
        elif step_ms and hasattr(msg, "time_usec"):
            msg.time_usec = max(0, msg.time_usec + 1000 * step_ms)
        return msg
