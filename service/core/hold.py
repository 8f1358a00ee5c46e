"""A failsafe hold inside the controller, pure: the observer dead-reckoning it (:func:`hold_step`)
and the heading hold of a position-only hold (``failsafe.hold_heading``, :class:`HeadingHold`).

While only the position is stale (a position dropout past ``failsafe.coast_s``) and the yaw
still arrives, the hold sends neutral surge and sway but keeps the heading on the mission's
(psi_d, r_d, r_d_dot of the reference) with a yaw moment. A neutral yaw would leave the vehicle
to its passive yaw dynamics: the Munk moment (m22 - m11) u v of eq. (1) turns a vehicle that
coasts sideways on, so it yawed 18-21 deg in a 1.5 s hold on config/scenarios/pose_faults.yaml.

In a current (``controller.current`` with ``hold_drift``) the hold dead-reckons the vehicle as what it
is, a body carried by the water: the model's damping acts on the velocity through the water,
nu - J^T V_hat (the estimate's :meth:`~current.CurrentEstimator.relative`), so a neutral vehicle
drifts towards the current's velocity instead of coming to rest over the ground, and the energy
bound is on that relative velocity.

The law is the yaw row of eq. (1) linearised by the nominal model (the ``model`` section, the one
the observer dead-reckons the hold on) and closed by a critically damped PD at ``wn``:

    r_dot_wanted = r_d_dot - wn^2 wrap(psi - psi_d) - 2 wn (r - r_d)
    N = (r_dot_wanted - a_n(nu, 0)) / b_n

with a_n(nu, tau) the model's yaw acceleration (``model.accel``) and b_n = a_n(0, (0, 0, 1)) its
yaw acceleration per N m (1 / m33 for a diagonal inertia). The caller clips N to the actuators'
yaw limit and sends it through the actuator map with zero surge and sway.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from auvftc.service.core.frames import ZERO3, Vec3, vec3, wrap_float
from auvftc.service.core.model import VesselModel
from auvftc.service.core.observer import NNObserver, innovation, observer_step, partial_innovation

if TYPE_CHECKING:
    from auvftc.service.core.current import CurrentEstimator


class HeadingHold:
    """N = the yaw moment that holds the heading on the mission's (module docstring)."""

    def __init__(self, model: VesselModel, wn: float):
        self._accel = model.accel_function()
        self._per_nm = self._accel(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)[2]  # b_n [rad/s^2 per N m]
        self.kp, self.kd = wn * wn, 2.0 * wn

    def moment(self, psi: float, nu: Sequence[float], psi_d: float, r_d: float, r_d_dot: float) -> float:
        """N [N m] at the measured heading ``psi`` [rad] and the velocity ``nu`` (u, v, r) for the
        mission's heading ``psi_d``, its rate ``r_d`` and acceleration ``r_d_dot``."""
        u, v, r = nu
        wanted = r_d_dot - self.kp * wrap_float(psi - psi_d) - self.kd * (r - r_d)
        return (wanted - self._accel(u, v, r, 0.0, 0.0, 0.0)[2]) / self._per_nm


def through_water(drift: CurrentEstimator | None, psi: float, nu: Vec3) -> Vec3:
    """nu less the estimated current at the heading psi, nu - J(psi)^T V_hat (``drift`` None: nu)."""
    return nu if drift is None else drift.relative(math.cos(psi), math.sin(psi), nu)


def kinetic(model: VesselModel, nu: Vec3) -> float:
    """nu^T diag(M) nu (twice the kinetic energy in the diagonal inertia)."""
    return model.m11 * nu[0] * nu[0] + model.m22 * nu[1] * nu[1] + model.m33 * nu[2] * nu[2]  # (inf, not OverflowError)


def hold_energy(e_max: float | None, model: VesselModel, nu: Vec3, moment: float, dt: float) -> float:
    """The bound of :func:`hold_step` this tick: nu_hat's energy when the hold began (``e_max``
    None), plus the work the yaw moment puts in over dt (twice it: :func:`kinetic` is twice the energy)."""
    e = kinetic(model, nu) if e_max is None else e_max
    return e + 2.0 * max(0.0, moment * nu[2]) * dt if moment else e


def hold_step(dt: float, substeps: int, obs: NNObserver, model: VesselModel, eta: Any,
              e_max: float, moment: float = 0.0, drift: CurrentEstimator | None = None) -> tuple[Vec3, Vec3]:
    """(eta_hat, nu_hat) after dt of (6) with tau = (0, 0, ``moment``) (0: neutral; a heading
    hold's yaw moment, ``hold.HeadingHold``) and f_hat = the nominal model's -M^-1 (C + D) nu_r
    (``substeps`` Euler steps), nu_r = nu_hat less the current estimate ``drift``'s J^T V_hat (None:
    nu_r = nu_hat); eta None: eta_tilde = 0 (dead reckoning); an axis None: not measured (the yaw
    alone, a position dropout). The kinetic energy of nu_r cannot grow beyond what the wrench puts
    in: nu_r is scaled back to ``e_max`` (its value when the hold began, plus the moment's work:
    the caller's, :func:`through_water`) if the explicit steps (quadratic Coriolis, a fast
    transient) would make it."""
    h = dt / substeps
    eh, nh = obs.eh, obs.nh
    meas = None if eta is None else tuple(eta[:3])
    partial = meas is not None and None in meas
    if meas is not None and not partial:
        meas = vec3(meas)
    m_inv_tau = ZERO3 if moment == 0.0 else model.accel(0.0, 0.0, 0.0, 0.0, 0.0, moment)
    for _ in range(substeps):
        et = ZERO3 if meas is None else partial_innovation(meas, eh) if partial else innovation(meas, eh)
        u, v, r = through_water(drift, eh[2], nh)
        f = model.accel(u, v, r, 0.0, 0.0, 0.0)
        eh, nh = observer_step(h, math.cos(eh[2]), math.sin(eh[2]), eh, nh, et, f, m_inv_tau, obs.gains)
    rel = through_water(drift, eh[2], nh)
    e = kinetic(model, rel)
    if not math.isfinite(e):
        return obs.eh, ZERO3
    if e > e_max:
        k = math.sqrt(e_max / e)
        nh = (nh[0] - (1.0 - k) * rel[0], nh[1] - (1.0 - k) * rel[1], rel[2] * k)
    return eh, nh
