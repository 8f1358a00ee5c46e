"""Supervision of the vehicle: what it says about itself, as a pure state machine, messages in,
notes out (the messages decoded by ``decode``).

:class:`VehicleMonitor` reads the vehicle's own messages (no socket, no clock: the caller
passes the wall time) and keeps

- the :class:`~auvftc.service.loop.VehicleStatus` the control loop reads (HEARTBEAT time,
  armed, custom mode);
- the vehicle's clock, per stamped stream (message id: ``time_boot_ms``, and TIMESYNC's ``tc1``),
  judged by ``decode.discontinuity``: after a **reboot** the vehicle counts as disarmed and in no
  mode until its next HEARTBEAT says otherwise, and every stream's history starts again; after a
  **clock step** (a step either way while the stream kept arriving): logged, and the stream's stamps
  are re-based from then on (:meth:`VehicleMonitor.on_message` rewrites them in the message) so
  that they go on from its newest one as our clock did: the decoder, the clock estimate and the
  delay line downstream see one continuous vehicle clock (docs/mavlink.md);
- STATUSTEXT: every one is logged; severity WARNING or worse also goes to the operator's
  screen, every time during start-up and once per distinct text after it;
- position readiness: the vehicle stands by its position when its EKF_STATUS_REPORT flags show
  ``EKF_POS_HORIZ_ABS`` and not ``EKF_UNINITIALIZED`` (if it sends EKF_STATUS_REPORT) and its
  GPS_RAW_INT has ``fix_type`` >= 3 (if it sends GPS_RAW_INT); a vehicle sending neither is
  taken at its word once it gives a valid pose;
- origin changes once ready: GPS_GLOBAL_ORIGIN or HOME_POSITION moving by more than
  ``ORIGIN_MOVE_M``, or the EKF flags losing ``EKF_POS_HORIZ_ABS``. (A step of the position
  itself is the pose gate's: ``pose.PoseDecoder``, its relocation rule.)

Each call returns a list of ``codes.Note`` for the caller to act on (log, stderr, hold).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.contract import EKF_POS_OK, EKF_UNINITIALIZED
from auvftc.service import decode
from auvftc.service.codes import Code, Note
from auvftc.service.core.frames import geodetic_to_ned
from auvftc.service.loop import VehicleStatus

ORIGIN_MOVE_M = 0.5  # GPS_GLOBAL_ORIGIN / HOME_POSITION moved further than this = a reset
GPS_FIX_3D = 3

# the kinds of its notes (``codes.Note``): ``vehicle_reboot`` (re-request streams), ``statustext`` (a
# vehicle message), ``origin_reset`` (origin change or position step: hold until
# VehicleMonitor.position_ok), ``clock_step`` (a stream's stamps stepped and are re-based: log it)
REBOOT, STATUSTEXT, RESET, CLOCK_STEP = Code.VEHICLE_REBOOT, Code.STATUSTEXT, Code.ORIGIN_RESET, Code.CLOCK_STEP


@dataclass
class Readiness:
    """What the vehicle last said about its position estimate (None = never said)."""

    ekf_flags: int | None = None
    gps_fix: int | None = None
    expect_ekf: bool = False  # the vehicle accepted a request for EKF_STATUS_REPORT: wait for it
    expect_gps: bool = False

    def missing(self) -> list[str]:
        """What keeps the position from being one the vehicle stands by (empty = ready)."""
        out = []
        if self.ekf_flags is None:
            if self.expect_ekf:
                out.append("no EKF_STATUS_REPORT yet")
        else:
            if self.ekf_flags & EKF_UNINITIALIZED:
                out.append("EKF uninitialized")
            if not self.ekf_flags & EKF_POS_OK:
                out.append("EKF flags lack EKF_POS_HORIZ_ABS")
        if self.gps_fix is None:
            if self.expect_gps:
                out.append("no GPS_RAW_INT yet")
        elif self.gps_fix < GPS_FIX_3D:
            out.append(f"GPS fix_type {self.gps_fix} < 3")
        return out


@dataclass
class _Stream:
    """One stamped stream: its newest raw stamp [ms], when it arrived (wall s, service ns), the
    shift [ms] its stamps get (the steps seen since the last reboot, undone) and its last gap [ms]
    between two stamps in a row."""

    raw: int
    wall_s: float
    t_ns: int | None
    shift: int = 0
    gap: int | None = None


@dataclass
class VehicleMonitor:
    """Feed it every vehicle message (:meth:`on_message`) and the pose decoder's verdicts
    (:meth:`on_position`); read :attr:`status`, :attr:`readiness`, :attr:`reset_reason`."""

    status: VehicleStatus = field(default_factory=VehicleStatus)
    readiness: Readiness = field(default_factory=Readiness)
    started: bool = False  # start-up is over (tracking): origin changes count, STATUSTEXT deduplicated
    reboots: int = 0
    clock_steps: int = 0
    resets: int = 0
    statustexts: int = 0
    reset_reason: str | None = None  # set while a reset waits for the position to be good again
    last_warning: tuple[float, str] | None = None  # (wall_s, text) of the latest WARNING-or-worse STATUSTEXT
    _streams: dict[int, _Stream] = field(default_factory=dict)
    _origin: dict[str, tuple[float, float]] = field(default_factory=dict)  # "GPS_GLOBAL_ORIGIN"/"HOME"
    _shown: set[str] = field(default_factory=set)

    # ------------------------------------------------------------------ input
    def on_message(self, m: Any, wall_s: float, t_ns: int | None = None) -> list[Note]:
        """One message from the vehicle, received at ``wall_s`` (time.monotonic()) and ``t_ns``
        (the service clock: sim time in lockstep; None: wall time only). A stamped stream's
        stamp is re-based in ``m`` after a clock step (module docstring)."""
        notes: list[Note] = []
        self.status.message_t = wall_s
        kind = m.get_type()
        boot_ms = getattr(m, "time_boot_ms", None)
        if boot_ms is not None:
            shift = self._check_stamp(m.get_msgId(), int(boot_ms), wall_s, t_ns, notes)
            if shift:
                m.time_boot_ms = (int(boot_ms) + shift) % decode.BOOT_WRAP_MS
        elif kind == "TIMESYNC" and isinstance(m.tc1, int) and m.tc1 > 0:  # a reply: the vehicle's time [ns]
            shift = self._check_stamp(m.get_msgId(), m.tc1 // 1_000_000, wall_s, t_ns, notes, wraps=False)
            if shift:
                m.tc1 += shift * 1_000_000
        if kind == "HEARTBEAT":
            hb = decode.heartbeat(m)
            self.status.heartbeat_t = wall_s
            self.status.armed, self.status.custom_mode = hb.armed, hb.custom_mode
        elif kind == "STATUSTEXT":
            notes += self._statustext(int(m.severity), decode.text_field(m.text), wall_s)
        elif kind == "EKF_STATUS_REPORT":
            notes += self._ekf(int(m.flags))
        elif kind == "GPS_RAW_INT":
            self.readiness.gps_fix = int(m.fix_type)
        elif kind == "GPS_GLOBAL_ORIGIN":
            notes += self._origin_at("GPS_GLOBAL_ORIGIN", m.latitude, m.longitude)
        elif kind == "HOME_POSITION":
            notes += self._origin_at("HOME_POSITION", m.latitude, m.longitude)
        return notes

    def mark_started(self) -> None:
        """Start-up is over: the current origins are the baseline."""
        self.started = True

    def missing(self) -> list[str]:
        return self.readiness.missing()

    @property
    def position_ok(self) -> bool:
        return not self.readiness.missing()

    def clear_reset(self) -> None:
        """The caller re-anchored after a reset."""
        self.reset_reason = None

    # ------------------------------------------------------------------ pieces
    def _check_stamp(self, msg_id: int, raw: int, wall_s: float, t_ns: int | None, notes: list[Note],
                     wraps: bool = True) -> int:
        """The stream's stamp against its newest one: a reboot, a clock step (notes), or neither;
        returns the shift [ms] this stamp gets."""
        s = self._streams.get(msg_id)
        if s is None:
            self._streams[msg_id] = _Stream(raw, wall_s, t_ns)
            return 0
        gap = decode.stamp_gap(s.raw, raw, wraps)
        ours = max(0.0, wall_s - s.wall_s) * 1e3  # how long our clocks say it was [ms]: lockstep's is sim time
        if t_ns is not None and s.t_ns is not None:
            ours = max(ours, (t_ns - s.t_ns) / 1e6)
        kind = decode.discontinuity(gap, raw, ours)
        if kind is None:
            if gap > 0:
                s.raw, s.wall_s, s.t_ns, s.gap = raw, wall_s, t_ns, gap
            return s.shift  # (a stamp behind the newest: reordering, the decoder's to judge)
        name = decode.msg_name(msg_id)
        field_name = "tc1" if name == "TIMESYNC" else "time_boot_ms"
        if kind == REBOOT:
            self._streams = {msg_id: _Stream(raw, wall_s, t_ns)}
            self.reboots += 1
            was = "armed" if self.status.armed else "disarmed"
            self.status.armed = False
            self.status.custom_mode = None
            notes.append(Note(REBOOT, f"vehicle reboot detected ({name} {field_name} {s.raw} -> {raw} ms after "
                                      f"{ours / 1e3:.1f} s of silence; was {was}): neutral until armed in MANUAL",
                              "warning"))
            return 0
        # the stream goes on from its newest stamp: by its last gap if this is the next message of a
        # regular stream (within two of them), else as our clock went (jitter, lockstep's ticks)
        went = s.gap if s.gap is not None and ours <= 2 * s.gap else round(ours)
        shift = s.shift + went - gap
        self._streams[msg_id] = _Stream(raw, wall_s, t_ns, shift, s.gap)
        self.clock_steps += 1
        notes.append(Note(CLOCK_STEP, f"vehicle clock step: {name} {field_name} {s.raw} -> {raw} ms "
                                      f"({gap / 1e3:+.3f} s in {ours / 1e3:.3f} s of ours, the stream went on: "
                                      f"not a reboot); its stamps shifted by {shift:+d} ms", "warning"))
        return shift

    def warning_since(self, wall_s: float) -> str | None:
        """The latest WARNING-or-worse STATUSTEXT received at or after ``wall_s``."""
        if self.last_warning is None or self.last_warning[0] < wall_s:
            return None
        return self.last_warning[1]

    def _statustext(self, severity: int, text: str, wall_s: float) -> list[Note]:
        self.statustexts += 1
        level = decode.severity_level(severity)
        important = severity <= mavlink.MAV_SEVERITY_WARNING
        if important:
            self.last_warning = (wall_s, text)
        screen = important and (not self.started or text not in self._shown)
        if screen:
            self._shown.add(text)
        return [Note(STATUSTEXT, text, level, screen)]

    def _ekf(self, flags: int) -> list[Note]:
        before = self.readiness.ekf_flags
        self.readiness.ekf_flags = flags
        if self.started and before is not None and before & EKF_POS_OK and not flags & EKF_POS_OK:
            return self._reset("EKF flags lost EKF_POS_HORIZ_ABS")
        return []

    def _origin_at(self, name: str, lat_e7: int, lon_e7: int) -> list[Note]:
        new = (lat_e7 * 1e-7, lon_e7 * 1e-7)
        old = self._origin.get(name)
        self._origin[name] = new
        if old is None or not self.started:
            return []
        n, e = geodetic_to_ned(new[0], new[1], old[0], old[1])
        moved = (n * n + e * e) ** 0.5
        if moved <= ORIGIN_MOVE_M:
            return []
        return self._reset(f"{name} moved {moved:.1f} m")

    def _reset(self, reason: str) -> list[Note]:
        if self.reset_reason is not None:
            return []  # one reset at a time
        self.reset_reason = reason
        self.resets += 1
        return [Note(RESET, reason, "warning")]


def describe(notes: Iterable[Note]) -> list[str]:
    """The notes' texts (tests, logs)."""
    return [n.text for n in notes]
