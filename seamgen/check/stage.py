"""`seamgen check` as plain functions: time a run's joint paths, check the timed trajectory,
compute the metrics and gates, write the run folder.

What is checked, on the samples of the timed trajectory (interpolation cycle) and between them
-------------------------------------------------------------------------------------------
* Joint position, velocity, acceleration (the sampled qd, qdd) and jerk (differences of qdd
  over one cycle, what the controller sees) against the limits the program was timed with.
* Speed: over gun-on samples |‖v_tcp‖ - v_process| / v_process in %, with v_tcp = J_p(q) qd.
* Wrist: the angle between the A4 and A6 axes on Cartesian (lin) samples; a PTP may pass
  the wrist singularity, the controller interpolates it in joint space.
* Tracking / axis error of gun-on samples against the seam reference at the same arc length.
* Collisions, **continuously**: every robot link and the gun (convex hulls) against the
  body, the nozzle against the body, and the non-adjacent link pairs against each other
  (seamgen.collision.scene). Between two configurations no point of a part moves farther
  than a bound δ (`MotionBound`: the motion of the part's bounding sphere from forward
  kinematics, plus how far the motion can bulge away from the joint-space chord, plus how
  far the trajectory itself deviates from that chord within a cycle); so if the distances
  at both ends are d_a and d_b, nothing in between is closer than (d_a + d_b - δ) / 2 (for a
  link pair, δ is the motion of one part relative to the other). The check evaluates the
  trajectory where this bound does not yet prove enough — branch and bound over the
  samples, then inside a cycle (cubic Hermite interpolation of the samples) — until (a)
  nothing between evaluations can be closer than `check_resolution_mm` (or 2 % of the
  minimum, if larger) below the reported minimum arm/gun clearance, and (b) every stretch is proven
  clear of its gate (clearance_mm for the arm and gun; contact, to within
  check_resolution_mm, for the nozzle and the link pairs) or evaluated on both sides of a
  violation. Far from the body a few evaluations cover many cycles; near the minimum the
  evaluations are dense.

Every failure names the time span, the leg, the parts (link pair, or link and body) and
the distance or value; `check_run` writes them to RUN/metrics.json ("check": "failures")."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np

from seamgen.geometry.rotations import angle_between
from seamgen.motion.assembly import build_program
from seamgen.motion.timing import Limits, time_program
from seamgen.motion.trajectory import Trajectory
from seamgen.plan.evaluate import stats
from seamgen.units import DEG, MM

CUTOFF_M = 0.1  # body distances at or beyond this are reported as this (as in `plan`)
SELF_EXACT_M = 0.05  # link pairs whose bounding spheres are closer than this get an exact FCL distance
INIT_STEP_M = 0.01  # first evaluations: every 10 mm of bounded motion (at most every INIT_MAX_SAMPLES)
INIT_MAX_SAMPLES = 16
METRIC_REL = 0.02  # a tracked minimum is exact to check_resolution_mm or 2 %, whichever is larger
MAX_SUBDIVISIONS = 24  # levels of bisection inside one interpolation cycle
LIMIT_RTOL = 1e-6  # relative slack on the joint limits (floating point)
PTP_MARGIN_M = 0.005  # PTP planning keeps this much more than clearance_mm, checked every 2x this of motion
MAX_REPORTED = 50  # failures written to metrics.json (the count is complete)


# -- results ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Failure:
    kind: str  # collision | clearance | nozzle | self_collision | joint_limit | velocity | acceleration | jerk | wrist | speed | tracking | axis
    t0: float  # s, first evaluated time of the span
    t1: float
    t: float  # s, the worst time
    leg: str  # leg name
    parts: tuple[str, ...]  # link pair, (link, "body"), (joint,), (seam,)
    value: float  # mm, deg, deg/s, ..., %
    limit: float
    unit: str
    message: str

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t0_s": round(self.t0, 4), "t1_s": round(self.t1, 4), "t_s": round(self.t, 4),
                "leg": self.leg, "parts": list(self.parts), "value": round(self.value, 4),
                "limit": round(self.limit, 4), "unit": self.unit, "message": self.message}


@dataclass(frozen=True, eq=False)
class CheckResult:
    trajectory: Trajectory
    metrics: dict  # contract keys + "check"
    gates: dict
    failures: tuple[Failure, ...]

    @property
    def ok(self) -> bool:
        return all(self.gates.values())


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
def body_measure(scene):
    def measure(Q):
        d, link, nd = scene.clearance_batch(Q, cutoff=CUTOFF_M)
        return np.column_stack([d, nd]), np.asarray(link).reshape(-1, 1)
    return measure


def self_measure(scene, pairs):
    """Per pair: exact hull distance (FCL; 0 on contact) where the bounding spheres come
    closer than SELF_EXACT_M, else the bounding-sphere gap (a lower bound)."""
    parts = scene.parts
    pa = np.array([a for a, _ in pairs], int)
    pb = np.array([b for _, b in pairs], int)
    parent = np.array([p.parent for p in parts], int)
    c1 = np.array([p.c1 for p in parts])
    r1 = np.array([p.r1 for p in parts])
    creq, dreq = fcl.CollisionRequest(), fcl.DistanceRequest()

    def measure(Q):
        P = scene.chain.link_poses(Q)
        Tp = P[:, parent]
        C = np.einsum("npij,pj->npi", Tp[..., :3, :3], c1) + Tp[..., :3, 3]
        gap = np.linalg.norm(C[:, pa] - C[:, pb], axis=-1) - r1[pa] - r1[pb]
        D = gap.copy()
        for i, k in zip(*np.nonzero(gap < SELF_EXACT_M)):
            A, B = parts[pa[k]], parts[pb[k]]
            A.place(P[i, A.parent])
            B.place(P[i, B.parent])
            if fcl.collide(A.convex, B.convex, creq, fcl.CollisionResult()):
                D[i, k] = 0.0
            else:
                D[i, k] = max(0.0, fcl.distance(A.convex, B.convex, dreq, fcl.DistanceResult()))
        return D, np.zeros((len(Q), 0), int)
    return measure


class FreeSpace:
    """The collision test `plan_ptp` uses: arm and gun at least clearance_mm + PTP_MARGIN_M
    from the body (boolean FCL tests of inflated hulls), the nozzle not touching it, no
    link pair in contact. A segment is bisected until no part moves more than
    2 PTP_MARGIN_M between neighbouring checked points (MotionBound), level by level, and
    rejected at the first point that is not free."""

    def __init__(self, wc, scene, pairs):
        self.scene = scene
        self.clear = wc.cell.process.clearance_mm * MM + PTP_MARGIN_M
        self.bound = MotionBound(wc.chain, scene.parts, [list(range(len(scene.parts)))])
        self._self = self_measure(scene, pairs) if pairs else None
        self.evaluations = 0

    def free(self, Q, clear: float | None = None) -> np.ndarray:
        """(N,) bool: arm and gun at least `clear` (default clearance_mm + PTP_MARGIN_M) from
        the body, no link pair in contact."""
        Q = np.atleast_2d(Q)
        self.evaluations += len(Q)
        ok = self.scene.within(Q, self.clear if clear is None else clear)
        if self._self is not None and ok.any():
            D, _ = self._self(Q[ok])
            ok[np.nonzero(ok)[0]] = D.min(axis=1) > 0
        return ok

    def segment(self, qa, qb) -> bool:
        qa, qb = np.asarray(qa, float), np.asarray(qb, float)
        if not self.free(np.array([qa, qb])).all():
            return False
        A, B = qa[None], qb[None]
        for _ in range(40):
            far = self.bound(A, B, np.zeros_like(A))[:, 0] > 2 * PTP_MARGIN_M
            if not far.any():
                return True
            A, B = A[far], B[far]
            M = (A + B) / 2
            if not self.free(M).all():
                return False
            A, B = np.vstack([A, M]), np.vstack([M, B])
        return False


# -- checks on the samples ----------------------------------------------------------------
def _spans(mask: np.ndarray, key=None):
    """(start, end) index ranges (inclusive) of consecutive True entries with the same key."""
    out, i, n = [], 0, len(mask)
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and mask[j + 1] and (key is None or key[j + 1] == key[i]):
            j += 1
        out.append((i, j))
        i = j + 1
    return out


def _leg_at(traj: Trajectory, t) -> np.ndarray:
    i = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, len(traj.t) - 1)
    return traj.leg[i]


def speed_profile(traj: Trajectory, chain) -> np.ndarray:
    J = chain.jacobian(traj.q)
    return np.linalg.norm(np.einsum("kij,kj->ki", J[:, :3], traj.qd), axis=1)


def reference_errors(wc, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(K,) tracking error (m) and nozzle-axis error (rad) of the gun-on samples against the
    seam reference at the same arc length (the reference frames interpolated at the sample's
    seam_s), NaN elsewhere and on samples of a seam the cell does not define. The measure of
    the tracking / axis gates (metrics.json tracking_error_mm, axis_error_deg) and of the
    report's plots along the seam."""
    legs = {leg.id: leg for leg in wc.legs}
    seams = np.asarray(traj.leg_seams)[traj.leg]
    track = np.full(len(traj.t), np.nan)
    axis = np.full(len(traj.t), np.nan)
    for sid in sorted(set(seams[traj.gun])):
        leg = legs.get(sid)
        if leg is None:
            continue
        m = traj.gun & (seams == sid)
        s = traj.seam_s[m]
        p_ref = np.stack([np.interp(s, leg.s, leg.frames[:, c, 3]) for c in range(3)], axis=1)
        z_ref = np.stack([np.interp(s, leg.s, leg.frames[:, c, 2]) for c in range(3)], axis=1)
        track[m] = np.linalg.norm(traj.tcp[m, :3, 3] - p_ref, axis=1)
        axis[m] = angle_between(traj.tcp[m, :3, 2], z_ref)
    return track, axis


