"""Compiled kernels (numba, nopython) of `seamgen.collision.sdf`: a whole `BatchClearance`
query in one call (`clearances`), per (configuration, part) owner:

* `_lookup`: the trilinear lookup in `BodyField`'s bricks (the numpy formulation's
  arithmetic: float32 interpolation of the float32 corner values, float64 coordinates);
* the cluster walk over the part's hull samples, with rank cuts per level;
* `_corner_nearest`: a sample's distance to the body triangles nearest the corners of its
  voxel (`BodyField.nearest`): a real triangle's distance, nearly always the sample's
  exact distance, for ~8 point-triangle tests;
* the exact distances near the body (`seamgen.collision.nearkernels`: a point to the body
  through an AABB tree, a part's hull to a triangle by GJK): below `near` they replace
  FCL's BVH-vs-BVH distance (~0.8 ms per part near the wheel arch's lip), FCL staying the
  judge only where contact is possible; `_free` proves a contact-only part (the nozzle)
  free with them, in place of a Python call of `fcl.collide` per configuration.

Speed notes (measured: docs/benchmarks.md "Clearance features at batch speed"): helpers
called per owner borrow their arrays (`_BORROW`), the lookup reads every array on every
path and indexes with unsigned ints, transforms and field constants travel as tuples (kept
in registers), the work arrays live in the caller (`BatchClearance`).

`cache=True` writes the machine code next to this file (__pycache__): the first call in a
fresh clone compiles.

Size: over 500 lines: one compiled query (`clearances`) whose walk, rank cuts and per-owner
exact paths share the caller's work arrays and tables through long argument lists; the exact
distances it calls live in `nearkernels`."""

from __future__ import annotations

import numba
import numpy as np

from seamgen.collision.nearkernels import BORROW as _BORROW
from seamgen.collision.nearkernels import SCAN_MAX
from seamgen.collision.nearkernels import box2, climb, gjk, nearest, pt_tri

# status codes of `clearances`, per owner
DONE, NOZZLE, EXACT = 0, 1, 2
HALF_DIAG = 0.8660254037844386  # √3/2: the field is within this many voxels of the true distance

@numba.njit(cache=True, inline="always")
def _lookup(ux, uy, uz, fc, base, vals, cvox, want_low):
    """The field at one point in voxel units, clamped onto the box: (distance, lower bound
    or -inf, clamped x, y, z). fc = (umax x, y, z, voxel, cell strides x, y, brick, log2
    brick), a tuple: its values stay in registers. Branch-free in the arrays (every array
    is read on every path), so that numba's reference-count pruning drops the array
    increfs of the inlined body: a conditional read cost an atomic incref/decref pair per
    lookup (half the walk's time); ux, uy, uz ≥ 0 after the clamp, so the indices are
    unsigned."""
    ux = min(max(ux, 0.0), fc[0])
    uy = min(max(uy, 0.0), fc[1])
    uz = min(max(uz, 0.0), fc[2])
    B = fc[6]
    shift = fc[7]
    S = B + 1
    SS = S * S
    ix, iy, iz = np.int64(ux), np.int64(uy), np.int64(uz)
    fx, fy, fz = np.float32(ux - ix), np.float32(uy - iy), np.float32(uz - iz)
    cx, cy, cz = ix >> shift, iy >> shift, iz >> shift
    lx, ly, lz = ix - (cx << shift), iy - (cy << shift), iz - (cz << shift)
    # unsigned indices: numba skips the negative-index fix-up of each access (~10 % here)
    flat = np.uint64(cx * fc[4] + cy * fc[5] + cz)
    b = np.uint64(base[flat] + lx * SS + ly * S + lz)
    uS, uSS, u1 = np.uint64(S), np.uint64(SS), np.uint64(1)
    v0, v1, v2, v3 = vals[b], vals[b + u1], vals[b + uS], vals[b + uS + u1]
    v4, v5, v6, v7 = vals[b + uSS], vals[b + uSS + u1], vals[b + uSS + uS], vals[b + uSS + uS + u1]
    cv = np.float64(cvox[flat])
    a0 = v0 + (v4 - v0) * fx
    a1 = v1 + (v5 - v1) * fx
    a2 = v2 + (v6 - v2) * fx
    a3 = v3 + (v7 - v3) * fx
    b0 = a0 + (a2 - a0) * fy
    b1 = a1 + (a3 - a1) * fy
    d = np.float64(b0 + (b1 - b0) * fz)
    low = -np.inf
    if want_low:  # scalars only in the branch
        h = 0.5 * B
        ox, oy, oz = fx + (lx - h), fy + (ly - h), fz + (lz - h)
        low = (cv - np.sqrt(ox * ox + oy * oy + oz * oz)) * fc[3]
    return d, low, ux, uy, uz


