"""Seam geometry: from CSV polylines on a body to reference nozzle frames.

Per seam: round its sharp corners (`round_corners`, corner_strategy "blend") or split the
seam there into legs ("split", and any turn beyond corner_max_deg), resample each leg by
arc length, project onto
the body surface, estimate smoothed surface normals (or interpolate the CSV's), and build
reference TCP frames: z (nozzle axis) = -normal tilted by the process tilt about the frame
y axis, x = seam tangent, TCP = surface point + standoff · normal."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from seamgen.errors import SeamError
from seamgen.geometry.rotations import arclength, axis_angle_matrix, transform_points, unit
from seamgen.units import DEG, MM

if TYPE_CHECKING:  # a type only: geometry does not depend on the cell loaders
    from seamgen.cell.load import SeamPolyline

# Faces whose plane lies this far in front of the seam point still count for its normal
# (the point sits on the surface to within float noise of the mesh).
FRONT_TOL_M = 1e-4
CORNER_SAMPLES = 4  # a leg with a rounded corner is sampled at least this often along the arc
CORNER_TURN_M = 0.08  # the reference frame turns through a rounded corner over about this stretch


@dataclass(frozen=True)
class SeamLeg:
    """One leg of a seam in world coordinates, sampled every `spacing` along its length (more
    often on a leg with a rounded corner: CORNER_SAMPLES along its arc)."""

    id: str  # "<seam>" or "<seam>.<leg>" when corners split it
    seam_id: str
    s: np.ndarray  # (M,) arc length from the leg start, m
    surface: np.ndarray  # (M, 3) points on the body surface
    normal: np.ndarray  # (M, 3) unit surface normals (out of the material)
    tangent: np.ndarray  # (M, 3) unit seam direction
    frames: np.ndarray  # (M, 4, 4) reference TCP poses
    speed: np.ndarray  # (M,) m/s

    @property
    def length(self) -> float:
        return float(self.s[-1])


def _interp(s_new, s, values):
    return np.stack([np.interp(s_new, s, values[:, k]) for k in range(values.shape[1])], axis=1)


def split_corners(points: np.ndarray, corner_deg: float) -> list[tuple[int, int]]:
    """Index ranges [a, b] (inclusive) of the legs between vertices turning more than corner_deg."""
    d = unit(np.diff(points, axis=0))
    turn = np.degrees(np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1, 1)))
    cuts = [0] + [i + 1 for i in np.nonzero(turn > corner_deg)[0]] + [len(points) - 1]
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def round_corners(points: np.ndarray, corner_deg: float, radius: float, max_deg: float,
                  step: float) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """The polyline with every vertex turning by more than corner_deg (and at most max_deg)
    replaced by a circular arc of `radius` tangent to both segments (sampled every <= step),
    the radius shrunk where the tangent length r·tan(turn/2) would use more than half of
    either segment. Returns (points (N', 3), u (N',)): u is each new point's arc length on the
    original polyline (the corner's points map linearly onto the stretch the arc replaces),
    for interpolating what the CSV gives per point (normals, speeds); arcs: (start, end) of
    each arc in arc length along the new polyline.

    The arc's middle lies r (1/cos(turn/2) - 1) inside the corner (1.66 mm for r = 4 mm at
    90 deg): the bead, centred on the arc, covers the corner point when its half-width is at
    least that."""
    P = np.asarray(points, float)
    u0 = arclength(P)
    if len(P) < 3:
        return P, u0, []
    seg = np.diff(P, axis=0)
    ln = np.linalg.norm(seg, axis=1)
    d = seg / np.maximum(ln, 1e-15)[:, None]
    turn = np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1, 1))
    out_p, out_u, arcs = [P[0]], [0.0], []
    for i in range(1, len(P) - 1):
        phi = turn[i - 1]
        if not (corner_deg * DEG < phi <= max_deg * DEG):
            out_p.append(P[i])
            out_u.append(u0[i])
            continue
        a_in, a_out = d[i - 1], d[i]
        t = min(radius * np.tan(phi / 2), 0.5 * ln[i - 1], 0.5 * ln[i])  # tangent length
        r = t / np.tan(phi / 2)
        A = P[i] - t * a_in
        axis = unit(np.cross(a_in, a_out))
        centre = A + r * unit(np.cross(axis, a_in))
        n = max(2, int(np.ceil(r * phi / step)))
        start = float(np.sum(np.linalg.norm(np.diff(np.array(out_p + [A]), axis=0), axis=1)))
        arcs.append((start, start + r * phi))
        for k in range(n + 1):
            ang = phi * k / n
            v = axis_angle_matrix(axis, ang) @ (A - centre)
            out_p.append(centre + v)
            out_u.append(u0[i] - t + 2 * t * k / n)
    out_p.append(P[-1])
    out_u.append(u0[-1])
    return np.array(out_p), np.array(out_u), arcs


def turn_through_corners(tangent: np.ndarray, s: np.ndarray, arcs) -> np.ndarray:
    """The frames' x direction: the tangent, but around each rounded corner the tangent
    smoothed along the seam (Gaussian, sigma CORNER_TURN_M / 4), so the frame turns over
    about CORNER_TURN_M instead of over the short arc. The nozzle axis does not depend on x
    (without tilt x only sets where the rotation about the nozzle axis counts from); with a
    tilt the lean turns through the corner over that stretch."""
    if not arcs:
        return tangent
    sigma = CORNER_TURN_M / 4
    W = np.exp(-0.5 * ((s[:, None] - s[None, :]) / sigma) ** 2)
    smooth = unit(W @ tangent / W.sum(1, keepdims=True))
    d = np.min([np.maximum(0.0, np.maximum(a - s, s - b)) for a, b in arcs], axis=0)  # distance to the nearest arc
    w = np.clip(1.5 - d / (2 * sigma), 0.0, 1.0)[:, None]  # 1 up to 1 sigma from an arc, 0 from 3 sigma
    return unit(w * smooth + (1 - w) * tangent)


def mesh_normals(mesh: trimesh.Trimesh, pts: np.ndarray, faces: np.ndarray, radius: float) -> np.ndarray:
    """Area-weighted mean of the normals of faces within `radius` of each point that the point
    lies in front of (so the back side of a thin sheet does not cancel the front)."""
    fn = mesh.face_normals
    if radius <= 0:
        return fn[faces]
    out = np.empty((len(pts), 3))
    tree = mesh.triangles_tree
    centers = mesh.triangles_center
    for i, p in enumerate(pts):
        cand = np.fromiter(tree.intersection(np.concatenate([p - radius, p + radius])), dtype=int)
        cand = np.union1d(cand, [faces[i]])
        # faces facing the point: the point is on their positive side
        front = np.einsum("ij,ij->i", p - centers[cand], fn[cand]) > -FRONT_TOL_M
        front |= cand == faces[i]
        c = cand[front]
        # near faces only: weight by area, fading out with centre distance
        dist = np.linalg.norm(centers[c] - p, axis=1)
        w = mesh.area_faces[c] * np.clip(1.0 - dist / (2 * radius), 0.05, 1.0)
        w = np.where(np.einsum("ij,j->i", fn[c], fn[faces[i]]) > 0.0, w, w * 0.5)
        out[i] = (w[:, None] * fn[c]).sum(0)
    return unit(out)


def _smooth_along(values: np.ndarray, s: np.ndarray, width: float) -> np.ndarray:
    """Gaussian smoothing along arc length (sigma = width/2), end-preserving, renormalised."""
    if width <= 0 or len(s) < 3:
        return values
    sigma = width / 2
    W = np.exp(-0.5 * ((s[:, None] - s[None, :]) / sigma) ** 2)
    return unit(W @ values / W.sum(1, keepdims=True))


def reference_frames(surface, normal, tangent, standoff: float, tilt: float) -> np.ndarray:
    z = -normal
    x = unit(tangent - np.sum(tangent * z, axis=1, keepdims=True) * z)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-1)  # columns
    if tilt:
        R = R @ axis_angle_matrix(np.array([0.0, 1.0, 0.0]), tilt)
    T = np.zeros((len(surface), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = surface + standoff * normal
    T[:, 3, 3] = 1.0
    return T


def build_legs(seam: SeamPolyline, mesh_world: trimesh.Trimesh, world_T_body: np.ndarray, process) -> list[SeamLeg]:
    """SeamLegs of one seam polyline. `mesh_world`: the body in world coordinates (m)."""
    R = world_T_body[:3, :3]
    pts = transform_points(world_T_body, seam.points)
    # every CSV point must lie on the surface (within max_offset)
    closest, dist, _ = trimesh.proximity.closest_point(mesh_world, pts)
    bad = np.nonzero(dist > process.max_offset_mm * MM)[0]
    if bad.size:
        i = bad[0]
        hint = " (body pose or units mistake?)" if bad.size == len(pts) else ""
        raise SeamError(
            f"seam {seam.id!r}: point is {dist[i] / MM:.1f} mm from the body surface "
            f"(max_offset {process.max_offset_mm:g} mm){hint}", f"{seam.file}:{seam.lines[i]}")
    legs = []
    u_all = arclength(pts)  # arc length on the CSV polyline: what normals and speeds are given over
    blend = process.corner_strategy == "blend"
    ranges = split_corners(pts, process.corner_max_deg if blend else process.corner_deg)
    for k, (a, b) in enumerate(ranges):
        p, u_leg, arcs = pts[a:b + 1], u_all[a:b + 1], []
        if blend:
            p, u_new, arcs = round_corners(p, process.corner_deg, process.corner_radius_mm * MM, process.corner_max_deg,
                                     process.spacing_mm * MM / 4)
            u_leg = u_all[a] + u_new
        s0 = arclength(p)
        L = s0[-1]
        # a leg with a rounded corner is sampled finely enough for the arc to be followed
        spacing = min([process.spacing_mm * MM] + [(b - a) / CORNER_SAMPLES for a, b in arcs])
        m = max(2, int(np.ceil(L / spacing - 1e-9)) + 1)
        s = np.linspace(0.0, L, m)
        u = np.interp(s, s0, u_leg)  # where each sample lies on the CSV polyline
        raw = _interp(s, s0, p)
        surface, _, faces = trimesh.proximity.closest_point(mesh_world, raw)
        if seam.normals is not None:
            normal = unit(_interp(u, u_all, seam.normals @ R.T))
        else:
            normal = mesh_normals(mesh_world, surface, faces, process.normal_smoothing_mm * MM)
            normal = _smooth_along(normal, s, process.normal_smoothing_mm * MM)
        tangent = unit(np.gradient(surface, s, axis=0))
        x_dir = turn_through_corners(tangent, s, arcs)
        speed = np.interp(u, u_all, seam.speeds) if seam.speeds is not None else np.full(m, process.speed_mm_s * MM)
        frames = reference_frames(surface, normal, x_dir, process.standoff_mm * MM, process.tilt_deg * DEG)
        leg_id = seam.id if len(ranges) == 1 else f"{seam.id}.{k + 1}"
        legs.append(SeamLeg(leg_id, seam.id, s, surface, normal, tangent, frames, speed))
    return legs