def check_samples(wc, traj: Trajectory, limits: Limits, timing: dict) -> tuple[dict, list[Failure]]:
    """Limits, speed, wrist, tracking on the samples. Returns (values, failures)."""
    chain, proc, mot, pl = wc.chain, wc.cell.process, wc.cell.motion, wc.cell.planner
    names = wc.robot.joint_names
    fails: list[Failure] = []
    legname = lambda k: traj.leg_names[traj.leg[k]]  # noqa: E731

    def report(kind, mask, score, value_of, limit, unit, parts_of, text, key=None):
        for i, j in _spans(mask, key):
            k = i + int(np.argmax(score[i:j + 1]))
            v = float(value_of(k))
            parts = parts_of(k)
            fails.append(Failure(kind, float(traj.t[i]), float(traj.t[j]), float(traj.t[k]), legname(k), parts, v,
                                 float(limit(k)), unit,
                                 f"t {traj.t[i]:.3f}-{traj.t[j]:.3f} s, {legname(k)}: {text(k, v)}"))

    # joint position
    margin = np.minimum(traj.q - chain.lower, chain.upper - traj.q)
    mj = margin.argmin(axis=1)
    mmin = margin.min(axis=1)
    report("joint_limit", mmin < 0, -mmin, lambda k: -mmin[k] / DEG, lambda k: 0.0, "deg",
           lambda k: (names[mj[k]],), lambda k, v: f"{names[mj[k]]} {v:.3f} deg beyond its limit", key=mj)
    # velocity, acceleration, jerk
    jerk = np.vstack([np.diff(traj.qdd, axis=0) / np.diff(traj.t)[:, None], np.zeros((1, chain.n))])
    util = {}
    for kind, x, lim, unit in (("velocity", traj.qd, limits.velocity, "deg/s"),
                               ("acceleration", traj.qdd, limits.acceleration, "deg/s^2"),
                               ("jerk", jerk, limits.jerk, "deg/s^3")):
        r = np.abs(x) / lim
        util[kind] = round(float(r.max()), 4)
        rj, rmax = r.argmax(axis=1), r.max(axis=1)
        report(kind, rmax > 1 + LIMIT_RTOL, rmax, lambda k, x=x, rj=rj: abs(x[k, rj[k]]) / DEG,
               lambda k, lim=lim, rj=rj: lim[rj[k]] / DEG, unit, lambda k, rj=rj: (names[rj[k]],),
               lambda k, v, lim=lim, rj=rj, unit=unit: f"{names[rj[k]]} {v:.1f} {unit} (limit {lim[rj[k]] / DEG:.1f})",
               key=rj)
    # wrist on Cartesian samples
    wrist = chain.wrist_angle(traj.q)
    lin = traj.kind == "lin"
    wmin = pl.wrist_min_deg * DEG
    report("wrist", lin & (wrist < wmin), -wrist, lambda k: wrist[k] / DEG, lambda k: pl.wrist_min_deg, "deg",
           lambda k: ("joint_a5",) if "joint_a5" in names else (), lambda k, v: f"wrist {v:.1f} deg from singular (min {pl.wrist_min_deg:g} deg)")
    # speed over gun-on samples
    v = speed_profile(traj, chain)
    g = traj.gun
    dev = np.where(g, np.abs(v - np.nan_to_num(traj.v_ref)) / np.where(g, traj.v_ref, 1.0) * 100, 0.0)
    feas = {p["name"]: p["feasible_speed"] for p in timing["passes"]}
    seam_of = lambda k: traj.leg_seams[traj.leg[k]]  # noqa: E731

    def speed_text(k, val):
        f = feas.get(seam_of(k), {})
        i, j = next((a, b) for a, b in _spans(g & (dev > mot.speed_tolerance_pct)) if a <= k <= b)
        hint = ""
        if f:
            hint = (f"; highest feasible constant speed {f['speed_mm_s']:g} mm/s "
                    f"({(f['joint'] + ' ') if f['joint'] else 'path-shape '}{f['limit']} limit at s = {f['at_seam_mm']:g} mm"
                    f" with limit_scale {mot.limit_scale:g})")
        return (f"seam {seam_of(k)!r}: TCP speed {v[k] / MM:.1f} mm/s at s = {traj.seam_s[i] / MM:.0f}-"
                f"{traj.seam_s[j] / MM:.0f} mm, process speed {traj.v_ref[k] / MM:.0f} mm/s ({val:.1f} % off){hint}")
    report("speed", g & (dev > mot.speed_tolerance_pct), dev, lambda k: dev[k], lambda k: mot.speed_tolerance_pct, "%",
           lambda k: (seam_of(k),), speed_text)
    # tracking and axis against the reference at the same arc length
    track, axis = reference_errors(wc, traj)
    for kind, x, tol, unit, scale in (("tracking", track, proc.position_tolerance_mm, "mm", MM),
                                      ("axis", axis, proc.axis_tolerance_deg, "deg", DEG)):
        bad = g & (np.nan_to_num(x) > tol * scale)
        report(kind, bad, np.nan_to_num(x), lambda k, x=x, scale=scale: x[k] / scale, lambda k, tol=tol: tol, unit,
               lambda k: (seam_of(k),), lambda k, val, kind=kind, tol=tol, unit=unit:
               f"seam {seam_of(k)!r} at s = {traj.seam_s[k] / MM:.0f} mm: {kind} error {val:.3f} {unit} (tolerance {tol:g} {unit})")
    values = {
        "speed_deviation_pct": ({"mean": round(float(dev[g].mean()), 4), "max": round(float(dev[g].max()), 4)}
                                if g.any() else None),
        "joint_limit_margin_deg": round(float(mmin.min()) / DEG, 3),
        "min_wrist_angle_deg": round(float(wrist[lin].min()) / DEG, 3) if lin.any() else None,
        "min_wrist_angle_ptp_deg": round(float(wrist[~lin].min()) / DEG, 3) if (~lin).any() else None,
        "tracking_error_mm": stats(track[g], MM),
        "axis_error_deg": stats(axis[g], DEG),
        "limit_utilisation": util,
        "min_speed_mm_s": round(float(v[g].min()) / MM, 3) if g.any() else None,
    }
    return values, fails


