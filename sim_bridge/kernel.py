"""The simulated vehicle's plant steps as plain functions on floats, compiled by numba when the
accelerator is on (:mod:`auvftc.jit`); the same source runs as it is without it.

State x = [x, y, psi, u, v, r] (NED position, heading; body velocities). The dynamics are eq. (1)
with the true ``plant`` parameters (:func:`auvftc.service.core.model.accel`, the controller's
own equations, compiled here). The ocean current enters through the relative velocity
nu_r = nu - J(psi)^T [Vc_n, Vc_e, 0]: Coriolis and damping act on nu_r, which for an
irrotational, constant current is Fossen's relative-velocity model.

With ``dof: 4`` the state gains [z, w] (depth, NED down, and heave velocity) and
:func:`heave_steps` advances them beside :func:`plant_steps`: with no pitch or roll the heave
equation shares nothing with the horizontal one (the rigid-body Coriolis terms in w vanish for
p = q = 0), so RK4 of the two apart is RK4 of the whole and the horizontal state is the 3-DOF
plant's, bit for bit.

Arguments are flat float sequences: numpy arrays when compiled, lists or tuples when not (there
numpy's scalar arithmetic would cost ~3x Python's floats); ``x, y, psi, ... = seq`` reads both.
:class:`auvftc.sim_bridge.vehicle.SimulatedVehicle` builds them (``constants``) and keeps the
state between calls.
"""

from __future__ import annotations

import math
from collections.abc import MutableSequence, Sequence

from auvftc.jit import jit
from auvftc.service.core import model, thrusters

accel = jit(model.accel)
thruster_wrench = jit(thrusters.motor_wrench)  # the plant's true thrusters, stick -> wrench

# the heave step's constants (4-DOF), in this order (SimulatedVehicle builds them)
HEAVE_CONSTANTS = ("h", "lag", "has_lag", "mz", "Zw", "Zww", "buoyancy", "surface", "deepest", "cur_d")

# the plant step's constants, in this order (SimulatedVehicle builds them); flags are 1.0 / 0.0
CONSTANTS = ("h", "lag", "lim_x", "lim_y", "lim_n", "amp_x", "amp_y", "amp_n", "omega", "a_w", "g_x", "g_y", "g_n",
             "cur_n", "cur_e", "dir_n", "dir_e", "cur_var", "cur_period",
             "has_lag", "has_limits", "sine", "random", "steady")


@jit
def keyframes(sched: Sequence[float], t: float) -> tuple[float, float]:
    """The two values of a schedule of keyframes (``sched`` = t_k, a_k, b_k, flat, times
    non-decreasing, at least one) at t: linear between keyframes, the first before it, the last
    after it; equal times: a step."""
    n = len(sched) // 3
    k = 0
    while k + 1 < n and sched[3 * (k + 1)] <= t:
        k += 1
    a, b = sched[3 * k + 1], sched[3 * k + 2]
    if k + 1 < n and t > sched[3 * k]:  # t_k < t < t_k+1
        f = (t - sched[3 * k]) / (sched[3 * k + 3] - sched[3 * k])
        a += f * (sched[3 * k + 4] - a)
        b += f * (sched[3 * k + 5] - b)
    return a, b


@jit
def current_ned(cur_n: float, cur_e: float, dir_n: float, dir_e: float, var: float, period: float,
                sched: Sequence[float], t: float) -> tuple[float, float]:
    """The current at t [m/s]: the mean (cur_n, cur_e), or with a schedule (``sched`` = keyframes
    t_k, speed_k, direction_k [s, m/s, rad], flat, times non-decreasing; empty: none) its value at t
    (speed and direction linear between keyframes, the first before it, the last after it; equal
    times: a step), plus var sin(2 pi t / period) along its direction."""
    if len(sched) >= 3:
        speed, ang = keyframes(sched, t)
        dir_n, dir_e = math.cos(ang), math.sin(ang)
        cur_n, cur_e = speed * dir_n, speed * dir_e
    s = math.sin(2.0 * math.pi * t / period)
    return cur_n + dir_n * var * s, cur_e + dir_e * var * s


