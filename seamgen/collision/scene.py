"""python-fcl collision scene: robot links + sealing gun against a car body, and self-collision.

Geometry model
--------------
* Every chain link with a collision mesh is represented by the **convex hull** of that mesh,
  and the tool by two cylinders (`tool_meshes`): link clearances are therefore measured to
  the convex hulls, which contain the real links — the reported clearances are conservative
  (never larger than the clearance of the real link meshes).
* The tool cylinders are polygonal prisms *circumscribed* about the true cylinders, so they
  are conservative too (the flat end cap of the nozzle, i.e. the tip plane, is exact).
* The body is a triangle surface (sheet metal): distances are surface distances, and a
  collision is a robot part (a solid convex hull) intersecting a body triangle.

How a query works (FCL facts measured on a 2-core machine, see PITFALLS.md)
---------------------------------------------------------------------------
* **Cheap lower bound first.** The body surface is sampled so densely that every surface
  point lies within `h` (`sample_spacing`) of a sample (the vertices of a longest-edge
  bisection of the triangles; about area / h² points), and the samples go into a cKDTree.
  Every part (link hull, gun, nozzle) is covered by spheres: one bounding sphere and a set
  of smaller spheres that bound the pieces of the hull cut by a grid of cells. For a sphere
  of centre c and radius r, ``dist(c, nearest sample) - r - h`` is a lower bound on the
  distance of everything inside the sphere to the body surface; the minimum over a part's
  spheres bounds the part. Parts whose bound is ≥ `cutoff` are not queried with FCL.
* **Exact only near the body**, in order of increasing bound, stopping as soon as the best
  exact distance found is below the next part's bound (branch and bound): first a boolean
  `fcl.collide` of the part's `fcl.Convex` against the body BVH (≈ 200k/s, volume
  semantics), and if free an `fcl.distance` between a BVH of the hull *surface* and the
  body BVH (triangle–triangle distance: exact, and 2–20× faster than Convex–BVH distance,
  which runs one GJK per body triangle — 75–100/s for an upper arm near a 50k-triangle
  body; GJK on fcl.Cylinder was also measured up to 1.6 mm off against large triangles).
* **Distances ≥ cutoff are reported as exactly `cutoff`** ("≥ cutoff"), with no closest
  link (``None`` / index -1) and no points. Pass ``cutoff=np.inf`` for exact distances
  everywhere (that is also the naive reference used in tests and benchmarks).
* **Contact**: FCL's distance is meaningless on penetration (it returns -1 or 0), so contact
  is detected with `fcl.collide`; the reported distance is then ``-penetration depth``
  (≤ 0; the largest depth FCL reports for the part's contacts, the deepest part wins) and
  both points are that contact point. The depth of a convex part against a triangle soup is
  only a hint of how deep: use the sign.

Self-collision
--------------
`self_collisions` tests the convex hulls of non-adjacent chain links, and the gun/nozzle
against all links but the last two (the flange link the tool is bolted to and its parent).
Hulls of real robot models may overlap for adjacent-but-one links in some or all poses
(the KR 16's do not at its home pose), like MoveIt's "always in collision" pairs: `ignore_pairs_at(q_ref)` adds the pairs that touch at
reference configuration(s) to an ignore set (an allowed-collision matrix); the constructor
takes such a set too. Pairs that touch *by construction* are ignored from the start
(`touching_pairs`): two parts that both contain a point lying on every joint axis between
their links touch at every configuration (a spherical wrist whose link-4 shape ends at the
wrist centre and whose link-6 shape starts there, as in the URDF generated from a DH table),
so testing them says nothing and would reject every configuration. Any other contact of
such a wrist (the gun folded back into the forearm) is still tested.
"""

from __future__ import annotations

import hashlib
import itertools
import warnings
from dataclasses import dataclass
from typing import Iterable, NamedTuple

import fcl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, cKDTree

from seamgen.cell.models import Tool
from seamgen.errors import MeshError
from seamgen.robots.kinematics import Chain
from seamgen.units import MM

GUN_MIN_LENGTH = 0.01  # m: a gun body segment shorter than this is left out
CYLINDER_SECTIONS = 24