def check_collisions(wc, traj: Trajectory, scene) -> tuple[dict, list[Failure]]:
    """Continuous body and self-collision checks (see the module docstring)."""
    res = wc.cell.motion.check_resolution_mm * MM
    gate = wc.cell.process.clearance_mm * MM
    parts = scene.parts
    arm = [k for k, p in enumerate(parts) if p.name != "nozzle"]
    noz = [k for k, p in enumerate(parts) if p.name == "nozzle"]
    t0 = time.perf_counter()
    body = certify(traj, body_measure(scene), MotionBound(wc.chain, parts, [arm, noz or arm]),
                   np.array([gate, res]), np.array([True, False]), res)
    t_body = time.perf_counter() - t0
    pairs = scene.checked_pairs()
    specs = [("pair",) + tuple(sorted((a, b), key=lambda i: parts[i].parent)) for a, b in pairs]
    t0 = time.perf_counter()
    selfc = certify(traj, self_measure(scene, pairs), MotionBound(wc.chain, parts, specs), np.full(len(pairs), res),
                    np.zeros(len(pairs), bool), res) if pairs else None
    t_self = time.perf_counter() - t0
    fails: list[Failure] = []
    name = scene.link_names

    def add(kind, tt, mask, score, who, parts_of, value_of, limit, text):
        """One failure per run of consecutive violating evaluations within a leg; names the
        worst part (pair) and, in the message, every part involved."""
        legs = _leg_at(traj, tt)
        for i, j in _spans(mask, legs):
            k = i + int(np.argmax(score[i:j + 1]))
            leg = traj.leg_names[legs[k]]
            v = float(value_of(k))
            others = sorted({who(x) for x in range(i, j + 1) if mask[x]} - {who(k)})
            also = f" (also {', '.join(others)})" if others else ""
            fails.append(Failure(kind, float(tt[i]), float(tt[j]), float(tt[k]), leg, parts_of(k), v, limit, "mm",
                                 f"t {tt[i]:.3f}-{tt[j]:.3f} s, {leg}: {text(k, v)} at t {tt[k]:.3f} s{also}"))

    bt, bD, link = body["t"], body["D"], body["aux"][:, 0]
    d, nd = bD[:, 0], bD[:, 1]
    lname = lambda k: name[link[k]] if link[k] >= 0 else "arm"  # noqa: E731
    add("collision", bt, d <= 0, -d, lname, lambda k: (lname(k), "body"), lambda k: d[k] / MM, 0.0,
        lambda k, v: f"{lname(k)} - body collision (deepest; penetration hint {-v:.1f} mm)")
    add("clearance", bt, (d > 0) & (d < gate), -d, lname, lambda k: (lname(k), "body"), lambda k: d[k] / MM,
        gate / MM, lambda k, v: f"{lname(k)} - body {v:.1f} mm apart (clearance {gate / MM:g} mm)")
    add("nozzle", bt, nd <= 0, -nd, lambda k: "nozzle", lambda k: ("nozzle", "body"), lambda k: nd[k] / MM, 0.0,
        lambda k, v: "nozzle - body contact")
    contact_t = list(bt[(d <= 0) | (nd <= 0)])
    min_self = None
    if selfc is not None:
        st, sD = selfc["t"], selfc["D"]
        kmin = sD.argmin(axis=1)
        dmin = sD.min(axis=1)
        pair_names = [(parts[a].name, parts[b].name) for a, b in pairs]
        add("self_collision", st, dmin <= 0, -dmin, lambda k: " - ".join(pair_names[kmin[k]]),
            lambda k: pair_names[kmin[k]], lambda k: dmin[k] / MM, 0.0,
            lambda k, v: f"self-collision {pair_names[kmin[k]][0]} - {pair_names[kmin[k]][1]}")
        contact_t += list(st[dmin <= 0])
        min_self = round(float(dmin.min()) / MM, 3)
    hit = set(np.clip(np.searchsorted(traj.t, contact_t, side="right") - 1, 0, len(traj.t) - 1).tolist())
    values = {
        "min_clearance_mm": round(float(d.min()) / MM, 3),
        "min_clearance_link": lname(int(d.argmin())),
        "min_clearance_t_s": round(float(bt[d.argmin()]), 4),
        "min_nozzle_clearance_mm": round(float(nd.min()) / MM, 3),
        "min_self_distance_mm": min_self,
        "collisions": len(hit),
        "collision_check": {
            "resolution_mm": res / MM, "cutoff_mm": CUTOFF_M / MM,
            "body_evaluations": body["evaluations"], "self_evaluations": selfc["evaluations"] if selfc else 0,
            "self_pairs": len(pairs), "unsettled_gaps": body["unsettled"] + (selfc["unsettled"] if selfc else 0),
            "touching_pairs": sorted(sorted(p) for p in scene.touching_pairs),
            "body_s": round(t_body, 4), "self_s": round(t_self, 4)},
    }
    return values, fails


