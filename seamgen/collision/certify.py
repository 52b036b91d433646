"""Continuous collision certification: a trajectory proven clear *between* its samples.

Between two configurations no point of a part moves farther than a bound δ (`MotionBound`:
the motion of the part's bounding sphere from forward kinematics, plus how far the motion
can bulge away from the joint-space chord, plus how far the trajectory itself deviates from
that chord within a cycle); so if the distances at both ends are d_a and d_b, nothing in
between is closer than (d_a + d_b - δ) / 2 (for a link pair, δ is the motion of one part
relative to the other). `certify` evaluates the trajectory where this bound does not yet
prove enough — branch and bound over the samples, then inside a cycle (cubic Hermite
interpolation of the samples, `Sampler`) — until (a) nothing between evaluations can be
closer than the resolution (or 2 % of the minimum, if larger) below a tracked minimum, and
(b) every stretch is proven clear of its gate or evaluated on both sides of a violation.
Far from the body a few evaluations cover many cycles; near the minimum the evaluations are
dense.

The measures it certifies: `body_measure` (arm/gun and nozzle against the body, capped at
CUTOFF_M) and `self_measure` (the checked link pairs against each other). `seamgen check`
(seamgen.check.collisions) and `seamgen verify` turn the result into failures; the PTP
planner's free-space test (seamgen.collision.freespace) uses the same bound and self measure."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from seamgen.collision.scene import CUTOFF_M

if TYPE_CHECKING:  # a type only: collision does not depend on motion
    from seamgen.motion.trajectory import Trajectory

SELF_EXACT_M = 0.05  # link pairs whose bounding spheres are closer than this get an exact FCL distance
INIT_STEP_M = 0.01  # first evaluations: every 10 mm of bounded motion (at most every INIT_MAX_SAMPLES)
INIT_MAX_SAMPLES = 16
METRIC_REL = 0.02  # a tracked minimum is exact to the resolution or 2 %, whichever is larger
MAX_SUBDIVISIONS = 24  # levels of bisection inside one interpolation cycle


# -- motion bounds ------------------------------------------------------------------------
def part_rates(chain, parts) -> np.ndarray:
    """(P, n): R[p, i] bounds the distance of any point of part p from the axis of joint i
    (0 for joints that do not move it). Joint i turns chain link i+1 about an axis through
    that link's origin; the distance from joint i to a later joint is bounded by the sum of
    the link offsets between them."""
    robot = chain.robot
    off = np.array([np.linalg.norm(o[:3, 3]) for o in robot.origins])  # link k origin -> joint k
    R = np.zeros((len(parts), chain.n))
    for k, p in enumerate(parts):
        V = np.asarray(p.hull.vertices, float)
        L = p.parent
        if L == 0:
            continue
        a = robot.axes[L - 1] / np.linalg.norm(robot.axes[L - 1])
        R[k, L - 1] = np.max(np.linalg.norm(V - np.outer(V @ a, a), axis=1))
        rho = np.max(np.linalg.norm(V, axis=1))
        for i in range(L - 1):
            R[k, i] = off[i + 1:L].sum() + rho
    return R


class MotionBound:
    """Bounds on how far the points of parts move while the robot goes from Qa to Qb along
    the trajectory (one interpolation cycle or less), per measure: a part in the world
    (body clearance) or a part relative to another (a self-collision pair).

    For a part with bounding sphere (centre c, radius r) fixed to a link: the endpoints
    move by at most |Δc| + r θ (θ the link's rotation angle); a point between deviates from
    its chord by at most ρ (Σ|Δq_i|)² / 4 (ρ: the part's largest distance from the joints
    that move it, so |d²p/dλ²| <= 2 ρ (Σ|Δq|)² along the joint-space chord) plus
    Σ_i R_i e_i for the trajectory's own deviation from the chord (e_i = a_i h² / 8, a_i the
    largest joint acceleration in the cycle). δ = |Δc| + r θ + 2 · deviation bounds the sum
    of the distances from both ends (module docstring)."""

    def __init__(self, chain, parts, measures):
        """measures: list of (indices of parts in the world, or None) or ("pair", a, b)."""
        self.chain, self.parts = chain, parts
        self.R = part_rates(chain, parts)  # (P_parts, n)
        self.link = np.array([p.parent for p in parts], int)
        self.c = np.array([p.c1 for p in parts])
        self.r = np.array([p.r1 for p in parts])
        self.measures = measures

    def __call__(self, Qa, Qb, dev_q) -> np.ndarray:
        """(G, M) bounds for G gaps: configurations Qa, Qb (G, n), dev_q (G, n) how far the
        motion can leave the joint-space chord, per joint (rad)."""
        chain = self.chain
        Pa, Pb = chain.link_poses(Qa), chain.link_poses(Qb)
        dq = np.abs(Qb - Qa)
        out = np.zeros((len(Qa), len(self.measures)))
        for m, spec in enumerate(self.measures):
            if spec[0] == "pair":
                _, a, b = spec
                La, Lb = self.link[a], self.link[b]
                Ra, Rb = Pa[:, La], Pb[:, La]  # frame of the lower part
                A = np.einsum("gji,gj->gi", Ra[:, :3, :3], Pa[:, Lb, :3, :3] @ self.c[b] + Pa[:, Lb, :3, 3] - Ra[:, :3, 3])
                B = np.einsum("gji,gj->gi", Rb[:, :3, :3], Pb[:, Lb, :3, :3] @ self.c[b] + Pb[:, Lb, :3, 3] - Rb[:, :3, 3])
                rel_a = np.swapaxes(Ra[:, :3, :3], -1, -2) @ Pa[:, Lb, :3, :3]
                rel_b = np.swapaxes(Rb[:, :3, :3], -1, -2) @ Pb[:, Lb, :3, :3]
                theta = _angle(rel_b @ np.swapaxes(rel_a, -1, -2))
                Rj = np.zeros(chain.n)
                Rj[La:Lb] = self.R[b, La:Lb]
                out[:, m] = np.linalg.norm(B - A, axis=1) + self.r[b] * theta + 2 * self._dev(dq, dev_q, Rj)
            else:
                best = np.zeros(len(Qa))
                for k in spec:
                    L = self.link[k]
                    ca = Pa[:, L, :3, :3] @ self.c[k] + Pa[:, L, :3, 3]
                    cb = Pb[:, L, :3, :3] @ self.c[k] + Pb[:, L, :3, 3]
                    theta = _angle(Pb[:, L, :3, :3] @ np.swapaxes(Pa[:, L, :3, :3], -1, -2))
                    d = np.linalg.norm(cb - ca, axis=1) + self.r[k] * theta + 2 * self._dev(dq, dev_q, self.R[k])
                    best = np.maximum(best, d)
                out[:, m] = best
        return out

    @staticmethod
    def _dev(dq, dev_q, Rj) -> np.ndarray:
        moving = Rj > 0
        travel = (dq * moving).sum(axis=1)
        return Rj.max() * travel**2 / 4 + (dev_q * Rj).sum(axis=1)


def _angle(R) -> np.ndarray:
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0))


class Sampler:
    """The trajectory between its samples: cubic Hermite interpolation of (q, qd)."""

    def __init__(self, traj: Trajectory):
        self.t, self.q, self.qd = traj.t, traj.q, traj.qd

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[k + 1] - self.t[k]
        x = ((t - self.t[k]) / h)[:, None]
        h = h[:, None]
        h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
        h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
        return h00 * self.q[k] + h10 * h * self.qd[k] + h01 * self.q[k + 1] + h11 * h * self.qd[k + 1]


def certify(traj: Trajectory, measure, bound: MotionBound, gates: np.ndarray, track_min: np.ndarray,
            res: float) -> dict:
    """Branch and bound along the trajectory for M distance-like measures (see the module
    docstring). measure(Q (N, n)) -> (D (N, M) lower bounds, aux (N, A) ints); bound gives
    the motion bound δ of a gap.

    A gap between evaluated times a < b with β = (d_a + d_b - δ) / 2 is settled per measure
    when δ <= res, or when β >= best - max(res, METRIC_REL · best) (if the minimum is
    tracked) and either
    β >= gate - res or both ends violate the gate. Returns the evaluated times (sorted), D,
    aux, the number of evaluations and of gaps left unsettled (0 unless the subdivision
    limit is hit)."""
    t, q = traj.t, traj.q
    K = len(t)
    dt = np.diff(t)
    jerk = np.max(np.abs(np.diff(traj.qdd, axis=0)) / dt[:, None], axis=0)
    a_cyc = np.maximum(np.abs(traj.qdd[:-1]), np.abs(traj.qdd[1:])) + jerk * dt[:, None]  # (K-1, n)
    e_cyc = a_cyc * dt[:, None] ** 2 / 8
    inc = bound(q[:-1], q[1:], e_cyc)  # (K-1, M)
    cum = np.vstack([np.zeros(inc.shape[1]), np.cumsum(inc, axis=0)])
    sel, last = [0], 0
    for i in range(1, K):
        if i - last >= INIT_MAX_SAMPLES or np.max(cum[i] - cum[last]) >= INIT_STEP_M or i == K - 1:
            sel.append(i)
            last = i
    idx = np.array(sel)
    D, aux = measure(q[idx])
    n_eval = len(idx)

    def settled(da, db, delta, best):
        beta = (da + db - delta) / 2
        metric = ~track_min | (beta >= best - np.maximum(res, METRIC_REL * best))
        gate = (beta >= gates - res) | ((da < gates) & (db < gates))
        return np.all((delta <= res) | (metric & gate), axis=-1)

    # level 1: bisection over sample indices
    while True:
        best = D.min(axis=0)
        a, b = idx[:-1], idx[1:]
        ok = settled(D[:-1], D[1:], cum[b] - cum[a], best)
        split = ~ok & (b - a > 1)
        if not split.any():
            break
        mids = (a[split] + b[split]) // 2
        Dm, am = measure(q[mids])
        n_eval += len(mids)
        order = np.argsort(np.concatenate([idx, mids]), kind="stable")
        idx = np.concatenate([idx, mids])[order]
        D, aux = np.vstack([D, Dm])[order], np.vstack([aux, am])[order]
    times, Q = t[idx], q[idx]
    # level 2: inside single cycles, bisection in time on the Hermite interpolation
    sampler = Sampler(traj)
    extra_t, extra_D, extra_aux = [], [], []
    g0 = np.nonzero(~ok)[0]
    # gap: (t0, t1, q0, q1, d0, d1, cycle index)
    gaps = [(times[i], times[i + 1], Q[i], Q[i + 1], D[i], D[i + 1], idx[i]) for i in g0]
    best = D.min(axis=0)
    for _ in range(MAX_SUBDIVISIONS):
        if not gaps:
            break
        tm = np.array([(g[0] + g[1]) / 2 for g in gaps])
        qm = sampler(tm)
        Dm, am = measure(qm)
        n_eval += len(tm)
        extra_t.extend(tm)
        extra_D.extend(Dm)
        extra_aux.extend(am)
        best = np.minimum(best, Dm.min(axis=0))
        cyc = np.array([g[6] for g in gaps])
        h = np.array([(g[1] - g[0]) / 2 for g in gaps])
        e = a_cyc[cyc] * (h[:, None] ** 2) / 8
        q0 = np.array([g[2] for g in gaps])
        q1 = np.array([g[3] for g in gaps])
        dl, dr = bound(q0, qm, e), bound(qm, q1, e)
        d0 = np.array([g[4] for g in gaps])
        d1 = np.array([g[5] for g in gaps])
        okl, okr = settled(d0, Dm, dl, best), settled(Dm, d1, dr, best)
        new = []
        for k, g in enumerate(gaps):
            if not okl[k]:
                new.append((g[0], tm[k], g[2], qm[k], g[4], Dm[k], g[6]))
            if not okr[k]:
                new.append((tm[k], g[1], qm[k], g[3], Dm[k], g[5], g[6]))
        gaps = new
    if extra_t:
        times = np.concatenate([times, extra_t])
        D = np.vstack([D, np.array(extra_D)])
        aux = np.vstack([aux, np.array(extra_aux)])
        order = np.argsort(times, kind="stable")
        times, D, aux = times[order], D[order], aux[order]
    return {"t": times, "D": D, "aux": aux, "evaluations": int(n_eval), "unsettled": len(gaps)}


# -- the collision measures ---------------------------------------------------------------
def body_measure(scene, cutoff: float = CUTOFF_M):
    """Per configuration: (arm/gun distance, nozzle distance) to the body, capped at
    `cutoff`; aux: the index of the nearest part in `scene.link_names` (-1 if ≥ cutoff)."""

    def measure(Q):
        d, link, nd = scene.clearance_batch(Q, cutoff=cutoff)
        return np.column_stack([d, nd]), np.asarray(link).reshape(-1, 1)
    return measure


def self_measure(scene, pairs):
    """Per pair: exact hull distance (CollisionScene.hull_distance; 0 on contact) where the
    bounding spheres come closer than SELF_EXACT_M, else the bounding-sphere gap (a lower
    bound)."""
    parts = scene.parts
    pa = np.array([a for a, _ in pairs], int)
    pb = np.array([b for _, b in pairs], int)
    parent = np.array([p.parent for p in parts], int)
    c1 = np.array([p.c1 for p in parts])
    r1 = np.array([p.r1 for p in parts])

    def measure(Q):
        P = scene.chain.link_poses(Q)
        Tp = P[:, parent]
        C = np.einsum("npij,pj->npi", Tp[..., :3, :3], c1) + Tp[..., :3, 3]
        gap = np.linalg.norm(C[:, pa] - C[:, pb], axis=-1) - r1[pa] - r1[pb]
        D = gap.copy()
        for i, k in zip(*np.nonzero(gap < SELF_EXACT_M)):
            D[i, k] = scene.hull_distance(pa[k], pb[k], P[i])
        return D, np.zeros((len(Q), 0), int)
    return measure