@numba.njit(cache=True, **_BORROW)
def _gradient(ux, uy, uz, ff, fi, base, vals):
    """The trilinear gradient (per voxel; only its direction is used) at a point in voxel
    units inside the box (as `BodyField.lookup`)."""
    ux = min(max(ux, 0.0), ff[0])
    uy = min(max(uy, 0.0), ff[1])
    uz = min(max(uz, 0.0), ff[2])
    B = fi[2]
    shift = fi[3]
    S = B + 1
    SS = S * S
    ix, iy, iz = np.int64(ux), np.int64(uy), np.int64(uz)
    fy, fz = np.float32(uy - iy), np.float32(uz - iz)
    fx = np.float32(ux - ix)
    cx, cy, cz = ix >> shift, iy >> shift, iz >> shift
    lx, ly, lz = ix - (cx << shift), iy - (cy << shift), iz - (cz << shift)
    b = base[cx * fi[0] + cy * fi[1] + cz] + lx * SS + ly * S + lz
    v0, v1, v2, v3 = vals[b], vals[b + 1], vals[b + S], vals[b + S + 1]
    v4, v5, v6, v7 = vals[b + SS], vals[b + SS + 1], vals[b + SS + S], vals[b + SS + S + 1]
    a0 = v0 + (v4 - v0) * fx
    a1 = v1 + (v5 - v1) * fx
    a2 = v2 + (v6 - v2) * fx
    a3 = v3 + (v7 - v3) * fx
    e0, e1, e2, e3 = v4 - v0, v5 - v1, v6 - v2, v7 - v3
    e0 = e0 + (e2 - e0) * fy
    e1 = e1 + (e3 - e1) * fy
    gx = e0 + (e1 - e0) * fz
    g0, g1 = a2 - a0, a3 - a1
    gy = g0 + (g1 - g0) * fz
    gz = (a1 + (a3 - a1) * fy) - (a0 + (a2 - a0) * fy)
    return np.float64(gx), np.float64(gy), np.float64(gz)


@numba.njit(cache=True, inline="always")
def _apply(T, o, x0, x1, x2):
    return (T[o, 0] * x0 + T[o, 1] * x1 + T[o, 2] * x2 + T[o, 9],
            T[o, 3] * x0 + T[o, 4] * x1 + T[o, 5] * x2 + T[o, 10],
            T[o, 6] * x0 + T[o, 7] * x1 + T[o, 8] * x2 + T[o, 11])


@numba.njit(cache=True, inline="always")
def _row(T, o):
    """Row o of a (M, 12) transform table as a tuple (kept in registers by the walk)."""
    return (T[o, 0], T[o, 1], T[o, 2], T[o, 3], T[o, 4], T[o, 5], T[o, 6], T[o, 7], T[o, 8], T[o, 9], T[o, 10],
            T[o, 11])


@numba.njit(cache=True, inline="always")
def _tx(t, x0, x1, x2):
    return (t[0] * x0 + t[1] * x1 + t[2] * x2 + t[9],
            t[3] * x0 + t[4] * x1 + t[5] * x2 + t[10],
            t[6] * x0 + t[7] * x1 + t[8] * x2 + t[11])


# -- the body's triangles: AABB tree and exact point distance -------------------------------
@numba.njit(cache=True, **_BORROW)
def _corner_nearest(ux, uy, uz, fc, base, fnear, tri0, px, py, pz):
    """(squared distance, closest point x, y, z, triangle) of the world point p to the
    triangles nearest the 8 corners of its voxel (ux, uy, uz: p in voxel units; fnear: `BodyField.nearest`
    flattened, tri0 (T, 9) the triangles in mesh order): an upper bound of p's distance to
    the body, its exact distance when p's nearest triangle is one of the corners' (inf when
    no corner has one)."""
    ux = min(max(ux, 0.0), fc[0])
    uy = min(max(uy, 0.0), fc[1])
    uz = min(max(uz, 0.0), fc[2])
    B = fc[6]
    shift = fc[7]
    S = B + 1
    SS = S * S
    ix, iy, iz = np.int64(ux), np.int64(uy), np.int64(uz)
    cx, cy, cz = ix >> shift, iy >> shift, iz >> shift
    lx, ly, lz = ix - (cx << shift), iy - (cy << shift), iz - (cz << shift)
    b = base[cx * fc[4] + cy * fc[5] + cz] + lx * SS + ly * S + lz
    best = np.inf
    bt = -1
    qx = qy = qz = np.nan
    last = -2
    for c in range(8):
        t = fnear[b + (c >> 2) * SS + ((c >> 1) & 1) * S + (c & 1)]
        if t < 0 or t == last:
            continue
        last = t
        d2, x, y, z = pt_tri(px, py, pz, tri0, t)
        if d2 < best:
            best, qx, qy, qz, bt = d2, x, y, z, t
    return best, qx, qy, qz, bt


@numba.njit(cache=True)
def transforms(P, parent, voxel, origin):
    """Per owner o = n*U + u (configuration n, part u on link parent[u]) of link poses P (N,
    n+1, 4, 4): its rotation (row-major) and translation into the field's voxel units
    (T12) and in the world (Tw), both (N*U, 12)."""
    N, U = P.shape[0], parent.shape[0]
    T12 = np.empty((N * U, 12))
    Tw = np.empty((N * U, 12))
    inv = 1.0 / voxel
    for n in range(N):
        for u in range(U):
            o = n * U + u
            k = parent[u]
            for i in range(3):
                for j in range(3):
                    r = P[n, k, i, j]
                    Tw[o, 3 * i + j] = r
                    T12[o, 3 * i + j] = r * inv
                t = P[n, k, i, 3]
                Tw[o, 9 + i] = t
                T12[o, 9 + i] = (t - origin[i]) * inv
    return T12, Tw


@numba.njit(cache=True)
def group_min(d, pr, pb, U, members, caps):
    """Per configuration and group the nearest of its parts (members (G, K): part indices in
    ascending order, -1 padded; the first on ties): distance (N, G), the cap when none is
    below it, and its points (N, G, 3), NaN then."""
    N = d.shape[0] // U
    G = members.shape[0]
    dist = np.empty((N, G))
    rp = np.full((N, G, 3), np.nan)
    bp = np.full((N, G, 3), np.nan)
    for n in range(N):
        for g in range(G):
            best = np.inf
            bo = -1
            for q in range(members.shape[1]):
                u = members[g, q]
                if u < 0:
                    break
                if d[n * U + u] < best:
                    best, bo = d[n * U + u], n * U + u
            if best < caps[g]:
                dist[n, g] = best
                for a in range(3):
                    rp[n, g, a] = pr[bo, a]
                    bp[n, g, a] = pb[bo, a]
            else:
                dist[n, g] = caps[g]
    return dist, rp, bp