# -- the whole check ----------------------------------------------------------------------
def check_trajectory(wc, traj: Trajectory, limits: Limits, timing: dict, scene) -> CheckResult:
    t0 = time.perf_counter()
    v_samples, f_samples = check_samples(wc, traj, limits, timing)
    v_coll, f_coll = check_collisions(wc, traj, scene)
    proc, mot, pl = wc.cell.process, wc.cell.motion, wc.cell.planner
    m = {**v_samples, **v_coll, "cycle_time_s": round(traj.duration, 3)}
    timed = {s for s in traj.leg_seams if s}
    missing = [leg.id for leg in wc.legs if leg.id not in timed]
    gates = {
        "speed": m["speed_deviation_pct"] is not None and m["speed_deviation_pct"]["max"] <= mot.speed_tolerance_pct,
        "collisions": m["collisions"] == 0,
        "clearance": m["min_clearance_mm"] >= proc.clearance_mm,
        "joint_limits": m["joint_limit_margin_deg"] >= 0,
        "joint_dynamics": all(u <= 1 + LIMIT_RTOL for u in m["limit_utilisation"].values()),
        "wrist": m["min_wrist_angle_deg"] is None or m["min_wrist_angle_deg"] >= pl.wrist_min_deg,
        "tracking": m["tracking_error_mm"] is not None and m["tracking_error_mm"]["max"] <= proc.position_tolerance_mm,
        "axis": m["axis_error_deg"] is not None and m["axis_error_deg"]["max"] <= proc.axis_tolerance_deg,
        "all_seams_timed": not missing,
    }
    failures = sorted(f_samples + f_coll, key=lambda f: (f.t0, f.kind))
    m["check_s"] = round(time.perf_counter() - t0, 4)
    m["missing_seams"] = missing
    return CheckResult(traj, m, gates, tuple(failures))


