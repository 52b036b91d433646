"""Where to put the body in front of the robot: the placement rule (docs/placement.md).

The robot stands at its base pose (the world origin, or a riser/track offset); the body
keeps its roll and pitch and is turned about the vertical (yaw) and shifted. Candidates:

- side: the nozzle comes from the side the seam normals point to, so the body is turned
  until the mean horizontal normal of the seams points at the robot (and ±20°, ±40° about
  that). Seams whose normals are mostly vertical (a panel lying flat) have no side: eight
  yaws, 45° apart, are tried.
- distance: the seams' centre at 0.35 .. 0.75 of the arm's horizontal reach from the A1
  axis, on the robot's x axis.
- height: the seams' centre relative to the shoulder (A2) height, below it for normals
  that point up (the nozzle comes from above), above it for normals that point down,
  around it for side seams.

Hard constraints drop a candidate: the body's lowest point under the floor height, the
robot's footprint (a BASE_RADIUS_M cylinder around A1 up to the shoulder) inside the body
or inside a keep-out box. The rest are scored coarsely (reach.reach_map on COARSE_SAMPLES
samples, first-joint branches, no collision scene), the best FINE_CANDIDATES again on
FINE_SAMPLES samples (one every FINE_SPACING_M on longer seams) with every IK branch and
the arm's clearance to the body; the
highest fine score wins (ties: the earlier candidate, so the result is deterministic).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from seamgen.errors import CellError
from seamgen.geometry.rotations import pose_matrix
from seamgen.place.reach import ReachMap, Requirements, reach_map
from seamgen.units import DEG, MM

DISTANCES = (0.35, 0.45, 0.55, 0.65, 0.75)  # x horizontal reach
HEIGHTS_UP = (-0.8, -0.6, -0.4, -0.2, 0.0)  # x reach, relative to the shoulder
HEIGHTS_SIDE = (-0.4, -0.2, 0.0, 0.2, 0.4)
HEIGHTS_DOWN = (0.0, 0.2, 0.4, 0.6)
SIDE_YAWS_DEG = (0.0, -20.0, 20.0, -40.0, 40.0)
FREE_YAWS_DEG = tuple(float(a) for a in range(0, 360, 45))
SIDE_MIN = 0.35  # |mean horizontal normal| from which the seams have a side
COARSE_SAMPLES = 12
FINE_SAMPLES = 40  # at least; more on long seams, so that they are FINE_SPACING_M apart at most
FINE_SPACING_M = 0.05
FINE_MAX_SAMPLES = 160
FINE_CANDIDATES = 6
BASE_RADIUS_M = 0.35
MAX_FOOTPRINT_VERTICES = 20_000


@dataclass(frozen=True)
class Box:
    """An axis-aligned keep-out box in the body frame (m): the robot may not stand in it."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def parse(cls, text: str) -> "Box":
        """'x0,y0,z0,x1,y1,z1' in mm (body frame)."""
        try:
            v = [float(x) for x in text.replace(" ", "").split(",")]
        except ValueError:
            v = []
        if len(v) != 6 or not all(np.isfinite(v)):
            raise ValueError(f"--keep-out {text!r}: give six numbers x0,y0,z0,x1,y1,z1 in mm")
        a, b = np.array(v[:3]) * MM, np.array(v[3:]) * MM
        return cls(np.minimum(a, b), np.maximum(a, b))


@dataclass(frozen=True)
class Constraints:
    floor_z: float = 0.0  # m, world: the body's lowest point stays at or above it
    body_z: float | None = None  # m, world: a fixed height of the body frame (conveyor, fixture)
    keep_out: tuple[Box, ...] = ()


