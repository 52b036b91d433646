"""Compiled kernels (numba, nopython) of `seamgen.collision.sdf`: the trilinear lookup in
`BodyField`'s bricks and the cluster walk of `BatchClearance` per (configuration, part)
owner. Same arithmetic as the numpy formulation they replace (float32 interpolation of the
float32 corner values, float64 coordinates and bounds), one owner at a time.

`cache=True` writes the machine code next to this file (__pycache__): the first call in a
fresh clone compiles (measured: docs/benchmarks.md "Clearance features at batch speed")."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _lookup(ux, uy, uz, fld, base, vals, cvox, want_low):
    """The field at one point in voxel units, clamped onto the box: (distance, lower bound
    or -inf, clamped x, y, z). fld = (umax x, y, z, cell strides x, y, brick, voxel, log2 brick)."""
    ux = min(max(ux, 0.0), fld[0])
    uy = min(max(uy, 0.0), fld[1])
    uz = min(max(uz, 0.0), fld[2])
    B = np.int64(fld[5])
    shift = np.int64(fld[7])
    S = B + 1
    ix, iy, iz = np.int64(ux), np.int64(uy), np.int64(uz)
    fx, fy, fz = np.float32(ux - ix), np.float32(uy - iy), np.float32(uz - iz)
    cx, cy, cz = ix >> shift, iy >> shift, iz >> shift
    lx, ly, lz = ix - (cx << shift), iy - (cy << shift), iz - (cz << shift)
    flat = cx * np.int64(fld[3]) + cy * np.int64(fld[4]) + cz
    b = base[flat] + lx * S * S + ly * S + lz
    SS = S * S
    v0, v1, v2, v3 = vals[b], vals[b + 1], vals[b + S], vals[b + S + 1]
    v4, v5, v6, v7 = vals[b + SS], vals[b + SS + 1], vals[b + SS + S], vals[b + SS + S + 1]
    a0 = v0 + (v4 - v0) * fx
    a1 = v1 + (v5 - v1) * fx
    a2 = v2 + (v6 - v2) * fx
    a3 = v3 + (v7 - v3) * fx
    b0 = a0 + (a2 - a0) * fy
    b1 = a1 + (a3 - a1) * fy
    d = np.float64(b0 + (b1 - b0) * fz)
    low = -np.inf
    if want_low:
        h = 0.5 * B
        ox, oy, oz = fx + (lx - h), fy + (ly - h), fz + (lz - h)
        low = (np.float64(cvox[flat]) - np.sqrt(ox * ox + oy * oy + oz * oz)) * fld[6]
    return d, low, ux, uy, uz


@numba.njit(cache=True, inline="always")
def _apply(T, o, x0, x1, x2):
    return (T[o, 0] * x0 + T[o, 1] * x1 + T[o, 2] * x2 + T[o, 9],
            T[o, 3] * x0 + T[o, 4] * x1 + T[o, 5] * x2 + T[o, 10],
            T[o, 6] * x0 + T[o, 7] * x1 + T[o, 8] * x2 + T[o, 11])


@numba.njit(cache=True)
def estimate(T12, U, part_f, part_i, reps, rads, c0s, cc_s, lvl_off, bound, points,
             fld, origin, lo, hi, base, vals, cvox, top_clusters, top_k, slack, width):
    """The cluster walk of `BatchClearance` for owners o = n*U + u (T12 (N*U, 12): rotation
    and translation into voxel units). part_f (U, 8): c1 x y z, r1, thr, slack, near, cap;
    part_i (U, 3): contact-only, first top-level cluster, count. Level li's clusters are
    rows lvl_off[li]:lvl_off[li+1] of reps (C, 3) / rads / c0s / cc_s (children: the next
    level's clusters, points for the finest). Returns the estimate per owner (inf: nothing
    below the threshold), and per owner in [near, cap) its up to `top_k` finest points (world)
    with the smallest field distances within 2·slack of the smallest, sorted: (cand (N*U,
    top_k, 3), count (N*U,))."""
    NU = T12.shape[0]
    L = lvl_off.shape[0] - 1
    est = np.full(NU, np.inf)
    cand = np.full((NU, top_k, 3), np.nan)
    ncand = np.zeros(NU, np.int64)
    cur = np.empty(width, np.int64)
    nxt = np.empty(width, np.int64)
    E = np.empty(width)
    inr = np.zeros(width, np.bool_)
    srt = np.empty(max(top_clusters, 1))
    wx = np.empty((width, 3))
    for oo in range(NU):
        # part by part: the same part of neighbouring configurations reads the same bricks
        u, n0 = oo // (NU // U), oo % (NU // U)
        o = n0 * U + u
        cx, cy, cz = _apply(T12, o, part_f[u, 0], part_f[u, 1], part_f[u, 2])
        d1, low, vx, vy, vz = _lookup(cx, cy, cz, fld, base, vals, cvox, True)
        # the sphere centre in the world from the unclamped voxel coordinates
        c = (cx * fld[6] + origin[0], cy * fld[6] + origin[1], cz * fld[6] + origin[2])
        bx = max(max(lo[0] - c[0], c[0] - hi[0]), 0.0)
        by = max(max(lo[1] - c[1], c[1] - hi[1]), 0.0)
        bz = max(max(lo[2] - c[2], c[2] - hi[2]), 0.0)
        box = np.sqrt(bx * bx + by * by + bz * bz)
        lb0 = max(max(d1, low), box) - part_f[u, 3]
        thr, sl, near, cap = part_f[u, 4], part_f[u, 5], part_f[u, 6], part_f[u, 7]
        if part_i[u, 0]:
            est[o] = lb0
            continue
        if not lb0 < thr + sl:
            continue
        best = np.inf
        n = part_i[u, 2]
        for k in range(n):
            cur[k] = part_i[u, 1] + k
        for li in range(L):
            if n == 0:
                break
            off = lvl_off[li]
            for k in range(n):
                j = off + cur[k]
                x0, x1, x2 = _apply(T12, o, reps[j, 0], reps[j, 1], reps[j, 2])
                d, low, vx, vy, vz = _lookup(x0, x1, x2, fld, base, vals, cvox, bound[li])
                if bound[li]:
                    d = max(d, low)
                E[k] = d
                best = min(best, d)
            lim = min(thr, best) + slack if best >= near else -np.inf
            ranked = li == L - 1 and top_clusters > 0 and n > top_clusters
            if ranked:
                # rank < top_clusters in the order of min(E, 0.999) (ties: first in order)
                # cut: the top_clusters-th smallest key (insertion into a sorted buffer)
                nb = 0
                for k in range(n):
                    e = min(E[k], 0.999)
                    if nb == top_clusters and e >= srt[nb - 1]:
                        continue
                    i = nb if nb < top_clusters else nb - 1
                    while i > 0 and srt[i - 1] > e:
                        srt[i] = srt[i - 1]
                        i -= 1
                    srt[i] = e
                    if nb < top_clusters:
                        nb += 1
                cut = srt[top_clusters - 1]
                room = top_clusters
                for k in range(n):
                    if min(E[k], 0.999) < cut:
                        room -= 1
                for k in range(n):
                    e = min(E[k], 0.999)
                    inr[k] = e < cut
                    if e == cut and room > 0:
                        inr[k] = True
                        room -= 1
            m = 0
            for k in range(n):
                j = off + cur[k]
                lbk = E[k] - rads[j]
                ok = lbk < lim
                if ok and ranked:
                    ok = inr[k] or lbk < near
                if ok:
                    for ch in range(c0s[j], c0s[j] + cc_s[j]):
                        nxt[m] = ch
                        m += 1
            cur, nxt = nxt, cur
            n = m
        # the finest points
        for k in range(n):
            p = cur[k]
            x0, x1, x2 = _apply(T12, o, points[p, 0], points[p, 1], points[p, 2])
            d, low, vx, vy, vz = _lookup(x0, x1, x2, fld, base, vals, cvox, False)
            E[k] = d
            wx[k, 0] = vx * fld[6] + origin[0]
            wx[k, 1] = vy * fld[6] + origin[1]
            wx[k, 2] = vz * fld[6] + origin[2]
            best = min(best, d)
        est[o] = best
        if n == 0 or not (best >= near and best < cap):
            continue
        lo_e = np.inf
        for k in range(n):
            lo_e = min(lo_e, E[k])
        # the top_k smallest, first occurrence on ties
        c_n = 0
        for t in range(top_k):
            kb = -1
            for k in range(n):
                if E[k] <= lo_e + 2 * slack and (kb < 0 or E[k] < E[kb]):
                    kb = k
            if kb < 0:
                break
            cand[o, t, 0], cand[o, t, 1], cand[o, t, 2] = wx[kb, 0], wx[kb, 1], wx[kb, 2]
            E[kb] = np.inf
            c_n += 1
        ncand[o] = c_n
    return est, cand, ncand