def check_run(run: str | Path | None = None, write: bool = True) -> tuple[CheckResult, Path]:
    """Time and check a run folder; rewrite RUN/trajectory.npz (timed, with the untimed path
    as path_*) and update RUN/metrics.json. Returns (result, run path)."""
    from seamgen import runfolder
    from seamgen.collision.scene import CollisionScene

    t_start = time.perf_counter()
    run = runfolder.resolve_run(run)
    wc = runfolder.load_workcell(run)
    path = runfolder.read_untimed_path(run)
    metrics = runfolder.read_metrics(run, required=False)
    t0 = time.perf_counter()
    scene = CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M)
    t_scene = time.perf_counter() - t0
    t0 = time.perf_counter()
    program = build_program(wc, path, FreeSpace(wc, scene, scene.checked_pairs()))
    t_program = time.perf_counter() - t0
    t0 = time.perf_counter()
    limits = Limits.from_cell(wc.robot, wc.cell.motion)
    traj, timing = time_program(wc.chain, program, limits, wc.cell.motion.ipo_cycle_ms / 1000.0)
    t_timing = time.perf_counter() - t0
    result = check_trajectory(wc, traj, limits, timing, scene)
    m = update_metrics(metrics, result, timing, limits, wc)
    m["check"]["wall_s"] = {"scene": round(t_scene, 4), "program": round(t_program, 4), "timing": round(t_timing, 4),
                            "check": result.metrics["check_s"], "total": round(time.perf_counter() - t_start, 4)}
    if write:
        runfolder.write_checked(run, traj.to_arrays(), path, m)
    return CheckResult(result.trajectory, m, result.gates, result.failures), run