@dataclass(frozen=True, eq=False)
class Placement:
    xyz_mm: tuple[float, float, float]
    rpy_deg: tuple[float, float, float]
    score: float
    reach: ReachMap  # the fine map of the winner
    samples: np.ndarray  # indices into the concatenated seam samples that the fine score rated
    side: str  # "facing" (normals point at the robot) or "free" (mostly vertical normals)
    candidates: int  # scored (after the hard constraints)
    rejected: dict  # constraint -> count
    wall_s: float

    @property
    def binds(self) -> str:
        return self.reach.binds()

    def matrix(self) -> np.ndarray:
        return pose_matrix(np.asarray(self.xyz_mm) * MM, np.asarray(self.rpy_deg) * DEG)


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def evenly(n_total: int, k: int) -> np.ndarray:
    return np.unique(np.round(np.linspace(0, n_total - 1, min(k, n_total))).astype(int))


def robot_frame(chain) -> tuple[float, float, np.ndarray]:
    """(horizontal reach from A1, shoulder height above the base, base pose) of the arm."""
    from seamgen.robots.kinematics import Chain

    local = Chain(chain.robot)
    q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    _, origins = local.joint_axes(q)
    flange = local.flange(q)[:3, 3]
    return float(np.hypot(flange[0], flange[1])), float(origins[1, 2]), chain.base


def candidate_poses(frames_body: np.ndarray, normals_body: np.ndarray, body_R: np.ndarray, frame,
                    cons: Constraints) -> tuple[list[np.ndarray], str]:
    """world_T_body of every candidate, in a fixed order, and the side rule used (frame:
    robot_frame of the chain)."""
    reach, shoulder, base = frame
    n_world = normals_body @ body_R.T  # roll/pitch of the body kept: normals as they will stand
    n_mean = n_world.mean(0)
    horiz = n_mean[:2]
    pts = frames_body[:, :3, 3] @ body_R.T
    centre = (pts.min(0) + pts.max(0)) / 2
    if np.linalg.norm(horiz) >= SIDE_MIN:
        side = "facing"
        face = np.pi - np.arctan2(horiz[1], horiz[0])  # turns the mean normal to -x (at the robot)
        yaws = [face + a * DEG for a in SIDE_YAWS_DEG]
        heights = HEIGHTS_SIDE
    else:
        side = "free"
        yaws = [a * DEG for a in FREE_YAWS_DEG]
        heights = HEIGHTS_UP if n_mean[2] > 0 else HEIGHTS_DOWN
    out = []
    A1 = base[:3, :3]
    for yaw in yaws:
        Rz = _rot_z(yaw)
        for d in DISTANCES:
            for h in heights:
                target = base[:3, 3] + A1 @ np.array([d * reach, 0.0, shoulder + h * reach])
                T = np.eye(4)
                T[:3, :3] = Rz @ body_R
                T[:3, 3] = target - Rz @ centre
                if cons.body_z is not None:
                    T[2, 3] = cons.body_z
                out.append(T)
    # a fixed body height makes the height choices equal: keep the first of each
    uniq, seen = [], set()
    for T in out:
        key = tuple(np.round(T[:3, :].ravel(), 9))
        if key not in seen:
            seen.add(key)
            uniq.append(T)
    return uniq, side


def violated(T: np.ndarray, verts_body: np.ndarray, frame, cons: Constraints) -> str | None:
    """The hard constraint a candidate breaks, or None (frame: robot_frame of the chain)."""
    V = verts_body @ T[:3, :3].T + T[:3, 3]
    if V[:, 2].min() < cons.floor_z - 1e-9:
        return "floor"
    reach, shoulder, base = frame
    axis = base[:3, 3]
    top = axis[2] + shoulder
    near = np.hypot(V[:, 0] - axis[0], V[:, 1] - axis[1]) < BASE_RADIUS_M
    if np.any(near & (V[:, 2] < top)):
        return "footprint"
    if cons.keep_out:
        body_T = np.linalg.inv(T)
        foot = body_T[:3, :3] @ axis + body_T[:3, 3]
        for b in cons.keep_out:
            gap = np.maximum(np.maximum(b.lo - foot, foot - b.hi), 0.0)
            if np.hypot(gap[0], gap[1]) < BASE_RADIUS_M and b.lo[2] - BASE_RADIUS_M <= foot[2] <= b.hi[2] + top:
                return "keep-out"
    return None