@numba.njit(cache=True, **_BORROW)
def _offer(ce, cx, top_k, e, x, y, z):
    """Insert (e, x, y, z) into the sorted buffer of the top_k smallest estimates (first
    occurrence on ties; the same point twice is skipped)."""
    if not e < ce[top_k - 1]:
        return
    for t in range(top_k):
        if ce[t] == e and cx[t, 0] == x and cx[t, 1] == y and cx[t, 2] == z:
            return
    i = top_k - 1
    while i > 0 and ce[i - 1] > e:
        ce[i] = ce[i - 1]
        cx[i, 0], cx[i, 1], cx[i, 2] = cx[i - 1, 0], cx[i - 1, 1], cx[i - 1, 2]
        i -= 1
    ce[i] = e
    cx[i, 0], cx[i, 1], cx[i, 2] = x, y, z


@numba.njit(cache=True, **_BORROW)
def _rank_cut(key, E, rads, off, cur, n, near, M, srt, keep):
    """Of the clusters k < n kept so far (keep[k]), keep those whose key is at most the M-th
    smallest (ties at the cut all stay) and those whose lower bound E - rad is below near
    (contact is never pruned)."""
    nb = 0
    for k in range(n):
        if not keep[k]:
            continue
        e = key[k]
        if nb == M:
            if e >= srt[M - 1]:
                continue
            i = M - 1
        else:
            i = nb
            nb += 1
        while i > 0 and srt[i - 1] > e:
            srt[i] = srt[i - 1]
            i -= 1
        srt[i] = e
    cut = srt[M - 1]
    for k in range(n):
        if keep[k] and key[k] > cut and not E[k] - rads[np.uint64(off + cur[k])] < near:
            keep[k] = False


@numba.njit(cache=True, inline="always")
def _to_part(tri, tk, Tw, o, Tl):
    """Triangle tk of tri in the frame of owner o's part: R^T (x - t) (Tl (3, 3))."""
    for vtx in range(3):
        px = tri[tk, 3 * vtx] - Tw[o, 9]
        py = tri[tk, 3 * vtx + 1] - Tw[o, 10]
        pz = tri[tk, 3 * vtx + 2] - Tw[o, 11]
        Tl[vtx, 0] = Tw[o, 0] * px + Tw[o, 3] * py + Tw[o, 6] * pz
        Tl[vtx, 1] = Tw[o, 1] * px + Tw[o, 4] * py + Tw[o, 7] * pz
        Tl[vtx, 2] = Tw[o, 2] * px + Tw[o, 5] * py + Tw[o, 8] * pz


@numba.njit(cache=True, **_BORROW)
def _plane_gap(Tl, KV, k0, k1, nbr_off, nbr, hint):
    """How far the hull KV lies wholly on one side of the plane of triangle Tl (both in the
    part's frame): a lower bound of their distance (<= 0: the plane cuts the hull; -inf for
    a degenerate triangle). Supports by `climb` from vertex hint[0]."""
    e1x, e1y, e1z = Tl[1, 0] - Tl[0, 0], Tl[1, 1] - Tl[0, 1], Tl[1, 2] - Tl[0, 2]
    e2x, e2y, e2z = Tl[2, 0] - Tl[0, 0], Tl[2, 1] - Tl[0, 1], Tl[2, 2] - Tl[0, 2]
    nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
    if not nn > 0.0:
        return -np.inf
    nx, ny, nz = nx / nn, ny / nn, nz / nn
    pl = nx * Tl[0, 0] + ny * Tl[0, 1] + nz * Tl[0, 2]
    if k1 - k0 <= SCAN_MAX:  # one pass for both ends
        smin, smax = np.inf, -np.inf
        for q in range(k0, k1):
            sq = nx * KV[q, 0] + ny * KV[q, 1] + nz * KV[q, 2]
            smin, smax = min(smin, sq), max(smax, sq)
        return max(smin - pl, pl - smax)
    _, smax = climb(KV, k0, k1, nbr_off, nbr, hint[0], nx, ny, nz)
    _, smin = climb(KV, k0, k1, nbr_off, nbr, hint[0], -nx, -ny, -nz)
    return max(-smin - pl, pl - smax)


@numba.njit(cache=True, **_BORROW)
def _axis(pa, pb, d, Tw, o, KV, k0, k1, nrm, dl, nbr_off, nbr):
    """The unit direction nrm (world) from the body point pb to the part point pa (d apart),
    the same direction in the part's frame (dl), and the hull's smallest extent along it
    (world): a triangle whose largest extent along nrm is at least d below it is no nearer
    than d."""
    for a in range(3):
        nrm[a] = (pa[a] - pb[a]) / d
    for a in range(3):
        dl[a] = Tw[o, a] * nrm[0] + Tw[o, 3 + a] * nrm[1] + Tw[o, 6 + a] * nrm[2]
    _, s = climb(KV, k0, k1, nbr_off, nbr, k0, -dl[0], -dl[1], -dl[2])
    return -s + nrm[0] * Tw[o, 9] + nrm[1] * Tw[o, 10] + nrm[2] * Tw[o, 11]


