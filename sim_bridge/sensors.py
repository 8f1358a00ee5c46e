"""Simulated sensors and the message-stream scheduler of the SITL plant (no I/O, no clock).

Time is counted in whole plant steps ``n`` (``t = n * h``, ``h = 1 / plant.rate_hz``, 1 ms by
default), so every schedule is exact integer arithmetic and deterministic. Each stream
(:class:`MessageStream`) has

- an interval in plant steps (``None`` = disabled; changed at run time by
  ``MAV_CMD_SET_MESSAGE_INTERVAL``; intervals are rounded to whole plant steps);
- a latency in plant steps: a sample taken at step ``n`` is *sent* at ``n + latency`` and
  stamped with the send time (``time_boot_ms`` = send time, like an autopilot whose estimate
  lags: the receiver cannot see the latency in the timestamp). Before ``t = 0`` the vehicle is
  taken to have rested in its initial state, so delayed streams start at ``t = 0`` too;
- a sampler drawing its white noise from its own generator seeded with
  ``[sensors.seed, msg_id]`` (changing one stream's rate does not change another's noise);
- its scheduled faults (``sensors.faults``, :mod:`sim_bridge.sensor_faults`): dropout, jump,
  NaN/Inf, freeze, time_boot_ms step, latency step, per stream and time window.

Sensor streams built by :func:`sensor_streams` (GPS noise/bias/latency from ``sensors.gps``,
heading from ``sensors.compass``; a rate of 0 means "every control tick" =
``1 / sim.lockstep_step_s``):

==================== ============================================================
GLOBAL_POSITION_INT  lat/lon (1e-7 deg) of the noisy NED position around
                     ``sensors.origin_lat_deg/lon_deg``; alt = relative_alt = 0 mm;
                     vx/vy NED velocity [cm/s]; hdg compass heading [cdeg, 0..35999]
GPS_RAW_INT          3D fix, same position model, vel [cm/s], cog [cdeg] (65535 when
                     slower than 0.1 m/s), h_acc = 1000 * noise std [mm]
ATTITUDE             yaw wrapped to (-pi, pi] [rad], yawspeed [rad/s]; roll = pitch = 0
LOCAL_POSITION_NED   x/y noisy NED position [m], vx/vy [m/s]; z = vz = 0
==================== ============================================================

With ``dof: 4`` a depth sensor (``sensors.depth``: rate, white noise, bias, latency; its own
seed or ``sensors.seed``) samples the true depth z + bias + noise as SCALED_PRESSURE2 (the
BlueROV2's pressure sensor: press_abs = (101325 + 1023.6 * 9.80665 * depth) / 100 hPa, 15 degC;
the sensor's own rate: SET_MESSAGE_INTERVAL does not change it), streamed first at each step,
and the position messages carry its newest reading when they are sent, as ArduSub's EKF reports
its depth: LOCAL_POSITION_NED z [m], GLOBAL_POSITION_INT alt = relative_alt = -1000 depth [mm]
(negative below the surface). Their vertical velocity (LOCAL_POSITION_NED vz [m/s],
GLOBAL_POSITION_INT vz [cm/s], down positive) is the EKF's like vx, vy: the heave velocity w when
the position is sampled, with ``sensors.gps.velocity_noise_std_mps`` noise of the stream's
second generator, [sensors.seed, msg_id, 3] (appended to the position payload, after the heading:
the horizontal draws stay the 3-DOF plant's). The scheduled faults do not reach the depth sensor.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.schema import Config
from auvftc.service.core.frames import J, ned_to_geodetic, wrap_float
from auvftc.service.core.velocity import VelocityReports
from auvftc.sim_bridge.noise import Noise
from auvftc.sim_bridge.sensor_faults import StreamFaults

Sampler = Callable[[np.ndarray, Noise], Any]
Encoder = Callable[[Any, int], mavlink.MAVLink_message]  # (payload, send step) -> message


@dataclass(slots=True)
class MessageStream:
    """One periodic message: when to sample, how late to send, how to encode."""

    msg_id: int
    default_steps: int | None  # interval at start and after "interval 0" [plant steps]
    latency_steps: int
    sample: Sampler  # (state x, noise) -> payload, called at the sample step
    encode: Encoder  # (payload, send step) -> message
    rng: np.random.Generator  # the stream's noise generator (drawn through ``noise``)
    faults: StreamFaults | None = None  # sensors.faults of this stream
    settable: bool = True  # SET_MESSAGE_INTERVAL may change it (not a sensor's own rate: the depth sensor)
    interval_steps: int | None = None
    next_sample: int = 0
    queue: deque[tuple[int, Any]] = field(default_factory=deque)  # (send step, payload)
    noise: Noise = field(init=False)  # rng's draws, in blocks

    def __post_init__(self) -> None:
        self.interval_steps = self.default_steps
        self.next_sample = -self.latency_steps
        self.noise = Noise(self.rng)


class StreamSet:
    """All streams of the plant, polled at plant steps in a fixed order."""

    def __init__(self, h: float, streams: list[MessageStream]):
        self.h = h
        self.streams = {s.msg_id: s for s in streams}

    def set_interval_us(self, msg_id: int, interval_us: float, n: int) -> bool:
        """``MAV_CMD_SET_MESSAGE_INTERVAL`` semantics at step n: -1 off, 0 default, >0 µs.

        Returns False for a message this plant does not stream (or whose rate is a sensor's own).
        A started stream samples at step n first; a running one keeps its phase: its next sample
        is the new interval after its last one, never before n (restarting it at n would send two
        samples a few ms apart, whose noise difference over that dt looks like an implausible
        speed).
        """
        s = self.streams.get(msg_id)
        if s is None or not s.settable or not (interval_us == -1 or interval_us >= 0):
            return False
        old = s.interval_steps
        if interval_us == -1:
            s.interval_steps = None
            return True
        s.interval_steps = (s.default_steps if interval_us == 0
                            else max(1, round(interval_us * 1e-6 / self.h)))
        if s.interval_steps is not None:
            s.next_sample = n if old is None else max(n, s.next_sample - old + s.interval_steps)
        return True

    def interval_us(self, msg_id: int) -> int | None:
        """Current interval [µs] (-1 = disabled), None for a message this plant does not stream."""
        s = self.streams.get(msg_id)
        if s is None:
            return None
        return -1 if s.interval_steps is None else round(s.interval_steps * self.h * 1e6)

    def next_step(self) -> int | None:
        """The earliest plant step at which :meth:`poll` has something to do."""
        best = None
        for s in self.streams.values():
            if s.interval_steps is not None and (best is None or s.next_sample < best):
                best = s.next_sample
            if s.queue and (best is None or s.queue[0][0] < best):
                best = s.queue[0][0]
            held = None if s.faults is None else s.faults.next_release()
            if held is not None and (best is None or held < best):
                best = held
        return best

    def poll(self, n: int, x: np.ndarray) -> list[mavlink.MAVLink_message]:
        """Take the samples due at step n from the true state x; return the messages due."""
        out = []
        for s in self.streams.values():
            faults, queue = s.faults, s.queue
            while s.interval_steps is not None and s.next_sample <= n:
                send, p = s.next_sample + s.latency_steps, s.sample(x, s.noise)
                if faults is None and send <= n and not queue:  # due now, nothing queued before it: sent at once
                    out.append(s.encode(p, n))
                elif faults is None or not faults.held_up(s.next_sample, send, p):
                    if faults is not None:
                        send = faults.send_step(s.next_sample, send, queue[-1][0] if queue else None)
                    queue.append((send, p))
                s.next_sample += s.interval_steps
            if not queue and faults is None:  # (the usual stream: whatever it sampled is sent already)
                continue
            due = []
            while queue and queue[0][0] <= n:
                due.append((n, queue.popleft()[1]))
            if faults is not None:
                due += faults.release(n)  # held-up samples, stamped when they were due
            for stamp, p in due:
                if faults is None:
                    out.append(s.encode(p, stamp))
                elif (p := faults.payload(p, n)) is not None:
                    msg = s.encode(p, stamp)
                    out.append(msg if msg is None else faults.stamp(msg, n))
        return out


def steps_for_rate(rate_hz: float, h: float) -> int | None:
    """Interval in plant steps of length h [s] for a rate [Hz]; None (disabled) for rate 0."""
    return None if rate_hz <= 0 else max(1, round(1.0 / (rate_hz * h)))


def _cdeg(angle_rad: float) -> int:
    """Heading [rad] -> centidegrees in 0..35999; 65535 (unknown) for a non-finite angle."""
    if not math.isfinite(angle_rad):
        return 65535
    return round(math.degrees(angle_rad % (2.0 * math.pi)) * 100.0) % 36000


def _int(v: float, bits: int, signed: bool = True) -> int:
    """round(v); a non-finite v gives the type's minimum (signed) or maximum (unsigned), what a C
    cast of a NaN gives on x86 and MAVLink's 'unknown' (a ``nan`` sensor fault in integer fields)."""
    if math.isfinite(v):
        return round(v)
    return -(2 ** (bits - 1)) if signed else 2**bits - 1


def stream_faults(cfg: Config, msg_id: int, h: float) -> StreamFaults | None:
    """The scheduled faults of one stream (None: it has none)."""
    return StreamFaults(cfg.sensors.faults, msg_id, h) or None


class SensorModel:
    """The sensors' noise and bias model (``sensors`` section) as pure samplers of the true state
    x = [x, y, psi, u, v, r]: ``(x, noise) -> payload``. One model for the SITL streams
    (:func:`sensor_streams`) and the offline simulation (:class:`PoseSampler`).

    On Python floats (the same IEEE operations, in the same order, as the numpy expressions
    ``x[:2] + bias + std * n``); the NED velocity J(psi) nu stays numpy's product (its rounding
    is BLAS's) and is computed once per state for the position streams sampling at one step.
    """

    def __init__(self, cfg: Config):
        gps, compass = cfg.sensors.gps, cfg.sensors.compass
        self.pos_std, self.vel_std = gps.noise_std_m, gps.velocity_noise_std_mps
        self.bias = np.array(gps.bias_m, dtype=float)
        self._b0, self._b1 = (float(b) for b in self.bias)
        self.yaw_std, self.yaw_bias = math.radians(compass.noise_std_deg), math.radians(compass.bias_deg)
        self.rate_std = math.radians(compass.yaw_rate_noise_std_dps)
        self.depth_std, self.depth_bias = cfg.sensors.depth.noise_std_m, cfg.sensors.depth.bias_m
        self._vel_key: tuple[float, ...] | None = None
        self._vel = (0.0, 0.0)

    def _velocity(self, x: np.ndarray) -> tuple[float, float]:
        """(vn, ve) = (J(psi) nu)[:2] of the true state [m/s] (cached for the last state)."""
        key = tuple(x[2:6].tolist())
        if key != self._vel_key:
            vn, ve = (J(x[2]) @ x[3:6])[:2].tolist()
            self._vel_key, self._vel = key, (vn, ve)
        return self._vel

    def position(self, x: np.ndarray, noise: Noise) -> tuple[float, float, float, float]:
        """Noisy (north, east) [m] and NED velocity (vn, ve) [m/s]."""
        n0, n1, n2, n3 = noise.take(4)
        pos_std, vel_std = self.pos_std, self.vel_std
        vn, ve = self._velocity(x)
        return ((float(x[0]) + self._b0) + pos_std * n0, (float(x[1]) + self._b1) + pos_std * n1,
                vn + vel_std * n2, ve + vel_std * n3)

    def position_xy(self, x: np.ndarray, noise: Noise, draws: int = 4) -> tuple[float, float, float, float]:
        """:meth:`position` without the velocity (nan; its draws are taken): the offline pose."""
        n0, n1 = noise.take(draws)[:2]
        pos_std = self.pos_std
        return ((float(x[0]) + self._b0) + pos_std * n0, (float(x[1]) + self._b1) + pos_std * n1,
                math.nan, math.nan)

    def heading(self, x: np.ndarray, noise: Noise, draw: float | None = None) -> float:
        """Compass heading, wrapped to (-pi, pi] [rad] (``draw``: its noise draw, taken already)."""
        n = noise.take(1)[0] if draw is None else draw
        return wrap_float((float(x[2]) + self.yaw_bias) + self.yaw_std * n)

    def global_position(self, x: np.ndarray, noise: Noise) -> tuple:
        """GLOBAL_POSITION_INT: (north, east, vn, ve, heading)."""
        return (*self.position(x, noise), self.heading(x, noise))

    def global_position_xy(self, x: np.ndarray, noise: Noise) -> tuple:
        """:meth:`global_position` as the offline pose uses it (no velocity, heading nan; the 5 draws taken)."""
        return (*self.position_xy(x, noise, 5), math.nan)

    def attitude(self, x: np.ndarray, noise: Noise) -> tuple[float, float]:
        """ATTITUDE: (yaw, yaw rate)."""
        n0, n1 = noise.take(2)
        return self.heading(x, noise, n0), float(x[5]) + self.rate_std * n1

    def depth(self, x: np.ndarray, noise: Noise) -> tuple[float]:
        """The depth sensor (4-DOF state): (depth [m, down],)."""
        return ((float(x[6]) + self.depth_bias) + self.depth_std * noise.take(1)[0],)

    def with_heave(self, sample: Sampler, vertical: Noise) -> Sampler:
        """A position sampler whose payload ends with the heave velocity w [m/s, down] (4-DOF), its
        noise drawn from ``vertical`` (so the horizontal draws are the 3-DOF plant's)."""
        def sampled(x: np.ndarray, noise: Noise) -> tuple:
            return (*sample(x, noise), float(x[7]) + self.vel_std * vertical.take(1)[0])
        return sampled


class DepthReading:
    """The newest depth reading the position messages carry (4-DOF; 0 before the first and in
    3-DOF): what the depth stream delivered last."""

    def __init__(self) -> None:
        self.z = 0.0

    def stream(self, cfg: Config, h: float, control_hz: float, model: SensorModel, encode: Encoder) -> MessageStream:
        """The depth sensor's stream (SCALED_PRESSURE2): each delivered sample becomes the reading,
        then encoded."""
        depth = cfg.sensors.depth
        msg_id = mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2

        def deliver(p: tuple[float], n: int) -> Any:
            self.z = p[0]
            return encode(p, n)

        seed = cfg.sensors.seed if depth.seed is None else depth.seed
        return MessageStream(msg_id, steps_for_rate(depth.rate_hz or control_hz, h), round(depth.latency_s / h),
                             model.depth, deliver, np.random.default_rng([seed, msg_id]), settable=False)


def stream_rng(cfg: Config, msg_id: int) -> np.random.Generator:
    """The noise generator of one stream: seeded with [sensors.seed, msg_id]."""
    return np.random.default_rng([cfg.sensors.seed, msg_id])


def vertical_noise(cfg: Config, msg_id: int) -> Noise:
    """A position stream's vertical velocity noise (4-DOF): seeded with [sensors.seed, msg_id, 3]."""
    return Noise(np.random.default_rng([cfg.sensors.seed, msg_id, 3]))


def sensor_intervals(cfg: Config, h: float, control_hz: float) -> tuple[int | None, int | None, int, int]:
    """(gps interval, compass interval, gps latency, compass latency) in plant steps; a rate of 0
    samples every control tick (``control_hz``)."""
    gps, compass = cfg.sensors.gps, cfg.sensors.compass
    return (steps_for_rate(gps.rate_hz or control_hz, h), steps_for_rate(compass.rate_hz or control_hz, h),
            round(gps.latency_s / h), round(compass.latency_s / h))


class PoseSampler:
    """The pose as the service decodes it from the SITL streams, for the offline simulation:
    the position stream of ``link.position_source`` (GLOBAL_POSITION_INT or LOCAL_POSITION_NED)
    and ATTITUDE's yaw, with the same samplers, generators, rates and latencies as
    :func:`sensor_streams` (a rate of 0: every tick at ``control_hz``; the position sampler
    skips the velocity unless the controller uses the reports (below), but takes its draws). Not modelled: MAVLink's
    field quantisation (lat/lon in 1e-7 deg) and link timing.

    The scheduled faults (``sensors.faults``) apply as in the SITL streams; what the offline loop
    makes of them: a dropped stream or a non-finite sample (the service's decoder rejects it too;
    counted in :attr:`rejected`) is not taken, and the loop judges the pose's age by
    :attr:`arrived` (the streams' messages, which only such a fault stops) as the service does
    (coast, then hold, ``failsafe.late_fix``); a frozen stream
    repeats the last pose, a jump is taken as measured (there is no pose gate offline), a
    time_boot_ms step changes nothing (there is no vehicle clock here) and a held-up sample
    (``reorder``) is not taken (it is older than the one taken before it).

    With ``observer.velocity_source`` vehicle or blend, :attr:`velocity` holds the velocity
    reports as the service reads them (GLOBAL_POSITION_INT / LOCAL_POSITION_NED vn, ve with
    ``sensors.gps.velocity_noise_std_mps``, ATTITUDE's yaw rate with
    ``sensors.compass.yaw_rate_noise_std_dps``; the same checks and timeout); else None.

    :meth:`advance` steps the vehicle, stopping at every plant step where a stream samples (the
    plant's steps are bit-identical however they are split).
    """

    def __init__(self, cfg: Config, h: float, control_hz: float):
        model = SensorModel(cfg)
        gps_steps, compass_steps, gps_lat, compass_lat = sensor_intervals(cfg, h, control_hz)
        # the vehicle's velocity report only where the controller uses it (the same draws either way)
        self.velocity = None if cfg.observer.velocity_source == "observer" else VelocityReports(cfg)
        full = self.velocity is not None
        if cfg.link.position_source == "local":
            pos_id, pos_sample = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                  model.position if full else model.position_xy)
        else:
            pos_id, pos_sample = (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                  model.global_position if full else model.global_position_xy)
        if cfg.dof == 4:  # the SITL's draws (the heave velocity appended)
            pos_sample = model.with_heave(pos_sample, vertical_noise(cfg, pos_id))
        att_id = mavlink.MAVLINK_MSG_ID_ATTITUDE
        self.h = h
        self.n = 0
        self.xy: tuple[float, float] | None = None
        self.psi: float | None = None
        lat = cfg.observer  # the estimate latencies the service is told of (not the simulated ones)
        self._lat = (lat.position_latency_s, lat.yaw_latency_s)
        self.taken: tuple[float, float] = (0.0, 0.0)  # when xy and psi arrived, less those latencies [s]
        self.rejected = 0  # non-finite samples not taken
        # when the position / yaw stream last sent something usable [s, simulation time]: in the SITL the
        # plant streams at the rate the service asks for, so only a dropout or a non-finite fault stops it
        self.arrived: tuple[float, float] = (0.0, 0.0)
        self._pos_id = pos_id
        self._stamp: dict[int, int] = {}  # per stream: the send step of the newest sample taken
        self._faults = (stream_faults(cfg, pos_id, h), stream_faults(cfg, att_id, h))
        self._faulted = any(f is not None for f in self._faults)
        # 4-DOF: the depth the position messages carry (their newest reading) and when it arrived [s]
        self._reading = DepthReading() if cfg.dof == 4 else None
        self.z: tuple[float, float] | None = None
        depth = [] if self._reading is None else [self._reading.stream(cfg, h, control_hz, model, lambda p, n: None)]
        self.streams = StreamSet(h, [
            *depth,
            MessageStream(pos_id, gps_steps, gps_lat, pos_sample, lambda p, n: (pos_id, p, n),
                          stream_rng(cfg, pos_id), self._faults[0]),
            MessageStream(att_id, compass_steps, compass_lat, model.attitude, lambda p, n: (att_id, p, n),
                          stream_rng(cfg, att_id), self._faults[1]),
        ])
        self._due = self.streams.next_step()  # the streams' next event (their schedule changes only in poll)

    def poll(self, x: np.ndarray) -> None:
        """Take the samples due at the current step from the true state x; keep the newest; then
        :attr:`arrived` at this step."""
        n, t = self.n, self.n * self.h
        if self._due is not None and n >= self._due:  # (else nothing due: only the arrival times move on)
            for item in self.streams.poll(n, x):
                if item is None:  # the depth sensor's sample: taken into the reading
                    continue
                msg_id, p, stamp = item
                if self._faulted:  # (without faults a stream's stamps only grow)
                    if stamp < self._stamp.get(msg_id, -1):  # held up (reorder) behind a newer one: not taken
                        continue
                    self._stamp[msg_id] = stamp
                if self.velocity is not None:  # (vn, ve) of the position payload, the ATTITUDE's rate
                    t_ns = round(t * 1e9)
                    if msg_id == self._pos_id:
                        self.velocity.on_ned(p[2], p[3], t_ns)
                    else:
                        self.velocity.on_rate(p[1], t_ns)
                if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                    self.rejected += 1
                elif msg_id == self._pos_id:
                    self.xy = (p[0], p[1])
                    self.taken = (t - self._lat[0], self.taken[1])
                    if self._reading is not None:
                        self.z = (self._reading.z, t)
                else:
                    self.psi = p[0]
                    self.taken = (self.taken[0], t - self._lat[1])
            self._due = self.streams.next_step()
        self.arrived = tuple(a if self._silent(k) else t for k, a in enumerate(self.arrived)) if self._faulted \
            else (t, t)

    def _silent(self, k: int) -> bool:
        """Stream k (0 position, 1 yaw) sends nothing usable now: a dropout or non-finite fault."""
        f = self._faults[k]
        return f is not None and any(x.kind in ("dropout", "nan") for x in f.active(self.n))

    def advance(self, vehicle: Any, dt: float, tau: np.ndarray) -> None:
        """Step ``vehicle`` by dt (whole plant steps) with tau held, sampling on the way."""
        n = self.n
        target = n + max(1, round(dt / self.h))
        while n < target:
            due = self._due
            nxt = target if due is None or due <= n else min(target, due)
            vehicle.steps(nxt - n, tau)
            self.n = n = nxt
            self.poll(vehicle.x)

    def depth(self) -> tuple[float, float] | None:
        """4-DOF: the newest measured depth [m, down] and when it arrived [s]: what the position
        stream's newest message carried (the depth sensor's newest reading when it was sent, as
        LOCAL_POSITION_NED z / GLOBAL_POSITION_INT relative_alt carry it); None before, in 3-DOF."""
        return self.z

    def pose(self) -> np.ndarray:
        """The newest measured [x, y, psi] (after the first :meth:`poll`), as a new array."""
        return np.array([self.xy[0], self.xy[1], self.psi])


