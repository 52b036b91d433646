"""Compiled exact distances near the body (numba, nopython), for `seamgen.collision.sdf`'s
batch query (`sdfkernels.clearances`) and its exact point path (`BodyField`):

* `build_bvh` / `nearest` / `point_distances`: an AABB tree over the body's triangles and
  the exact distance of a point to the body (closest point on the nearest triangle,
  Ericson's region test): libigl's distances, ~2x faster per point here and without a
  Python call per batch;
* `gjk`: the distance between a part's convex hull and one body triangle (GJK with
  Johnson's sub-simplex solve, supports by climbing the hull's edge graph), exact like
  FCL's.

`cache=True` writes the machine code next to this file (__pycache__): the first call in a
fresh clone compiles."""

from __future__ import annotations

import numba
import numpy as np
from numba.core import cpu

# helpers that take arrays but allocate none are compiled without numba's reference counting
# (`_nrt=False`, a numba target option): a jitted callee otherwise increfs and decrefs each
# array argument (an atomic operation each) on every call; measured ~10 % of a batch query.
# The caller holds the references for the call's duration.
BORROW = {"_nrt": False} if hasattr(cpu.CPUTargetOptions, "_nrt") else {}

SCAN_MAX = 64  # hulls of at most this many vertices are scanned for a support, bigger ones climbed


@numba.njit(cache=True)
def build_bvh(A, B, C, leaf):
    """An AABB tree over the triangles (A, B, C (T, 3) corners): per node its box (M, 6:
    lo x y z, hi x y z), its first child (the second is the next node; -1: a leaf), and for
    leaves the range start, count in `order` (T,), the triangles sorted by node. Split at
    the median centroid along the longest centroid extent."""
    T = A.shape[0]
    cen = (A + B + C) / 3.0
    tlo = np.minimum(np.minimum(A, B), C)
    thi = np.maximum(np.maximum(A, B), C)
    order = np.arange(T)
    M = max(2 * T, 1)
    box = np.empty((M, 6))
    child = np.full(M, -1, np.int64)
    start = np.zeros(M, np.int64)
    count = np.zeros(M, np.int64)
    stack = np.empty(128, np.int64)
    nodes = 1
    count[0] = T
    stack[0] = 0
    sp = 1
    clo = np.empty(3)
    chi = np.empty(3)
    while sp > 0:
        sp -= 1
        nd = stack[sp]
        s, c = start[nd], count[nd]
        for a in range(3):
            box[nd, a] = np.inf
            box[nd, 3 + a] = -np.inf
            clo[a] = np.inf
            chi[a] = -np.inf
        for k in range(s, s + c):
            t = order[k]
            for a in range(3):
                box[nd, a] = min(box[nd, a], tlo[t, a])
                box[nd, 3 + a] = max(box[nd, 3 + a], thi[t, a])
                clo[a] = min(clo[a], cen[t, a])
                chi[a] = max(chi[a], cen[t, a])
        if c <= leaf:
            continue
        ax = np.argmax(chi - clo)
        seg = order[s:s + c].copy()
        o = np.argsort(cen[seg, ax], kind="mergesort")
        order[s:s + c] = seg[o]
        h = c // 2
        l = nodes
        nodes += 2
        child[nd] = l
        start[l], count[l] = s, h
        start[l + 1], count[l + 1] = s + h, c - h
        stack[sp] = l
        stack[sp + 1] = l + 1
        sp += 2
    return box[:nodes].copy(), child[:nodes].copy(), start[:nodes].copy(), count[:nodes].copy(), order


@numba.njit(cache=True, inline="always")
def pt_tri(px, py, pz, tri, k):
    """Squared distance and closest point of p on triangle k of tri (T, 9: corners a, b, c)
    (Ericson, Real-Time Collision Detection 5.1.5)."""
    ax, ay, az = tri[k, 0], tri[k, 1], tri[k, 2]
    abx, aby, abz = tri[k, 3] - ax, tri[k, 4] - ay, tri[k, 5] - az
    acx, acy, acz = tri[k, 6] - ax, tri[k, 7] - ay, tri[k, 8] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = apx - abx, apy - aby, apz - abz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        vc = d1 * d4 - d3 * d2
        if d3 >= 0.0 and d4 <= d3:
            qx, qy, qz = ax + abx, ay + aby, az + abz
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            v = d1 / (d1 - d3)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        else:
            cpx, cpy, cpz = apx - acx, apy - acy, apz - acz
            d5 = abx * cpx + aby * cpy + abz * cpz
            d6 = acx * cpx + acy * cpy + acz * cpz
            vb = d5 * d2 - d1 * d6
            va = d3 * d6 - d5 * d4
            if d6 >= 0.0 and d5 <= d6:
                qx, qy, qz = ax + acx, ay + acy, az + acz
            elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
                w = d2 / (d2 - d6)
                qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
            elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
                w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
                qx, qy, qz = ax + abx + w * (acx - abx), ay + aby + w * (acy - aby), az + abz + w * (acz - abz)
            else:
                den = 1.0 / (va + vb + vc)
                v = vb * den
                w = vc * den
                qx, qy, qz = ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w
    dx, dy, dz = px - qx, py - qy, pz - qz
    return dx * dx + dy * dy + dz * dz, qx, qy, qz