@numba.njit(cache=True, **_BORROW)
def _collect(tr, Tw, o, u, part_i, reps, rads, c0s, cc_s, lvl_off, bound, fc, base, vals, cvox, lim, cur, nxt, balls):
    """The finest clusters of owner o's part u whose lower bound (estimate - radius) is below
    lim, without rank cuts: balls (centre world x, y, z, radius) that hold every sample
    estimated below lim. Returns their count (-1 when they do not fit in `balls`) and the
    voxel coordinates of the representative with the smallest estimate among them."""
    L = lvl_off.shape[0] - 1
    nb = 0
    best = np.inf
    bvx = bvy = bvz = 0.0
    n = part_i[u, 2]
    for k in range(n):
        cur[k] = part_i[u, 1] + k
    for li in range(L):
        off = lvl_off[li]
        m = 0
        for k in range(n):
            j = off + cur[k]
            x0, x1, x2 = _tx(tr, reps[j, 0], reps[j, 1], reps[j, 2])
            d, low, vx, vy, vz = _lookup(x0, x1, x2, fc, base, vals, cvox, bound[li])
            if bound[li]:
                d = max(d, low)
            if d - rads[j] < lim:
                if li == L - 1:
                    if nb == balls.shape[0]:
                        return -1, bvx, bvy, bvz
                    wx, wy, wz = _apply(Tw, o, reps[j, 0], reps[j, 1], reps[j, 2])
                    balls[nb, 0], balls[nb, 1], balls[nb, 2], balls[nb, 3] = wx, wy, wz, rads[j]
                    if nb == 0 or d < best:
                        best, bvx, bvy, bvz = d, vx, vy, vz
                    nb += 1
                else:
                    for ch in range(c0s[j], c0s[j] + cc_s[j]):
                        nxt[m] = ch
                        m += 1
        cur, nxt = nxt, cur
        n = m
        if n == 0:
            break
    return nb, bvx, bvy, bvz


@numba.njit(cache=True, **_BORROW)
def _free(balls, nb, reach, Tw, o, KV, k0, k1, c1, nrm, box, child, start, count, tri, stack, Tl, out, dl, gW, gA, gB,
          glam, gv, gidx, gtl, gbl, budget, nbr_off, nbr, hint):
    """True when no body triangle within reach + radius of a ball touches the hull KV[k0:k1]
    of owner o's part; False when one may touch (possible contact). First along the unit
    direction nrm (world; the field's gradient near the body): a tree box or triangle whose
    largest extent along it stays below the hull's smallest is separated from the hull (a
    flat sheet under a nozzle goes in a few boxes); GJK separates each other one (c1: a
    point inside the hull, part frame, for GJK's first direction), at most `budget` of them
    (then False: FCL is cheaper). Returns (free, GJK calls)."""
    calls = 0
    for a in range(3):
        dl[a] = Tw[o, a] * nrm[0] + Tw[o, 3 + a] * nrm[1] + Tw[o, 6 + a] * nrm[2]
    hint[0] = k0
    _, sK = climb(KV, k0, k1, nbr_off, nbr, k0, -dl[0], -dl[1], -dl[2])
    sK = -sK + nrm[0] * Tw[o, 9] + nrm[1] * Tw[o, 10] + nrm[2] * Tw[o, 11]
    blo0 = blo1 = blo2 = np.inf
    bhi0 = bhi1 = bhi2 = -np.inf
    rmax = 0.0
    for q in range(nb):
        blo0, blo1, blo2 = min(blo0, balls[q, 0]), min(blo1, balls[q, 1]), min(blo2, balls[q, 2])
        bhi0, bhi1, bhi2 = max(bhi0, balls[q, 0]), max(bhi1, balls[q, 1]), max(bhi2, balls[q, 2])
        rmax = max(rmax, balls[q, 3])
    g = reach + rmax
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        nd = stack[sp]
        if (box[nd, 0] > bhi0 + g or box[nd, 3] < blo0 - g or box[nd, 1] > bhi1 + g or box[nd, 4] < blo1 - g
                or box[nd, 2] > bhi2 + g or box[nd, 5] < blo2 - g):
            continue
        mb = 0.0
        for a in range(3):
            mb += max(nrm[a] * box[nd, a], nrm[a] * box[nd, 3 + a])
        if mb < sK - 1e-9:
            continue
        near_ball = False  # the box within reach + radius of a ball
        for q in range(nb):
            r = reach + balls[q, 3]
            if box2(balls[q, 0], balls[q, 1], balls[q, 2], box, nd) < r * r:
                near_ball = True
                break
        if not near_ball:
            continue
        ch = child[nd]
        if ch >= 0:
            stack[sp] = ch
            stack[sp + 1] = ch + 1
            sp += 2
            continue
        for tk in range(start[nd], start[nd] + count[nd]):
            mt = -np.inf
            for vtx in range(3):
                mt = max(mt, nrm[0] * tri[tk, 3 * vtx] + nrm[1] * tri[tk, 3 * vtx + 1] + nrm[2] * tri[tk, 3 * vtx + 2])
            if mt < sK - 1e-9:
                continue
            # the hull wholly on one side of the triangle's plane
            _to_part(tri, tk, Tw, o, Tl)
            if _plane_gap(Tl, KV, k0, k1, nbr_off, nbr, hint) > 1e-9:
                continue
            near_ball = False
            for q in range(nb):
                r = reach + balls[q, 3]
                d2, qx, qy, qz = pt_tri(balls[q, 0], balls[q, 1], balls[q, 2], tri, tk)
                if d2 < r * r:
                    near_ball = True
                    break
            if not near_ball:
                continue
            if calls == budget:
                return False, calls
            calls += 1
            for a in range(3):
                dl[a] = c1[a] - (Tl[0, a] + Tl[1, a] + Tl[2, a]) / 3.0
            r = gjk(KV, k0, k1, Tl, 1e-9, out, dl, gW, gA, gB, glam, gv, gidx, gtl, gbl, nbr_off, nbr, hint)
            if r == 1 or (r == 0 and out[0] <= 1e-9):
                return False, calls
    return True, calls


