"""Narrow-band distance field of the car body (`BodyField`) and the learning environment's
per-group clearance features for a batch of configurations in one call (`BatchClearance`,
the batched twin of `seamgen.collision.groups.SceneClearance`).

Units are metres; points and poses are in the world frame of the body.

The field (measured: docs/benchmarks.md "Clearance features at batch speed (issue 11)")
---------------------------------------------------------------------------------------
Exact unsigned distances (libigl `point_mesh_squared_distance`, ~0.2-0.5 M points/s on 2
cores) at the corners of a 5 mm grid, kept in 8³-voxel bricks only where the body is within
`band` (60 mm), trilinear in between: ~3 M lookups/s in numpy (`BodyField.lookup`), ~10-25 ns
per lookup in the compiled query (`seamgen.collision.sdfkernels`), with the body triangle
nearest each corner (`BodyField.nearest`). Its error (≤ 1 mm from 5 mm on; up to half a
voxel at the surface, where |d| has its kink) is why the field only *culls and ranks*: the
reported distances are distances to real body triangles (those nearest a sample's voxel
corners, an AABB tree's, GJK's) or FCL's. 4 mm voxels halve the error but take twice the
build time; the 5 mm field of a door is ~9-19 MB with the triangle indices and builds in 3-5
s, once per body (cached on disk by the mesh's sha256).

Size: one module for the field and its one client (~700 lines): the batch query hands the
field's brick layout to the compiled query (`sdfkernels.clearances`) directly."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from seamgen.collision.groups import GroupClearance

FIELD_VERSION = 4  # bump when the field's layout or build changes: the disk cache is keyed by it
VOXEL_M = 0.005  # m: grid spacing (docs/benchmarks.md "Clearance features at batch speed")
BAND_M = 0.06  # m: distances are exact up to here, `band` beyond
BRICK = 8  # voxels per brick edge; a brick stores (BRICK + 1)^3 corner values
REACH_M = 0.5  # m: the coarse lower bound covers the body's box grown by this
_CHUNK = 1 << 19  # points per libigl call while building


def cache_dir() -> Path:
    """$SEAMGEN_CACHE/sdf (default ~/.cache/seamgen/sdf)."""
    root = os.environ.get("SEAMGEN_CACHE") or str(Path.home() / ".cache" / "seamgen")
    return Path(root) / "sdf"


def field_key(vertices, faces, **params) -> str:
    """sha256 of the mesh's vertex (float64) and face (int64) bytes and the grid parameters."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(json.dumps({"version": FIELD_VERSION, **params}, sort_keys=True).encode())
    return h.hexdigest()


