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

How a query works (python-fcl, measured on a 2-core machine; docs/benchmarks.md#collision)
-----------------------------------------------------------------------------------------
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
  link (``None`` / index -1) and no points. The default cutoff `CUTOFF_M` (0.1 m) is the
  one of every stage (plan, check, verify, report). Pass ``cutoff=np.inf`` for exact distances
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
such a wrist (the gun folded back into the forearm) is still tested. `hull_distance` is the
exact distance of one such pair (the continuous check's self-distances,
seamgen.collision.certify).

The geometry (tool cylinders, body samples, covering spheres, FCL objects) is built by
seamgen.collision.shapes.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass
from typing import Iterable, NamedTuple

import fcl
import numpy as np
import trimesh
from scipy.spatial import cKDTree

from seamgen.cell.models import Tool
from seamgen.collision.shapes import (TOOL_PARTS, bounding_sphere, covering_spheres, fcl_bvh, fcl_convex, inflated_hull,
                                      surface_samples, tool_meshes)
from seamgen.errors import MeshError
from seamgen.robots.kinematics import Chain

CUTOFF_M = 0.1  # m: body distances at or beyond this are reported as this (every stage's scene)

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


class _Part:
    """One rigid collision part: a convex hull fixed to chain link `parent`."""

    def __init__(self, name: str, index: int, parent: int, hull: trimesh.Trimesh, cell: float):
        self.name, self.index, self.parent, self.hull = name, index, parent, hull
        self.convex = fcl.CollisionObject(fcl_convex(hull))
        self.surface = fcl.CollisionObject(fcl_bvh(hull))
        c, r = bounding_sphere(np.asarray(hull.vertices))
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

    def __init__(self, chain: Chain, body: trimesh.Trimesh, tool: Tool, cutoff: float = CUTOFF_M,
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
        self.link_names: tuple[str, ...] = tuple(robot.link_names) + TOOL_PARTS
        last = len(robot.link_names) - 1
        parts: list[_Part] = []
        for i, m in enumerate(robot.link_meshes):
            if m is not None and len(m.faces):
                parts.append(_Part(robot.link_names[i], i, i, m.convex_hull, sphere_cell))
        tm = tool_meshes(tool, chain.tcp)
        for name in TOOL_PARTS:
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
        self._body = fcl.CollisionObject(fcl_bvh(body))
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
            if {pa.name, pb.name} == set(TOOL_PARTS):
                continue  # one rigid tool
            tool_a, tool_b = pa.name in TOOL_PARTS, pb.name in TOOL_PARTS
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

    def within(self, qs, margin: float, nozzle_margin: float = 0.0) -> np.ndarray:
        """(N,) True where every arm part (links + gun) is at least `margin` from the body and
        the nozzle at least `nozzle_margin` (default: it does not touch it). Boolean FCL tests
        only (inflated hulls for the margins), no distances: the fast filter for planners.
        Conservative: may say False for a part slightly (< 8 % of its margin) farther."""
        qs = np.asarray(qs, float).reshape(-1, self.chain.n)
        P = self.chain.link_poses(qs)
        LB = self._lower_bounds(P, max(margin, nozzle_margin, 1e-6))
        ok = np.ones(len(qs), bool)
        for k, part in enumerate(self.parts):
            m = nozzle_margin if part.name == "nozzle" else margin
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
            cache[key] = fcl.CollisionObject(fcl_convex(hull))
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

    def hull_distance(self, a: int, b: int, poses: np.ndarray) -> float:
        """Exact distance (m) between the convex hulls of parts a and b (indices into `parts`)
        at one configuration's link poses (`chain.link_poses`, (links, 4, 4)); 0 when they
        touch or overlap."""
        A, B = self.parts[a], self.parts[b]
        A.place(poses[A.parent])
        B.place(poses[B.parent])
        if fcl.collide(A.convex, B.convex, self._creq, fcl.CollisionResult()):
            return 0.0
        return max(0.0, fcl.distance(A.convex, B.convex, self._dreq_fast, fcl.DistanceResult()))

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
