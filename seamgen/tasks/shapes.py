"""Shapes the task families share, in millimetres, on top of sheetmetal: coordinate steps,
sheets over a (u, v) grid, a hem strip on any surface z(x, y), sheets swept around a
closed outline (a ring around an opening), planar paths of lines and arcs (steps along an
L-profile), the rounded-rectangle outline, rotations and the placement of a seam's centre
at a world point. Pure functions; no randomness."""

from __future__ import annotations

import math

import numpy as np

from seamgen.geometry.rotations import matrix_rpy, rpy_matrix
from seamgen.tasks import sheetmetal as sm


def steps(a: float, b: float, step: float) -> np.ndarray:
    """a .. b (both included) in equal steps no longer than `step`."""
    n = max(1, math.ceil(abs(b - a) / step - 1e-9))
    return np.linspace(a, b, n + 1)


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def surface_grid(us, vs, w_of) -> np.ndarray:
    """The grid (nu, nv, 3) of the surface (u, v, w(u, v)): its grid normal is +w."""
    U, V = np.meshgrid(np.asarray(us, float), np.asarray(vs, float), indexing="ij")
    return np.stack([U, V, w_of(U, V)], axis=-1)


def grad_normal(z_of, x, y, h: float = 1e-3) -> np.ndarray:
    """Unit normal (N, 3) of the surface z = z_of(x, y), upward (central differences)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    dzx = (z_of(x + h, y) - z_of(x - h, y)) / (2 * h)
    dzy = (z_of(x, y + h) - z_of(x, y - h)) / (2 * h)
    return unit(np.column_stack([-dzx, -dzy, np.ones_like(dzx)]))


def loft_hem_xy(edge_pts, inward, z_of, prof=None):
    """The hem strip (sm.hem_section) along the edge stations (N, 2) with their in-plane
    inward vectors (N, 2), lifted onto the panel top z_of(x, y) (sm.loft_hem for a surface
    that varies along the edge too)."""
    prof = sm.hem_section() if prof is None else prof
    secs = []
    for ek, mk in zip(np.asarray(edge_pts, float), np.asarray(inward, float)):
        xy = ek[None, :] + prof[:, :1] * mk[None, :]
        secs.append(np.column_stack([xy, z_of(xy[:, 0], xy[:, 1]) + prof[:, 1]]))
    return sm.loft_closed(np.asarray(secs))


def rounded_rect_outline(a: float, b: float, r: float, step: float, arc_step: float):
    """Closed rounded rectangle of half sizes a, b and corner radius r, counter-clockwise
    from the middle of its -y side (first point not repeated): points (N, 2), unit outward
    normals (N, 2). Straight sides in steps <= `step`, arcs in steps <= `arc_step` (arc
    length at the radius r)."""
    pts, nrm = [], []

    def side(p0, p1, n):
        q = steps(0.0, 1.0, step / max(float(np.linalg.norm(np.subtract(p1, p0))), 1e-9))
        for t in q[:-1]:
            pts.append(np.add(p0, np.multiply(t, np.subtract(p1, p0))))
            nrm.append(n)

    def arc(cx, cy, a0):
        n = max(4, math.ceil((math.pi / 2) * r / arc_step))
        for t in np.linspace(a0, a0 + math.pi / 2, n + 1)[:-1]:
            pts.append((cx + r * math.cos(t), cy + r * math.sin(t)))
            nrm.append((math.cos(t), math.sin(t)))

    side((0.0, -b), (a - r, -b), (0.0, -1.0))
    arc(a - r, -(b - r), -math.pi / 2)
    side((a, -(b - r)), (a, b - r), (1.0, 0.0))
    arc(a - r, b - r, 0.0)
    side((a - r, b), (-(a - r), b), (0.0, 1.0))
    arc(-(a - r), b - r, math.pi / 2)
    side((-a, b - r), (-a, -(b - r)), (-1.0, 0.0))
    arc(-(a - r), -(b - r), math.pi)
    side((-(a - r), -b), (0.0, -b), (0.0, -1.0))
    return np.asarray(pts, float), np.asarray(nrm, float)


def ring_surface(outline, outward, prof, z_of=None):
    """A sheet swept around a closed outline: the profile (M, 2) of (offset along the
    outward normal, height) at every outline station, the stations joined around. z_of(x, y)
    (optional) lifts every point by the surface height there. Returns (vertices (N*M, 3),
    faces); the face normal is +z on a profile part that runs inward (decreasing offset)
    along a counter-clockwise outline."""
    O, Nn, P = np.asarray(outline, float), np.asarray(outward, float), np.asarray(prof, float)
    n, m = len(O), len(P)
    xy = O[:, None, :] + P[None, :, 0, None] * Nn[:, None, :]
    z = np.broadcast_to(P[None, :, 1], (n, m)).copy()
    if z_of is not None:
        z = z + z_of(xy[..., 0], xy[..., 1])
    V = np.concatenate([xy, z[..., None]], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m - 1), indexing="ij")
    a = (i * m + j).ravel()
    b = (((i + 1) % n) * m + j).ravel()
    c = (((i + 1) % n) * m + j + 1).ravel()
    d = (i * m + j + 1).ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def planar_path(segments, s):
    """A path in the (x, z) plane from (0, 0) heading +x, made of ("line", length) and
    ("arc", radius, signed angle rad; + turns up) pieces: (x, z, heading) at arc lengths s
    (beyond the end: the last heading, straight on)."""
    s = np.asarray(s, float)
    x, z, th = np.zeros_like(s), np.zeros_like(s), np.zeros_like(s)
    done = np.zeros(s.shape, bool)
    x0 = z0 = h0 = s0 = 0.0
    for seg in segments:
        length = seg[1] if seg[0] == "line" else abs(seg[1] * seg[2])
        m = ~done & (s <= s0 + length + 1e-12)
        d = s[m] - s0
        if seg[0] == "line":
            x[m], z[m], th[m] = x0 + d * math.cos(h0), z0 + d * math.sin(h0), h0
            x1, z1, h1 = x0 + length * math.cos(h0), z0 + length * math.sin(h0), h0
        else:
            r, ang = seg[1], seg[2]
            sg = 1.0 if ang > 0 else -1.0
            cx, cz = x0 - sg * r * math.sin(h0), z0 + sg * r * math.cos(h0)  # centre on the turning side
            h = h0 + sg * d / r
            x[m], z[m], th[m] = cx + sg * r * np.sin(h), cz - sg * r * np.cos(h), h
            h1 = h0 + ang
            x1, z1 = cx + sg * r * math.sin(h1), cz - sg * r * math.cos(h1)
        done |= m
        x0, z0, h0, s0 = x1, z1, h1, s0 + length
    m = ~done
    d = s[m] - s0
    x[m], z[m], th[m] = x0 + d * math.cos(h0), z0 + d * math.sin(h0), h0
    return x, z, th


def path_length(segments) -> float:
    return float(sum(seg[1] if seg[0] == "line" else abs(seg[1] * seg[2]) for seg in segments))


def rot(rpy_deg) -> np.ndarray:
    return rpy_matrix(np.radians(np.asarray(rpy_deg, float)))


def rpy_deg(R) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees, rounded to 0.01 (as a cell file gives them)."""
    return tuple(float(v) + 0.0 for v in np.round(np.degrees(np.asarray(matrix_rpy(R))), 2))


def centre_at(R: np.ndarray, points_mm: np.ndarray, target_mm) -> tuple[float, float, float]:
    """The body position (mm, rounded to 0.1) that puts the centre of the points' bounding
    box, turned by R, at the world point target."""
    P = np.asarray(points_mm, float) @ np.asarray(R).T
    c = (P.min(0) + P.max(0)) / 2
    return tuple(float(v) + 0.0 for v in np.round(np.asarray(target_mm, float) - c, 1))


def fillet_vertex(prof: np.ndarray, point) -> int:
    """The index of the profile vertex at `point` (it must be one, within 1e-6 mm)."""
    k = int(np.argmin(np.linalg.norm(np.asarray(prof) - np.asarray(point, float), axis=1)))
    if np.linalg.norm(prof[k] - np.asarray(point, float)) > 1e-6:
        raise ValueError(f"the profile has no vertex at {point}")
    return k
