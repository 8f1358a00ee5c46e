"""Frozen records that cross stage boundaries. SI units, NED, integer nanoseconds."""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PoseSample:
    """A measured pose eta = [x, y, psi] in NED (psi wrapped to (-pi, pi])."""

    t_ns: int  # time on the service clock when the sample was taken/received
    x: float
    y: float
    psi: float
    source: str = "global"  # "global" (GLOBAL_POSITION_INT+ATTITUDE) | "local" | "sim"


@dataclass(frozen=True)
class Reference:
    """Desired eta_d, its first and second time derivatives (psi_d unwrapped)."""

    t_ns: int
    eta: Vec3
    eta_dot: Vec3
    eta_ddot: Vec3


@dataclass(frozen=True)
class Wrench:
    """Body-frame generalised force tau = [X (N), Y (N), N (N m)]."""

    t_ns: int
    tau: Vec3
