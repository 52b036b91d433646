"""The LIN geometry of the controller model: `LinSegment` (a programmed straight line,
position linear and orientation slerp) and `Blend` (the LIN-LIN approximation of a corner:
a quadratic Bezier curve at constant speed)."""

from __future__ import annotations

import numpy as np

from seamgen.geometry.rotations import axis_angle_matrix, rotation_log, slerp
from seamgen.units import DEG

ORI_SPEED_DEG_S = 200.0  # LIN orientation speed limit (KUKA $VEL.ORI1 default; seamgen writes none)


def _poses(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses from rotations (N, 3, 3) and positions (N, 3)."""
    P = np.tile(np.eye(4), (len(p), 1, 1))
    P[:, :3, :3] = R
    P[:, :3, 3] = p
    return P


def _smoothstep(w) -> np.ndarray:
    w = np.clip(np.asarray(w, float), 0.0, 1.0)
    return w * w * (3.0 - 2.0 * w)


class LinSegment:
    """The programmed straight line of a LIN from pose A to pose B (4x4, world, m): position
    linear and orientation slerp on one parameter u in [0, 1] (u outside it extrapolates
    the line and the rotation, which a blend uses), run in T = max(L / v, angle / 200 deg/s)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, v: float):
        self.A, self.B, self.v = np.asarray(A, float), np.asarray(B, float), float(v)
        self.delta = self.B[:3, 3] - self.A[:3, 3]
        self.L = float(np.linalg.norm(self.delta))
        w = rotation_log(self.A[:3, :3].T @ self.B[:3, :3])
        self.th = float(np.linalg.norm(w))
        self.axis = w / self.th if self.th > 1e-12 else np.array([0.0, 0.0, 1.0])
        self.T = max(self.L / self.v, self.th / (ORI_SPEED_DEG_S * DEG))

    @property
    def speed(self) -> float:
        """The TCP speed along the segment (m/s): v, or less where the orientation limit rules."""
        return self.L / self.T if self.T > 0 else self.v

    def position(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        return self.A[:3, 3] + u[..., None] * self.delta

    def rotation(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        if self.th <= 1e-12:
            return np.broadcast_to(self.A[:3, :3], u.shape + (3, 3)).copy()
        return self.A[:3, :3] @ axis_angle_matrix(self.axis, u * self.th)

    def pose(self, u) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, float))
        return _poses(self.rotation(u), self.position(u))


class Blend:
    """The approximation (KRL C_DIS, RAPID zone, URScript r) of the corner between LIN
    segment a (ending at the corner) and b (starting there), as verify models it:

    * it starts where the TCP is d before the corner on a and ends d after it on b, with
      d = min(approximation distance, a.L / 2, b.L / 2) (blends of one segment never overlap);
    * the position follows the quadratic Bezier curve from that start to that end with the
      corner as control point: tangent to a at its start and to b at its end, closest to
      the corner at its middle, at d * sin(theta / 2) / 2 (theta: the turning angle);
    * the orientation goes from a's slerp (continued past the corner) to b's slerp (started
      before it), weighted with a smoothstep of the travelled fraction: equal to a's at the
      start, b's at the end, the rotation speed continuous at both;
    * the TCP runs along it at constant speed (arc length parameterised, the mean of the two
      segments' speeds; slower only if the orientation speed limit demands it), in T.

    An approximation of what a controller does (KUKA's C_DIS contour, ABB's corner zone and
    UR's blend are each their own curve), not a model of one."""

    TABLE = 256  # Simpson intervals of the arc-length table

    def __init__(self, a: LinSegment, b: LinSegment, d: float):
        self.a, self.b = a, b
        self.d = float(max(0.0, min(d, a.L / 2, b.L / 2)))
        self.ua = 1.0 - self.d / a.L if a.L > 0 else 1.0
        self.ub = self.d / b.L if b.L > 0 else 0.0
        self.start = a.position(self.ua)
        self.corner = a.B[:3, 3].copy()
        self.end = b.position(self.ub)
        n = self.TABLE
        tg = np.linspace(0.0, 1.0, n + 1)
        f, fm = self._speed(tg), self._speed((tg[:-1] + tg[1:]) / 2)
        self._t = tg
        self._s = np.concatenate([[0.0], np.cumsum((f[:-1] + 4 * fm + f[1:]) / (6 * n))])
        self.length = float(self._s[-1])
        R0, R1 = a.rotation(self.ua), b.rotation(self.ub)
        turn = float(np.linalg.norm(rotation_log(R0.T @ R1)))
        v = (a.speed + b.speed) / 2
        self.T = max(self.length / v, turn / (ORI_SPEED_DEG_S * DEG)) if v > 0 else 0.0

    def _speed(self, t) -> np.ndarray:
        """|dc/dt| of the Bezier curve."""
        t = np.asarray(t, float)[..., None]
        return np.linalg.norm(2 * (1 - t) * (self.corner - self.start) + 2 * t * (self.end - self.corner), axis=-1)

    def bezier(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None]
        return (1 - t) ** 2 * self.start + 2 * t * (1 - t) * self.corner + t**2 * self.end

    def t_of(self, s) -> np.ndarray:
        """The Bezier parameter at arc length s (m from the blend's start)."""
        return np.interp(np.asarray(s, float), self._s, self._t)

    def point(self, s) -> np.ndarray:
        return self.bezier(self.t_of(s))

    def tangent(self, s) -> np.ndarray:
        """Unit tangent at arc length s."""
        t = self.t_of(s)[..., None]
        d = 2 * (1 - t) * (self.corner - self.start) + 2 * t * (self.end - self.corner)
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)

    @property
    def corner_distance(self) -> float:
        """The blend's closest distance to the corner (at its middle): d * sin(theta / 2) / 2."""
        return float(np.linalg.norm(self.bezier(0.5) - self.corner))

    def rotation(self, s) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        if self.length <= 0:
            return self.b.rotation(np.full(len(s), self.ub))
        Ra = self.a.rotation(self.ua + s / self.a.L)
        Rb = self.b.rotation(self.ub - (self.length - s) / self.b.L)
        return slerp(Ra, Rb, _smoothstep(s / self.length))

    def pose(self, s) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        return _poses(self.rotation(s), self.point(s))