@numba.njit(cache=True, **_BORROW)
def _hull_distance(px, py, pz, tr, Tw, o, u, part_i, reps, rads, c0s, cc_s, lvl_off, bound, fc, base, vals, cvox,
                   margin, spacing, box, child, start, count, tri, stack, KV, k0, k1, nbr_off, nbr, cur, nxt, balls,
                   bkey, bpa, bpb, blo, bhi, nrm, dl, Tl, out, gW, gA, gB, glam, gv, gidx, gtl, gbl, hint, counts):
    """The exact distance of owner o's part (hull KV[k0:k1]) to the body when it is
    estimated below near, p its best sample: (possible contact, distance), the witness
    points in bpa (hull) and bpb (body). An upper bound first: p's exact distance ub; every
    triangle nearer than ub to the hull lies within ub + spacing of a sample, whose estimate
    is then below ub + margin (spacing + √3/2 voxel + slack): the finest clusters below
    that (`_collect`) are balls, and each triangle within reach + radius of a ball goes
    against the hull (GJK), pruned by the best distance so far, first along the best
    pair's direction n (a triangle or tree box whose extent along n stops at least `best`
    short of the hull's is no nearer). Its own function: the compiled query's size (its
    compile time) stays down."""
    d2, qx, qy, qz, _ = nearest(px, py, pz, box, child, start, count, tri, stack)
    ub = np.sqrt(d2)
    nb, _, _, _ = _collect(tr, Tw, o, u, part_i, reps, rads, c0s, cc_s, lvl_off, bound, fc, base, vals, cvox,
                           ub + margin, cur, nxt, balls)
    # the triangles within reach + radius of a ball, against the hull (GJK), pruned by
    # the best distance so far, first along the best pair's direction n: a triangle (or
    # tree box) whose extent along n stops at least `best` short of the hull's is no nearer
    best = ub
    bpa[0], bpa[1], bpa[2] = px, py, pz
    bpb[0], bpb[1], bpb[2] = qx, qy, qz
    contact = nb <= 0 or not ub > 1e-9
    for a in range(3):
        blo[a] = np.inf
        bhi[a] = -np.inf
    rmax = 0.0
    for q in range(nb):
        for a in range(3):
            blo[a] = min(blo[a], balls[q, a])
            bhi[a] = max(bhi[a], balls[q, a])
        rmax = max(rmax, balls[q, 3])
    sK = _axis(bpa, bpb, best, Tw, o, KV, k0, k1, nrm, dl, nbr_off, nbr)
    hint[0] = k0
    # the balls sorted along their longest extent (shell sort: no numpy sort to compile)
    ax = 0
    for a in (1, 2):
        if bhi[a] - blo[a] > bhi[ax] - blo[ax]:
            ax = a
    for q in range(nb):
        bkey[q] = balls[q, ax]
    gap = nb // 2
    while gap > 0:
        for i in range(gap, nb):
            kq, b0, b1, b2, b3 = bkey[i], balls[i, 0], balls[i, 1], balls[i, 2], balls[i, 3]
            j = i
            while j >= gap and bkey[j - gap] > kq:
                bkey[j] = bkey[j - gap]
                balls[j, 0], balls[j, 1], balls[j, 2], balls[j, 3] = (balls[j - gap, 0], balls[j - gap, 1],
                                                                      balls[j - gap, 2], balls[j - gap, 3])
                j -= gap
            bkey[j] = kq
            balls[j, 0], balls[j, 1], balls[j, 2], balls[j, 3] = b0, b1, b2, b3
        gap //= 2
    sp = 1
    stack[0] = 0
    while sp > 0 and not contact:
        sp -= 1
        nd = stack[sp]
        g = best + spacing + rmax
        ok = True
        for a in range(3):
            if box[nd, a] > bhi[a] + g or box[nd, 3 + a] < blo[a] - g:
                ok = False
        if not ok:
            continue
        mb = 0.0
        for a in range(3):
            mb += max(nrm[a] * box[nd, a], nrm[a] * box[nd, 3 + a])
        if sK - mb >= best:
            continue
        ch = child[nd]
        if ch >= 0:
            stack[sp] = ch
            stack[sp + 1] = ch + 1
            sp += 2
            continue
        for tk in range(start[nd], start[nd] + count[nd]):
            mt = -np.inf
            for vtx in range(3):
                mt = max(mt, nrm[0] * tri[tk, 3 * vtx] + nrm[1] * tri[tk, 3 * vtx + 1] + nrm[2] * tri[tk, 3 * vtx + 2])
            if sK - mt >= best - 1e-12:
                continue
            # the triangle's box against the balls
            tlx = min(min(tri[tk, 0], tri[tk, 3]), tri[tk, 6])
            tly = min(min(tri[tk, 1], tri[tk, 4]), tri[tk, 7])
            tlz = min(min(tri[tk, 2], tri[tk, 5]), tri[tk, 8])
            thx = max(max(tri[tk, 0], tri[tk, 3]), tri[tk, 6])
            thy = max(max(tri[tk, 1], tri[tk, 4]), tri[tk, 7])
            thz = max(max(tri[tk, 2], tri[tk, 5]), tri[tk, 8])
            near_ball = False
            # the balls are sorted along axis ax: only those within reach along it
            lo_ax = (tlx if ax == 0 else tly if ax == 1 else tlz) - (best + spacing + rmax)
            hi_ax = (thx if ax == 0 else thy if ax == 1 else thz) + (best + spacing + rmax)
            q, qh = 0, nb  # the first ball at lo_ax or beyond (binary search)
            while q < qh:
                mid = (q + qh) // 2
                if bkey[mid] < lo_ax:
                    q = mid + 1
                else:
                    qh = mid
            while q < nb and bkey[q] <= hi_ax:
                ex = max(max(tlx - balls[q, 0], balls[q, 0] - thx), 0.0)
                ey = max(max(tly - balls[q, 1], balls[q, 1] - thy), 0.0)
                ez = max(max(tlz - balls[q, 2], balls[q, 2] - thz), 0.0)
                r = best + spacing + balls[q, 3]
                if ex * ex + ey * ey + ez * ez < r * r:  # the box first, then the triangle
                    d2t, _, _, _ = pt_tri(balls[q, 0], balls[q, 1], balls[q, 2], tri, tk)
                    if d2t < r * r:
                        near_ball = True
                        break
                q += 1
            if not near_ball:
                continue
            _to_part(tri, tk, Tw, o, Tl)
            counts[2] += 1
            r = gjk(KV, k0, k1, Tl, best, out, dl, gW, gA, gB, glam, gv, gidx, gtl, gbl, nbr_off, nbr, hint)
            if r == 1 or (r == 0 and out[0] <= 1e-9):
                contact = True
                break
            if r == 0 and out[0] < best:
                best = out[0]
                for a in range(3):
                    bpa[a] = Tw[o, 3 * a] * out[1] + Tw[o, 3 * a + 1] * out[2] + Tw[o, 3 * a + 2] * out[3] + Tw[o, 9 + a]
                    bpb[a] = Tw[o, 3 * a] * out[4] + Tw[o, 3 * a + 1] * out[5] + Tw[o, 3 * a + 2] * out[6] + Tw[o, 9 + a]
                sK = _axis(bpa, bpb, best, Tw, o, KV, k0, k1, nrm, dl, nbr_off, nbr)
    return contact, best


