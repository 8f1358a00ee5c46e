"""The earth-frame estimate's fourth component (``dof: 4``, ``controller.current.vertical``): the
heave force the model misses, on floats (docs/control_law.md, "The water current").

With no pitch or roll the heave axis is the same in the body and the earth frame (J's heave row is
1), and a vertical current w_c and a change of the net buoyancy db both enter the heave equation as
a force the model lacks:

    mz w_dot = Z - D(w - w_c) - (b + db),   D(w) = Zw w + Zww |w| w
    d = D(w) - D(w - w_c) - db          (the force the model misses, + down [N])

What is estimated is d, not w_c: with quadratic damping (the BlueROV2's Zw = 0) the force of a
current at rest is Zww |w_c| w_c, whose slope in w_c is 0 at w_c = 0, so an integral on w_c would
learn nothing from a hovering vehicle, while a buoyancy change is a force at any velocity; d is
linear in the innovation whatever its cause. Both readings are reported: the force d, and the
vertical current that would explain it at the vehicle's velocity, w_c = w - D^-1(D(w) - d).

As the horizontal part (current.py): d_hat is the integral of the innovation of an observer of its
own, (6)'s heave row on the nominal model with d_hat and without the NN,

    z_c_dot = w_c + K1_z z_tilde_c,   w_c_dot = (Z_applied + d_hat - D(w_c) - b) / mz + K2_z z_tilde_c
    d_hat_dot = (mz K2_z / T) g <z_tilde_c>,   |d_hat| <= min(D(max_speed_mps), limit_z)

(a steady innovation z_tilde_c = (d - d_hat) / (mz K2_z), so d_hat follows d with the time constant
T = ``vertical_time_s``; Chen, Yang, Guo & Li 2016, the disturbance observer of an extended state),
stepped at new depth fixes only on the innovation averaged over ``vertical_filter_s``, with the dead zone g
on that average against what the depth noise (``failsafe.depth_noise_m`` at the position stream's
rate) alone leaves x ``dead_zone``, no update on a tick whose applied Z is off its command by more
than 1 % of ``actuation.limit_z`` (``saturation: freeze``), none while the tracking pilot coasts or
rejoins, and none shallower than ``min_depth_m`` (at the surface the vehicle loses its buoyancy and
the thrust that would lift it out goes into the air: not a force to learn).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from auvftc.service.core.adaptation import dead_zone
from auvftc.service.core.current import innovation_floor

if TYPE_CHECKING:
    from auvftc.service.core.heave import HeaveModel
    from auvftc.service.core.interfaces import LawSections


def damping_inverse(zw: float, zww: float, y: float) -> float:
    """x with Zw x + Zww |x| x = y (NaN when the model has no heave damping)."""
    if zww > 0.0:
        return math.copysign((-zw + math.sqrt(zw * zw + 4.0 * zww * abs(y))) / (2.0 * zww), y)
    return y / zw if zw > 0.0 else math.nan


class VerticalEstimate:
    """d_hat (``force``: the heave force the model misses, + down [N]) and its observer; the heave
    axis adds ``force / mz`` to its f_hat and calls :meth:`update` once a tick."""

    def __init__(self, cfg: LawSections, model: HeaveModel):
        cc, o, fs = cfg.controller.current, cfg.observer, cfg.failsafe
        self.model = model
        self.K1, self.K2 = float(o.K1_z), float(o.K2_z)
        self.k = model.mz * self.K2 / cc.vertical_time_s
        self.tf = cc.vertical_filter_s
        self.min_depth = cc.min_depth_m
        self.freeze = cc.saturation == "freeze"
        self.tolerance = 0.01 * cfg.actuation.limit_z
        damping = model.Zw * cc.max_speed_mps + model.Zww * cc.max_speed_mps ** 2
        self.bound = min(damping, cfg.actuation.limit_z) if damping > 0.0 else cfg.actuation.limit_z
        rates = cfg.link.stream_rates
        pos = rates.LOCAL_POSITION_NED if cfg.link.position_source == "local" else rates.GLOBAL_POSITION_INT
        self.floor = cc.dead_zone * innovation_floor(fs.depth_noise_m, pos, self.K1, self.K2, self.tf)
        self.window = cc.uncertainty_s
        self.substeps = cfg.controller.substeps if cfg.controller.substeps_z is None else cfg.controller.substeps_z
        self.force = 0.0
        self.zc: float | None = None  # its observer's state (None: starts at the next update)
        self.wc = 0.0
        self.w_avg = 0.0  # its velocity averaged over vertical_filter_s (the velocity d_hat's average was learnt at)
        self._avg = 0.0  # the averaged innovation [m]
        self._mean = self._var = 0.0  # d_hat's running mean and mean square deviation (the uncertainty)
        self._last_z: float | None = None  # the last depth fix's
        self._since = 0.0  # time since it [s]
        self._held = 0.0  # time its observer ran on it held [s]

    def learning(self, tau_cmd: float, tau_applied: float, paused: bool) -> bool:
        """This tick updates the estimate: not ``paused`` and (``saturation: freeze``) Z applied
        within 1 % of ``limit_z`` of its command."""
        return not paused and (not self.freeze or abs(tau_applied - tau_cmd) <= self.tolerance)

    def restart(self) -> None:
        """Its observer starts again at the next update (after a hold); d_hat is kept."""
        self.zc = None

    def update(self, dt: float, z: float, w_hat: float, tau_applied: float, learn: bool) -> None:
        """Once a control tick (dt) with the measured depth z and the Z applied over it: its observer
        advanced (started at z and the heave axis's w_hat); on a new depth fix (z changed) one step
        of the averaged innovation and, ``learn`` and deeper than ``min_depth_m``, of d_hat over the
        time since the last fix; its position correction at the fix only, weighted by the ticks since
        the last one (current.py's reasons)."""
        if self.zc is None:
            self.zc, self.wc = z, w_hat
        zc, wc, m = self.zc, self.wc, self.model
        self._since += dt
        fresh = z != self._last_z
        if fresh:
            self._last_z = z
            self._fix(z - zc, learn and z >= self.min_depth)
        w = round(self._held / dt) + 1 if fresh else 0
        self._held = 0.0 if fresh else self._held + dt
        h = dt / self.substeps
        push = tau_applied + self.force
        for _ in range(self.substeps):
            zt = w * (z - zc)
            zc, wc = zc + h * (wc + self.K1 * zt), wc + h * (m.accel(wc, push) + self.K2 * zt)
        if math.isfinite(zc) and math.isfinite(wc):
            self.zc, self.wc = zc, wc
            self.w_avg += min(dt / self.tf, 1.0) * (wc - self.w_avg)
        else:
            self.zc = None
        a = min(dt / self.window, 1.0)
        dev = self.force - self._mean
        self._mean += a * dev
        self._var += a * ((1.0 - a) * dev * dev - self._var)

    def _fix(self, z_tilde: float, learn: bool) -> None:
        """A new fix with this innovation: the average and, ``learn``, the integral of the average."""
        h, self._since = self._since, 0.0
        self._avg += min(h / self.tf, 1.0) * (z_tilde - self._avg)
        g = dead_zone(self._avg, self.floor) if learn else 0.0
        if g == 0.0:
            return
        d = self.force + min(h, 1.0) * self.k * g * self._avg
        if math.isfinite(d):
            self.force = min(max(d, -self.bound), self.bound)

    def current(self) -> float:
        """The vertical current [m/s, down] that would explain d_hat at its observer's velocity
        (averaged as the innovation is: d_hat is the force over that window)."""
        m = self.model
        w = self.w_avg
        return w - damping_inverse(m.Zw, m.Zww, m.Zw * w + m.Zww * abs(w) * w - self.force)

    @property
    def uncertainty(self) -> float:
        """The RMS wander of d_hat about its running mean over ``uncertainty_s`` [N]."""
        return math.sqrt(max(self._var, 0.0))

    def report(self) -> tuple[float, float, float]:
        """(vertical current [m/s, down], force [N, down], its uncertainty [N]) for ``/current``."""
        return self.current(), self.force, self.uncertainty
