"""System identification from logged runs: ``auvftc identify LOG.mcap [LOG2 ...] --out model.yaml``.

Fits the controller's model of eq. (1) (diagonal M, linear + quadratic damping per axis, no
Coriolis unless ``--coriolis``) and the thrust curve (dead band, ``max_thrust_n``) from what a
log holds: the sticks sent (``/setpoint``, held between samples: ZOH) and the measured motion
(raw ``/mavlink/in`` frames: GLOBAL_POSITION_INT or LOCAL_POSITION_NED vx/vy, ATTITUDE
yaw/yawspeed; ``/pose`` differentiated when there are no frames). ``/truth`` is never read.

Force model: ArduSub's mixer and thrust curve (``service/core/thrusters.py``): per motor
o_i = clamp(B gain stick / 1000, -1, 1), thrust_i = K c(o_i) with c(o) = o|o| (or o) outside the
dead band and 0 inside it, wrench = A thrust. For a fixed dead band the wrench is K times a known
unit wrench phi(stick).

Equation error in integral form over short windows [t1, t2] (no differentiated velocity), per
axis, e.g. surge: m11 (u(t2) - u(t1)) = int (K phi_x - Xu u - Xuu |u| u) dt, on each axis's own
velocity samples: the change is the exact difference of two samples, the force term the exact
integral of the held unit wrench shifted by a transport delay, the damping terms integrals over
a reconstruction of the velocity between samples (``windows.RowBuilder``).
Divided by m the equation is linear in (K/m, Xu/m, Xuu/m): one least-squares fit per axis.
Motion alone fixes only ratios; one known quantity sets the scale (the *anchor*): m11
(``--mass`` or ``calibrate.mass_kg``) or else ``max_thrust_n`` of the thruster map.

The dead band and the delay enter nonlinearly: a 1-D search of the total weighted residual
(dead band: over the distinct motor outputs in the data, where the residual can change; delay:
a grid), with the linear fits inside, alternated twice. Uncertainties: the least-squares
covariance (non-overlapping windows), propagated to the physical parameters; the dead band's
from its residual profile. Fit quality: a free-run simulation of the identified model driven by
the logged sticks, per axis R^2 and residual RMS of the velocity.

The package: ``flight`` (a log read back), ``windows`` (force model, grid, window rows), ``fit``
(least squares, physical parameters, fit quality), ``estimate`` (``identify_logs``, step by
step), ``model_file`` (the ``--model`` file and its header), ``command`` (``auvftc identify``).
"""

from auvftc.tools.identify.estimate import MIN_ACTIVE_S, identify_logs
from auvftc.tools.identify.model_file import header_lines, write_model
from auvftc.tools.identify.windows import unit_wrench

__all__ = ["MIN_ACTIVE_S", "header_lines", "identify_logs", "unit_wrench", "write_model"]