@numba.njit(cache=True, inline="always")
def box2(px, py, pz, box, n):
    dx = max(max(box[n, 0] - px, px - box[n, 3]), 0.0)
    dy = max(max(box[n, 1] - py, py - box[n, 4]), 0.0)
    dz = max(max(box[n, 2] - pz, pz - box[n, 5]), 0.0)
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True, **BORROW)
def nearest(px, py, pz, box, child, start, count, tri, stack):
    """(squared distance, closest point x, y, z, triangle (row of tri)) of p on the body:
    depth first through the tree, nearer child first, pruning boxes not nearer than the
    best triangle so far."""
    best = np.inf
    bt = -1
    qx = qy = qz = np.nan
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        nd = stack[sp]
        if box2(px, py, pz, box, nd) >= best:
            continue
        c = child[nd]
        if c < 0:
            for k in range(start[nd], start[nd] + count[nd]):
                d2, x, y, z = pt_tri(px, py, pz, tri, k)
                if d2 < best:
                    best, qx, qy, qz, bt = d2, x, y, z, k
            continue
        dl = box2(px, py, pz, box, c)
        dr = box2(px, py, pz, box, c + 1)
        if dl <= dr:
            if dr < best:
                stack[sp] = c + 1
                sp += 1
            if dl < best:
                stack[sp] = c
                sp += 1
        else:
            if dl < best:
                stack[sp] = c
                sp += 1
            if dr < best:
                stack[sp] = c + 1
                sp += 1
    return best, qx, qy, qz, bt


@numba.njit(cache=True)
def point_distances(X, box, child, start, count, tri):
    """Exact distances (M,) of points X (M, 3) to the body and their closest points (M, 3)."""
    n = X.shape[0]
    d = np.empty(n)
    Q = np.empty((n, 3))
    stack = np.empty(128, np.int64)
    for i in range(n):
        b, x, y, z, _ = nearest(X[i, 0], X[i, 1], X[i, 2], box, child, start, count, tri, stack)
        d[i] = np.sqrt(b)
        Q[i, 0], Q[i, 1], Q[i, 2] = x, y, z
    return d, Q


# -- GJK: a part's convex hull against one triangle ------------------------------------------
@numba.njit(cache=True, **BORROW)
def _closest_segment(W, i, j):
    """Closest point to the origin on segment W[i]-W[j]: (t on j, region 0: W[i], 1: W[j], 2: inside)."""
    dx, dy, dz = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    dd = dx * dx + dy * dy + dz * dz
    if dd <= 0.0:
        return 0.0, 0
    t = -(W[i, 0] * dx + W[i, 1] * dy + W[i, 2] * dz) / dd
    if t <= 0.0:
        return 0.0, 0
    if t >= 1.0:
        return 1.0, 1
    return t, 2


