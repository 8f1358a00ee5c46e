"""Finite-time MIMO command filter (15)-(17), one channel per component of alpha1, on floats.

    e = phi1 - alpha1
    theta_f = -r1 |e|^(1/2) atan(kappa e) + phi2     (16), X_2c_dot = theta_f
    phi1_dot = theta_f                               (15), X_2c = phi1
    phi2_dot = -r2 atan(phi2 - theta_f)              (17)

kappa = 1 is the paper; kappa ~ 10 sharpens atan towards sign and cuts the steady error.
3-vectors are tuples of three floats (the controller's hot path; see controller.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvftc.service.core.frames import ZERO3, Vec3, vec3


class FilterGains(NamedTuple):
    r1: Vec3
    r2: Vec3
    kappa: float


def filter_rate(phi1: Vec3, phi2: Vec3, alpha1: Vec3, g: FilterGains) -> Vec3:
    """X_2c_dot of (16) for the input alpha1 (the output X_2c is phi1)."""
    sqrt, atan = math.sqrt, math.atan
    r1x, r1y, r1n = g.r1
    kappa = g.kappa
    ex, ey, en = phi1[0] - alpha1[0], phi1[1] - alpha1[1], phi1[2] - alpha1[2]
    return (-r1x * sqrt(abs(ex)) * atan(kappa * ex) + phi2[0],
            -r1y * sqrt(abs(ey)) * atan(kappa * ey) + phi2[1],
            -r1n * sqrt(abs(en)) * atan(kappa * en) + phi2[2])


def filter_step(h: float, phi1: Vec3, phi2: Vec3, rate: Vec3, r2: Vec3) -> tuple[Vec3, Vec3]:
    """One explicit Euler step of (15), (17) with X_2c_dot = rate: the new (phi1, phi2)."""
    atan = math.atan
    rx, ry, rn = rate
    p2x, p2y, p2n = phi2
    return ((phi1[0] + h * rx, phi1[1] + h * ry, phi1[2] + h * rn),
            (p2x + h * (-r2[0] * atan(p2x - rx)), p2y + h * (-r2[1] * atan(p2y - ry)),
             p2n + h * (-r2[2] * atan(p2n - rn))))


class CommandFilter:
    """The filter's state (phi1, phi2) and gains; numpy copies of the state on read."""

    def __init__(self, gains: FilterGains):
        self.gains = gains
        self.p1: Vec3 = ZERO3
        self.p2: Vec3 = ZERO3

    @property
    def phi1(self) -> np.ndarray:
        return np.array(self.p1)

    @phi1.setter
    def phi1(self, value) -> None:
        self.p1 = vec3(value)

    @property
    def phi2(self) -> np.ndarray:
        return np.array(self.p2)

    @phi2.setter
    def phi2(self, value) -> None:
        self.p2 = vec3(value)

    def reset(self, alpha1: Vec3) -> None:
        """Start-up: phi1 = alpha1(0), phi2 = 0."""
        self.p1 = vec3(alpha1)
        self.p2 = ZERO3