@jit
def xdot(c: Sequence[float], psi: float, u: float, v: float, r: float, fx: float, fy: float, fn: float,
         vc_n: float, vc_e: float) -> tuple[float, float, float, float, float, float]:
    """x_dot of eq. (1), eta_dot = J nu, M nu_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + d, for
    the model c (:attr:`VesselModel.coefficients`), (fx, fy, fn) = tau + d [N, N, N m] and
    (vc_n, vc_e) the current in NED [m/s]. x and y do not enter the dynamics."""
    cs, sn = math.cos(psi), math.sin(psi)
    # relative velocity: the current in body axes subtracted
    du, dv, dr = accel(c, u - (cs * vc_n + sn * vc_e), v - (-sn * vc_n + cs * vc_e), r, fx, fy, fn)
    return cs * u - sn * v, sn * u + cs * v, r, du, dv, dr


@jit
def clip(v: float, lim: float) -> float:
    """min(max(v, -lim), lim), as Python evaluates it (a NaN stays NaN)."""
    if -lim > v:
        v = -lim
    return lim if lim < v else v


@jit
def plant_steps(n: int, steps: int, x: Sequence[float], ta: Sequence[float], w: Sequence[float],
                tc: Sequence[float], c: Sequence[float], p: Sequence[float], sched: Sequence[float],
                noise: Sequence[float], k: int, out: MutableSequence[float]) -> int:
    """n plant steps of h from step number ``steps`` (t = steps h) holding the commanded tau tc
    (ZOH): thrust limits, first-order thruster lag, the Gauss-Markov random force
    w <- a w + g noise (three draws from noise[k:] a step), then classical RK4 of :func:`xdot`
    with d(t) = A sin(w t) + w and the current of :func:`current_ned` at the step's start (``sched``
    its schedule). Writes the state after them into ``out`` (x, delivered tau, w: 12 floats; no
    tuples to box, no arrays to make from them) and returns the next k.

    Written out on scalars (with 6 states, per-call overhead would cost more than the
    arithmetic in pure Python); tests/reference/plant.py holds the same step in numpy (matrix
    form of eq. (1), generic RK4) and the tests compare them. Without a sine disturbance the
    force is the same at the four stages of a step."""
    (h, lag, lim0, lim1, lim2, amp0, amp1, amp2, omega, a_w, g0, g1, g2, cur_n, cur_e, dir_n, dir_e, cur_var,
     cur_period, has_lag, has_limits, sine, random, steady) = p
    half, sixth = 0.5 * h, h / 6.0
    tc0, tc1, tc2 = tc
    if has_limits:
        tc0, tc1, tc2 = clip(tc0, lim0), clip(tc1, lim1), clip(tc2, lim2)
    ta0, ta1, ta2 = ta
    w0, w1, w2 = w
    x0, x1, psi, u, v, r = x
    t0 = steps * h
    vn, ve = (cur_n, cur_e) if steady else current_ned(cur_n, cur_e, dir_n, dir_e, cur_var, cur_period, sched, t0)
    arg4, s4 = math.nan, 0.0  # the last step's end: its sine is this step's start when the arguments are equal
    for _ in range(n):
        if has_lag:  # first-order thruster lag
            ta0, ta1, ta2 = ta0 + (tc0 - ta0) * lag, ta1 + (tc1 - ta1) * lag, ta2 + (tc2 - ta2) * lag
        else:
            ta0, ta1, ta2 = tc0, tc1, tc2
        if random:
            w0, w1, w2 = a_w * w0 + g0 * noise[k], a_w * w1 + g1 * noise[k + 1], a_w * w2 + g2 * noise[k + 2]
            k += 3
        if not steady:
            vn, ve = current_ned(cur_n, cur_e, dir_n, dir_e, cur_var, cur_period, sched, t0)
        # k1 .. k4 of x_dot = f(t, x) with tau held and d(t) = A sin(w t) + w_random
        if sine:
            arg0 = omega * t0
            s0 = s4 if arg0 == arg4 else math.sin(arg0)
            fx, fy, fn = ta0 + (amp0 * s0 + w0), ta1 + (amp1 * s0 + w1), ta2 + (amp2 * s0 + w2)
        else:
            fx, fy, fn = ta0 + w0, ta1 + w1, ta2 + w2
        a0, a1, a2, a3, a4, a5 = xdot(c, psi, u, v, r, fx, fy, fn, vn, ve)
        if sine:
            s1 = math.sin(omega * (t0 + half))
            fx, fy, fn = ta0 + (amp0 * s1 + w0), ta1 + (amp1 * s1 + w1), ta2 + (amp2 * s1 + w2)
        b0, b1, b2, b3, b4, b5 = xdot(c, psi + half * a2, u + half * a3, v + half * a4, r + half * a5,
                                      fx, fy, fn, vn, ve)
        c0, c1, c2, c3, c4, c5 = xdot(c, psi + half * b2, u + half * b3, v + half * b4, r + half * b5,
                                      fx, fy, fn, vn, ve)
        if sine:
            arg4 = omega * (t0 + h)
            s4 = math.sin(arg4)
            fx, fy, fn = ta0 + (amp0 * s4 + w0), ta1 + (amp1 * s4 + w1), ta2 + (amp2 * s4 + w2)
        d0, d1, d2, d3, d4, d5 = xdot(c, psi + h * c2, u + h * c3, v + h * c4, r + h * c5, fx, fy, fn, vn, ve)
        x0 += sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        x1 += sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        psi += sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        u += sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        v += sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        r += sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        steps += 1
        t0 = steps * h
    out[0], out[1], out[2], out[3], out[4], out[5] = x0, x1, psi, u, v, r
    out[6], out[7], out[8], out[9], out[10], out[11] = ta0, ta1, ta2, w0, w1, w2
    return k