# -- results ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Clearance:
    """Clearance of one configuration. Distances in metres, points in the world frame.

    distance: min over robot links + gun vs the body (≤ 0: contact, = cutoff: "≥ cutoff").
    link: name of the closest part (a chain link name or "gun"), None if ≥ cutoff.
    point_robot / point_body: nearest points (a contact point for both on contact), None if
    ≥ cutoff. nozzle_distance: the nozzle vs the body, same conventions."""

    distance: float
    link: str | None
    point_robot: np.ndarray | None
    point_body: np.ndarray | None
    nozzle_distance: float

    @property
    def in_contact(self) -> bool:
        return self.distance <= 0.0 or self.nozzle_distance <= 0.0


class ClearanceBatch(NamedTuple):
    """Per configuration (N,): distance (links + gun), index of the closest part in
    `CollisionScene.link_names` (-1 if ≥ cutoff), nozzle distance. Unpacks as a tuple."""

    distance: np.ndarray
    link: np.ndarray
    nozzle_distance: np.ndarray


# -- tool geometry ------------------------------------------------------------------------
def _cylinder(radius: float, p0, p1, sections: int = CYLINDER_SECTIONS) -> trimesh.Trimesh:
    """Prism circumscribed about the cylinder of `radius` on the segment p0-p1."""
    r_out = radius / np.cos(np.pi / sections)
    return trimesh.creation.cylinder(radius=r_out, segment=np.array([p0, p1], float), sections=sections)


def tool_meshes(tool: Tool, tcp_in_flange: np.ndarray) -> dict[str, trimesh.Trimesh]:
    """The tool's collision cylinders in the FLANGE frame (metres).

    "nozzle": radius nozzle_radius, from the TCP back nozzle_length along -z of the TCP;
    "gun": radius body_radius, from the flange origin to the nozzle root (left out when that
    segment is shorter than 1 cm). Both are prisms circumscribed about the cylinders."""
    T = np.asarray(tcp_in_flange, float)
    tip, z = T[:3, 3], T[:3, 2] / np.linalg.norm(T[:3, 2])
    root = tip - tool.nozzle_length_mm * MM * z
    out = {"nozzle": _cylinder(tool.nozzle_radius_mm * MM, root, tip)}
    if np.linalg.norm(root) >= GUN_MIN_LENGTH:
        out["gun"] = _cylinder(tool.body_radius_mm * MM, np.zeros(3), root)
    return out


# -- sampling and bounding spheres --------------------------------------------------------
def _covering_radius(tri: np.ndarray) -> np.ndarray:
    """Largest distance from a point of each triangle (T, 3, 3) to its nearest vertex: the
    circumradius of an acute triangle, half the longest edge otherwise."""
    e = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=-1)  # (T, 3)
    L = e.max(axis=1)
    acute = 2 * L**2 < (e**2).sum(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = e.prod(axis=1) / (4 * area)
    return np.where(acute & (area > 0), R, L / 2)


def surface_samples(mesh: trimesh.Trimesh, h: float) -> np.ndarray:
    """Points on the surface such that every surface point is within `h` of one of them.

    Triangles are bisected at their longest edge until the covering radius of each piece by
    its vertices is ≤ h; the samples are the (unique) vertices. Slivers split only along
    their length, so long thin triangles stay cheap."""
    V = np.asarray(mesh.vertices, float)
    F = np.asarray(mesh.faces)
    tri = V[F]
    done = [V[np.unique(F)]]
    while len(tri):
        big = _covering_radius(tri) > h
        tri = tri[big]
        if not len(tri):
            break
        e = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=-1)  # edge k: vertex k -> k+1
        k = e.argmax(axis=1)
        i = np.arange(len(tri))
        a, b, c = tri[i, k], tri[i, (k + 1) % 3], tri[i, (k + 2) % 3]
        m = (a + b) / 2
        done.append(m)
        tri = np.concatenate([np.stack([a, m, c], axis=1), np.stack([m, b, c], axis=1)])
    P = np.concatenate(done)
    return np.unique(np.round(P, 9), axis=0)


