"""The simulated ArduSub autopilot: arming, modes, pilot input, failsafes, parameters, commands.

No socket and no clock of its own: the bridge hands it each decoded message (:meth:`ArduSub.handle`),
the sim step (``sim_step()``, plant steps) and the wall time since boot (``boot_time()`` [s]).

- HEARTBEAT at 1 Hz wall time: MAV_TYPE_SUBMARINE, autopilot MAV_AUTOPILOT_ARDUPILOTMEGA
  (``sim.autopilot: generic`` = MAV_AUTOPILOT_GENERIC), base_mode CUSTOM_MODE_ENABLED |
  MANUAL_INPUT_ENABLED (| SAFETY_ARMED), custom_mode in ArduSub numbering (``contract.py``; boot
  mode ``sim.initial_mode``), system_status STANDBY / ACTIVE / CRITICAL (pilot failsafe). With it,
  the counters (:data:`COUNTER_NAMES`) as NAMED_VALUE_INT.
- COMMAND_LONG/COMMAND_INT to us (target sysid ours or 0, compid ours or 0), each answered with
  COMMAND_ACK: MAV_CMD_COMPONENT_ARM_DISARM (refused with MAV_RESULT_FAILED and a CRITICAL
  STATUSTEXT ``sim.boot.arm_refused_text`` for ``sim.boot.arm_refused_s`` after boot, unless
  forced with param2 = 2989 like ArduPilot), MAV_CMD_DO_SET_MODE (param2 = custom mode),
  MAV_CMD_SET_MESSAGE_INTERVAL (param1 msg id, param2 interval µs: -1 off, 0 default),
  MAV_CMD_GET_MESSAGE_INTERVAL (answers MESSAGE_INTERVAL), anything else MAV_RESULT_UNSUPPORTED; a
  non-finite parameter is MAV_RESULT_DENIED. SET_MODE (message 11) is answered with
  COMMAND_ACK(command=11) as ArduPilot does. TIMESYNC requests (tc1 = 0) are answered as
  ArduPilot answers them: tc1 = our boot time [ns] (the sim time, the clock of every
  ``time_boot_ms``; at least 1: tc1 = 0 would be a request), ts1 echoed.
- Pilot input, only from the GCS sysid (parameter SYSID_MYGCS / MAV_GCS_SYSID, ``sim.gcs_sysid``):
  MANUAL_CONTROL with ``target`` = our sysid: x forward, y lateral, r yaw in ±1000, z heave 0..1000
  (500 neutral, > 500 up; ignored in 3-DOF); RC_CHANNELS_OVERRIDE to us (target sysid and compid
  ours or 0 = broadcast, as ArduPilot's routing takes it):
  channel 5 forward, 6 lateral, 4 yaw, 3 throttle (4-DOF: the vertical motors; checked, then
  ignored in 3-DOF) and, 4-DOF, 2 roll (the vertical pair's roll input); 1500 µs neutral,
  1100–1900 µs, ±400 µs = ±1000 stick (throttle: z = 500 ± 500, up above 1500); 65535 = leave that
  channel as it is, 0 = release it (neutral); any other value outside 1100–1900 rejects the message
  (REJ_RC). The stick becomes a force through the plant's true actuator map
  (``plant_thrusters(cfg)``: ``plant.thrusters``, else ``actuation``). With a thruster map,
  ArduSub's joystick gain (JS_GAIN_DEFAULT, and JS_THR_GAIN for z) scales MANUAL_CONTROL only:
  ArduSub turns MANUAL_CONTROL into PWM 1500 ± 400·gain·stick/1000 (throttle
  1500 + (z - 500)·0.8·gain·JS_THR_GAIN), while an RC override *is* a PWM (RC 1900 = full motor
  input at any gain). Applied only when armed and in
  MANUAL (19); held (ZOH) until the next accepted input. An input while disarmed or not in
  MANUAL counts as rejected for that reason (REJ_DISARM / REJ_MODE) and commands zero.
- RC_OVERRIDE_TIME (``sim.pilot_timeout_s``, sim time): like ArduSub, the last pilot input is
  held that long, then the channels go neutral. FS_PILOT_INPUT says what else happens then: 0
  nothing, 1 (default) STATUSTEXT "Pilot input failsafe: neutral" and FS_PILOT counted, 2 also
  disarm. The next accepted input clears it. FS_PILOT_TIMEOUT reports the same timer (the plant
  has one).
- GCS failsafe (FS_GCS_ENABLE, on with action 2 = disarm iff ``sim.gcs_failsafe_s`` > 0;
  FS_GCS_TIMEOUT = that time): armed, a GCS HEARTBEAT seen once, and none from the GCS sysid for
  FS_GCS_TIMEOUT wall seconds → STATUSTEXT "MYGCS: N, heartbeat lost", FS_GCS counted, disarm
  (FS_GCS_ENABLE 1: warn only). Once per loss; cleared by the next GCS HEARTBEAT.
- Parameters (``params.py``): :meth:`ArduSub._param_table` lists them. FILE_TRANSFER_PROTOCOL
  (MAVFTP) requests are answered with a NAK: no file system, so a ground station's parameter
  download falls back to PARAM_REQUEST_LIST at once.

Counters (stats key: NAMED_VALUE_INT name): accepted MC_OK accepted MANUAL_CONTROL, rc_override
RC_OK accepted RC_CHANNELS_OVERRIDE, wrong_sysid REJ_SYSID, wrong_target REJ_TARGET, disarmed
REJ_DISARM, not_manual REJ_MODE (pilot input of either kind), bad_rc REJ_RC, pilot_failsafes
FS_PILOT, gcs_failsafes FS_GCS, arm_refused REJ_ARM, param_refused REJ_PARAM, bad_frames
BAD_FRAME (undecodable datagrams or frames), bad_signature REJ_SIGN (unsigned/badly
signed/replayed frames). The first rejection of each kind is also reported once as STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.config import replace
from auvftc.contract import (
    ARDUSUB_MODES,
    GCS_PARAMS,
    MODE_MANUAL,
    RC_CHANNELS,
    RC_MAX_US,
    RC_MIN_US,
    RC_NEUTRAL_US,
    STICK_MAX,
    Z_NEUTRAL,
)
from auvftc.schema import Config
from auvftc.service.core.thrusters import LinearMap, ThrusterMap
from auvftc.sim_bridge.params import Param, ParamTable, param_name
from auvftc.sim_bridge.sensors import StreamSet
from auvftc.sim_bridge.vehicle import PlantThrusters, plant_thrusters

COUNTER_NAMES = {  # stats key -> NAMED_VALUE_INT name (<= 10 chars)
    "accepted": "MC_OK", "rc_override": "RC_OK", "wrong_sysid": "REJ_SYSID", "wrong_target": "REJ_TARGET",
    "disarmed": "REJ_DISARM", "not_manual": "REJ_MODE", "bad_rc": "REJ_RC", "pilot_failsafes": "FS_PILOT",
    "gcs_failsafes": "FS_GCS", "arm_refused": "REJ_ARM", "param_refused": "REJ_PARAM",
    "bad_frames": "BAD_FRAME", "bad_signature": "REJ_SIGN",
}
RC_RELEASE, RC_IGNORE = 0, 65535  # RC_CHANNELS_OVERRIDE: give the channel back / leave it alone
RC_HALF_RANGE_US = RC_MAX_US - RC_NEUTRAL_US  # 400 µs = full stick
RC_AXES = (("forward", 0), ("lateral", 1), ("yaw", 2))  # RC_CHANNELS name -> stick axis (x, y, r)
RC_HEAVE_AXES = (("throttle", 3), ("roll", 4))  # 4-DOF: the z stick and the roll input (ThrusterMap.wrench)
ARM_FORCE = 2989  # ARM_DISARM param2: skip the arming checks (ArduPilot; MAVProxy "arm throttle force")
FS_ACTIONS = (0.0, 1.0, 2.0)  # FS_*: 0 off, 1 warn only, 2 disarm
GCS_TIMEOUT_DEFAULT_S = 5.0  # ArduSub's FS_GCS_TIMEOUT
FTP_HEADER, FTP_ACK, FTP_NAK, FTP_ERR_UNKNOWN_COMMAND = 12, 128, 129, 7  # MAVFTP framing


class ArduSub:
    """The autopilot's state machine (module docstring); ``tau()`` is the force it commands now."""

    def __init__(self, cfg: Config, send: Callable[[mavlink.MAVLink_message], None], streams: StreamSet,
                 sim_step: Callable[[], int], boot_time: Callable[[], float],
                 flush: Callable[[], None] = lambda: None):
        self.cfg = cfg
        sc = cfg.sim
        self.send = send
        self.streams = streams
        self.sim_step = sim_step
        self.boot_time = boot_time
        self.flush = flush  # emit what a stream change made due now
        self.h = 1.0 / cfg.plant.rate_hz
        self.gcs_sysid = sc.gcs_sysid
        self.armed = False
        self.mode = sc.initial_mode
        self.expired = False  # RC_OVERRIDE_TIME passed without pilot input: neutral
        self.last_pilot_n = 0
        self.pilot_timeout_s = sc.pilot_timeout_s
        self.fs_pilot_input = 1.0
        self.fs_gcs_enable = 2.0 if sc.gcs_failsafe_s > 0 else 0.0
        self.fs_gcs_timeout_s = sc.gcs_failsafe_s if sc.gcs_failsafe_s > 0 else GCS_TIMEOUT_DEFAULT_S
        self.gcs_seen_at: float | None = None  # boot time of the last GCS HEARTBEAT
        self.gcs_failsafe = False
        self.dof = cfg.dof
        # neutral pilot input: (x, y, r), 4-DOF (x, y, r, z, roll) with z = 500
        self._neutral = np.zeros(3) if cfg.dof == 3 else np.array([0.0, 0.0, 0.0, Z_NEUTRAL, 0.0])
        self.axes = self._neutral.copy()  # held pilot input in sticks of the gain-1 map
        self.tau_cmd = np.zeros(cfg.dof)
        # the RC channels checked (3-DOF: throttle too, as before, but not roll) and those that move sticks
        self._rc_axes = RC_AXES + (RC_HEAVE_AXES if cfg.dof == 4 else ())
        self._rc_checked = [RC_CHANNELS[name] for name in RC_CHANNELS if cfg.dof == 4 or name != "roll"]
        self.counters = dict.fromkeys(COUNTER_NAMES, 0)
        self._reported: set[str] = set()
        self.js_gain, self.thr_gain, self.actuator = _pilot_map(cfg)
        self.params = ParamTable(self._param_table())

    # ------------------------------------------------------------------ state
    @property
    def timeout_n(self) -> int:
        return max(1, round(self.pilot_timeout_s / self.h))

    def tau(self) -> np.ndarray:
        """The force commanded now: the held input when armed, in MANUAL and not expired."""
        ok = self.armed and self.mode == MODE_MANUAL and not self.expired
        return self.tau_cmd if ok else np.zeros(self.dof)

    @property
    def pilot_failsafe(self) -> bool:
        return self.expired and self.fs_pilot_input >= 1

    def deadline(self) -> int | None:
        """The plant step at which the held input expires (None: nothing to expire)."""
        return self.last_pilot_n + self.timeout_n if self.armed and not self.expired else None

    def check_pilot_timeout(self, n: int) -> None:
        """RC_OVERRIDE_TIME: at plant step n without pilot input → neutral (+ FS_PILOT_INPUT action)."""
        if not (self.armed and not self.expired and n - self.last_pilot_n >= self.timeout_n):
            return
        self.expired = True
        if self.fs_pilot_input >= 1:
            self.counters["pilot_failsafes"] += 1
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Pilot input failsafe: neutral")
        if self.fs_pilot_input >= 2:
            self._disarm("Disarmed: pilot input failsafe")

    def wall_tick(self) -> None:
        """GCS heartbeat-loss failsafe (wall time)."""
        t = self.boot_time()
        if (self.fs_gcs_enable >= 1 and self.armed and not self.gcs_failsafe and self.gcs_seen_at is not None
                and t - self.gcs_seen_at >= self.fs_gcs_timeout_s):
            self.gcs_failsafe = True
            self.counters["gcs_failsafes"] += 1
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"MYGCS: {self.gcs_sysid}, heartbeat lost")
            if self.fs_gcs_enable >= 2:
                self._disarm("Disarmed: GCS failsafe")

    def stats(self) -> dict:
        return {"armed": self.armed, "custom_mode": self.mode, "pilot_failsafe": self.pilot_failsafe,
                "gcs_failsafe": self.gcs_failsafe, "params": self.params.values()}

    # ------------------------------------------------------------------ output
    def heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        if self.pilot_failsafe or self.gcs_failsafe:
            state = mavlink.MAV_STATE_CRITICAL
        autopilot = (mavlink.MAV_AUTOPILOT_GENERIC if self.cfg.sim.autopilot == "generic"
                     else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, autopilot, base, self.mode,
                                                    state, 3))
        ms = round(self.sim_step() * self.h * 1e3) % 2**32
        for key, name in COUNTER_NAMES.items():
            self.send(mavlink.MAVLink_named_value_int_message(ms, name.encode(), self.counters[key]))

    def statustext(self, severity: int, text: str) -> None:
        self.send(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def _reject(self, reason: str, text: str) -> None:
        self.counters[reason] += 1
        if reason not in self._reported:
            self._reported.add(reason)
            self.statustext(mavlink.MAV_SEVERITY_WARNING, text)

    def _ack(self, m: mavlink.MAVLink_message, command: int, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, m.get_srcSystem(),
                                                      m.get_srcComponent()))

    # ------------------------------------------------------------------ input
    def handle(self, m: mavlink.MAVLink_message) -> bool:
        """React to one message; True for pilot input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE, accepted
        or not: in lockstep it means "the controller has answered this step")."""
        kind = m.get_type()
        if kind == "MANUAL_CONTROL":
            self._manual_control(m)
            return True
        if kind == "RC_CHANNELS_OVERRIDE":
            self._rc_override(m)
            return True
        if kind == "HEARTBEAT":
            if m.get_srcSystem() == self.gcs_sysid:
                self.gcs_seen_at = self.boot_time()
                if self.gcs_failsafe:
                    self.gcs_failsafe = False
                    self.statustext(mavlink.MAV_SEVERITY_INFO, "GCS failsafe cleared")
        elif kind in ("COMMAND_LONG", "COMMAND_INT") and self._for_us(m.target_system, m.target_component):
            self._command(m)
        elif kind == "SET_MODE" and m.target_system == self.cfg.sim.system_id:
            ok = bool(m.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            result = self._set_mode(m.custom_mode) if ok else mavlink.MAV_RESULT_DENIED
            self._ack(m, mavlink.MAVLINK_MSG_ID_SET_MODE, result)
        elif kind == "PARAM_REQUEST_LIST" and self._for_us(m.target_system, m.target_component):
            for pv in self.params.all_messages():
                self.send(pv)
        elif kind == "PARAM_REQUEST_READ" and self._for_us(m.target_system, m.target_component):
            pv = self.params.read(param_name(m.param_id), m.param_index)
            if pv is not None:
                self.send(pv)
        elif kind == "PARAM_SET" and self._for_us(m.target_system, m.target_component):
            self._param_set(m)
        elif kind == "FILE_TRANSFER_PROTOCOL" and self._for_us(m.target_system, m.target_component):
            self._ftp_nak(m)
        elif kind == "TIMESYNC" and m.tc1 == 0:  # as ArduPilot: our boot time [ns], their ts1 echoed
            # never 0 (at sim time 0 in lockstep): tc1 = 0 would be a request, which the other
            # side answers, and the two would ping-pong until the first step
            self.send(mavlink.MAVLink_timesync_message(max(1, round(self.sim_step() * self.h * 1e9)), m.ts1))
        return False

    def _for_us(self, system: int, component: int) -> bool:
        sc = self.cfg.sim
        return system in (0, sc.system_id) and component in (0, sc.component_id)

    def _pilot_source_ok(self, m: mavlink.MAVLink_message, what: str, target_ok: bool, target: str) -> bool:
        src = m.get_srcSystem()
        if src != self.gcs_sysid:
            self._reject("wrong_sysid", f"{what} from sysid {src} ignored (GCS {self.gcs_sysid})")
            return False
        if not target_ok:
            self._reject("wrong_target", f"{what} for target {target} ignored")
            return False
        return True

    def _pilot_input(self, what: str, counter: str, axes: np.ndarray) -> None:
        """An input from the GCS: refresh the hold timer, gate on armed + MANUAL, set the force."""
        self.last_pilot_n = self.sim_step()
        if self.expired:
            self.expired = False
            if self.fs_pilot_input >= 1:
                self.statustext(mavlink.MAV_SEVERITY_INFO, "Pilot input failsafe cleared")
        if not self.armed:
            self.axes, self.tau_cmd = self._neutral.copy(), np.zeros(self.dof)
            self._reject("disarmed", f"{what} ignored: disarmed")
        elif self.mode != MODE_MANUAL:
            self.axes, self.tau_cmd = self._neutral.copy(), np.zeros(self.dof)
            self._reject("not_manual", f"{what} ignored: not in MANUAL")
        else:
            self.axes = axes
            self.tau_cmd = self.actuator.wrench(axes)
            self.counters[counter] += 1

    def _manual_control(self, m: mavlink.MAVLink_message) -> None:
        if not self._pilot_source_ok(m, "MANUAL_CONTROL", m.target == self.cfg.sim.system_id, str(m.target)):
            return
        stick = np.clip(np.array([m.x, m.y, m.r], dtype=float), -STICK_MAX, STICK_MAX)
        stick *= 1.0 if self.js_gain is None else self.js_gain
        if self.dof == 4:  # throttle 1500 + (z - 500) 0.8 gain JS_THR_GAIN: z - 500 scaled likewise
            z = min(max(float(m.z), 0.0), 2.0 * Z_NEUTRAL) - Z_NEUTRAL
            z *= 1.0 if self.js_gain is None else self.js_gain * self.thr_gain
            stick = np.array([*stick, Z_NEUTRAL + z, self.axes[4]])  # (roll: the RC override's)
        self._pilot_input("MANUAL_CONTROL", "accepted", stick)

    def _rc_override(self, m: mavlink.MAVLink_message) -> None:
        ok = self._for_us(m.target_system, m.target_component)  # MAVLink routing: 0 = broadcast
        if not self._pilot_source_ok(m, "RC_CHANNELS_OVERRIDE", ok, f"{m.target_system}/{m.target_component}"):
            return
        pwm = {ch: getattr(m, f"chan{ch}_raw") for ch in self._rc_checked}
        bad = {ch: v for ch, v in pwm.items() if v not in (RC_RELEASE, RC_IGNORE) and not RC_MIN_US <= v <= RC_MAX_US}
        if bad:
            ch, v = next(iter(bad.items()))
            self._reject("bad_rc", f"RC override ignored: chan{ch} {v} us not {RC_MIN_US}-{RC_MAX_US}")
            return
        axes = self.axes.copy()
        for name, k in self._rc_axes:
            v = pwm[RC_CHANNELS[name]]
            neutral, half = (Z_NEUTRAL, Z_NEUTRAL) if name == "throttle" else (0.0, STICK_MAX)
            if v == RC_RELEASE:
                axes[k] = neutral
            elif v != RC_IGNORE:
                axes[k] = neutral + (v - RC_NEUTRAL_US) / RC_HALF_RANGE_US * half
        self._pilot_input("RC_CHANNELS_OVERRIDE", "rc_override", axes)

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.expired = False
        self.axes, self.tau_cmd = self._neutral.copy(), np.zeros(self.dof)
        self.statustext(mavlink.MAV_SEVERITY_INFO, text)

    def _set_mode(self, custom_mode: float) -> int:
        mode = int(custom_mode)
        if mode not in ARDUSUB_MODES:
            return mavlink.MAV_RESULT_DENIED
        if mode != self.mode:
            self.mode = mode
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mode {ARDUSUB_MODES[mode]}")
        return mavlink.MAV_RESULT_ACCEPTED

    def _arm(self, m: mavlink.MAVLink_message) -> int:
        arm = m.param1 == 1.0
        if arm and not self.armed:
            boot = self.cfg.sim.boot
            if self.boot_time() < boot.arm_refused_s and m.param2 != ARM_FORCE:
                self.counters["arm_refused"] += 1
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, boot.arm_refused_text)
                return mavlink.MAV_RESULT_FAILED
            self.armed = True
            self.expired = False
            self.last_pilot_n = self.sim_step()
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Armed")
        elif not arm and self.armed:
            self._disarm("Disarmed")
        return mavlink.MAV_RESULT_ACCEPTED

    def _command(self, m: mavlink.MAVLink_message) -> None:
        cmd = m.command
        result = mavlink.MAV_RESULT_ACCEPTED
        params = (m.param1, m.param2, m.param3, m.param4, getattr(m, "param5", 0.0),
                  getattr(m, "param6", 0.0), getattr(m, "param7", getattr(m, "z", 0.0)))
        if not all(math.isfinite(p) for p in params):
            result = mavlink.MAV_RESULT_DENIED  # a NaN/Inf parameter is garbage, not a request
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm(m)
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(m.param2)
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = self.streams.set_interval_us(int(m.param1), m.param2, self.sim_step())
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
            self.flush()  # a started stream sends its first sample now
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            interval = self.streams.interval_us(int(m.param1))
            if interval is None:
                result = mavlink.MAV_RESULT_DENIED
            else:
                self.send(mavlink.MAVLink_message_interval_message(int(m.param1), interval))
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._ack(m, cmd, result)

    def _ftp_nak(self, m: mavlink.MAVLink_message) -> None:
        """MAVFTP: no file system here. Every request gets a NAK (ERR_UnknownCommand), so a ground
        station that tries to download the parameters as a file falls back to PARAM_REQUEST_LIST
        at once instead of after its timeouts."""
        req = bytes(m.payload[:FTP_HEADER])
        if len(req) < FTP_HEADER:
            return
        seq, session, opcode = int.from_bytes(req[0:2], "little"), req[2], req[3]
        if opcode in (FTP_ACK, FTP_NAK):
            return
        header = ((seq + 1) % 65536).to_bytes(2, "little") + bytes([session, FTP_NAK, 1, opcode, 0, 0]) + bytes(4)
        payload = list(header + bytes([FTP_ERR_UNKNOWN_COMMAND]))
        self.send(mavlink.MAVLink_file_transfer_protocol_message(
            0, m.get_srcSystem(), m.get_srcComponent(), payload + [0] * (251 - len(payload))))

    # ------------------------------------------------------------------ parameters
    def _param_set(self, m: mavlink.MAVLink_message) -> None:
        name = param_name(m.param_id)
        pv, why = self.params.write(name, m.param_value)
        if why is not None:
            self.counters["param_refused"] += 1
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param {name} not set: {why}")
        if pv is not None:
            self.send(pv)

    def _param_table(self) -> list[Param]:
        """The parameters this plant models (name: meaning; settable ones change the behaviour)."""
        sc = self.cfg.sim
        i8, i16, f32 = mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_REAL32

        def set_gcs(v: float) -> None:
            self.gcs_sysid = int(v)

        def setter(attr: str) -> Callable[[float], None]:
            return lambda v: setattr(self, attr, v)

        table = [
            Param("SYSID_THISMAV", i16, lambda: sc.system_id),  # read-only: the plant's identity
            *[Param(name, i16, lambda: self.gcs_sysid, set_gcs, 1, 255) for name in GCS_PARAMS],
            Param("RC_OVERRIDE_TIME", f32, lambda: self.pilot_timeout_s, setter("pilot_timeout_s"), 0.01, 120.0),
            Param("FS_PILOT_INPUT", i8, lambda: self.fs_pilot_input, setter("fs_pilot_input"), allowed=FS_ACTIONS),
            Param("FS_PILOT_TIMEOUT", f32, lambda: self.pilot_timeout_s),  # one timer: RC_OVERRIDE_TIME
            Param("FS_GCS_ENABLE", i8, lambda: self.fs_gcs_enable, setter("fs_gcs_enable"), allowed=FS_ACTIONS),
            Param("FS_GCS_TIMEOUT", f32, lambda: self.fs_gcs_timeout_s, setter("fs_gcs_timeout_s"), 0.1, 120.0),
        ]
        if self.js_gain is not None:
            table.append(Param("JS_GAIN_DEFAULT", f32, lambda: self.js_gain, setter("js_gain"), 0.1, 1.0))
            if self.dof == 4:
                table.append(Param("JS_THR_GAIN", f32, lambda: self.thr_gain, setter("thr_gain"), 0.5, 4.0))
        return sorted(table, key=lambda p: p.name)  # stable indices, in name order


def _pilot_map(cfg: Config) -> tuple[float | None, float, LinearMap | ThrusterMap | PlantThrusters]:
    """(JS_GAIN_DEFAULT or None, JS_THR_GAIN, the map from pilot input to force).

    With thrusters (``plant.thrusters``, else ``actuation.thrusters`` when ``actuation.map`` is
    thrusters) the map is ``plant_thrusters`` at gain 1 (and JS_THR_GAIN 1) and MANUAL_CONTROL sticks
    are scaled by the gains first: the same force as the map at those gains, and room for RC
    overrides (which bypass them) to reach full motor input. A linear map has no gain: both inputs
    go straight in.
    """
    if cfg.plant.thrusters is not None:
        path, thr = "plant.thrusters", cfg.plant.thrusters
    elif cfg.actuation.map == "thrusters":
        path, thr = "actuation.thrusters", cfg.actuation.thrusters
    else:
        return None, 1.0, plant_thrusters(cfg)
    unit = {f"{path}.gain": 1.0, f"{path}.throttle_gain": 1.0}
    return thr.gain, thr.throttle_gain, plant_thrusters(replace(cfg, **unit))