def sensor_streams(cfg: Config, h: float) -> list[MessageStream]:
    """GLOBAL_POSITION_INT, GPS_RAW_INT, ATTITUDE and LOCAL_POSITION_NED, 4-DOF after the depth
    sensor's SCALED_PRESSURE2 (module docstring)."""
    sc = cfg.sensors
    lat0, lon0 = sc.origin_lat_deg, sc.origin_lon_deg
    model = SensorModel(cfg)
    gps_steps, compass_steps, gps_lat, compass_lat = sensor_intervals(cfg, h, 1.0 / cfg.sim.lockstep_step_s)
    pos_std, vel_std = model.pos_std, model.vel_std

    def ms(n: int) -> int:
        return round(n * h * 1e3) % 2**32

    def lat_lon(pn: float, pe: float) -> tuple[int, int]:
        lat, lon = ned_to_geodetic(pn, pe, lat0, lon0)
        return _int(lat * 1e7, 32), _int(lon * 1e7, 32)

    reading = DepthReading()  # 4-DOF: the depth stream's newest (0 in 3-DOF: no depth stream)

    def gpi_encode(p: tuple, n: int) -> mavlink.MAVLink_message:
        pn, pe, vn, ve, yaw = p[:5]
        lat, lon = lat_lon(pn, pe)
        alt = _int(-1000.0 * reading.z, 32)
        vz = _int(p[5] * 100, 16) if len(p) > 5 else 0
        return mavlink.MAVLink_global_position_int_message(
            ms(n), lat, lon, alt, alt, _int(vn * 100, 16), _int(ve * 100, 16), vz, _cdeg(yaw))

    def raw_encode(p: tuple, n: int) -> mavlink.MAVLink_message:
        pn, pe, vn, ve = p[:4]
        lat, lon = lat_lon(pn, pe)
        speed = math.hypot(vn, ve)
        cog = _cdeg(math.atan2(ve, vn)) if speed >= 0.1 else 65535
        return mavlink.MAVLink_gps_raw_int_message(
            round(n * h * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, lat, lon, 0, 100, 65535,
            min(_int(speed * 100, 16, signed=False), 65534) if math.isfinite(speed) else 65535, cog, 12, 0,
            round(pos_std * 1000), 0, round(vel_std * 1000), 0, 0)

    def att_encode(p: tuple[float, float], n: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_attitude_message(ms(n), 0.0, 0.0, p[0], 0.0, 0.0, p[1])

    def local_encode(p: tuple, n: int) -> mavlink.MAVLink_message:
        pn, pe, vn, ve = p[:4]
        return mavlink.MAVLink_local_position_ned_message(ms(n), pn, pe, reading.z, vn, ve, p[4] if len(p) > 4 else 0.0)

    def pressure_encode(p: tuple[float], n: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_scaled_pressure2_message(ms(n), (101325.0 + 1023.6 * 9.80665 * p[0]) / 100.0, 0.0,
                                                        1500, 0)

    def rng(msg_id: int) -> np.random.Generator:
        return stream_rng(cfg, msg_id)

    ids = (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
           mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    four = cfg.dof == 4
    depth = [reading.stream(cfg, h, 1.0 / cfg.sim.lockstep_step_s, model, pressure_encode)] if four else []
    gpi, local = ((model.with_heave(model.global_position, vertical_noise(cfg, ids[0])),
                   model.with_heave(model.position, vertical_noise(cfg, ids[3]))) if four
                  else (model.global_position, model.position))
    return [
        *depth,
        MessageStream(ids[0], gps_steps, gps_lat, gpi, gpi_encode, rng(ids[0]), stream_faults(cfg, ids[0], h)),
        MessageStream(ids[1], gps_steps, gps_lat, model.position, raw_encode, rng(ids[1]),
                      stream_faults(cfg, ids[1], h)),
        MessageStream(ids[2], compass_steps, compass_lat, model.attitude, att_encode, rng(ids[2]),
                      stream_faults(cfg, ids[2], h)),
        MessageStream(ids[3], gps_steps, gps_lat, local, local_encode, rng(ids[3]), stream_faults(cfg, ids[3], h)),
    ]