def _clip_segments(p0, p1, A, b, eps=1e-9):
    """Clip segments p0-p1 (S, 3) to the polytope A x + b ≤ 0; endpoints of the non-empty parts."""
    d = p1 - p0
    num = -(p0 @ A.T + b)  # (S, H): constraint t * den ≤ num
    den = d @ A.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    upper = np.where(den > 1e-15, t, np.inf).min(axis=1)
    lower = np.where(den < -1e-15, t, -np.inf).max(axis=1)
    parallel_out = ((np.abs(den) <= 1e-15) & (num < -eps)).any(axis=1)
    t0, t1 = np.maximum(lower, 0.0), np.minimum(upper, 1.0)
    ok = (t0 <= t1 + eps) & ~parallel_out
    return np.concatenate([p0[ok] + t0[ok, None] * d[ok], p0[ok] + t1[ok, None] * d[ok]])


def _bounding_sphere(P: np.ndarray) -> tuple[np.ndarray, float]:
    c = (P.min(axis=0) + P.max(axis=0)) / 2
    return c, float(np.sqrt(((P - c) ** 2).sum(axis=1).max()))


_SPHERE_CACHE: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}
COVER_VERSION = 1  # bump when `_covering_spheres` changes: the disk cache is keyed by it


def _disk_cache_dir():
    import os
    from pathlib import Path

    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "seamgen" / "spheres"