@numba.njit(cache=True)
def clearances(T12, Tw, U, part_f, part_i, reps, rads, c0s, cc_s, lvl_off, bound, points, ff, fi, origin, lo, hi,
               base, vals, cvox, top_clusters, beam, beam_alpha, top_k, slack, refine, hullv, hull_off,
               box, child, start, count, tri, polish, prove, corners, fnear, tri0, nbr_off, nbr, scratch):
    """The clearance of every owner o = n*U + u (configuration n, part u) of a batch.

    T12 (N*U, 12): the part's rotation (row-major) and translation into the field's voxel
    units; Tw the same in the world (m) (`transforms`). part_f (U, 9): bounding sphere c1
    x y z, r1, pruning threshold, slack, near, cap, sample spacing; part_i (U, 3):
    contact-only, first top-level cluster, count. Level li's clusters are rows
    lvl_off[li]:lvl_off[li+1] of reps (C, 3) / rads / c0s / cc_s (children: the next
    level's clusters, points for the finest); bound[li]: the level adds the far-field bound.
    ff, fi, base, vals, cvox: the field's lookup tables; fnear: `BodyField.nearest`
    flattened. hullv[hull_off[u]:hull_off[u+1]]: part u's hull vertices (its frame), nbr_off
    / nbr their edge graph. box, child, start, count, tri: `build_bvh` of the body (tri in
    tree order), tri0 the triangles in mesh order. scratch: work arrays (`BatchClearance`).

    The walk (per owner): the bounding sphere, then the clusters level by level, keeping a
    cluster while its lower bound (estimate at its representative sample − radius) is below
    min(threshold, best so far) + slack, and of those at most beam[li] per coarse level (the
    smallest estimate − beam_alpha·radius) and `top_clusters` finest (smallest estimate),
    always every cluster whose lower bound is below near; the estimate is the smallest
    field value over the evaluated samples (representatives and points). Then:

    * contact-only parts (bound below near): free when no sample is estimated within
      spacing + √3/2 voxel (+ slack) of the body, or when each body triangle near those
      samples is separated from the hull (an axis, the triangle's plane or GJK; at most
      `prove` GJK calls); else status NOZZLE (FCL decides). prove = 0: FCL always;
    * estimate ≥ cap (or nothing evaluated): distance inf (nothing below the cap);
    * estimate < near: the exact distance of the hull to the body triangles near it (GJK
      on each triangle within reach of the samples estimated below the best sample's
      distance + spacing + √3/2 voxel); status EXACT on possible contact (FCL decides, with
      the penetration depth);
    * estimate < refine: of the `top_k` samples with the smallest estimates (within 2·slack
      of the best) the one nearest the triangles nearest its voxel's corners (the tree when
      no corner has one), and below `polish` the hull against that triangle (GJK);
    * else: the best sample's distance to the triangles nearest its voxel's corners
      (`corners`), or the estimate and the body point sample − d·∇d/|∇d|.

    Returns distance (N*U,), robot point, body point (N*U, 3), status (N*U,) and counts
    (refined parts, parts answered by GJK below near, those GJK calls, contact-only parts
    proven free, those GJK calls)."""
    NU = T12.shape[0]
    L = lvl_off.shape[0] - 1
    dist = np.full(NU, np.inf)
    pr = np.full((NU, 3), np.nan)
    pb = np.full((NU, 3), np.nan)
    status = np.zeros(NU, np.int8)
    counts = np.zeros(5, np.int64)
    cur, nxt, E, key, keep, balls, bkey = scratch
    mb = top_clusters
    for li in range(beam.shape[0]):
        mb = max(mb, beam[li])
    srt = np.empty(max(mb, 1) + 1)
    ce = np.empty(top_k)
    cx = np.empty((top_k, 3))
    stack = np.empty(128, np.int64)
    Tl = np.empty((3, 3))
    out = np.empty(7)
    bpa = np.empty(3)
    bpb = np.empty(3)
    blo = np.empty(3)
    bhi = np.empty(3)
    nrm = np.empty(3)
    dl = np.empty(3)
    gW = np.empty((4, 3))
    gA = np.empty((4, 3))
    gB = np.empty((4, 3))
    glam = np.empty(4)
    gv = np.empty(3)
    gidx = np.empty(4, np.int64)
    gtl = np.empty(4)
    gbl = np.empty(3)
    hint = np.zeros(1, np.int64)
    hv = HALF_DIAG * ff[3]
    fc = (ff[0], ff[1], ff[2], ff[3], fi[0], fi[1], fi[2], fi[3])
    for oo in range(NU):
        # part by part: the same part of neighbouring configurations reads the same bricks
        u, n0 = oo // (NU // U), oo % (NU // U)
        o = n0 * U + u
        tr = _row(T12, o)
        cx0, cy0, cz0 = _tx(tr, part_f[u, 0], part_f[u, 1], part_f[u, 2])
        d1, low, vx, vy, vz = _lookup(cx0, cy0, cz0, fc, base, vals, cvox, True)
        # the sphere centre in the world from the unclamped voxel coordinates
        c = (cx0 * ff[3] + origin[0], cy0 * ff[3] + origin[1], cz0 * ff[3] + origin[2])
        bx = max(max(lo[0] - c[0], c[0] - hi[0]), 0.0)
        by = max(max(lo[1] - c[1], c[1] - hi[1]), 0.0)
        bz = max(max(lo[2] - c[2], c[2] - hi[2]), 0.0)
        lb0 = max(max(d1, low), np.sqrt(bx * bx + by * by + bz * bz)) - part_f[u, 3]
        thr, sl, near, cap, spacing = part_f[u, 4], part_f[u, 5], part_f[u, 6], part_f[u, 7], part_f[u, 8]
        if part_i[u, 0]:
            # contact only: free when no sample is within spacing of the body (every hull
            # surface point is within spacing of a sample) or when GJK separates the hull
            # from each triangle near the samples that might be; else FCL decides
            if lb0 < near:
                if prove <= 0:
                    status[o] = NOZZLE
                    continue
                nb, gx, gy, gz = _collect(tr, Tw, o, u, part_i, reps, rads, c0s, cc_s, lvl_off, bound, fc, base, vals,
                                          cvox, spacing + hv + slack, cur, nxt, balls)
                free = nb == 0
                if nb > 0:
                    gx, gy, gz = _gradient(gx, gy, gz, ff, fi, base, vals)
                    g = np.sqrt(gx * gx + gy * gy + gz * gz)
                    if g > 0.0:
                        nrm[0], nrm[1], nrm[2] = gx / g, gy / g, gz / g
                        free, calls = _free(balls, nb, spacing, Tw, o, hullv, hull_off[u], hull_off[u + 1],
                                            part_f[u, :3], nrm, box, child, start, count, tri, stack, Tl, out, dl, gW,
                                            gA, gB, glam, gv, gidx, gtl, gbl, prove, nbr_off, nbr, hint)
                        counts[4] += calls
                if not free:
                    status[o] = NOZZLE
                else:
                    counts[3] += 1
            continue
        if not lb0 < thr + sl:
            continue
        best = np.inf
        bj = -1  # the representative with the best estimate (a sample too), its estimate
        bje = np.inf
        npt = 0  # finest points evaluated (E[:npt], indices cur[:npt])
        n = part_i[u, 2]
        for k in range(n):
            cur[k] = part_i[u, 1] + k
        for li in range(L):
            if n == 0:
                break
            off = lvl_off[li]
            for k in range(n):
                j = off + cur[k]
                uj = np.uint64(j)  # unsigned: no negative-index fix-up (~10 %)
                x0, x1, x2 = _tx(tr, reps[uj, 0], reps[uj, 1], reps[uj, 2])
                d, low, vx, vy, vz = _lookup(x0, x1, x2, fc, base, vals, cvox, bound[li])
                if bound[li]:
                    d = max(d, low)
                E[k] = d
                if d < best:
                    best = d
                    bj, bje = j, d
            if best < near:
                break
            lim = min(thr, best) + slack
            finest = li == L - 1
            M = top_clusters if finest else beam[li]
            npass = 0
            for k in range(n):
                rk = rads[np.uint64(off + cur[k])]
                keep[k] = E[k] - rk < lim
                if keep[k]:
                    npass += 1
                    key[k] = E[k] if finest else E[k] - beam_alpha * rk
            if M > 0 and npass > M:
                _rank_cut(key, E, rads, off, cur, n, near, M, srt, keep)
            m = 0
            for k in range(n):
                if keep[k]:
                    j = off + cur[k]
                    for ch in range(c0s[j], c0s[j] + cc_s[j]):
                        nxt[m] = ch
                        m += 1
            cur, nxt = nxt, cur
            n = m
            if finest:
                # the finest points
                for k in range(n):
                    p = np.uint64(cur[k])
                    x0, x1, x2 = _tx(tr, points[p, 0], points[p, 1], points[p, 2])
                    d, low, vx, vy, vz = _lookup(x0, x1, x2, fc, base, vals, cvox, False)
                    E[k] = d
                    if d < best:
                        best = d
                npt = n
        if not best < cap:
            continue
        # the top_k samples with the smallest estimates (the best representative first: it
        # is one of the points too when its finest cluster was evaluated)
        for t in range(top_k):
            ce[t] = np.inf
        if bj >= 0:
            wx, wy, wz = _apply(Tw, o, reps[bj, 0], reps[bj, 1], reps[bj, 2])
            _offer(ce, cx, top_k, bje, wx, wy, wz)
        for k in range(npt):
            if E[k] < ce[top_k - 1]:
                p = cur[k]
                wx, wy, wz = _apply(Tw, o, points[p, 0], points[p, 1], points[p, 2])
                _offer(ce, cx, top_k, E[k], wx, wy, wz)
        if not best < cap:
            continue
        if best >= near:
            if best < refine:
                # the candidates' distances to the triangles nearest their voxel's corners
                # (exact unless a sample's nearest triangle is none of them; the tree when no
                # corner has one), then the hull against the best one's triangle (GJK: never
                # farther than the sample)
                bd = np.inf
                btk = -1
                bvh = False
                for t in range(top_k):
                    if not ce[t] <= best + 2 * slack:
                        break
                    d2, qx, qy, qz, tk = _corner_nearest((cx[t, 0] - origin[0]) / ff[3], (cx[t, 1] - origin[1]) / ff[3],
                                                         (cx[t, 2] - origin[2]) / ff[3], fc, base, fnear, tri0,
                                                         cx[t, 0], cx[t, 1], cx[t, 2])
                    in_tree = not d2 < np.inf
                    if in_tree:
                        d2, qx, qy, qz, tk = nearest(cx[t, 0], cx[t, 1], cx[t, 2], box, child, start, count, tri, stack)
                    dd = np.sqrt(d2)
                    if dd < bd:
                        bd, btk, bvh = dd, tk, in_tree
                        dist[o] = dd
                        pr[o, 0], pr[o, 1], pr[o, 2] = cx[t, 0], cx[t, 1], cx[t, 2]
                        pb[o, 0], pb[o, 1], pb[o, 2] = qx, qy, qz
                if best < polish and btk >= 0 and bd > 0.0:
                    for a in range(3):
                        bpa[a], bpb[a] = pr[o, a], pb[o, a]
                    _axis(bpa, bpb, bd, Tw, o, hullv, hull_off[u], hull_off[u + 1], nrm, dl, nbr_off, nbr)
                    _to_part(tri if bvh else tri0, btk, Tw, o, Tl)
                    hint[0] = hull_off[u]
                    r = gjk(hullv, hull_off[u], hull_off[u + 1], Tl, bd, out, dl, gW, gA, gB, glam, gv, gidx, gtl, gbl,
                             nbr_off, nbr, hint)
                    if r == 0 and out[0] < bd:
                        dist[o] = out[0]
                        for a in range(3):
                            pr[o, a] = Tw[o, 3 * a] * out[1] + Tw[o, 3 * a + 1] * out[2] + Tw[o, 3 * a + 2] * out[3] + Tw[o, 9 + a]
                            pb[o, a] = Tw[o, 3 * a] * out[4] + Tw[o, 3 * a + 1] * out[5] + Tw[o, 3 * a + 2] * out[6] + Tw[o, 9 + a]
                counts[0] += 1
            else:
                ux, uy, uz = (cx[0, 0] - origin[0]) / ff[3], (cx[0, 1] - origin[1]) / ff[3], (cx[0, 2] - origin[2]) / ff[3]
                d2 = np.inf
                if corners:
                    d2, qx, qy, qz, _ = _corner_nearest(ux, uy, uz, fc, base, fnear, tri0, cx[0, 0], cx[0, 1], cx[0, 2])
                pr[o, 0], pr[o, 1], pr[o, 2] = cx[0, 0], cx[0, 1], cx[0, 2]
                if d2 < np.inf:
                    dist[o] = np.sqrt(d2)
                    pb[o, 0], pb[o, 1], pb[o, 2] = qx, qy, qz
                else:
                    gx, gy, gz = _gradient(ux, uy, uz, ff, fi, base, vals)
                    g = max(np.sqrt(gx * gx + gy * gy + gz * gz), 1e-12)
                    dist[o] = best
                    pb[o, 0], pb[o, 1], pb[o, 2] = cx[0, 0] - best * gx / g, cx[0, 1] - best * gy / g, cx[0, 2] - best * gz / g
            continue
        # below near: the hull against the triangles near it (`_hull_distance`)
        k0, k1 = hull_off[u], hull_off[u + 1]
        contact, best = _hull_distance(cx[0, 0], cx[0, 1], cx[0, 2], tr, Tw, o, u, part_i, reps, rads, c0s, cc_s,
                                       lvl_off, bound, fc, base, vals, cvox, spacing + hv + slack, spacing, box, child,
                                       start, count, tri, stack, hullv, k0, k1, nbr_off, nbr, cur, nxt, balls, bkey,
                                       bpa, bpb, blo, bhi, nrm, dl, Tl, out, gW, gA, gB, glam, gv, gidx, gtl, gbl, hint,
                                       counts)
        if contact:
            status[o] = EXACT
            continue
        dist[o] = best
        pr[o, 0], pr[o, 1], pr[o, 2] = bpa[0], bpa[1], bpa[2]
        pb[o, 0], pb[o, 1], pb[o, 2] = bpb[0], bpb[1], bpb[2]
        counts[1] += 1
    return dist, pr, pb, status, counts
