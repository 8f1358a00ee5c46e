"""Frames and small maths: J(psi) (2), the angle wrap (Fossen's ssa), geodetic <-> NED.

:func:`wrap` is the one angle wrap of the code base (controller, observer, sensors, pose
decoding, log metrics): every wrapped angle is in (-pi, pi].
"""

from __future__ import annotations

import math

import numpy as np

# WGS-84
_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_TWO_PI = 2.0 * math.pi

Vec3 = tuple[float, float, float]  # the controller's 3-vectors: three Python floats
ZERO3: Vec3 = (0.0, 0.0, 0.0)


def vec3(v) -> Vec3:
    """A 3-vector (array, list or tuple) as three Python floats."""
    a, b, c = v.tolist() if isinstance(v, np.ndarray) else v
    return float(a), float(b), float(c)


def J(psi: float) -> np.ndarray:
    """Rotation body -> NED, eq. (2): eta_dot = J(psi) nu."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_float(angle: float) -> float:
    """:func:`wrap` of a Python float (the controller's hot path: no type dispatch)."""
    return math.pi - (math.pi - angle) % _TWO_PI


def wrap(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap to (-pi, pi] (smallest signed angle); arrays elementwise."""
    if isinstance(angle, (float, int)):  # scalar fast path: Python's % is numpy's floor mod
        return math.pi - (math.pi - angle) % _TWO_PI
    a = np.asarray(angle, dtype=float)
    w = np.pi - np.mod(np.pi - a, _TWO_PI)
    return float(w) if w.ndim == 0 else w


def unwrap_to(angle: float, near: float) -> float:
    """The representative of ``angle`` (mod 2 pi) closest to ``near``: keeps a yaw continuous."""
    return near + wrap_float(angle - near)


def _radii(lat_rad: float) -> tuple[float, float]:
    """Meridian (north) and prime-vertical (east) radii of curvature [m]."""
    s2 = math.sin(lat_rad) ** 2
    rn = _A / math.sqrt(1.0 - _E2 * s2)
    rm = rn * (1.0 - _E2) / (1.0 - _E2 * s2)
    return rm, rn


def geodetic_to_ned(lat_deg: float, lon_deg: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """Flat-earth (equirectangular on WGS-84 radii) projection around an origin: (north, east) [m]."""
    lat0 = math.radians(lat0_deg)
    rm, rn = _radii(lat0)
    dlon = (lon_deg - lon0_deg + 180.0) % 360.0 - 180.0
    return math.radians(lat_deg - lat0_deg) * rm, math.radians(dlon) * rn * math.cos(lat0)


def ned_to_geodetic(north: float, east: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """Inverse of :func:`geodetic_to_ned`: (lat_deg, lon_deg)."""
    lat0 = math.radians(lat0_deg)
    rm, rn = _radii(lat0)
    return lat0_deg + math.degrees(north / rm), lon0_deg + math.degrees(east / (rn * math.cos(lat0)))