def _write_atomic(path: Path, arrays: dict) -> None:
    """Write an .npz next to `path` under a temporary name, then os.replace it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(buf.getvalue())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _exact_distances(V: np.ndarray, F: np.ndarray, points: np.ndarray, nearest: bool = False):
    """Exact unsigned distances (m) of points (M, 3) to the triangles (libigl AABB tree), and
    with `nearest` the index of the nearest triangle of each point (M,)."""
    import igl

    tree = igl.AABB()
    tree.init(V, F)
    out = np.empty(len(points))
    tri = np.empty(len(points), np.int32)
    for s in range(0, len(points), _CHUNK):
        d2, i, _ = tree.squared_distance(V, F, np.ascontiguousarray(points[s:s + _CHUNK]))
        out[s:s + _CHUNK] = np.sqrt(np.maximum(d2, 0.0))
        tri[s:s + _CHUNK] = np.asarray(i).ravel()
    return (out, tri) if nearest else out


class BodyField:
    """Unsigned distance to the body surface in a narrow band, on a sparse grid of bricks.

    Layout: a dense array `index` (int32) over cells of edge `brick`·`voxel` covering the
    body's bounding box grown by `reach`; a cell within `band` of the body points to a brick
    of (brick+1)³ corner distances (`values`, float32; corners shared with the neighbours are
    stored twice, so one lookup serves a trilinear interpolation); brick 0 is a dummy filled
    with `band` that every other cell points to. Corner values are exact (libigl), clamped to
    `band`; `nearest` (int32, the layout of `values`) is the body triangle nearest each
    corner (-1 where the corner is at `band`): the candidates of a point's exact distance
    (`BatchClearance`). `centre` (float32, per cell) is a lower bound of the distance of the cell centre
    (exact near the band), so that centre − |x − centre| bounds the distance of any point x
    of the cell from below: it culls parts far beyond the band.

    Build with `BodyField.build(mesh)` (cached on disk, see `cache_dir`)."""

    def __init__(self, origin, voxel: float, band: float, brick: int, reach: float,
                 index: np.ndarray, centre: np.ndarray, values: np.ndarray, key: str = "",
                 nearest: np.ndarray | None = None):
        self.origin = np.asarray(origin, float)
        self.voxel, self.band, self.brick, self.reach = float(voxel), float(band), int(brick), float(reach)
        if self.brick & (self.brick - 1):
            raise ValueError("brick must be a power of two")
        self.index = np.ascontiguousarray(index, dtype=np.int32)
        self.centre = np.array(centre, dtype=np.float32)  # a copy: boundary cells are clamped below
        self.values = np.ascontiguousarray(values, dtype=np.float32)
        self.nearest = (np.full(self.values.shape, -1, np.int32) if nearest is None
                        else np.ascontiguousarray(nearest, dtype=np.int32))
        self.key = key
        self.shape = np.array(self.index.shape)
        self.loaded = False  # True when `build` read it from the cache
        self.build_seconds = 0.0
        # boundary cells stand for every point outside the box (clamped onto them), all at
        # least `reach` from the body: their bound must not exceed `reach`
        for ax in range(3):
            for side in (0, -1):
                sl = [slice(None)] * 3
                sl[ax] = side
                np.minimum(self.centre[tuple(sl)], self.reach, out=self.centre[tuple(sl)])
        # lookup tables: per cell the offset of its brick's first value, the centre bound in
        # voxel units, strides of the cells and of a brick's corners
        S = self.brick + 1
        self._shift = self.brick.bit_length() - 1
        self._base = self.index.ravel().astype(np.int64) * S ** 3
        self._vals = self.values.ravel()
        self._centre_vox = self.centre.ravel() * np.float32(1.0 / self.voxel)
        self._corner = np.array([dx * S * S + dy * S + dz for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)])[:, None]
        self._cstride = np.array([self.shape[1] * self.shape[2], self.shape[2], 1], np.int64)
        self._lstride = np.array([S * S, S, 1], np.int64)
        self._umax = (self.shape * self.brick - 1e-6)[:, None]
        self._far = float(np.float32(self.band)) - 1e-9  # band as stored

    # -- building -------------------------------------------------------------------------
    @classmethod
    def build(cls, mesh, voxel: float = VOXEL_M, band: float = BAND_M, brick: int = BRICK,
              reach: float = REACH_M, cache: bool = True) -> BodyField:
        """The field of a trimesh (metres): read from the disk cache when its key (mesh bytes +
        parameters) is there, else computed and written atomically."""
        V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        params = {"voxel": float(voxel), "band": float(band), "brick": int(brick), "reach": float(reach)}
        key = field_key(V, F, **params)
        path = cache_dir() / f"{key}.npz"
        t0 = time.perf_counter()
        if cache and path.exists():
            try:
                with np.load(path) as z:
                    f = cls(z["origin"], voxel, band, brick, reach, z["index"], z["centre"], z["values"], key,
                            z["nearest"])
                f.loaded, f.build_seconds = True, time.perf_counter() - t0
                return f
            except (OSError, KeyError, ValueError):
                pass  # a damaged file is rebuilt
        origin, index, centre, values, nearest = _build_arrays(V, F, voxel, band, brick, reach)
        f = cls(origin, voxel, band, brick, reach, index, centre, values, key, nearest)
        f.build_seconds = time.perf_counter() - t0
        if cache:
            try:
                _write_atomic(path, {"origin": f.origin, "index": f.index, "centre": f.centre, "values": f.values,
                                     "nearest": f.nearest})
            except OSError:  # a read-only cache is fine: it is an optimisation
                pass
        return f

    @property
    def nbytes(self) -> int:
        """Bytes of every array the field holds (stored and lookup tables)."""
        return int(sum(a.nbytes for a in (self.index, self.centre, self.values, self.nearest, self._base,
                                          self._centre_vox)))

    @property
    def bricks(self) -> int:
        return int(self.values.shape[0] - 1)

    # -- queries --------------------------------------------------------------------------
    def to_voxels(self, points: np.ndarray) -> np.ndarray:
        """World points (M, 3) in voxel units of the grid, transposed: a new (3, M) array."""
        return ((points - self.origin) * (1.0 / self.voxel)).T.copy()

    def lookup(self, u: np.ndarray, gradient: bool = False, bound: bool = False):
        """The field at points u (3, M) given in voxel units (`to_voxels`; u is clipped in
        place onto the covered box): (distance (M,) m, gradient (M, 3) or None, lower bound
        (M,) m or None). The distance is trilinear in the corner values, `band` outside the
        bricks; the lower bound is the cell centre's distance minus the distance to the
        centre, valid everywhere: points outside the box are clamped onto its boundary
        cells, which hold no brick and a centre value of at most `reach` (every point
        outside is at least that far). Transposed (3, M) layout: each coordinate is one
        contiguous row, which makes the arithmetic ~30 % faster."""
        np.maximum(u, 0.0, out=u)
        np.minimum(u, self._umax, out=u)
        iv = u.astype(np.int64)  # floor: u ≥ 0
        f = (u - iv).astype(np.float32)
        cell = iv >> self._shift
        local = iv - (cell << self._shift)
        flat = self._cstride @ cell
        v = self._vals[(self._base[flat] + self._lstride @ local)[None, :] + self._corner]  # (8, M)
        fx, fy, fz = f
        a = v[:4] + (v[4:] - v[:4]) * fx  # (4, M): x done, rows (y, z)
        b = a[:2] + (a[2:] - a[:2]) * fy  # (2, M): y done
        d = (b[0] + (b[1] - b[0]) * fz).astype(np.float64)
        low = None
        if bound:
            off = (f + (local - 0.5 * self.brick))  # voxels from the cell centre
            low = (self._centre_vox[flat] - np.sqrt(np.einsum("im,im->m", off, off))) * self.voxel
        if not gradient:
            return d, None, low
        dx = v[4:] - v[:4]
        dx = dx[:2] + (dx[2:] - dx[:2]) * fy
        gx = dx[0] + (dx[1] - dx[0]) * fz
        dy = a[2:] - a[:2]
        gy = dy[0] + (dy[1] - dy[0]) * fz
        gz = b[1] - b[0]
        return d, np.stack([gx, gy, gz], axis=1).astype(np.float64) * (1.0 / self.voxel), low

    def query(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(distance (M,), gradient (M, 3)) at points (M, 3), trilinear in the corner values;
        points farther than `band` (outside every brick) get `band` and a zero gradient."""
        P = np.asarray(points, float).reshape(-1, 3)
        d, g, _ = self.lookup(self.to_voxels(P), gradient=True)
        far = d >= self._far
        if far.any():
            d = np.where(far, self.band, d)
            g[far] = 0.0
        return d, g

    def interpolate(self, points) -> np.ndarray:
        """(M,) the trilinear distance at points (M, 3), `band` outside the bricks."""
        return self.lookup(self.to_voxels(np.asarray(points, float).reshape(-1, 3)))[0]

    def estimate(self, points) -> np.ndarray:
        """(M,) the interpolated distance where it is below `band`, else a lower bound of
        the distance (≥ band; from the exact distance at the cell's centre), for culling far
        beyond the band."""
        d, _, low = self.lookup(self.to_voxels(np.asarray(points, float).reshape(-1, 3)), bound=True)
        return np.maximum(d, low)


