"""The collision geometry of the FCL scene, built once per scene: the tool's cylinders, the
samples covering the body surface, the spheres covering each part's convex hull (cached on
disk), the FCL objects of a mesh and hulls inflated by a margin. How the scene uses them:
the docstring of seamgen.collision.scene."""

from __future__ import annotations

import hashlib
import itertools

import fcl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from seamgen.cell.models import Tool
from seamgen.units import MM

TOOL_PARTS = ("gun", "nozzle")  # the tool's collision parts, after the chain's links
GUN_MIN_LENGTH = 0.01  # m: a gun body segment shorter than this is left out
CYLINDER_SECTIONS = 24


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


def bounding_sphere(P: np.ndarray) -> tuple[np.ndarray, float]:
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
                from seamgen.files import atomic_write_bytes, npz_bytes

                atomic_write_bytes(path, npz_bytes({"C": _SPHERE_CACHE[key][0], "r": _SPHERE_CACHE[key][1]}))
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
        c, r = bounding_sphere(V)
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
        c, r = bounding_sphere(P)
        centres.append(c)
        radii.append(r)
    C = np.array(centres) @ U.T + mean
    return C, np.array(radii) + 1e-9


def fcl_convex(m: trimesh.Trimesh) -> fcl.Convex:
    F = np.hstack([np.full((len(m.faces), 1), 3), m.faces]).ravel()
    return fcl.Convex(np.asarray(m.vertices, float), len(m.faces), F)


def fcl_bvh(m: trimesh.Trimesh) -> fcl.BVHModel:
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
