"""References with analytic first and second derivatives: circle, figure-eight, waypoints, hold.

psi_d = atan2(y_d_dot, x_d_dot) is unwrapped continuously over time (docs/control_law.md); where the
reference speed is zero the last heading is held.

With ``dof: 4`` the reference gains a depth z_d (``trajectory.depth``, :class:`DepthProfile`):
X_d = [x_d, y_d, psi_d, z_d]. A helix is a circle with a descending profile; a lawnmower at a
survey depth is waypoints with one level.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from auvftc.schema import DepthProfileConfig, TrajectoryConfig
from auvftc.service.core.frames import unwrap_to

_EPS_SPEED = 1e-9


class RefSample(NamedTuple):
    """X_d = [x_d, y_d, psi_d], X_d_dot and X_d_ddot at one time (a named tuple: one is made every
    tick, at a third of a frozen dataclass's cost)."""

    eta: np.ndarray
    eta_dot: np.ndarray
    eta_ddot: np.ndarray


class Path2D:
    """A planar path p(t) with analytic p_dot(t), p_ddot(t)."""

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def sample_floats(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(x, y, x_dot, y_dot, x_ddot, y_ddot): :meth:`sample` as plain floats (the
        controller's per-tick path; paths with closed forms override it without arrays)."""
        p, pd, pdd = self.sample(t)
        return float(p[0]), float(p[1]), float(pd[0]), float(pd[1]), float(pdd[0]), float(pdd[1])


class _Periodic(Path2D):
    """A closed-form path of radius R and angular rate w: ``sample_floats`` is the definition."""

    def __init__(self, radius: float, omega: float):
        self.R, self.w = radius, omega

    def sample(self, t):
        x, y, xd, yd, xdd, ydd = self.sample_floats(t)
        return np.array([x, y]), np.array([xd, yd]), np.array([xdd, ydd])


class Circle(_Periodic):
    """The paper's circle: x = R sin(w t), y = R - R cos(w t) (starts at the origin heading north)."""

    def sample_floats(self, t):
        R, w = self.R, self.w
        s, c = math.sin(w * t), math.cos(w * t)
        return R * s, R - R * c, R * w * c, R * w * s, -R * w * w * s, R * w * w * c


class FigureEight(_Periodic):
    """Lemniscate of Gerono: x = R sin(w t), y = (R/2) sin(2 w t) (starts at the origin)."""

    def sample_floats(self, t):
        R, w = self.R, self.w
        return (R * math.sin(w * t), 0.5 * R * math.sin(2 * w * t),
                R * w * math.cos(w * t), R * w * math.cos(2 * w * t),
                -R * w * w * math.sin(w * t), -2 * R * w * w * math.sin(2 * w * t))


class Waypoints(Path2D):
    """Straight legs at constant speed; each corner replaced by a quadratic Bezier blend.

    The blend starts ``blend_radius`` before the corner and ends the same distance after it
    (less on short legs), traversed at the cruise speed of its chord length ratio so position,
    velocity direction and speed stay continuous up to the blend's curvature. The reference
    stops at the last waypoint.
    """

    def __init__(self, points: list[tuple[float, float]], speed: float, blend_radius: float):
        pts = [np.array(p, dtype=float) for p in points]
        self.speed = speed
        self.pieces: list[tuple[str, tuple, float]] = []  # (kind, geometry, duration)
        start = pts[0]
        for i in range(1, len(pts)):
            a, b = pts[i - 1], pts[i]
            leg = b - a
            L = float(np.linalg.norm(leg))
            if L < 1e-9:
                continue
            if i < len(pts) - 1:
                nxt = pts[i + 1] - b
                Ln = float(np.linalg.norm(nxt))
                rb = min(blend_radius, 0.45 * L, 0.45 * Ln) if Ln > 1e-9 else 0.0
            else:
                rb = 0.0
            p_in = b - leg / L * rb
            self._line(start, p_in)
            if rb > 0.0:
                p_out = b + nxt / Ln * rb
                # quadratic Bezier start p_in, control b, end p_out with duration T so that the
                # speed at both ends equals the cruise speed: |B'(0)| = 2 rb / T
                T = 2.0 * rb / speed
                self.pieces.append(("bezier", (p_in, b, p_out), T))
                start = p_out
            else:
                start = p_in
        self.end = start
        self.total = sum(p[2] for p in self.pieces)

    def _line(self, a: np.ndarray, b: np.ndarray) -> None:
        L = float(np.linalg.norm(b - a))
        if L > 1e-12:
            self.pieces.append(("line", (a, (b - a) / L), L / self.speed))

    def sample(self, t):
        tau = max(0.0, t)
        for kind, g, T in self.pieces:
            if tau <= T:
                if kind == "line":
                    a, d = g
                    return a + d * self.speed * tau, d * self.speed, np.zeros(2)
                p0, p1, p2 = g
                s = tau / T
                pos = (1 - s) ** 2 * p0 + 2 * (1 - s) * s * p1 + s * s * p2
                vel = (2 * (1 - s) * (p1 - p0) + 2 * s * (p2 - p1)) / T
                acc = 2 * (p2 - 2 * p1 + p0) / (T * T)
                return pos, vel, acc
            tau -= T
        return self.end.copy(), np.zeros(2), np.zeros(2)


class Hold(Path2D):
    def sample(self, t):
        return np.zeros(2), np.zeros(2), np.zeros(2)

    def sample_floats(self, t):
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


class Reference:
    """X_d(t) from a path placed by an NED offset and a rotation; psi_d unwrapped over time."""

    def __init__(self, path: Path2D, offset=(0.0, 0.0), rotation: float = 0.0, psi0: float = 0.0):
        self.path = path
        self.offset = np.asarray(offset, dtype=float)
        c, s = math.cos(rotation), math.sin(rotation)
        self.R = np.array([[c, -s], [s, c]])
        self._cs = (c, s, float(self.offset[0]), float(self.offset[1]))
        self.rotation = rotation
        self._psi = psi0  # last heading: continuity anchor
        self._initialised = False

    def sample(self, t: float) -> RefSample:
        px, py, vx, vy, ax, ay = self.path.sample_floats(t)
        c, s, ox, oy = self._cs  # R = [[c, -s], [s, c]]: p = R p_path + offset, p_dot = R p_path_dot
        px, py = c * px - s * py + ox, s * px + c * py + oy
        vx, vy = c * vx - s * vy, s * vx + c * vy
        ax, ay = c * ax - s * ay, s * ax + c * ay
        speed2 = vx * vx + vy * vy
        if speed2 > _EPS_SPEED:
            psi = math.atan2(vy, vx)
            psi = unwrap_to(psi, self._psi) if self._initialised else psi
            r = (vx * ay - vy * ax) / speed2
            # d/dt of r is not needed by the controller (it uses X_d and X_d_dot only)
            self._psi, self._initialised = psi, True
        else:
            psi, r = self._psi, 0.0
        return RefSample(np.array((px, py, psi)), np.array((vx, vy, r)), np.array((ax, ay, 0.0)))


    def positions(self, ts: list[float]) -> list[tuple[float, float]]:
        """(x_d, y_d) at each time of ``ts``, placed as :meth:`sample` places them; the heading's
        continuity anchor is not touched (the controller's reference is unchanged)."""
        c, s, ox, oy = self._cs
        out = []
        for t in ts:
            px, py = self.path.sample_floats(t)[:2]
            out.append((c * px - s * py + ox, s * px + c * py + oy))
        return out


class DepthProfile:
    """z_d(t): piecewise linear through the breakpoints the levels make (module docstring).

    From the start depth the reference dives to the first level at ``dive_rate_mps`` (from t = 0,
    or the level's t if later), then from each next level's t (or when the previous move ended,
    if later) it moves to that level at ``rate_mps`` (0: a step); from ``surface_at_s`` it rises
    to 0 at ``dive_rate_mps``. No level: the start depth is held."""

    def __init__(self, cfg: DepthProfileConfig, z0: float):
        moves = [(t, z, cfg.dive_rate_mps if i == 0 else cfg.rate_mps) for i, (t, z) in enumerate(cfg.levels)]
        if cfg.surface_at_s is not None:
            moves = [m for m in moves if m[0] < cfg.surface_at_s] + [(cfg.surface_at_s, 0.0, cfg.dive_rate_mps)]
        pts = [(0.0, z0)]
        for t, z, rate in moves:
            t0 = max(t, pts[-1][0])
            z_prev = pts[-1][1]
            pts.append((t0, z_prev))
            pts.append((t0 + (abs(z - z_prev) / rate if rate > 0 else 0.0), z))
        self.points = pts

    def sample(self, t: float) -> tuple[float, float]:
        """(z_d, z_d_dot) at t."""
        pts = self.points
        for (t0, z0), (t1, z1) in zip(pts, pts[1:]):
            if t < t1:
                if t < t0 or t1 == t0:
                    return z0, 0.0
                rate = (z1 - z0) / (t1 - t0)
                return z0 + rate * (t - t0), rate
        return pts[-1][1], 0.0


class DivingReference(Reference):
    """:class:`Reference` with the depth profile's z_d appended (dof 4)."""

    def __init__(self, path: Path2D, depth: DepthProfile, offset=(0.0, 0.0), rotation: float = 0.0,
                 psi0: float = 0.0):
        super().__init__(path, offset, rotation, psi0)
        self.depth = depth

    def sample(self, t: float) -> RefSample:
        ref = super().sample(t)
        z, zd = self.depth.sample(t)
        return RefSample(np.append(ref.eta, z), np.append(ref.eta_dot, zd), np.append(ref.eta_ddot, 0.0))


def make_path(cfg: TrajectoryConfig) -> Path2D:
    if cfg.kind == "circle":
        return Circle(cfg.radius, cfg.omega)
    if cfg.kind == "figure8":
        return FigureEight(cfg.radius, cfg.omega)
    if cfg.kind == "waypoints":
        return Waypoints([(w.x, w.y) for w in cfg.waypoints], cfg.speed, cfg.blend_radius)
    return Hold()


def make_reference(cfg: TrajectoryConfig, start_eta: np.ndarray | None = None, dof: int = 3) -> Reference:
    """The configured reference; ``relative`` places its start on the vehicle's start pose. dof 4:
    with the depth profile from the start's depth (``start_eta[3]``, 0 without one)."""
    path = make_path(cfg)
    if cfg.relative and start_eta is not None:
        offset = np.asarray(start_eta[:2]) + np.asarray(cfg.offset)
        rotation = float(start_eta[2]) if cfg.kind != "hold" else 0.0
    else:
        offset, rotation = cfg.offset, 0.0
    psi0 = float(start_eta[2]) if start_eta is not None else 0.0
    if dof == 4:
        depth = DepthProfile(cfg.depth, float(start_eta[3]) if start_eta is not None else 0.0)
        return DivingReference(path, depth, offset, rotation, psi0=psi0)
    return Reference(path, offset, rotation, psi0=psi0)
