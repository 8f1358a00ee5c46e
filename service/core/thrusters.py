"""Actuator maps: MANUAL_CONTROL stick (x, y, r) <-> body wrench (X, Y, N); with ``dof: 4`` stick
(x, y, r, z) <-> wrench (X, Y, N, Z), z in 0..1000 (500 neutral, > 500 up) and Z the heave force
(NED: positive down). Pure numpy.

Two maps with one interface (``wrench(stick)`` forward, ``solve(tau)`` inverse):

- :class:`LinearMap`: stick 1000 = ``actuation.full_scale`` on each axis (the simple case); in
  4-DOF Z = -(z - 500) / 500 ``actuation.full_scale_z``.
- :class:`ThrusterMap`: ArduSub's path (docs/ardusub.md). Pilot input = gain * stick / 1000;
  per horizontal motor out_i = clamp(f_i x + l_i y + w_i r, -1, 1) (no renormalisation:
  saturation is per motor, so combined axes couple); thrust_i = curve(out_i); body wrench
  X = sum thrust_i f_i, Y = sum thrust_i l_i, N = sum thrust_i w_i * yaw_arm_m. In 4-DOF the
  throttle t = gain * JS_THR_GAIN * (z - 500) / 500 (clipped to [-1, 1]) drives the vertical
  motors: out_j = clamp(throttle_j t + roll_j roll, -1, 1) (roll neutral from MANUAL_CONTROL;
  the clamp couples the pair when it is not), thrust along body +z, Z = sum thrust_j (ArduSub's
  motors 5, 6: throttle factor -1, so z > 500 pushes up).

``solve`` returns the integer stick whose *produced* wrench is nearest the request (weighted by
each axis's full-stick wrench) and that produced wrench, which is what the observer and the
anti-windup must see. For the thruster map it starts from each axis's exact one-axis inverse
(a monotonic table of the forward map) and refines the coupled problem with a few damped
Gauss-Newton steps, then rounds to integer sticks. Heave has motors of its own (the vertical
ones, roll neutral), so its inverse is the exact one-axis one, whatever the other axes do.

A stick without a 4th entry has z = 500 (neutral heave): 3-DOF code drives a 4-DOF map as it is.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from auvftc.schema import ActuationConfig, Config, ThrustCurve, ThrustersConfig

STICK_MAX = 1000.0
Z_NEUTRAL = 500.0  # MANUAL_CONTROL z: 0..1000, 500 neutral (contract.Z_NEUTRAL)
_GN_STEPS = 12
_TOL = 1e-8  # weighted squared residual: 1e-4 of full stick per axis, below the stick's resolution


class Actuator(Protocol):
    def wrench(self, stick: Sequence[float]) -> np.ndarray: ...

    def solve(self, tau: Sequence[float]) -> tuple[np.ndarray, np.ndarray]: ...


class LinearMap:
    """stick = tau / full_scale * 1000 (rounded, clipped); wrench = stick / 1000 * full_scale.
    A 4th full-scale entry (4-DOF): Z = -(z - 500) / 500 * full_scale[3], z = 500 - 500 Z / full."""

    def __init__(self, full_scale: Sequence[float]):
        self.full = np.asarray(full_scale, dtype=float)  # wrench at full stick
        self.unit = self.full[:3] / STICK_MAX
        self.dof = 4 if len(self.full) == 4 else 3

    def wrench(self, stick: Sequence[float]) -> np.ndarray:
        w = np.clip(np.asarray(stick[:3], dtype=float), -STICK_MAX, STICK_MAX) * self.unit
        if self.dof == 3:
            return w
        z = min(max(float(stick[3]), 0.0), 2.0 * Z_NEUTRAL) if len(stick) > 3 else Z_NEUTRAL
        return np.append(w, (Z_NEUTRAL - z) / Z_NEUTRAL * self.full[3])

    def solve(self, tau: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        tau = np.asarray(tau, dtype=float)
        stick = np.clip(np.rint(tau[:3] / self.unit), -STICK_MAX, STICK_MAX)
        if self.dof == 3:
            return stick, stick * self.unit
        z = min(max(float(np.rint(Z_NEUTRAL - tau[3] / self.full[3] * Z_NEUTRAL)), 0.0), 2.0 * Z_NEUTRAL)
        stick = np.append(stick, z)
        return stick, self.wrench(stick)


class Curve:
    """Motor output o in [-1, 1] -> thrust [N] (in :func:`motor_wrench`), and the slope the
    inverse steers by (``slope``: inside the dead band, the slope at its edge, so a motor parked
    there can be driven out when another axis needs it)."""

    def __init__(self, c: ThrustCurve):
        self.kind = c.kind
        self.dead = c.deadband
        self.k = c.max_thrust_n
        self.xs: list[float] = []  # the table's outputs and thrusts (kind: table)
        self.ys: list[float] = []
        if c.kind == "table":
            pts = np.asarray(c.table, dtype=float)
            self.xs, self.ys = pts[:, 0].tolist(), pts[:, 1].tolist()

        # the kind's slope, chosen once (the inverse calls it per motor and step)
        self.slope = {"table": self._table_slope, "deadband_quadratic": self._quadratic_slope}.get(
            c.kind, self._linear_slope)

    def _table_slope(self, o: float) -> float:
        xs, ys = self.xs, self.ys
        i = min(max(int(np.searchsorted(xs, o)) - 1, 0), len(xs) - 2)
        return (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])

    def _quadratic_slope(self, o: float) -> float:
        return 2.0 * self.k * max(abs(o), self.dead)

    def _linear_slope(self, o: float) -> float:
        return self.k


class ThrusterMap:
    """ArduSub's stick -> mixer -> motor -> thrust -> wrench (module docstring).

    Plain Python floats on the per-tick path: a handful of motors, where numpy's per-call
    overhead would cost more than the arithmetic.
    """

    def __init__(self, cfg: ThrustersConfig, dof: int = 3):
        self.dof = dof
        self.gain = cfg.gain
        self.motors = [tuple(float(v) for v in m) for m in cfg.motors]  # (forward, lateral, yaw)
        self.arm = cfg.yaw_arm_m
        self.curve = Curve(cfg.curve)
        self._scale = self.gain / STICK_MAX
        # what motor_wrench takes: (gain / 1000, yaw arm, curve kind, dead band, max thrust, then
        # forward, lateral, yaw of each motor), all floats
        self.coefficients = (self._scale, float(self.arm), float(CURVE_KINDS.index(self.curve.kind)),
                             float(self.curve.dead), float(self.curve.k), *(v for m in self.motors for v in m))
        # one-axis forward tables over every integer stick (monotonic): the inverse's start
        self._tables, self._branches = _axis_tables(self.coefficients, tuple(self.curve.xs), tuple(self.curve.ys))
        self.full = np.array([max(abs(t[0]), abs(t[-1])) for t in self._tables])  # full-stick wrench
        self._w = [1.0 / v for v in self.full]  # residual weights: each axis relative to its full stick
        self._last = (0.0, 0.0, 0.0)  # the previous solution: the next request is usually near it
        self._zero_w = self._wrench((0.0, 0.0, 0.0))  # the wrenches of the neutral stick and of _last (the
        self._last_w = self._zero_w  # inverse's start candidates: not evaluated again every solve)
        if dof == 4:
            self._heave_setup(cfg)

    def _heave_setup(self, cfg: ThrustersConfig) -> None:
        """The vertical motors as :func:`motor_wrench` takes them (``heave_coefficients``): pilot
        input x = (z - 500) * gain * JS_THR_GAIN / 500 = t, y = roll (as 1000 * roll), factors
        (throttle_j, roll_j, 1) and arm 1, so its third output is sum thrust_j = Z; the one-axis
        table over z = 0..1000 (the inverse)."""
        t_scale = cfg.gain * cfg.throttle_gain / Z_NEUTRAL
        self._t_cap = min(Z_NEUTRAL, 1.0 / t_scale)  # |z - 500| beyond this is |t| > 1: clipped
        roll = 1.0 / (STICK_MAX * t_scale)  # roll_j y = roll_j roll for y = s1 t_scale, s1 = 1000 roll
        self.heave_coefficients = (t_scale, 1.0, *self.coefficients[2:5],
                                   *(v for thr, rl in cfg.vertical for v in (float(thr), float(rl) * roll, 1.0)))
        table, self._heave_branches = _heave_table(self.heave_coefficients, tuple(self.curve.xs),
                                                   tuple(self.curve.ys), self._t_cap)
        self.full = np.append(self.full, max(abs(table[0]), abs(table[-1])))

    def heave_input(self, z: float) -> float:
        """z stick (0..1000) -> what :func:`motor_wrench` takes with ``heave_coefficients``: z - 500,
        clipped where the throttle reaches +-1."""
        return _heave_input(z, self._t_cap)

    def _heave(self, z: float, roll: float = 0.0) -> float:
        """Z [N] of z stick z (0..1000) and roll stick roll (+-1000 = roll input +-1)."""
        return motor_wrench(self.heave_coefficients, self.curve.xs, self.curve.ys, self.heave_input(z), roll,
                            0.0)[2]

    def outputs(self, stick: Sequence[float]) -> list[float]:
        """Motor outputs in [-1, 1] for a stick (clipped to +-1000)."""
        sc, cap = self._scale, STICK_MAX
        x, y, r = (min(max(float(v), -cap), cap) * sc for v in stick)
        return [min(max(f * x + l * y + w * r, -1.0), 1.0) for f, l, w in self.motors]

    def wrench(self, stick: Sequence[float]) -> np.ndarray:
        """The wrench of (x, y, r) (3-DOF) or (x, y, r[, z[, roll]]) (4-DOF: z 500 and roll 0 when
        not given; roll = 1000 x ArduSub's roll input, which only the plant's RC override sets)."""
        if self.dof == 3:
            return np.array(self._wrench(stick))
        z = float(stick[3]) if len(stick) > 3 else Z_NEUTRAL
        roll = float(stick[4]) if len(stick) > 4 else 0.0
        return np.array((*self._wrench(stick[:3]), self._heave(z, roll)))

    def _wrench(self, stick: Sequence[float]) -> tuple[float, float, float]:
        s0, s1, s2 = stick
        return motor_wrench(self.coefficients, self.curve.xs, self.curve.ys, float(s0), float(s1), float(s2))

    def _one_axis(self, k: int, tau_k: float) -> float:
        """The stick on axis k alone whose wrench is nearest tau_k (:func:`_nearest`)."""
        return _nearest(self._branches[k], tau_k)

    def _residual(self, tau: Sequence[float], s: Sequence[float], W: tuple[float, float, float] | None = None
                  ) -> tuple[list[float], float, tuple[float, float, float]]:
        """The weighted residual of stick s (floats) against tau, its square, and s's wrench (``W``:
        known already)."""
        if W is None:
            W = motor_wrench(self.coefficients, self.curve.xs, self.curve.ys, s[0], s[1], s[2])
        w0, w1, w2 = self._w
        r = [w0 * (tau[0] - W[0]), w1 * (tau[1] - W[1]), w2 * (tau[2] - W[2])]
        return r, r[0] * r[0] + r[1] * r[1] + r[2] * r[2], W

    def _jacobian(self, s: Sequence[float]) -> list[list[float]]:
        """d(weighted wrench)/d stick (3 x 3), with surrogate slopes the steps steer by: a motor
        in the dead band counts with the slope at its edge, a clipped one with a tenth of the slope
        at full output (so a step can bring it back)."""
        sc, slope = self._scale, self.curve.slope
        x, y, r = (v * sc for v in s)
        ff = fl = fw = ll = lw = ww = 0.0
        for f, l, w in self.motors:
            o = f * x + l * y + w * r
            g = (slope(o) if abs(o) <= 1.0 else 0.1 * slope(1.0 if o > 0 else -1.0)) * sc
            ff += g * f * f
            fl += g * f * l
            fw += g * f * w
            ll += g * l * l
            lw += g * l * w
            ww += g * w * w
        wx, wy, wn = self._w
        wn *= self.arm
        return [[wx * ff, wx * fl, wx * fw], [wy * fl, wy * ll, wy * lw], [wn * fw, wn * lw, wn * ww]]

    def solve(self, tau: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        stick = self._solve_horizontal([float(v) for v in tau[:3]])
        if self.dof == 4:  # the vertical motors alone: the exact one-axis inverse
            z = Z_NEUTRAL + round(_nearest(self._heave_branches, float(tau[3])))
            stick = np.append(stick, min(max(z, 0.0), 2.0 * Z_NEUTRAL))
        return stick, self.wrench(stick)

    def _solve_horizontal(self, tau: list[float]) -> np.ndarray:
        """(x, y, r) of the module docstring's inverse for tau = (X, Y, N)."""
        # start from the best of: each axis's own inverse, the previous solution, neutral
        s, r, err, W = None, None, math.inf, None
        for cand, known in (([self._one_axis(k, tau[k]) for k in range(3)], None), (list(self._last), self._last_w),
                            ([0.0, 0.0, 0.0], self._zero_w)):
            rc, ec, wc = self._residual(tau, cand, known)
            if ec < err:
                s, r, err, W = cand, rc, ec, wc
        cap = STICK_MAX
        for _ in range(_GN_STEPS):
            if err < _TOL:
                break
            (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self._jacobian(s)
            r0, r1, r2 = r
            # Gauss-Newton: (J^T J + damping) step = J^T r
            h00, h11, h22 = a0 * a0 + b0 * b0 + c0 * c0, a1 * a1 + b1 * b1 + c1 * c1, a2 * a2 + b2 * b2 + c2 * c2
            h01, h02, h12 = a0 * a1 + b0 * b1 + c0 * c1, a0 * a2 + b0 * b2 + c0 * c2, a1 * a2 + b1 * b2 + c1 * c2
            damp = 1e-6 * (h00 + h11 + h22) + 1e-15
            step = _solve3([[h00 + damp, h01, h02], [h01, h11 + damp, h12], [h02, h12, h22 + damp]],
                           [a0 * r0 + b0 * r1 + c0 * r2, a1 * r0 + b1 * r1 + c1 * r2, a2 * r0 + b2 * r1 + c2 * r2])
            for _ in range(6):  # backtracking: take the first step that lowers the residual
                s_new = [min(max(a + b, -cap), cap) for a, b in zip(s, step)]
                r_new, err_new, w_new = self._residual(tau, s_new)
                if err_new < err:
                    break
                step = [0.5 * v for v in step]
            else:
                break
            s, r, err, W = s_new, r_new, err_new, w_new
        self._last, self._last_w = tuple(s), W
        # np.clip(np.rint(s), -cap, cap) on three floats (round: half to even as rint, copysign: rint's -0.0)
        return np.array([min(max(math.copysign(round(v), v), -cap), cap) for v in s])


CURVE_KINDS = ("deadband_quadratic", "linear", "table")  # ThrusterMap.coefficients[2] indexes this


def motor_wrench(c: Sequence[float], xs: Sequence[float], ys: Sequence[float], s0: float, s1: float, s2: float
                 ) -> tuple[float, float, float]:
    """The body wrench (X, Y, N) of stick (s0, s1, s2) through the thrusters c =
    :attr:`ThrusterMap.coefficients` (the table's points xs, ys when the curve is one): the
    module docstring's path, stick clipped to +-1000, motor outputs to +-1.

    The one forward map: the controller's inverse calls it as it is, the simulated plant
    (sim_bridge/kernel.py) compiles this same function when the accelerator is on (plain floats,
    a flat tuple, no calls numba could not compile)."""
    scale, arm, kind, dead, k = c[0], c[1], c[2], c[3], c[4]
    cap = STICK_MAX
    s0 = -cap if -cap > s0 else s0  # min(max(s, -cap), cap)
    s1 = -cap if -cap > s1 else s1
    s2 = -cap if -cap > s2 else s2
    x, y, r = (cap if cap < s0 else s0) * scale, (cap if cap < s1 else s1) * scale, (cap if cap < s2 else s2) * scale
    X = Y = N = 0.0
    for i in range(5, len(c), 3):
        f, lat, w = c[i], c[i + 1], c[i + 2]
        o = f * x + lat * y + w * r
        o = -1.0 if o < -1.0 else o
        o = 1.0 if o > 1.0 else o
        if kind == 2.0:  # table
            t = float(np.interp(o, xs, ys))
        elif abs(o) < dead:
            t = 0.0
        elif kind == 0.0:  # deadband_quadratic
            t = k * o * abs(o)
        else:  # linear
            t = k * o
        X += f * t
        Y += lat * t
        N += w * t
    return X, Y, N * arm


def _heave_input(z: float, cap: float) -> float:
    """:meth:`ThrusterMap.heave_input` with the throttle's cap on |z - 500|."""
    h = min(max(z, 0.0), 2.0 * Z_NEUTRAL) - Z_NEUTRAL
    return -cap if -cap > h else (cap if cap < h else h)


# The one-axis tables are 2001 (heave: 1001) forward evaluations each, ~60 ms a map in all: memoised
# on what they depend on (a campaign's runs, and a run's plant and service, build the same maps).
# The arrays are shared: read-only.
@functools.lru_cache(maxsize=32)
def _axis_tables(c: tuple[float, ...], xs: tuple[float, ...], ys: tuple[float, ...]
                 ) -> tuple[list[np.ndarray], list[dict[float, tuple[np.ndarray, np.ndarray, float]]]]:
    """The horizontal axes' forward tables over every integer stick, each axis alone, and their
    :func:`_branch` inverses."""
    grid = np.arange(-STICK_MAX, STICK_MAX + 1.0)
    tables = [_frozen(np.array([motor_wrench(c, xs, ys, *(float(v) if i == k else 0.0 for i in range(3)))[k]
                                for v in grid])) for k in range(3)]
    return tables, [{sgn: _branch(t, sgn) for sgn in (1.0, -1.0)} for t in tables]


@functools.lru_cache(maxsize=32)
def _heave_table(c: tuple[float, ...], xs: tuple[float, ...], ys: tuple[float, ...], cap: float
                 ) -> tuple[np.ndarray, dict[float, tuple[np.ndarray, np.ndarray, float]]]:
    """The vertical motors' Z over every z stick 0..1000 (index = z, roll neutral) and its
    :func:`_branch` inverses."""
    table = _frozen(np.array([motor_wrench(c, xs, ys, _heave_input(float(z), cap), 0.0, 0.0)[2]
                              for z in np.arange(0.0, 2.0 * Z_NEUTRAL + 1.0)]))
    return table, {sgn: _branch(table, sgn) for sgn in (1.0, -1.0)}


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _branch(table: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray, float]:
    """One axis alone from its forward ``table`` over every integer stick (odd length, neutral in
    the middle), wrench of sign ``sign``: strictly increasing |wrench| -> stick offset from
    neutral, and the smallest non-zero |wrench| (the jump at the dead band's edge)."""
    half = (len(table) - 1) // 2
    d = sign * (1.0 if table[-1] >= table[0] else -1.0)  # stick direction giving that sign
    j = np.arange(half + 1)
    mag = np.maximum.accumulate(np.maximum(sign * table[(j * d + half).astype(int)], 0.0))
    keep = np.concatenate([[True], np.diff(mag) > 0])
    xs, js = mag[keep], d * j[keep]
    first = float(xs[1]) if len(xs) > 1 else math.inf
    if len(xs) > 1 and js[1] * d > 1:  # a dead band: interpolate from its edge, not from 0
        xs, js = xs[1:], js[1:]
    return xs, js.astype(float), first


def _nearest(branches: dict[float, tuple[np.ndarray, np.ndarray, float]], tau_k: float) -> float:
    """The stick offset whose one-axis wrench is nearest tau_k (inside the dead band's jump: 0 or
    the edge, whichever is nearer)."""
    xs, js, first = branches[1.0 if tau_k >= 0 else -1.0]
    target = abs(tau_k)
    if target < 0.5 * first:
        return 0.0
    return float(np.interp(target, xs, js))


def _solve3(H: list[list[float]], g: list[float]) -> list[float]:
    """H x = g for a symmetric positive definite 3 x 3 (Cramer's rule)."""
    (a, b, c), (d, e, f), (p, q, k) = H
    det = a * (e * k - f * q) - b * (d * k - f * p) + c * (d * q - e * p)
    if det == 0.0:
        return [0.0, 0.0, 0.0]
    x = g[0] * (e * k - f * q) - b * (g[1] * k - f * g[2]) + c * (g[1] * q - e * g[2])
    y = a * (g[1] * k - f * g[2]) - g[0] * (d * k - f * p) + c * (d * g[2] - g[1] * p)
    z = a * (e * g[2] - g[1] * q) - b * (d * g[2] - g[1] * p) + g[0] * (d * q - e * p)
    return [x / det, y / det, z / det]


def actuator(act: ActuationConfig, dof: int = 3) -> LinearMap | ThrusterMap:
    """The service's map: how it believes sticks become forces (``dof`` 4: with heave)."""
    if act.map == "linear":
        return LinearMap(act.full_scale if dof == 3 else (*act.full_scale, act.full_scale_z))
    return ThrusterMap(act.thrusters, dof)


def plant_actuator(cfg: Config) -> LinearMap | ThrusterMap:
    """The simulated vehicle's true map: ``plant.thrusters`` when given, else the service's."""
    if cfg.plant.thrusters is not None:
        return ThrusterMap(cfg.plant.thrusters, cfg.dof)
    return actuator(cfg.actuation, cfg.dof)
