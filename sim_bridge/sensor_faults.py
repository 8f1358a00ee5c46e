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

Stream ``link`` (:class:`LinkFaults`, the bridge's send and receive): ``dropout`` = the vehicle
silent and deaf (a freeze: no pose, no heartbeat, and its setpoints lost: the vehicle keeps its
last pilot input until its pilot timeout); ``loss`` = each message either way lost with
probability ``loss`` (a loss burst; the draw is a hash of the seed, the message id and the
plant step, so lockstep repeats it exactly); ``latency`` = every message to the service sent
``latency_s`` later, in order (a delay step; the setpoints go on time: lockstep's step waits for
each). SYSTEM_TIME (lockstep's step marker) and the ground truth are never affected; in lockstep
a lost setpoint still ends its step (on the last input).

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
STREAM_IDS = {"position": POSITION_IDS, "yaw": YAW_IDS, "pose": POSITION_IDS + YAW_IDS, "link": ()}
LINK_EXEMPT = (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY)  # marker, truth
MASK64 = 2**64 - 1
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


def _uniform(*key: int) -> float:
    """A uniform draw in [0, 1) from integers (splitmix64 over them): the same key, the same draw."""
    z = 0
    for k in key:
        z = (z + (k & MASK64) + 0x9E3779B97F4A7C15) & MASK64
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        z ^= z >> 31
    return z / 2**64


IN = -1  # the draws of the messages received (setpoints, commands) are keyed apart


class LinkFaults:
    """The faults of stream ``link`` on plant steps of length h [s] (module docstring)."""

    def __init__(self, faults: tuple[SensorFault, ...], h: float, seed: int):
        self.h = h
        self.seed = seed
        self.windows = [(round(f.start_s / h), round((f.start_s + f.duration_s) / h), f)
                        for f in faults if f.stream == "link"]
        self.held: list[tuple[int, int, Any]] = []  # heap of (due step, seq, message)
        self._seq = 0
        self._last_due = 0
        self.lost = 0  # messages to the service dropped
        self.lost_in = 0  # messages from the service lost
        self.delayed = 0

    def __bool__(self) -> bool:
        return bool(self.windows)

    def _lost(self, faults: list[SensorFault], *key: int) -> bool:
        u = _uniform(self.seed, *key)  # (not a running count: wall-time heartbeats interleave)
        return any(f.kind == "dropout" or f.kind == "loss" and u < f.loss for f in faults)

    def send(self, msg: Any, n: int) -> bool:
        """A message to the service at step n: True to send it now (else dropped, or held)."""
        msg_id = msg.get_msgId()
        faults = [f for n0, n1, f in self.windows if n0 <= n < n1] if msg_id not in LINK_EXEMPT else []
        self._seq += 1
        if faults and self._lost(faults, msg_id, n):
            self.lost += 1
            return False
        due = max(n + sum(round(f.latency_s / self.h) for f in faults if f.kind == "latency"), self._last_due)
        if due <= n and not self.held:
            return True
        self._last_due = due  # in order: nothing overtakes a held message
        heapq.heappush(self.held, (due, self._seq, msg))
        self.delayed += 1
        return False

    def release(self, n: int) -> list[Any]:
        """The held messages due by step n, in order."""
        out = []
        while self.held and self.held[0][0] <= n:
            out.append(heapq.heappop(self.held)[2])
        return out

    def next_release(self) -> int | None:
        return self.held[0][0] if self.held else None

    def receive_lost(self, msg_id: int, n: int) -> bool:
        """True if a message the vehicle receives at step n is lost (dropout, loss)."""
        faults = [f for n0, n1, f in self.windows if n0 <= n < n1 and f.kind != "latency"]
        if faults and self._lost(faults, IN, msg_id, n):
            self.lost_in += 1
            return True
        return False