def _build_arrays(V, F, h, band, B, reach):
    """origin, index, centre, values, nearest of a field (see BodyField): exact distances at
    the cell centres, bricks for the cells that may hold a point nearer than band, exact
    distances and nearest triangles at the corners of those bricks that may be nearer than
    band (others: band and -1)."""
    bs = B * h
    lo, hi = V.min(axis=0), V.max(axis=0)
    n = np.maximum(1, np.ceil((hi - lo + 2 * reach) / bs).astype(int))
    origin = (lo + hi) / 2 - n * bs / 2
    # coarse pass: blocks of 4³ cells, then the cells of blocks that may reach the band
    hd = bs * np.sqrt(3) / 2
    K = 4
    nb = -(-n // K)
    ijk = np.indices(nb).reshape(3, -1).T
    Dblk = _exact_distances(V, F, origin + (ijk + 0.5) * K * bs)
    cells = np.indices(n).reshape(3, -1).T
    blk = np.ravel_multi_index((cells // K).T, nb)
    centres = origin + (cells + 0.5) * bs
    bc = origin + ((cells // K) + 0.5) * K * bs
    centre = Dblk[blk] - np.linalg.norm(centres - bc, axis=1)  # a lower bound of the centre's distance
    check = centre < band + 2 * hd
    Dc = np.full(len(cells), np.inf)
    Dc[check] = _exact_distances(V, F, centres[check])
    centre[check] = Dc[check]
    keep = np.nonzero(Dc < band + hd)[0]
    # bricks: corners on the global lattice of voxel corners, computed once each
    S = B + 1
    loc = np.indices((S, S, S)).reshape(3, -1).T  # (S³, 3)
    G = cells[keep][:, None, :] * B + loc[None]  # (nk, S³, 3) global corner indices
    gid = np.ravel_multi_index(G.reshape(-1, 3).T, n * B + 1)
    uid, inv = np.unique(gid, return_inverse=True)
    # a corner farther than band from the body keeps the value band without a query
    off = np.linalg.norm((loc - B / 2) * h, axis=1)
    lbc = (Dc[keep][:, None] - off[None]).ravel()
    best = np.full(len(uid), -np.inf)
    np.maximum.at(best, inv, lbc)
    need = best < band
    vals = np.full(len(uid), band)
    near_tri = np.full(len(uid), -1, np.int32)
    pts = origin + np.column_stack(np.unravel_index(uid[need], n * B + 1)) * h
    dn, near_tri[need] = _exact_distances(V, F, pts, nearest=True)
    vals[need] = np.minimum(dn, band)
    near_tri[vals >= band] = -1
    values = np.empty((len(keep) + 1, S, S, S), np.float32)
    values[0] = band
    values[1:] = vals[inv].reshape(len(keep), S, S, S)
    nearest = np.full(values.shape, -1, np.int32)
    nearest[1:] = near_tri[inv].reshape(len(keep), S, S, S)
    index = np.zeros(len(cells), np.int32)
    index[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    return origin, index.reshape(n), centre.reshape(n).astype(np.float32), values, nearest


# -- per-group clearances of a batch ------------------------------------------------------
SPACING_M = 0.002  # m: covering radius of the samples on each part's hull surface
NEAR_M = 0.006  # m: a part estimated nearer than this gets the exact hull distance (GJK, FCL on contact)
REFINE_M = 0.02  # m: below, the hull against the best sample's nearest triangle too (GJK); beyond: `far`
CLUSTER_M = 0.005  # m: finest cluster cell; the coarser levels double it (FACTORS)
FACTORS = (2, 2, 2, 2)  # coarsest cells 80 mm: a big link's top level stays small
SLACK_M = 0.0015  # m: pruning margin for the field's interpolation error
TOP_K = 1  # samples per part whose distances to the body are computed below the cap
NEAR_MARGIN_M = 0.0005  # m: `near` exceeds spacing + √3/2 voxel by at least this
MAX_POINTS = 150_000  # samples per part at most (a big hull gets a coarser spacing and `near`)
TOP_CLUSTERS = 8  # finest clusters per part evaluated point by point (0: all that may hold the minimum)
BEAM = 12  # clusters per coarser level kept per part (0: all that may hold the minimum)
BEAM_ALPHA = 0.5  # the coarse levels rank by estimate - BEAM_ALPHA * radius
BVH_LEAF = 4  # triangles per leaf of the body's AABB tree
FAR_BOUND_M = 0.03  # m: levels of smaller clusters skip the far-field bound (its sqrt costs more than it prunes)
PROVE_FREE = 8  # GJK calls at most to prove a contact-only part free before FCL decides (0: FCL always)


def _cluster(X: np.ndarray, cell: float, factors=(3, 3)):
    """Points X (K, 3) sorted into nested grid clusters: returns the sorted points and, per
    level from coarsest to finest, (rep (C, 3), radius (C,), child start, child count);
    the children of the finest level are points, the others' the next level's clusters.
    rep is the cluster's point nearest its mean, radius the largest distance from rep to a
    point of the cluster (so the cluster lies in the ball (rep, radius))."""
    keys = [np.floor(X / cell).astype(np.int64)]
    for m in factors:
        keys.insert(0, keys[0] // m)  # integer division keeps the levels nested
    order = np.lexsort([k[:, a] for k in reversed(keys) for a in (2, 1, 0)])
    Xs = X[order]
    levels, starts_of = [], []
    for k in keys:
        ks = k[order]
        new = np.ones(len(ks), bool)
        new[1:] = (ks[1:] != ks[:-1]).any(axis=1)
        starts_of.append(np.flatnonzero(new))
    for li, st in enumerate(starts_of):
        cnt = np.diff(np.append(st, len(Xs)))
        mean = np.add.reduceat(Xs, st, axis=0) / cnt[:, None]
        own = np.repeat(np.arange(len(st)), cnt)
        dm = np.linalg.norm(Xs - mean[own], axis=1)
        pick = np.lexsort((dm, own))[st]  # first (nearest the mean) of each cluster
        rep = Xs[pick]
        rad = np.maximum.reduceat(np.linalg.norm(Xs - rep[own], axis=1), st) + 1e-9
        if li + 1 < len(starts_of):
            nxt = starts_of[li + 1]
            c0 = np.searchsorted(nxt, st)
            cc = np.diff(np.append(c0, len(nxt)))
        else:
            c0, cc = st, cnt
        levels.append((rep, rad, c0, cc))
    return Xs, levels


_PART_CACHE: dict[tuple, tuple] = {}


def _part_spacing(hull, spacing: float, max_points: int) -> float:
    """`spacing`, or the coarser one at which the hull gets about `max_points` samples (the
    count of `surface_samples` goes with 1/spacing², measured on a 1 cm sampling); cached
    like `_part_samples`."""
    from seamgen.collision.shapes import surface_samples

    path = cache_dir() / "parts" / f"spacing-{field_key(hull.vertices, hull.faces, spacing=spacing, max_points=max_points)}.npz"
    if path.is_file():
        with np.load(path) as z:
            return float(z["spacing"])
    n = len(surface_samples(hull, 0.01))
    sp = float(max(spacing, 0.01 * np.sqrt(n / max_points)))
    _write_atomic(path, {"spacing": np.array(sp)})
    return sp


def _part_samples(hull, spacing: float, cluster: float, factors: tuple):
    """`_cluster` of the hull's surface samples (`surface_samples`), cached in memory and on
    disk (next to the fields, `parts/`) by the hull's bytes and the parameters: robots and
    tools repeat between scenes and runs, and sampling a big hull takes seconds."""
    from seamgen.collision.shapes import surface_samples

    key = field_key(hull.vertices, hull.faces, spacing=round(spacing, 9), cluster=round(cluster, 9),
                    factors=list(factors))
    if key in _PART_CACHE:
        return _PART_CACHE[key]
    path = cache_dir() / "parts" / f"samples-{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            X = z["X"]
            lv = [tuple(z[f"l{i}_{k}"] for k in ("rep", "rad", "c0", "cc")) for i in range(int(z["levels"]))]
    else:
        X, lv = _cluster(surface_samples(hull, spacing), cluster, factors)
        arrays = {"X": X, "levels": np.array(len(lv))}
        for i, level in enumerate(lv):
            arrays.update({f"l{i}_{k}": a for k, a in zip(("rep", "rad", "c0", "cc"), level)})
        _write_atomic(path, arrays)
    if len(_PART_CACHE) > 64:
        _PART_CACHE.clear()
    _PART_CACHE[key] = (X, lv)
    return X, lv


def _hull_graph(hulls, offsets):
    """The edge graph of the hulls' vertices (concatenated, vertex k of hull h at offsets[h]
    + k) in CSR: (neighbour offsets (V+1,), neighbours): GJK's supports climb along it."""
    nbrs = []
    for h, off in zip(hulls, offsets):
        e = np.asarray(h.edges_unique, np.int64).reshape(-1, 2)
        nv = len(h.vertices)
        lists = [[] for _ in range(nv)]
        for a, b in e:
            lists[a].append(b + off)
            lists[b].append(a + off)
        nbrs += lists
    ptr = np.cumsum([0] + [len(x) for x in nbrs]).astype(np.int64)
    flat = np.array([j for x in nbrs for j in x], np.int64)
    return ptr, flat


class BatchClearance:
    """The learning features of `SceneClearance` for N configurations in one call, on a
    `BodyField`: per group the distance of its parts to the body capped at the group's cap
    (`groups`: name -> (part names, cap m), as SceneClearance), and the nearest points.

    Each part (a convex hull of `scene.parts`) is represented by points on its hull surface
    within `spacing` of every surface point (`surface_samples`; coarser for big hulls, at
    most `max_points` per part), in nested grid clusters (cells of `cluster` times 16, 8, 4,
    2, 1 for the default `factors`), in its link frame. A query places each part's bounding
    sphere, then its clusters level by level, keeping a cluster while the field's distance
    at its representative sample minus its radius is below the cap and below the best
    distance found for the part + `slack`; of those it keeps the `beam` best per coarser
    level (smallest distance − `beam_alpha`·radius) and the `top_clusters` best finest ones
    (a gun parallel to the sheet ties over hundreds of them), and always every cluster
    whose bound is below `near`. The part's estimate is the smallest field distance over
    the evaluated samples. The walk and all that follows but FCL are one compiled call
    (`sdfkernels.clearances`, one owner = (configuration, part) at a time). Per part:

    * estimate ≥ cap: nothing nearer than the cap;
    * estimate < `near` (per part, see below): the exact distance of the hull to the body
      triangles near it (GJK against each triangle within reach of the samples estimated
      nearer than the best sample's distance + spacing + √3/2·voxel), exact like FCL; on
      possible contact the FCL answer (`CollisionScene._exact`: −penetration depth).
      Contact-only parts (named "nozzle", as in SceneClearance: 0 on contact, else the cap)
      are proven free in the kernel when they are (no sample within reach of the body, or
      each triangle near those samples separated from the hull; at most `prove_free` GJK
      calls), else `fcl.collide` decides;
    * estimate < `refine`: of the `top_k` samples with the smallest estimates, the distance
      to the body triangles nearest the corners of its voxel (an AABB tree of the body when
      none has one), and with `polish` the hull against that triangle (GJK: the part's
      distance to that triangle, never more than the sample's); the points are that pair;
    * else (`far`): "corners", the best sample's distance to the triangles nearest its
      voxel's corners and that point, or "field", the field's estimate and the body point
      robot − d·∇d/|∇d|.

    Contact is never missed: if a part touches the body, a sample lies within the part's
    spacing of the touching point, and the trilinear estimate exceeds the true distance by
    at most half a voxel diagonal (√3/2·voxel) wherever it is used, so with
    near = max(`near`, spacing + √3/2·voxel + 0.5 mm) per part, no cluster holding that
    sample is pruned (the rank cuts never drop a cluster whose bound is below near) and the
    part gets the exact test (a body piece wholly inside a hull, touching no hull face, is
    the one case surface samples cannot see). Group results follow SceneClearance:
    distance == cap and NaN points when nothing is nearer, ≤ 0 on contact (−penetration
    depth from FCL; NaN points for the contact-only nozzle). Every owner's answer depends on
    its pose alone: a batch gives what its configurations give one by one.

    Queries move the scene's FCL objects (like SceneClearance) and reuse work arrays: one
    instance per thread. `stats` counts calls, configurations, FCL answers (fallbacks:
    possible contact), nozzle FCL contact tests (collides), parts answered below `refine`
    (refined), parts answered by GJK below near (gjk) and its GJK calls (gjk_calls),
    contact-only parts proven free in the kernel (proven_free) and its GJK calls
    (free_gjk_calls)."""

    def __init__(self, scene, groups: dict[str, tuple[tuple[str, ...], float]], field: BodyField | None = None,
                 spacing: float = SPACING_M, near: float = NEAR_M, refine: float = REFINE_M,
                 cluster: float = CLUSTER_M, factors=FACTORS, slack: float = SLACK_M, top_k: int = TOP_K,
                 top_clusters: int = TOP_CLUSTERS, max_points: int = MAX_POINTS, beam=BEAM,
                 beam_alpha: float = BEAM_ALPHA, polish: bool = True, prove_free: int = PROVE_FREE,
                 far: str = "corners"):
        from seamgen.collision.nearkernels import build_bvh

        self.scene = scene
        self.field = field if field is not None else BodyField.build(scene.body)
        self.near, self.refine, self.slack, self.top_k = float(near), float(refine), float(slack), max(1, int(top_k))
        self.top_clusters, self.beam_alpha = int(top_clusters), float(beam_alpha)
        # clusters kept per coarser level: one count for all, or one per level (coarsest first)
        self.beam = np.broadcast_to(np.asarray(beam, np.int64), (len(factors),)).copy()
        self.polish, self.prove_free = bool(polish), int(prove_free)
        if far not in ("corners", "field"):
            raise ValueError(f"far must be 'corners' or 'field', not {far!r}")
        self.far = far
        self.spacing = float(spacing)
        index = {p.name: k for k, p in enumerate(scene.parts)}
        self.groups = {g: (tuple(parts), float(cap)) for g, (parts, cap) in groups.items()}
        self.names = tuple(self.groups)
        self._cap = np.array([cap for _, cap in self.groups.values()])
        idx = [[index[n] for n in parts if n in index] for parts, _ in self.groups.values()]
        used = sorted({k for g in idx for k in g})
        self._parts = [scene.parts[k] for k in used]  # the parts any group needs, "u" below
        self._group_of = [[used.index(k) for k in g] for g in idx]
        self._ucap = np.array([max(self._cap[g] for g, ks in enumerate(idx) if k in ks) for k in used])
        self._parent = np.array([p.parent for p in self._parts], np.int64)
        self._c1 = np.array([p.c1 for p in self._parts]).reshape(-1, 3)
        self._r1 = np.array([p.r1 for p in self._parts])
        self._contact_only = np.array([p.name == "nozzle" for p in self._parts], bool)
        # per part: sample spacing (coarser for big hulls, at most `max_points` samples) and
        # the exact-answer threshold, > spacing + √3/2 voxel so contact is never missed
        self._spacing = np.array([_part_spacing(p.hull, self.spacing, max_points) for p in self._parts])
        self._near = np.maximum(self.near, self._spacing + np.sqrt(3) / 2 * self.field.voxel + NEAR_MARGIN_M)
        # pruning threshold: the cap (or `near` if larger, so that contact is never pruned);
        # a contact-only part matters only below `near`
        self._thr = np.where(self._contact_only, self._near, np.maximum(self._ucap, self._near))
        # sampled hulls in nested clusters, concatenated over parts
        pts, levels, top, width = [], [[] for _ in range(len(factors) + 1)], [], 1
        for p, sp in zip(self._parts, self._spacing):
            X, lv = _part_samples(p.hull, float(sp), cluster, tuple(factors))
            top.append((sum(len(a[0]) for a in levels[0]), len(lv[0][0])))
            width = max([width, len(X)] + [len(a[0]) for a in lv])
            for li, (rep, rad, c0, cc) in enumerate(lv):
                off = sum(len(a) for a in pts) if li == len(lv) - 1 else sum(len(a[0]) for a in levels[li + 1])
                levels[li].append((rep, rad, c0 + off, cc))
            pts.append(X)
        self._points = np.concatenate(pts) if pts else np.zeros((0, 3))
        self._levels = []
        for lv in levels:  # (rep and radius as (C, 4), first child, child count)
            if not lv:
                lv = [(np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0, int))]
            rep, rad, c0, cc = (np.concatenate(col) for col in zip(*lv))
            self._levels.append((np.column_stack([rep, rad]), c0, cc))
        # the far-field bound matters only where a cluster's radius exceeds band - threshold,
        # and pays for its square root only on the coarse levels (FAR_BOUND_M)
        self._bound = [bool(lv[0][:, 3].max(initial=0.0) > max(self.field.band - self._thr.max() - self.slack, FAR_BOUND_M))
                       for lv in self._levels]
        # per group its parts (indices into _parts, ascending, -1 padded): `sdfkernels.group_min`
        self._members = np.full((len(self.names), max([1] + [len(g) for g in self._group_of])), -1, np.int64)
        for g, us in enumerate(self._group_of):
            self._members[g, :len(us)] = sorted(us)
        self._top = np.array(top, int).reshape(-1, 2)  # per part: first top-level cluster, count
        # the kernel's tables (`sdfkernels.clearances`): per part floats and ints, the levels
        # concatenated, the field's lookup constants, the hulls, the body's AABB tree
        co = self._contact_only
        self._kpart_f = np.column_stack([self._c1, self._r1, self._thr, np.where(co, 0.0, self.slack),
                                         self._near, self._ucap, self._spacing]).reshape(-1, 9)
        self._kpart_i = np.column_stack([co.astype(np.int64), self._top]).reshape(-1, 3).astype(np.int64)
        self._klevels = (np.ascontiguousarray(np.concatenate([lv[0][:, :3] for lv in self._levels])),
                         np.concatenate([lv[0][:, 3] for lv in self._levels]),
                         np.concatenate([lv[1] for lv in self._levels]).astype(np.int64),
                         np.concatenate([lv[2] for lv in self._levels]).astype(np.int64),
                         np.cumsum([0] + [len(lv[1]) for lv in self._levels]).astype(np.int64),
                         np.array(self._bound, np.bool_))
        f = self.field
        self._kff = np.array([*f._umax[:, 0], f.voxel], float)
        self._kfi = np.array([f._cstride[0], f._cstride[1], f.brick, f._shift], np.int64)
        self._width = int(width)
        # the kernel's work arrays, kept between calls (fresh large arrays cost page faults):
        # cluster indices (current, next level), estimates, rank keys, kept flags, balls, ball keys
        self._scratch = (np.empty(width, np.int64), np.empty(width, np.int64), np.empty(width), np.empty(width),
                         np.zeros(width, np.bool_), np.empty((width, 4)), np.empty(width))
        hulls = [np.asarray(p.hull.vertices, float).reshape(-1, 3) for p in self._parts]
        self._hullv = np.ascontiguousarray(np.concatenate(hulls) if hulls else np.zeros((0, 3)))
        self._hull_off = np.cumsum([0] + [len(h) for h in hulls]).astype(np.int64)
        self._nbr = _hull_graph([p.hull for p in self._parts], self._hull_off)
        V = np.ascontiguousarray(scene.body.vertices, dtype=np.float64)
        F = np.ascontiguousarray(scene.body.faces, dtype=np.int64)
        self._lo, self._hi = V.min(axis=0), V.max(axis=0)
        t0 = time.perf_counter()
        box, child, start, count, order = build_bvh(np.ascontiguousarray(V[F[:, 0]]), np.ascontiguousarray(V[F[:, 1]]),
                                                    np.ascontiguousarray(V[F[:, 2]]), BVH_LEAF)
        self._bvh = (box, child, start, count,
                     np.ascontiguousarray(np.concatenate([V[F[order, 0]], V[F[order, 1]], V[F[order, 2]]], axis=1)))
        self.bvh_seconds = time.perf_counter() - t0
        self._tri0 = np.ascontiguousarray(np.concatenate([V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]], axis=1))
        # counters: calls, configurations, FCL answers (fallbacks), FCL contact tests of
        # contact-only parts (collides), parts answered by exact point distances (refined),
        # parts answered by GJK below near (gjk) and GJK calls (hull vs one triangle)
        self.stats = {"queries": 0, "configs": 0, "fallbacks": 0, "collides": 0, "refined": 0, "gjk": 0,
                      "gjk_calls": 0, "proven_free": 0,
                      "free_gjk_calls": 0}

    @property
    def n_points(self) -> int:
        return len(self._points)

    def close(self) -> None:
        """Nothing to release (the interface of SceneClearance)."""

    def _kernel(self, T12, Tw):
        """`sdfkernels.clearances` on owners n*U+u: T12 (N*U, 12) the parts' rotations and
        translations into the field's voxel units, Tw (N*U, 12) the same in the world."""
        from seamgen.collision.sdfkernels import clearances

        f = self.field
        reps, rads, c0s, ccs, off, bound = self._klevels
        return clearances(T12, Tw, len(self._parts), self._kpart_f, self._kpart_i, reps, rads, c0s, ccs, off, bound,
                          self._points, self._kff, self._kfi, f.origin, self._lo, self._hi, f._base, f._vals,
                          f._centre_vox, self.top_clusters, self.beam, self.beam_alpha, self.top_k, self.slack,
                          self.refine, self._hullv, self._hull_off, *self._bvh,
                          self.refine if self.polish else -1.0, self.prove_free, self.far == "corners",
                          f.nearest.ravel(), self._tri0, *self._nbr, self._scratch)

    def point_distances(self, X):
        """Exact distances (M,) of world points X (M, 3) to the body and their closest body
        points (M, 3) (the kernel's AABB tree)."""
        from seamgen.collision.nearkernels import point_distances

        return point_distances(np.ascontiguousarray(np.asarray(X, float).reshape(-1, 3)), *self._bvh)

    # -- the query ------------------------------------------------------------------------
    def query(self, P) -> GroupClearance:
        """GroupClearance of N configurations given their link poses P (N, n+1, 4, 4)
        (`chain.link_poses`): distance (N, G), robot_point and body_point (N, G, 3)."""
        import fcl

        from seamgen.collision.sdfkernels import EXACT, NOZZLE, group_min, transforms

        P = np.ascontiguousarray(P, dtype=float)
        N, U = P.shape[0], len(self._parts)
        d, pr, pb, status, counts = self._kernel(*transforms(P, self._parent, self.field.voxel, self.field.origin))
        sc = self.scene
        for o in np.flatnonzero(status).tolist():
            n, u = divmod(o, U)
            part = self._parts[u]
            T = P[n, part.parent]
            if status[o] == NOZZLE:
                part.place(T)
                if fcl.collide(part.convex, sc._body, sc._creq):
                    d[o] = 0.0
                self.stats["collides"] += 1
            elif status[o] == EXACT:
                self.stats["fallbacks"] += 1
                d[o], a, b = sc._exact(part, T, True)
                if a is not None:
                    pr[o], pb[o] = a, b
        dist, rp, bp = group_min(d, pr, pb, U, self._members, self._cap)
        st = self.stats
        st["queries"] += 1
        st["configs"] += N
        st["refined"] += int(counts[0])
        st["gjk"] += int(counts[1])
        st["gjk_calls"] += int(counts[2])
        st["proven_free"] += int(counts[3])
        st["free_gjk_calls"] += int(counts[4])
        return GroupClearance(dist, rp, bp)