@jit
def heave_at(c: Sequence[float], sched: Sequence[float], t: float) -> tuple[float, float]:
    """(net buoyancy [N, + up], vertical current [m/s, down]) at t: the constants c's, or with a
    schedule (``sched`` = keyframes t_k, buoyancy change_k, current_k, flat, times non-decreasing;
    empty: none) plant.buoyancy_n + the change and the current at t (:func:`keyframes`)."""
    if len(sched) < 3:
        return c[6], c[9]
    db, wc = keyframes(sched, t)
    return c[6] + db, wc


@jit
def heave_accel(c: Sequence[float], z: float, w: float, tz: float, buoy: float, cur_d: float) -> float:
    """w_dot of the heave equation, mz w_dot + Zw w_r + Zww |w_r| w_r = tau_z - b(z), for the
    constants c (:data:`HEAVE_CONSTANTS`), w_r = w - cur_d (the current's vertical component) and
    b(z) = the net buoyancy ``buoy`` once the vehicle's centre is at least half its height below the
    surface (z >= surface), 0 above (it breaks the surface: it floats there)."""
    mz, Zw, Zww, surface = c[3], c[4], c[5], c[7]
    wr = w - cur_d
    b = buoy if z >= surface else 0.0
    return (tz - (Zw + Zww * abs(wr)) * wr - b) / mz


@jit
def heave_steps(n: int, steps: int, z: float, w: float, ta: float, tc: float, c: Sequence[float],
                sched: Sequence[float]) -> tuple[float, float, float]:
    """n heave steps of h from step number ``steps`` (t = steps h) holding the commanded heave force
    tc (ZOH): the thruster lag as :func:`plant_steps` applies it, then classical RK4 of
    (z_dot, w_dot) = (w, :func:`heave_accel`) with the buoyancy and vertical current of
    :func:`heave_at` at the step's start (``sched`` its schedule); after each step the surface and
    the floor stop the vehicle: its centre never rises above the surface (z >= 0) nor sinks deeper
    than ``deepest`` (resting on the floor), the velocity into them set to 0. Returns (z, w,
    delivered tau_z). tests/reference/plant.py holds the same step in numpy."""
    h, lag, has_lag, deepest = c[0], c[1], c[2], c[8]
    half, sixth = 0.5 * h, h / 6.0
    b, wc = heave_at(c, sched, steps * h)
    for _ in range(n):
        if len(sched) > 0:
            b, wc = heave_at(c, sched, steps * h)
        ta = ta + (tc - ta) * lag if has_lag else tc
        a1 = heave_accel(c, z, w, ta, b, wc)
        z2, w2 = z + half * w, w + half * a1
        a2 = heave_accel(c, z2, w2, ta, b, wc)
        z3, w3 = z + half * w2, w + half * a2
        a3 = heave_accel(c, z3, w3, ta, b, wc)
        z4, w4 = z + h * w3, w + h * a3
        a4 = heave_accel(c, z4, w4, ta, b, wc)
        z += sixth * (w + 2.0 * w2 + 2.0 * w3 + w4)
        w += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if z < 0.0:  # the surface: the thrust that would lift it out goes into the air
            z = 0.0
            w = 0.0 if w < 0.0 else w
        elif z > deepest:  # the sea floor: it rests there
            z = deepest
            w = 0.0 if w > 0.0 else w
        steps += 1
    return z, w, ta