def covering_spheres(vertices: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Cached `_covering_spheres`: in memory, and on disk under ~/.cache/seamgen (robots and
    tools repeat between scenes and runs; the KR 120's hulls take ~8 s to cover)."""
    V = np.ascontiguousarray(vertices, dtype=float)
    key = (hashlib.sha1(V.tobytes()).hexdigest(), float(cell))
    if key not in _SPHERE_CACHE:
        if len(_SPHERE_CACHE) > 256:
            _SPHERE_CACHE.clear()
        path = _disk_cache_dir() / f"v{COVER_VERSION}-{key[0]}-{key[1]:.6g}.npz"
        try:
            with np.load(path) as z:
                _SPHERE_CACHE[key] = (z["C"], z["r"])
        except (OSError, KeyError, ValueError):
            _SPHERE_CACHE[key] = _covering_spheres(V, cell)
            try:
                import io as _io

                from seamgen.files import atomic_write_bytes

                buf = _io.BytesIO()
                np.savez(buf, C=_SPHERE_CACHE[key][0], r=_SPHERE_CACHE[key][1])
                atomic_write_bytes(path, buf.getvalue())
            except OSError:  # a read-only home is fine: the cache is an optimisation
                pass
    C, r = _SPHERE_CACHE[key]
    return C.copy(), r.copy()


def _covering_spheres(vertices: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres (S, 3), radii (S,)) whose union contains the convex hull of `vertices`.

    The hull is cut by a grid of cells (edge ≈ `cell`) aligned with its principal axes; each
    piece hull ∩ cell is a convex polytope whose vertices are the endpoints of the hull edges
    clipped to the cell and of the cell edges clipped to the hull, and a sphere around those
    vertices contains the piece."""
    V = np.asarray(vertices, float)
    mean = V.mean(axis=0)
    _, _, Wt = np.linalg.svd(V - mean, full_matrices=False)
    U = Wt.T  # columns: principal axes
    X = (V - mean) @ U
    try:
        hull = ConvexHull(X)
    except Exception:  # degenerate (flat) hull: one bounding sphere
        c, r = _bounding_sphere(V)
        return c[None], np.array([r + 1e-9])
    A, b = hull.equations[:, :3], hull.equations[:, 3]
    simp = hull.simplices
    E = np.unique(np.sort(np.concatenate([simp[:, [0, 1]], simp[:, [1, 2]], simp[:, [0, 2]]]), axis=1), axis=0)
    lo, hi = X.min(axis=0), X.max(axis=0)
    n = np.maximum(1, np.ceil((hi - lo) / cell - 1e-9)).astype(int)
    size = (hi - lo) / n
    corners = np.array(list(itertools.product((0, 1), repeat=3)), float)
    cedges = np.array([(a, b_) for a in range(8) for b_ in range(a + 1, 8)
                       if np.sum(np.abs(corners[a] - corners[b_])) == 1])
    box_A = np.vstack([np.eye(3), -np.eye(3)])
    cells = np.array(list(itertools.product(*(range(k) for k in n))), float)
    # cheap rejection: a cell is empty if all its corners are outside one hull plane
    cc_all = lo + (cells[:, None, :] + corners[None]) * size  # (C, 8, 3)
    outside = ((cc_all @ A.T + b) > 1e-9).all(axis=1).any(axis=1)
    centres, radii = [], []
    for idx in cells[~outside]:
        c_lo = lo + idx * size
        c_hi = c_lo + size
        pad = 1e-9
        box_b = np.concatenate([-(c_hi + pad), c_lo - pad])
        pts = [_clip_segments(X[E[:, 0]], X[E[:, 1]], box_A, box_b)]
        cc = c_lo + corners * size
        pts.append(_clip_segments(cc[cedges[:, 0]], cc[cedges[:, 1]], A, b - 1e-9))
        P = np.concatenate(pts)
        if len(P) == 0:
            continue
        c, r = _bounding_sphere(P)
        centres.append(c)
        radii.append(r)
    C = np.array(centres) @ U.T + mean
    return C, np.array(radii) + 1e-9


def _fcl_convex(m: trimesh.Trimesh) -> fcl.Convex:
    F = np.hstack([np.full((len(m.faces), 1), 3), m.faces]).ravel()
    return fcl.Convex(np.asarray(m.vertices, float), len(m.faces), F)


def _fcl_bvh(m: trimesh.Trimesh) -> fcl.BVHModel:
    bvh = fcl.BVHModel()
    bvh.beginModel(len(m.vertices), len(m.faces))
    bvh.addSubModel(np.asarray(m.vertices, float), np.asarray(m.faces, dtype=np.int32))
    bvh.endModel()
    return bvh


def inflated_hull(hull: trimesh.Trimesh, margin: float) -> trimesh.Trimesh:
    """A convex polytope that contains every point within `margin` of `hull` (a conservative
    Minkowski sum with a ball): the hull of the vertices shifted along a set of directions,
    the shift enlarged so the directions' polytope circumscribes the unit sphere."""
    U = trimesh.creation.icosphere(subdivisions=1).vertices  # 42 directions
    # radius of the sphere inscribed in the direction polytope -> enlarge by its inverse
    D = trimesh.convex.convex_hull(U)
    inscribed = float(np.min(np.einsum("ij,ij->i", D.face_normals, D.triangles_center)))
    P = (np.asarray(hull.vertices)[:, None, :] + (margin / inscribed) * U[None]).reshape(-1, 3)
    return trimesh.convex.convex_hull(P)


class _Part:
    """One rigid collision part: a convex hull fixed to chain link `parent`."""

    def __init__(self, name: str, index: int, parent: int, hull: trimesh.Trimesh, cell: float):
        self.name, self.index, self.parent, self.hull = name, index, parent, hull
        self.convex = fcl.CollisionObject(_fcl_convex(hull))
        self.surface = fcl.CollisionObject(_fcl_bvh(hull))
        c, r = _bounding_sphere(np.asarray(hull.vertices))
        self.c1, self.r1 = c, r + 1e-9
        self.cs, self.rs = covering_spheres(hull.vertices, cell)

    def place(self, T: np.ndarray, convex: bool = True, surface: bool = False) -> None:
        tf = fcl.Transform(T[:3, :3], T[:3, 3])
        if convex:
            self.convex.setTransform(tf)
        if surface:
            self.surface.setTransform(tf)


TOUCH_TOL = 1e-6  # m: a point this close to the axes and inside both hulls is shared by construction


def common_point(points: np.ndarray, dirs: np.ndarray, tol: float = TOUCH_TOL) -> np.ndarray | None:
    """The point common to the lines p_i + t d_i (within `tol`), or None when they have no
    single common point (skew or parallel lines)."""
    U = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    M = np.zeros((3, 3))
    v = np.zeros(3)
    for p, u in zip(points, U):
        Pi = np.eye(3) - np.outer(u, u)
        M += Pi
        v += Pi @ p
    if np.linalg.svd(M, compute_uv=False)[-1] < 1e-6:  # all parallel: no single point
        return None
    c = np.linalg.solve(M, v)
    off = np.linalg.norm((c - points) - ((c - points) * U).sum(axis=1, keepdims=True) * U, axis=1)
    return c if off.max() <= tol else None


def touch_by_construction(chain: Chain, pa: _Part, pb: _Part, tol: float = TOUCH_TOL) -> bool:
    """True if parts a and b contain one point that stays fixed in both their links at every
    configuration, so their hulls touch wherever the joints are.

    Only the joints between the two links move one relative to the other; a point fixed in
    both lies on every one of those joint axes. That is the case of a spherical wrist whose
    link-4 geometry reaches the wrist centre and whose link-6 geometry (or the gun, when the
    flange is at the wrist centre) starts there: an "always in collision" pair of MoveIt's
    allowed-collision matrix, which carries no information and would make every plan fail."""
    lo, hi = sorted((pa.parent, pb.parent))
    if hi - lo < 2:
        return False
    z, o = chain.joint_axes(np.zeros(chain.n))  # world axes and origins; joint j moves link j+1
    c = common_point(o[lo:hi], z[lo:hi], tol)
    if c is None:
        return False
    P = chain.link_poses(np.zeros(chain.n))
    for part in (pa, pb):
        T = P[part.parent]
        x = T[:3, :3].T @ (c - T[:3, 3])  # in the part's link frame
        if not _in_hull(part.hull, x, tol):
            return False
    return True


def _in_hull(hull: trimesh.Trimesh, x: np.ndarray, tol: float) -> bool:
    """x inside or within tol of the convex polytope `hull`."""
    n = hull.face_normals
    d = np.einsum("ij,ij->i", n, hull.triangles[:, 0])
    return bool(np.all(n @ x - d <= tol))


# -- the scene ----------------------------------------------------------------------------
class CollisionScene:
    """Robot (convex link hulls) + tool (gun, nozzle) against one body, kept alive in FCL.

    chain: the robot in the cell; its `tcp` (TCP in the flange frame) places the tool
    cylinders. body: trimesh in the world frame, metres. tool: the gun's collision sizes.
    cutoff: distances ≥ cutoff are reported as cutoff (m). sample_spacing: covering radius
    h of the body samples used for the lower bound (m). sphere_cell: cell edge of the
    spheres bounding the parts (m). ignore_pairs: self-collision pairs to ignore (names);
    `touching_pairs` (pairs in contact at every configuration) are ignored as well.

    Queries move the FCL objects: one scene must not be used from several threads at once.
    """

    def __init__(self, chain: Chain, body: trimesh.Trimesh, tool: Tool, cutoff: float = 0.1,
                 sample_spacing: float = 0.01, sphere_cell: float = 0.08,
                 ignore_pairs: Iterable[tuple[str, str]] = ()):
        self.chain = chain
        self.robot = robot = chain.robot
        self.tool = tool
        self.cutoff = float(cutoff)
        self.h = float(sample_spacing)
        if not np.allclose(chain.tcp, tool.tcp_matrix(), atol=1e-9):
            warnings.warn("CollisionScene: chain.tcp differs from tool.tcp_matrix(); the tool "
                          "cylinders are placed at chain.tcp", stacklevel=2)
        self.link_names: tuple[str, ...] = tuple(robot.link_names) + ("gun", "nozzle")
        last = len(robot.link_names) - 1
        parts: list[_Part] = []
        for i, m in enumerate(robot.link_meshes):
            if m is not None and len(m.faces):
                parts.append(_Part(robot.link_names[i], i, i, m.convex_hull, sphere_cell))
        tm = tool_meshes(tool, chain.tcp)
        for name in ("gun", "nozzle"):
            if name in tm:
                m = tm[name].copy()
                m.apply_transform(robot.tip)  # flange frame -> last link frame
                parts.append(_Part(name, self.link_names.index(name), last, m.convex_hull, sphere_cell))
        self.parts = parts
        self._arm = [p for p in parts if p.name != "nozzle"]
        self._nozzle = next((p for p in parts if p.name == "nozzle"), None)
        self._arm_cols = np.array([k for k, p in enumerate(parts) if p.name != "nozzle"], dtype=int)
        self._nozzle_col = next((k for k, p in enumerate(parts) if p.name == "nozzle"), -1)
        self._parent_idx = np.array([p.parent for p in parts], dtype=int)
        self._c1 = np.array([p.c1 for p in parts]).reshape(-1, 3)
        self._r1 = np.array([p.r1 for p in parts])

        # body
        if body is None or len(getattr(body, "faces", ())) == 0:
            raise MeshError("the collision body has no triangles", "body")
        self.body = body
        self._body = fcl.CollisionObject(_fcl_bvh(body))
        self._samples = surface_samples(body, self.h)
        self._tree = cKDTree(self._samples)
        self._dreq = fcl.DistanceRequest(enable_nearest_points=True)
        self._dreq_fast = fcl.DistanceRequest(enable_nearest_points=False)
        self._creq = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        self._creq_contact = fcl.CollisionRequest(num_max_contacts=16, enable_contact=True)

        # self-collision pairs (part indices into self.parts)
        self.ignored_pairs: set[frozenset[str]] = {frozenset(p) for p in ignore_pairs}
        self._pairs = {True: [], False: []}
        for a, b in itertools.combinations(range(len(parts)), 2):
            pa, pb = parts[a], parts[b]
            if {pa.name, pb.name} == {"gun", "nozzle"}:
                continue  # one rigid tool
            tool_a, tool_b = pa.name in ("gun", "nozzle"), pb.name in ("gun", "nozzle")
            self._pairs[False].append((a, b))
            if tool_a or tool_b:
                link = pb if tool_a else pa
                if link.parent < last - 1:
                    self._pairs[True].append((a, b))
            elif abs(pa.parent - pb.parent) > 1:
                self._pairs[True].append((a, b))
        # pairs sharing a point that no joint motion separates touch at every configuration
        self.touching_pairs: frozenset[frozenset[str]] = frozenset(
            frozenset((parts[a].name, parts[b].name)) for a, b in self._pairs[True]
            if touch_by_construction(chain, parts[a], parts[b]))
        self.ignored_pairs |= self.touching_pairs

    # -- lower bounds ---------------------------------------------------------------------
    def _lower_bounds(self, poses: np.ndarray, cutoff: float) -> np.ndarray:
        """(N, len(self.parts)) lower bounds on the part–body distances; inf where a part is
        clearly ≥ cutoff away."""
        N = poses.shape[0]
        parts = self.parts
        LB = np.full((N, len(parts)), np.inf)
        if not parts:
            return LB
        Tp = poses[:, self._parent_idx]
        R, t = Tp[..., :3, :3], Tp[..., :3, 3]
        c1 = np.einsum("npij,pj->npi", R, self._c1) + t
        d1, _ = self._tree.query(c1.reshape(-1, 3), distance_upper_bound=cutoff + self._r1.max() + self.h)
        lb1 = d1.reshape(N, len(parts)) - self._r1 - self.h
        for k, p in enumerate(parts):
            near = np.nonzero(lb1[:, k] < cutoff)[0]
            if near.size == 0:
                continue
            if len(p.rs) == 1:
                LB[near, k] = lb1[near, k]
                continue
            cw = np.einsum("nij,sj->nsi", R[near, k], p.cs) + t[near, k, None, :]
            d2, _ = self._tree.query(cw.reshape(-1, 3), distance_upper_bound=cutoff + p.rs.max() + self.h)
            lb2 = (d2.reshape(near.size, -1) - p.rs).min(axis=1) - self.h
            LB[near, k] = np.maximum(lb2, lb1[near, k])
        return LB

    # -- exact part distance --------------------------------------------------------------
    def _exact(self, part: _Part, T: np.ndarray, points: bool):
        """(distance, point_robot, point_body) of one placed part; ≤ 0 on contact."""
        part.place(T, convex=True, surface=False)
        if fcl.collide(part.convex, self._body, self._creq):
            res = fcl.CollisionResult()
            fcl.collide(part.convex, self._body, self._creq_contact, res)
            if res.contacts:
                c = max(res.contacts, key=lambda c: c.penetration_depth)
                depth, pos = max(0.0, float(c.penetration_depth)), np.array(c.pos, float)
            else:  # pragma: no cover - FCL reports contacts when it reports a collision
                depth, pos = 0.0, None
            return -depth, pos, pos
        part.place(T, convex=False, surface=True)
        res = fcl.DistanceResult()
        d = fcl.distance(part.surface, self._body, self._dreq if points else self._dreq_fast, res)
        if d <= 0.0:  # surfaces touch but the hull volume test said free: touching contact
            d = 0.0
        if points:
            return float(d), np.array(res.nearest_points[0], float), np.array(res.nearest_points[1], float)
        return float(d), None, None

    def _min_over(self, parts, lb, P, cutoff, points):
        """Branch and bound over parts of one configuration: (d, part index or -1, p_r, p_b)."""
        best, who, pr, pb = cutoff, -1, None, None
        for k in np.argsort(lb, kind="stable"):
            # a part can only improve on `best` if its bound is below it; once in contact,
            # every part whose bound allows contact is checked so the deepest one is reported
            if not (lb[k] < best or (best <= 0.0 and lb[k] <= 0.0)):
                break
            part = parts[k]
            d, a, b = self._exact(part, P[part.parent], points)
            if d < best:
                best, who, pr, pb = d, k, a, b
        return best, who, pr, pb

    # -- public queries -------------------------------------------------------------------
    def clearance(self, q, cutoff: float | None = None) -> Clearance:
        """Clearance of one configuration q (n,) (see the module docstring)."""
        cutoff = self.cutoff if cutoff is None else float(cutoff)
        P = self.chain.link_poses(np.asarray(q, float).reshape(1, -1))
        LB = self._lower_bounds(P, cutoff)[0]
        arm = self._arm
        d, k, pr, pb = cutoff, -1, None, None
        if np.any(LB[self._arm_cols] < cutoff):
            d, k, pr, pb = self._min_over(arm, LB[self._arm_cols], P[0], cutoff, True)
        nd = cutoff
        if self._nozzle is not None and LB[self._nozzle_col] < cutoff:
            nd = self._min_over([self._nozzle], LB[[self._nozzle_col]], P[0], cutoff, False)[0]
        return Clearance(float(d), arm[k].name if k >= 0 else None, pr, pb, float(nd))

    def clearance_batch(self, qs, cutoff: float | None = None) -> ClearanceBatch:
        """Clearances of many configurations qs (..., n): one batched FK, one batched bound,
        exact FCL only for the configurations and parts near the body."""
        cutoff = self.cutoff if cutoff is None else float(cutoff)
        qs = np.asarray(qs, float)
        lead = qs.shape[:-1]
        flat = qs.reshape(-1, self.chain.n)
        N = flat.shape[0]
        P = self.chain.link_poses(flat)
        dist = np.full(N, cutoff)
        link = np.full(N, -1, dtype=int)
        ndist = np.full(N, cutoff)
        arm = self._arm
        LB = self._lower_bounds(P, cutoff)
        LA = LB[:, self._arm_cols]
        for i in np.nonzero((LA < cutoff).any(axis=1))[0]:
            d, k, _, _ = self._min_over(arm, LA[i], P[i], cutoff, False)
            dist[i] = d
            link[i] = arm[k].index if k >= 0 else -1
        if self._nozzle is not None:
            LN = LB[:, [self._nozzle_col]]
            for i in np.nonzero(LN[:, 0] < cutoff)[0]:
                ndist[i] = self._min_over([self._nozzle], LN[i], P[i], cutoff, False)[0]
        return ClearanceBatch(dist.reshape(lead), link.reshape(lead), ndist.reshape(lead))

    def within(self, qs, margin: float) -> np.ndarray:
        """(N,) True where every arm part (links + gun) is at least `margin` from the body and
        the nozzle does not touch it. Boolean FCL tests only (inflated hulls for the margin),
        no distances: the fast filter for planners. Conservative: may say False for a part
        slightly (< 8 % of margin) farther than margin."""
        qs = np.asarray(qs, float).reshape(-1, self.chain.n)
        P = self.chain.link_poses(qs)
        LB = self._lower_bounds(P, max(margin, 1e-6))
        ok = np.ones(len(qs), bool)
        for k, part in enumerate(self.parts):
            m = 0.0 if part.name == "nozzle" else margin
            obj = self._inflated(k, m)
            for i in np.nonzero(ok & (LB[:, k] < max(m, 1e-6)))[0]:
                T = P[i, part.parent]
                obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
                if fcl.collide(obj, self._body, self._creq):
                    ok[i] = False
        return ok

    def _inflated(self, k: int, margin: float):
        key = (k, round(margin, 9))
        cache = self.__dict__.setdefault("_inflated_cache", {})
        if key not in cache:
            hull = self.parts[k].hull if margin <= 0 else inflated_hull(self.parts[k].hull, margin)
            cache[key] = fcl.CollisionObject(_fcl_convex(hull))
        return cache[key]

    def exact_distances(self, q) -> dict[str, float]:
        """Exact distance of every part to the body, without bounds or cutoff (≤ 0 contact).
        The naive reference: slow, for tests and benchmarks."""
        P = self.chain.link_poses(np.asarray(q, float).reshape(1, -1))[0]
        return {p.name: self._exact(p, P[p.parent], False)[0] for p in self.parts}

    # -- self-collision -------------------------------------------------------------------
    def self_collisions(self, q, skip_adjacent: bool = True,
                        ignore: Iterable[tuple[str, str]] | None = None) -> list[tuple[str, str]]:
        """Pairs of parts whose convex hulls intersect at q, in chain order.

        skip_adjacent: test only non-adjacent chain links and the gun/nozzle against links
        other than the last two (False: every pair except gun–nozzle). Pairs in `ignore`
        (default: `self.ignored_pairs`) are not reported."""
        ign = self.ignored_pairs if ignore is None else {frozenset(p) for p in ignore}
        P = self.chain.link_poses(np.asarray(q, float).reshape(1, -1))[0]
        parts = self.parts
        Tp = P[[p.parent for p in parts]]
        R, t = Tp[..., :3, :3], Tp[..., :3, 3]
        c1 = np.einsum("pij,pj->pi", R, np.array([p.c1 for p in parts])) + t
        r1 = np.array([p.r1 for p in parts])
        placed: set[int] = set()
        out = []
        for a, b in self._pairs[bool(skip_adjacent)]:
            pa, pb = parts[a], parts[b]
            if frozenset((pa.name, pb.name)) in ign:
                continue
            if np.linalg.norm(c1[a] - c1[b]) > r1[a] + r1[b]:
                continue
            for k in (a, b):
                if k not in placed:
                    parts[k].place(P[parts[k].parent])
                    placed.add(k)
            if fcl.collide(pa.convex, pb.convex, self._creq):
                out.append((pa.name, pb.name))
        return out

    def checked_pairs(self, skip_adjacent: bool = True) -> list[tuple[int, int]]:
        """Index pairs into `parts` that `self_collisions` tests (ignored pairs left out)."""
        parts = self.parts
        return [(a, b) for a, b in self._pairs[bool(skip_adjacent)]
                if frozenset((parts[a].name, parts[b].name)) not in self.ignored_pairs]

    def ignore_pairs_at(self, q_ref, skip_adjacent: bool = True) -> frozenset[frozenset[str]]:
        """Add to `ignored_pairs` the pairs in contact at the reference configuration(s)
        q_ref ((n,) or (k, n): pairs in contact at all of them), like MoveIt's allowed
        collision matrix, and return them."""
        Q = np.asarray(q_ref, float).reshape(-1, self.chain.n)
        common = None
        for q in Q:
            s = {frozenset(p) for p in self.self_collisions(q, skip_adjacent, ignore=())}
            common = s if common is None else common & s
        new = frozenset(common or ())
        self.ignored_pairs |= new
        return new