@numba.njit(cache=True, **BORROW)
def _closest_triangle(W, i, j, k, lam):
    """Closest point to the origin on triangle W[i], W[j], W[k] (Ericson 5.1.5 with p = 0):
    barycentric weights into lam[0:3]; returns False for a degenerate triangle."""
    abx, aby, abz = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
    acx, acy, acz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
    apx, apy, apz = -W[i, 0], -W[i, 1], -W[i, 2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        lam[0], lam[1], lam[2] = 1.0, 0.0, 0.0
        return True
    bpx, bpy, bpz = -W[j, 0], -W[j, 1], -W[j, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        lam[0], lam[1], lam[2] = 0.0, 1.0, 0.0
        return True
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        lam[0], lam[1], lam[2] = 1.0 - v, v, 0.0
        return True
    cpx, cpy, cpz = -W[k, 0], -W[k, 1], -W[k, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        lam[0], lam[1], lam[2] = 0.0, 0.0, 1.0
        return True
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        lam[0], lam[1], lam[2] = 1.0 - w, 0.0, w
        return True
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        lam[0], lam[1], lam[2] = 0.0, 1.0 - w, w
        return True
    s = va + vb + vc
    if not s > 0.0:
        return False
    v = vb / s
    w = vc / s
    lam[0], lam[1], lam[2] = 1.0 - v - w, v, w
    return True


@numba.njit(cache=True, **BORROW)
def _reduce(W, SA, SB, idx, win, m, v, lam):
    """Keep simplex vertices idx[:m] with weights win[:m] (> 0 kept): compacts W, SA, SB
    (in place), writes the weights into lam and the point v = Σ lam W, returns the new
    size."""
    for q in range(1, m):  # ascending idx, so that the compaction reads before it writes
        i, w = idx[q], win[q]
        r = q
        while r > 0 and idx[r - 1] > i:
            idx[r], win[r] = idx[r - 1], win[r - 1]
            r -= 1
        idx[r], win[r] = i, w
    k = 0
    for q in range(m):
        if win[q] > 0.0:
            i = idx[q]
            if i != k:
                for a in range(3):
                    W[k, a], SA[k, a], SB[k, a] = W[i, a], SA[i, a], SB[i, a]
            lam[k] = win[q]
            k += 1
    v[0] = v[1] = v[2] = 0.0
    for q in range(k):
        for a in range(3):
            v[a] += lam[q] * W[q, a]
    return k


@numba.njit(cache=True, inline="always")
def _tet_face(f):
    """Face f of a tetrahedron 0123 and the vertex opposite it."""
    if f == 0:
        return 0, 1, 2, 3
    if f == 1:
        return 0, 3, 1, 2
    if f == 2:
        return 0, 2, 3, 1
    return 1, 3, 2, 0


@numba.njit(cache=True, **BORROW)
def _solve(W, SA, SB, n, lam, v, idx, tl, bl):
    """Closest point v of the simplex W[:n] to the origin; reduces the simplex to the
    smallest face holding it (weights in lam). Returns the new size, 0 when the origin is
    inside (a tetrahedron holding it) or the simplex is degenerate (the caller treats both
    as possible contact). idx, tl, bl: scratch (4 int, 4, 3)."""
    if n == 1:
        lam[0] = 1.0
        v[0], v[1], v[2] = W[0, 0], W[0, 1], W[0, 2]
        return 1
    if n == 2:
        t, r = _closest_segment(W, 0, 1)
        idx[0], idx[1] = 0, 1
        tl[0], tl[1] = 1.0 - t, t
        if r == 0:
            tl[1] = 0.0
            tl[0] = 1.0
        elif r == 1:
            tl[0] = 0.0
            tl[1] = 1.0
        return _reduce(W, SA, SB, idx, tl, 2, v, lam)
    if n == 3:
        if not _closest_triangle(W, 0, 1, 2, tl):
            return 0
        idx[0], idx[1], idx[2] = 0, 1, 2
        return _reduce(W, SA, SB, idx, tl, 3, v, lam)
    # tetrahedron: the origin against each face, seen from the opposite vertex
    best = np.inf
    bi = -1
    outside_any = False
    for f in range(4):
        i, j, k, o = _tet_face(f)
        abx, aby, abz = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
        acx, acy, acz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
        nx, ny, nz = aby * acz - abz * acy, abz * acx - abx * acz, abx * acy - aby * acx
        sp = -(nx * W[i, 0] + ny * W[i, 1] + nz * W[i, 2])
        sd = nx * (W[o, 0] - W[i, 0]) + ny * (W[o, 1] - W[i, 1]) + nz * (W[o, 2] - W[i, 2])
        if sd == 0.0:
            return 0  # flat: treated as possible contact
        if sp * sd < 0.0:
            outside_any = True
            if not _closest_triangle(W, i, j, k, tl):
                return 0
            px = tl[0] * W[i, 0] + tl[1] * W[j, 0] + tl[2] * W[k, 0]
            py = tl[0] * W[i, 1] + tl[1] * W[j, 1] + tl[2] * W[k, 1]
            pz = tl[0] * W[i, 2] + tl[1] * W[j, 2] + tl[2] * W[k, 2]
            d2 = px * px + py * py + pz * pz
            if d2 < best:
                best, bi = d2, f
                bl[0], bl[1], bl[2] = tl[0], tl[1], tl[2]
    if not outside_any:
        return 0
    i, j, k, o = _tet_face(bi)
    idx[0], idx[1], idx[2] = i, j, k
    tl[0], tl[1], tl[2] = bl[0], bl[1], bl[2]
    return _reduce(W, SA, SB, idx, tl, 3, v, lam)


@numba.njit(cache=True, inline="always")
def climb(KV, k0, k1, nbr_off, nbr, i, dx, dy, dz):
    """A vertex of the convex hull KV[k0:k1] maximizing d·x: a scan of small hulls, else hill
    climbing from vertex i along the hull's edges (nbr_off/nbr: each vertex's neighbours,
    CSR; on a convex polytope a vertex no neighbour improves on is a maximum). Returns
    (index, d·x)."""
    if k1 - k0 <= SCAN_MAX:
        i = k0
        s = KV[k0, 0] * dx + KV[k0, 1] * dy + KV[k0, 2] * dz
        for q in range(k0 + 1, k1):
            sq = KV[q, 0] * dx + KV[q, 1] * dy + KV[q, 2] * dz
            if sq > s:
                s, i = sq, q
        return i, s
    s = KV[i, 0] * dx + KV[i, 1] * dy + KV[i, 2] * dz
    moved = True
    while moved:
        moved = False
        for e in range(nbr_off[i], nbr_off[i + 1]):
            j = nbr[e]
            sj = KV[j, 0] * dx + KV[j, 1] * dy + KV[j, 2] * dz
            if sj > s:
                s, i = sj, j
                moved = True
    return i, s


@numba.njit(cache=True, **BORROW)
def gjk(KV, k0, k1, Tl, cutoff, out, d0, W, SA, SB, lam, v, idx, tl, bl, nbr_off, nbr, hint):
    """Distance between the convex hull of KV[k0:k1] and the triangle Tl (3, 3), both in
    the part's frame (GJK, Ericson 9.5 / van den Bergen), started from the hull's and the
    triangle's extreme vertices along d0 (a guess of the direction triangle -> hull).
    Returns 0: separated, distance out[0], witness points out[1:4] (hull) and out[4:7]
    (triangle); 1: possible contact (the origin in the Minkowski difference, a degenerate
    simplex or no convergence); 2: farther than cutoff (out[0] a lower bound). W, SA, SB
    (4, 3), lam (4), v (3), idx (4 int), tl (4), bl (3): scratch; the hull's supports by
    `climb` on its edge graph (nbr_off, nbr), from vertex hint[0] (updated: the next call
    starts where this one ended)."""
    ia, sa = climb(KV, k0, k1, nbr_off, nbr, hint[0], -d0[0], -d0[1], -d0[2])
    ib = 0
    sb = -np.inf
    for q in range(3):
        s = Tl[q, 0] * d0[0] + Tl[q, 1] * d0[1] + Tl[q, 2] * d0[2]
        if s > sb:
            sb, ib = s, q
    for a in range(3):
        SA[0, a] = KV[ia, a]
        SB[0, a] = Tl[ib, a]
        W[0, a] = SA[0, a] - SB[0, a]
        v[a] = W[0, a]
    lam[0] = 1.0
    n = 1
    for _ in range(64):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if vv <= 1e-24:
            return 1
        # support of the hull in -v, of the triangle in +v
        ia, sa = climb(KV, k0, k1, nbr_off, nbr, ia, -v[0], -v[1], -v[2])
        hint[0] = ia
        ib = 0
        sb = -np.inf
        for q in range(3):
            s = Tl[q, 0] * v[0] + Tl[q, 1] * v[1] + Tl[q, 2] * v[2]
            if s > sb:
                sb, ib = s, q
        wx, wy, wz = KV[ia, 0] - Tl[ib, 0], KV[ia, 1] - Tl[ib, 1], KV[ia, 2] - Tl[ib, 2]
        vw = v[0] * wx + v[1] * wy + v[2] * wz
        if vw > 0.0 and vw * vw > cutoff * cutoff * vv:
            out[0] = vw / np.sqrt(vv)
            return 2
        if vv - vw <= 1e-12 * vv:
            break
        dup = False
        for q in range(n):
            if W[q, 0] == wx and W[q, 1] == wy and W[q, 2] == wz:
                dup = True
        if dup:
            break
        W[n, 0], W[n, 1], W[n, 2] = wx, wy, wz
        for a in range(3):
            SA[n, a] = KV[ia, a]
            SB[n, a] = Tl[ib, a]
        n += 1
        n = _solve(W, SA, SB, n, lam, v, idx, tl, bl)
        if n == 0:
            return 1
    else:
        return 1
    out[0] = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    for a in range(3):
        pa = 0.0
        pb = 0.0
        for q in range(n):
            pa += lam[q] * SA[q, a]
            pb += lam[q] * SB[q, a]
        out[1 + a] = pa
        out[4 + a] = pb
    return 0


# -- the batch --------------------------------------------------------------------------------
