"""The simulated vehicle: plant + disturbances + actuators, advanced with RK4 under a held tau.

One implementation for `auvftc simulate` and the SITL endpoint. Time is the vehicle's own
(``t`` seconds since start); nothing here reads a clock.
"""

from __future__ import annotations

import math

import numpy as np

from auvftc import jit
from auvftc.config import replace
from auvftc.schema import Config, ThrustersConfig
from auvftc.service.core.thrusters import Z_NEUTRAL, LinearMap, ThrusterMap, plant_actuator
from auvftc.sim_bridge import kernel
from auvftc.sim_bridge.noise import NOISE_BLOCK
from auvftc.sim_bridge.plant import heave_parameters, plant_model


class Disturbance:
    """d(t) = A sin(w t) + band-limited random force; current_ned(t) slowly varying.

    The random part is a first-order Gauss-Markov process sampled at the plant rate and held
    within a step (deterministic for a seed): w <- a w + sqrt(1 - a^2) std n, n ~ N(0, I3) the
    seed's standard normal draws in order (drawn :data:`NOISE_BLOCK` at a time: the same
    sequence whatever the block).
    """

    def __init__(self, cfg: Config, dt: float):
        dc = cfg.disturbance
        self.amp = np.array(dc.sine_amplitude)
        self.omega = dc.sine_omega
        self.current = np.array(dc.current_ned, dtype=float)
        self.cur_var = dc.current_variation
        self.cur_period = dc.current_period_s
        sched = [v for k in dc.current_schedule for v in (k.t_s, k.speed_mps, math.radians(k.direction_deg))]
        self.schedule: np.ndarray | tuple[float, ...] = np.array(sched, dtype=float) if jit.ENABLED else tuple(sched)
        self.steady = self.cur_var == 0.0 and not sched  # the current is the same at every t
        hs = [v for k in dc.heave_schedule for v in (k.t_s, k.buoyancy_change_n, k.current_down_mps)]
        self.heave_schedule: np.ndarray | tuple[float, ...] = np.array(hs, dtype=float) if jit.ENABLED else tuple(hs)
        speed = float(np.hypot(*self.current))
        self.direction = self.current / speed if speed > 0 else np.array([1.0, 0.0])
        self.std = np.array(dc.random_std)
        self.a = math.exp(-2.0 * math.pi * dc.random_bandwidth_hz * dt)
        self.rng = np.random.default_rng(dc.seed)
        self.gain = (math.sqrt(1.0 - self.a**2) * self.std).tolist()  # sqrt(1 - a^2) std
        self.w = np.zeros(3)
        self.noise: np.ndarray | list[float] = np.zeros(0) if jit.ENABLED else []  # the draws not used yet
        self.k = 0  # noise[k] is the next one

    def reserve(self, m: int) -> None:
        """At least m draws from noise[k] on (the unused ones kept, new blocks after them)."""
        have = len(self.noise) - self.k
        if have < m:
            more = self.rng.standard_normal(NOISE_BLOCK * -(-(m - have) // NOISE_BLOCK))
            rest = self.noise[self.k:]
            self.noise = np.concatenate([rest, more]) if jit.ENABLED else rest + more.tolist()
            self.k = 0

    def force(self, t: float) -> np.ndarray:
        return self.amp * math.sin(self.omega * t) + self.w

    def current_ned(self, t: float) -> np.ndarray:
        """The horizontal current at t [m/s, NED] (:func:`kernel.current_ned`)."""
        if self.steady:
            return self.current
        return np.array(kernel.current_ned(*self.current.tolist(), *self.direction.tolist(), self.cur_var,
                                           self.cur_period, self.schedule, t))


class SimulatedVehicle:
    """State x = [x, y, psi, u, v, r] (``dof: 4``: [x, y, psi, u, v, r, z, w], z the depth and w
    the heave velocity, NED down); ``step(dt, tau)`` integrates at the plant rate
    (:func:`kernel.plant_steps` and, 4-DOF, :func:`kernel.heave_steps`, compiled when the
    accelerator is on)."""

    def __init__(self, cfg: Config):
        pc = cfg.plant
        self.dof = cfg.dof
        self.params = plant_model(pc)
        self.h = 1.0 / pc.rate_hz
        ini = pc.initial
        x = [ini.x, ini.y, math.radians(ini.yaw_deg), ini.u, ini.v, ini.r]
        self.x = np.array(x + ([ini.z, ini.w] if self.dof == 4 else []), dtype=float)
        self.t = 0.0
        self.lag = pc.thruster_lag_s
        self.limits = None if pc.thrust_limits is None else np.array(pc.thrust_limits)
        self.tau_actual = np.zeros(self.dof)  # what the thrusters deliver (after lag and limits)
        self.dist = d = Disturbance(cfg, self.h)
        self._steps = 0
        lag = 1.0 - math.exp(-self.h / self.lag) if self.lag > 0.0 else 0.0
        consts = [self.h, lag, *(pc.thrust_limits or (0.0, 0.0, 0.0)), *d.amp.tolist(), d.omega, d.a, *d.gain,
                  *d.current.tolist(), *d.direction.tolist(), d.cur_var, d.cur_period,
                  self.lag > 0.0, self.limits is not None, any(d.amp.tolist()), bool(d.std.any()), d.steady]
        consts = [float(v) for v in consts]
        assert len(consts) == len(kernel.CONSTANTS)
        self._random = bool(d.std.any())
        # the kernel's flat sequences: arrays for the compiled code, Python floats for the plain one
        self._c = np.array(self.params.coefficients) if jit.ENABLED else self.params.coefficients
        self._p = np.array(consts) if jit.ENABLED else tuple(consts)
        if self.dof == 4:
            heave = [self.h, lag, self.lag > 0.0, *heave_parameters(pc), 0.5 * pc.height_m,
                     pc.floor_depth_m - 0.5 * pc.height_m,
                     cfg.disturbance.current_down_mps]  # cur_d: the current's vertical component
            assert len(heave) == len(kernel.HEAVE_CONSTANTS)
            self._ph = np.array(heave, dtype=float) if jit.ENABLED else tuple(float(v) for v in heave)
        self._jit = jit.ENABLED
        if jit.ENABLED:  # load (or compile) the compiled step now, not in the middle of the first tick
            kernel.plant_steps(0, 0, self.x[:6], self.tau_actual[:3], d.w, self.tau_actual[:3], self._c, self._p,
                               d.schedule, d.noise, 0, np.empty(12))
            if self.dof == 4:
                kernel.heave_steps(0, 0, 0.0, 0.0, 0.0, 0.0, self._ph, d.heave_schedule)

    def step(self, dt: float, tau_cmd: np.ndarray) -> None:
        """Advance by dt (rounded to whole plant steps) holding the commanded tau (ZOH): (X, Y, N),
        and in 4-DOF (X, Y, N, Z) with Z the heave force [N, down] (a 3-vector: Z = 0)."""
        self.steps(max(1, round(dt / self.h)), tau_cmd)

    def steps(self, n: int, tau_cmd: np.ndarray) -> None:
        """:meth:`step` by n plant steps."""
        d = self.dist
        if self._random:
            d.reserve(3 * n)
        if self.dof == 4:
            z, wz, tz = kernel.heave_steps(n, self._steps, float(self.x[6]), float(self.x[7]),
                                           float(self.tau_actual[3]), float(tau_cmd[3]) if len(tau_cmd) > 3 else 0.0,
                                           self._ph, d.heave_schedule)
            x_h, ta_h, tau_h = self.x[:6], self.tau_actual[:3], tau_cmd[:3]
        else:
            x_h, ta_h, tau_h = self.x, self.tau_actual, tau_cmd
        if self._jit:  # the kernel writes the new state (x, tau delivered, w) into a new array
            out = np.empty(12)
            d.k = kernel.plant_steps(n, self._steps, x_h, ta_h, d.w, np.asarray(tau_h, dtype=float), self._c, self._p,
                                     d.schedule, d.noise, d.k, out)
        else:
            out = [0.0] * 12
            d.k = kernel.plant_steps(n, self._steps, x_h.tolist(), ta_h.tolist(), d.w.tolist(),
                                     [float(v) for v in tau_h], self._c, self._p, d.schedule, d.noise, d.k, out)
        self._steps += n
        self.t = self._steps * self.h
        state = np.asarray(out)  # (3-DOF: x, tau_actual and w are views of it)
        if self.dof == 4:
            self.tau_actual = np.append(state[6:9], tz)
            self.x = np.append(state[:6], (z, wz))
        else:
            self.tau_actual, self.x = state[6:9], state[:6]
        if self._random:
            d.w = state[9:]

    def heave_disturbance(self) -> tuple[float, float]:
        """4-DOF: (net buoyancy [N, + up] while submerged, vertical current [m/s, down]) now
        (:func:`kernel.heave_at`): the truth the controller's vertical estimate is scored on."""
        b, wc = kernel.heave_at(self._ph, self.dist.heave_schedule, self._steps * self.h)
        return float(b), float(wc)

    @property
    def eta(self) -> np.ndarray:
        return self.x[:3]

    @property
    def nu(self) -> np.ndarray:
        return self.x[3:6]


class PlantThrusters:
    """A :class:`ThrusterMap`'s forward map (stick -> wrench) through the compiled
    :func:`kernel.thruster_wrench`: the same function, bit for bit (in 4-DOF the vertical motors
    through it too, :meth:`ThrusterMap.wrench`'s stick (x, y, r[, z[, roll]]))."""

    def __init__(self, m: ThrusterMap):
        self.map = m
        self.dof = m.dof
        self._c = np.array(m.coefficients)
        self._cv = np.array(m.heave_coefficients) if m.dof == 4 else self._c
        xs, ys = (m.curve.xs, m.curve.ys) if m.curve.xs else ([0.0], [0.0])
        self._xs, self._ys = np.array(xs, dtype=float), np.array(ys, dtype=float)
        self.wrench(np.zeros(3))  # loaded (or compiled) now, not at the first stick

    def wrench(self, stick: np.ndarray) -> np.ndarray:
        s0, s1, s2 = stick[:3]
        w = kernel.thruster_wrench(self._c, self._xs, self._ys, float(s0), float(s1), float(s2))
        if self.dof == 3:
            return np.array(w)
        h = self.map.heave_input(float(stick[3]) if len(stick) > 3 else Z_NEUTRAL)
        roll = float(stick[4]) if len(stick) > 4 else 0.0
        return np.array((*w, kernel.thruster_wrench(self._cv, self._xs, self._ys, h, roll, 0.0)[2]))


def plant_thrusters(cfg: Config) -> LinearMap | ThrusterMap | PlantThrusters:
    """The plant's true stick -> wrench map (:func:`plant_actuator`), compiled when the
    accelerator is on."""
    act = plant_actuator(cfg)
    return PlantThrusters(act) if jit.ENABLED and isinstance(act, ThrusterMap) else act


def warm_up() -> None:
    """Call every compiled plant function once with the types the plant passes (compiling them,
    or loading them from the cache): the thrusters, a step with every disturbance and heave (a
    4-DOF plant), the current."""
    heave = {"dof": 4, **{f"{s}.{k}": 1.0 for s in ("plant", "model") for k in ("mz", "Zww", "buoyancy_n")}}
    cfg = replace(Config(), **{"disturbance.random_std": (1.0, 1.0, 0.1), "disturbance.current_variation": 0.1,
                               "plant.thrust_limits": (50.0, 50.0, 10.0), "plant.thruster_lag_s": 0.1,
                               "plant.thrusters": ThrustersConfig(), **heave})
    v = SimulatedVehicle(cfg)
    v.step(0.02, plant_thrusters(cfg).wrench(np.array([100.0, 0.0, 0.0, 700.0])))
    v.dist.current_ned(v.t)
