"""The home pose: checked when the cell gives one, chosen when it does not.

A given home must keep every part of the arm and gun `clearance_mm` from the body (and the
nozzle off it): otherwise the cell is refused before any planning, naming the part and how
close it is or how deep it lies behind the surface. Without a home, seamgen takes the
robot's built-in retracted pose with the first joint aimed at the first seam's start, and
if that is not clear, the nearest clear variant: A1 turned away in steps of HOME_TURN_DEG,
then the arm raised further back (A2 and A3 by RETRACT_DEG steps). Chosen homes keep
HOME_CLEARANCE_MM (or the cell's clearance, if larger).
"""

from __future__ import annotations

import numpy as np
import trimesh

from seamgen.units import DEG, MM

HOME_CLEARANCE_MM = 50.0
HOME_TURN_DEG = 30.0
MAX_TURNS = 6  # up to ±180°
RETRACT_DEG = (0.0, 15.0, 30.0)


def _part_depth(scene, q: np.ndarray, name: str) -> float | None:
    """How far (m) the deepest hull vertex of part `name` lies behind the body surface at q
    (behind: against the normal of the nearest face), or None when no vertex is behind."""
    part = next((p for p in scene.parts if p.name == name), None)
    if part is None:
        return None
    T = scene.chain.link_poses(np.asarray(q, float)[None])[0, part.parent]
    V = np.asarray(part.hull.vertices) @ T[:3, :3].T + T[:3, 3]
    closest, dist, faces = trimesh.proximity.closest_point(scene.body, V)
    behind = np.einsum("ij,ij->i", V - closest, scene.body.face_normals[faces]) < 0
    return float(dist[behind].max()) if behind.any() else None


def home_problem(scene, q: np.ndarray, clearance: float) -> str | None:
    """Why the home pose q is not acceptable (one phrase), or None when it is clear."""
    cb = scene.clearance_batch(np.asarray(q, float)[None])
    d, k, nd = float(cb[0][0]), int(cb[1][0]), float(cb[2][0])
    if nd <= 0.0:
        depth = _part_depth(scene, q, "nozzle")
        return f"nozzle {depth / MM:.0f} mm inside the body" if depth else "nozzle touches the body"
    if d >= clearance:
        return None
    name = scene.link_names[k] if k >= 0 else "arm"
    if d <= 0.0:
        depth = _part_depth(scene, q, name)
        return f"{name} {depth / MM:.0f} mm inside the body" if depth else f"{name} touches the body"
    return f"{name} {d / MM:.1f} mm from the body (clearance {clearance / MM:g} mm)"


def choose_home(chain, scene, start_tcp: np.ndarray, base_home: np.ndarray, clearance: float) -> tuple[np.ndarray, str]:
    """A clear retracted home near the first seam: (q, how it was chosen)."""
    need = max(clearance, HOME_CLEARANCE_MM * MM)
    p = np.linalg.solve(chain.base, np.append(start_tcp[:3, 3], 1.0))[:3]
    a1 = float(np.arctan2(p[1], p[0]))
    if abs(chain.robot.axes[0, 2]) > 0.5:
        a1 *= float(np.sign(chain.robot.axes[0, 2]))
    back = _retract_direction(chain, base_home)
    tried = []
    for r in RETRACT_DEG:
        for k in range(MAX_TURNS + 1):
            for sgn in ((1,) if k == 0 else (1, -1)):
                q = base_home.copy()
                q[0] = a1 + sgn * k * HOME_TURN_DEG * DEG
                q[1:3] = q[1:3] + back * r * DEG
                if np.any(q < chain.lower) or np.any(q > chain.upper):
                    continue
                tried.append(q)
    Q = np.array(tried)
    cb = scene.clearance_batch(Q)
    ok = (np.asarray(cb[0]) >= need) & (np.asarray(cb[2]) > 0)
    if ok.any():
        i = int(np.argmax(ok))
        turn = np.degrees(np.angle(np.exp(1j * (Q[i, 0] - a1))))
        return Q[i], f"A1 {turn:+.0f}° from the first seam, clearance {float(cb[0][i]) / MM:.0f} mm"
    i = int(np.argmax(cb[0]))
    return Q[i], f"no candidate keeps {need / MM:.0f} mm; the clearest ({float(cb[0][i]) / MM:.0f} mm)"


def _retract_direction(chain, q: np.ndarray) -> np.ndarray:
    """Signs for (A2, A3) that pull the wrist back towards the A1 axis and up (by FK)."""
    best, best_r = np.zeros(2), np.inf
    for s2 in (-1.0, 1.0):
        for s3 in (-1.0, 1.0):
            qq = q.copy()
            qq[1] += s2 * 10 * DEG
            qq[2] += s3 * 10 * DEG
            w = chain.flange(np.clip(qq, chain.lower, chain.upper))[:3, 3] - chain.base[:3, 3]
            r = np.hypot(w[0], w[1]) - 0.5 * w[2]
            if r < best_r:
                best, best_r = np.array([s2, s3]), r
    return best