def fine_count(frames_body: np.ndarray) -> int:
    """How many samples the fine score rates: FINE_SAMPLES, or one every FINE_SPACING_M along
    the concatenated samples (the gaps between seams count too) if that is more, at most
    FINE_MAX_SAMPLES."""
    p = frames_body[:, :3, 3]
    length = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0
    return int(min(FINE_MAX_SAMPLES, max(FINE_SAMPLES, np.ceil(length / FINE_SPACING_M) + 1)))


def world_frames(T: np.ndarray, frames_body: np.ndarray) -> np.ndarray:
    return T[None] @ frames_body


def place(chain, frames_body: np.ndarray, normals_body: np.ndarray, mesh_body, cell, tool,
          cons: Constraints = Constraints(), body_R: np.ndarray | None = None) -> Placement:
    """The best placement of the body (frames/normals: the seam samples in the body frame,
    concatenated over the legs; mesh_body in metres). body_R: the body's roll and pitch
    (identity: as modelled)."""
    t0 = time.perf_counter()
    body_R = np.eye(3) if body_R is None else body_R
    req = Requirements.from_cell(cell)
    frame = robot_frame(chain)
    poses, side = candidate_poses(frames_body, normals_body, body_R, frame, cons)
    verts = np.asarray(mesh_body.vertices)
    if len(verts) > MAX_FOOTPRINT_VERTICES:
        verts = verts[evenly(len(verts), MAX_FOOTPRINT_VERTICES)]
    coarse_idx = evenly(len(frames_body), COARSE_SAMPLES)
    fine_idx = evenly(len(frames_body), fine_count(frames_body))
    rejected: dict[str, int] = {}
    scored = []
    for i, T in enumerate(poses):
        why = violated(T, verts, frame, cons)
        if why:
            rejected[why] = rejected.get(why, 0) + 1
            continue
        m = reach_map(chain, world_frames(T, frames_body[coarse_idx]), req, coarse=True, iters=40)
        scored.append((m.score, -i, T))
    if not scored:
        raise CellError(f"every candidate placement breaks a constraint ({_counts(rejected)}): "
                        "relax --floor-z, --body-z or --keep-out", "placement")
    scored.sort(key=lambda x: (x[0], x[1]), reverse=True)
    best = None
    for _, neg_i, T in scored[:FINE_CANDIDATES]:
        m = assess(chain, frames_body[fine_idx], T, mesh_body, req, tool)
        if best is None or m.score > best[0] + 1e-12:
            best = (m.score, T, m)
    score, T, m = best
    xyz, rpy = pose_values(T)
    return Placement(xyz, rpy, float(score), m, fine_idx, side, len(scored), rejected, time.perf_counter() - t0)


def assess(chain, frames_body: np.ndarray, T: np.ndarray, mesh_body, req: Requirements, tool) -> ReachMap:
    """The fine ReachMap of the body placed at world_T_body T (every IK branch, clearance)."""
    from seamgen.collision.scene import CollisionScene

    body_world = mesh_body.copy()
    body_world.apply_transform(T)
    scene = CollisionScene(chain, body_world, tool)
    return reach_map(chain, world_frames(T, frames_body), req, scene=scene)


def pose_values(T: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(xyz mm, rpy deg) of a pose, rounded to 0.1 mm and 0.01° for an editable cell file."""
    from seamgen.geometry.rotations import matrix_rpy

    xyz = tuple(float(v) for v in np.round(T[:3, 3] / MM, 1))
    rpy = tuple(float(v) + 0.0 for v in np.round(np.asarray(matrix_rpy(T[:3, :3])) / DEG, 2))
    return xyz, rpy


def _counts(d: dict) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(d.items()))
