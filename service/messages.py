"""Frozen records that cross stage boundaries. SI units, NED, integer nanoseconds."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PoseSample:
    """A measured pose eta = [x, y, psi] in NED (psi wrapped to (-pi, pi])."""

    t_ns: int  # time on the service clock when the sample was taken/received
    x: float
    y: float
    psi: float
    source: str = "global"  # "global" (GLOBAL_POSITION_INT+ATTITUDE) | "local" | "sim"
    epoch: int = 0  # relocations accepted by the pose gate so far (a change: re-anchor the controller)
    jump: tuple[float, float, float] = (0.0, 0.0, 0.0)  # that relocation's jump off the prediction (x, y, psi)
    boot_ms: int | None = None  # the vehicle's stamp (time_boot_ms) of the position
    yaw_boot_ms: int | None = None  # and of the yaw
    z: float | None = None  # dof 4: the depth the position message carried [m, down]; None: none (or 3-DOF)