def update_metrics(metrics: dict, result: CheckResult, timing: dict, limits: Limits, wc) -> dict:
    """metrics.json with the check's contract keys filled in (the untimed path's tracking /
    axis / clearance values kept under "path"), a "check" section and the merged gates."""
    m = dict(metrics)
    r = result.metrics
    if "path" not in m:  # first check of this run: keep what the planner measured on its path
        m["path"] = {k: m[k] for k in ("tracking_error_mm", "axis_error_deg", "min_clearance_mm",
                                       "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg",
                                       "min_wrist_angle_deg") if k in m}
    for k in ("tracking_error_mm", "axis_error_deg", "speed_deviation_pct", "min_clearance_mm",
              "min_nozzle_clearance_mm", "collisions", "joint_limit_margin_deg", "min_wrist_angle_deg", "cycle_time_s"):
        m[k] = r[k]
    bad_seams = {}
    for f in result.failures:
        seam = next((s for s, n in zip(result.trajectory.leg_seams, result.trajectory.leg_names) if n == f.leg), "")
        if seam and seam not in bad_seams:
            bad_seams[seam] = f.message
    seams = []
    for s in m.get("seams", []):
        s = dict(s)
        if s.get("id") in bad_seams and s.get("ok", True):
            s["ok"], s["reason"] = False, bad_seams[s["id"]]
        seams.append(s)
    if seams:
        m["seams"] = seams
    traj = result.trajectory
    m["check"] = {
        "gates": result.gates,
        "failures": [f.to_dict() for f in result.failures[:MAX_REPORTED]],
        "n_failures": len(result.failures),
        "samples": traj.n_samples, "ipo_cycle_ms": round(traj.dt * 1000, 6),
        "legs": [{"name": n, "kind": k, "role": ro, "t0_s": round(float(a), 4), "t1_s": round(float(b), 4)}
                 for n, k, ro, (a, b) in zip(traj.leg_names, traj.leg_kinds, traj.leg_roles, traj.leg_t)],
        "gun_on_s": [round(float(x), 4) for x in traj.gun_on_t], "gun_off_s": [round(float(x), 4) for x in traj.gun_off_t],
        "limits": {"velocity_deg_s": np.round(limits.velocity / DEG, 3).tolist(),
                   "acceleration_deg_s2": np.round(limits.acceleration / DEG, 3).tolist(),
                   "jerk_deg_s3": np.round(limits.jerk / DEG, 3).tolist(), "limit_scale": wc.cell.motion.limit_scale},
        **{k: r[k] for k in ("limit_utilisation", "min_speed_mm_s", "min_wrist_angle_ptp_deg", "min_clearance_link",
                             "min_clearance_t_s", "min_self_distance_mm", "collision_check", "missing_seams")},
        "timing": timing,
    }
    gates = dict(m.get("gates") or {})
    gates.update(result.gates)
    m["gates"] = gates
    return m
