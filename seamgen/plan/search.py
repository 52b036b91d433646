"""The `search` baseline, in the spirit of Descartes / tool-axis sampling: at every seam
sample consider rotations about the nozzle axis x IK solution branches, drop nodes that
collide, leave the limits or come near the wrist singularity, and pick the path of least
(time-normalised) joint motion by dynamic programming.

Branches are tracked by warm-started IK from each solution of a multi-seed IK, re-seeded
every `RESEED_M` of seam so branches that open up later are found too. A transition between
samples is allowed only if every joint can make it at the process speed within its velocity
limit, and the nozzle rotation changes by at most one step. When no path holds the process
speed and the dosing follows the speed, the DP runs again allowing min_speed_pct of it (the
check then slows down where it must).

The pass that check times leaves each seam end along the seam's tangent and curvature for
motion.runup_mm before its approach / retreat curve rises (seamgen.motion.assembly), so the
DP also looks past the ends: an end node whose run-up (`_runup_clear`, warm-started IK along
`seam_extension` at the node's rotation) comes within the clearance of the body is left out,
when another node there has a clear one (RUNUP_SHARES: the whole run-up, half, none, the
first share the DP finds a path with). Without it the DP may end on a branch closing in on
the body, whose retreat then needs a run-up of a few millimetres: a hard bend at the seam
end that the path-shape jerk limit takes far below the process speed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.geometry.rotations import rot_z
from seamgen.motion.assembly import seam_extension
from seamgen.motion.timing import Limits
from seamgen.plan.common import LegPlan
from seamgen.units import DEG, MM

RESEED_M = 0.1  # re-seed branches every 10 cm of seam
RESEED_ITERS = 60  # 98 % of the solutions 100 iterations find, at 60 % of the time (measured on wheel_arch)
SAME_BRANCH_RAD = 1e-2  # two solutions closer than this (max over joints) are one branch
HOME_WEIGHT = 1e-3  # slight preference for the branch nearest home when costs tie
RUNUP_SHARES = (1.0, 0.5, 0.0)  # clear share of motion.runup_mm past each seam end the DP asks for, in turn


def _angles(planner) -> np.ndarray:
    lo, hi = planner.axis_rotation_deg
    a = np.arange(lo, hi + 1e-9, planner.axis_rotation_step_deg)
    if hi - lo >= 360 - 1e-9 and len(a) > 1 and abs(a[-1] - a[0] - 360) < 1e-9:
        a = a[:-1]
    return a * DEG


def _wrap_diff(a, b, wrap):
    """Joint differences with the wrapped joints (span > 2 pi) compared modulo 2 pi."""
    d = a - b
    return np.where(wrap, (d + np.pi) % (2 * np.pi) - np.pi, d)


def _track_branches(chain, targets: np.ndarray, s: np.ndarray):
    """targets (M, K, 4, 4) -> Q (M, C, n) NaN where a branch is dead, kidx (C,) angle index.

    New branches start in canonical form (wrapped joints in [-pi, pi)) and then move
    continuously by warm-started IK; a solution equal modulo 2 pi to a live branch of the
    same nozzle rotation is that branch and does not start a new one."""
    M, K = targets.shape[:2]
    wrap = (chain.upper - chain.lower) > 2 * np.pi
    q = np.empty((0, chain.n))
    kidx = np.empty(0, int)
    live = np.empty(0, bool)
    rows = []
    next_seed = 0.0
    for m in range(M):
        if s[m] >= next_seed - 1e-12:
            next_seed = s[m] + RESEED_M
            new_q, new_k = [], []
            for k, sols in enumerate(chain.ik_all_many(targets[m], iters=RESEED_ITERS)):
                sols = np.where(wrap, (sols + np.pi) % (2 * np.pi) - np.pi, sols)
                mine = q[live & (kidx == k)]
                for sol in sols:
                    if len(mine) and np.min(np.max(np.abs(_wrap_diff(mine, sol, wrap)), axis=1)) < SAME_BRANCH_RAD:
                        continue
                    mine = np.vstack([mine, sol])
                    new_q.append(sol)
                    new_k.append(k)
            if new_q:
                q = np.vstack([q, new_q])
                kidx = np.concatenate([kidx, new_k])
                live = np.concatenate([live, np.ones(len(new_q), bool)])
        idx = np.nonzero(live)[0]
        if idx.size:
            res = chain.ik(targets[m, kidx[idx]], q[idx], iters=30, tol_pos=1e-7, tol_rot=1e-7)
            q[idx] = res.q
            live[idx[~res.ok]] = False
        rows.append(np.where(live[:, None], q, np.nan))
    Qa = np.full((M, len(q), chain.n), np.nan)
    for m, row in enumerate(rows):
        Qa[m, : len(row)] = row
    return Qa, kidx


def _node_validity(wc, scene, Q):
    """valid (M, C) and per-node failure code: 0 ok, 1 limits, 2 wrist, 3 collision, 4 clearance."""
    chain, p, pl = wc.chain, wc.cell.process, wc.cell.planner
    M, C, n = Q.shape
    flat = Q.reshape(-1, n)
    have = ~np.isnan(flat[:, 0])
    code = np.full(M * C, -1)
    qv = flat[have]
    margin = np.minimum(qv - chain.lower, chain.upper - qv).min(1)
    wrist = chain.wrist_angle(qv)
    c = np.zeros(len(qv), int)
    c[margin < pl.limit_margin_deg * DEG] = 1
    c[(c == 0) & (wrist < pl.wrist_min_deg * DEG)] = 2
    todo = np.nonzero(c == 0)[0]
    if todo.size:  # boolean tests only; exact distances are computed for the chosen path
        ok = scene.within(qv[todo], p.clearance_mm * MM)
        bad = todo[~ok]
        c[bad] = np.where(scene.within(qv[bad], 0.0), 4, 3)
    code[have] = c
    code = code.reshape(M, C)
    return code == 0, code


def _runup_clear(wc, scene, leg, Q, kidx, Rz, outward: bool) -> np.ndarray:
    """(C,) how far (m, up to motion.runup_mm) the seam's continuation past its end (outward)
    or before its start (`seam_extension`: the way the retreat / approach curve leaves the
    seam) stays valid like a seam node (limits, wrist, clearance) when the joints follow it
    by warm-started IK from each branch's end node at its nozzle rotation; 0 for dead nodes."""
    M, C = Q.shape[:2]
    m = M - 1 if outward else 0
    out = np.zeros(C)
    L = wc.cell.motion.runup_mm * MM
    pts = seam_extension(leg.frames[:, :3, 3], leg.frames[:, :3, :3], L, wc.cell.process.spacing_mm * MM, outward)
    nodes = np.nonzero(~np.isnan(Q[m, :, 0]))[0]
    if not len(pts) or not nodes.size:
        return out
    sig = np.cumsum(np.linalg.norm(np.diff(np.vstack([leg.frames[m, :3, 3], pts]), axis=0), axis=1))
    T = np.broadcast_to(np.eye(4), (nodes.size, 4, 4)).copy()
    T[:, :3, :3] = leg.frames[m, :3, :3] @ Rz[kidx[nodes], :3, :3]
    q, alive = Q[m, nodes].copy(), np.ones(nodes.size, bool)
    for e, p in enumerate(pts):
        idx = np.nonzero(alive)[0]
        if not idx.size:
            break
        T[idx, :3, 3] = p
        r = wc.chain.ik(T[idx], q[idx], iters=60, tol_pos=1e-7, tol_rot=1e-7)
        q[idx] = r.q
        good = np.asarray(r.ok, bool) & _node_validity(wc, scene, r.q[None])[0][0]
        out[nodes[idx[good]]] = sig[e]
        alive[idx[~good]] = False
    return out


def _dp(Q, valid, kidx, step_max, vel, home, n_circle: int = 0, smooth=None):
    """Least time-normalised joint motion through valid nodes. Returns path (M,) of node
    indices or (None, m_fail) with the first sample no path reaches. n_circle > 0: the
    rotations close a full circle of that many steps (the last one neighbours the first).

    smooth: optional `Smoothness`, adding weight · Σ_j (u_a² + u_j²) · dt² per transition,
    u_a = |q''_j(s)| v² / a_j and u_j = |q'''_j(s)| v³ / j_j the joint's acceleration and
    jerk use at the process speed v (dt = ds / v, like the velocity term (Δq / v_max)²).
    q'' and q''' are finite differences of the transition with the one or two before it on
    the best path into the predecessor node (the DP's state is one node, so this is the
    usual greedy approximation of a second / third order cost)."""
    M, C, n = Q.shape
    cost = np.full(C, np.inf)
    v0 = np.nonzero(valid[0])[0]
    cost[v0] = HOME_WEIGHT * np.sum(((Q[0, v0] - home) / vel) ** 2, axis=1)
    back = np.zeros((M, C), int)
    if not np.isfinite(cost).any():
        return None, 0
    d1_in = np.full((C, n), np.nan)  # q'(s) of the last transition on the best path into each node
    d2_in = np.full((C, n), np.nan)  # ... and its q''(s)
    for m in range(1, M):
        a = np.nonzero(np.isfinite(cost))[0]
        b = np.nonzero(valid[m])[0]
        new = np.full(C, np.inf)
        n1, n2 = np.full((C, n), np.nan), np.full((C, n), np.nan)
        if a.size and b.size:
            d = Q[m, b][None, :, :] - Q[m - 1, a][:, None, :]  # (A, B, n)
            dk = np.abs(kidx[a][:, None] - kidx[b][None, :])
            if n_circle:
                dk = np.minimum(dk, n_circle - dk)
            ia, ib = np.nonzero(np.all(np.abs(d) <= step_max, axis=-1) & (dk <= 1))
            dd = d[ia, ib]  # (P, n): the feasible transitions only
            step = cost[a[ia]] + np.sum((dd / vel) ** 2, axis=-1)
            if smooth is not None:
                extra, q1, q2 = smooth.transition(m, dd, d1_in[a[ia]], d2_in[a[ia]])
                step = step + extra
            total = np.full((a.size, b.size), np.inf)
            total[ia, ib] = step
            best = np.argmin(total, axis=0)
            cols = np.arange(b.size)
            new[b] = total[best, cols]
            back[m, b] = a[best]
            if smooth is not None and ia.size:
                pair = np.zeros((a.size, b.size), int)
                pair[ia, ib] = np.arange(ia.size)
                k = pair[best, cols]
                n1[b], n2[b] = q1[k], q2[k]  # unreachable nodes keep garbage: their cost is inf
        cost, d1_in, d2_in = new, n1, n2
        if not np.isfinite(cost).any():
            return None, m
    path = [int(np.argmin(cost))]
    for m in range(M - 1, 0, -1):
        path.append(int(back[m, path[-1]]))
    return np.array(path[::-1]), None


@dataclass(frozen=True)
class Smoothness:
    """The DP's smoothness cost (see `_dp`): sample arc lengths s (M,) m, process speed v
    (M,) m/s, joint acceleration and jerk limits (n,) (the ones the program is timed with)
    and the weight (planner.smoothness_weight)."""

    s: np.ndarray
    v: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    weight: float

    def transition(self, m: int, d, d1_in, d2_in):
        """Extra cost (P,) of the steps d (P, n) from sample m-1 to m after their
        predecessors' incoming q'(s), q''(s) (P, n), and the steps' own q'(s), q''(s)
        (P, n) to carry along (NaN where not defined yet: no term)."""
        s, v = self.s, self.v
        h = s[m] - s[m - 1]
        q1 = d / h
        q2 = (q1 - d1_in) / (0.5 * (s[m] - s[max(m - 2, 0)]))
        q3 = (q2 - d2_in) / (0.5 * (s[m] - s[max(m - 3, 0)]) if m >= 3 else 1.0)
        use = np.nan_to_num((q2 * v[m] ** 2 / self.acc) ** 2) + np.nan_to_num((q3 * v[m] ** 3 / self.jerk) ** 2)
        return self.weight * np.sum(use, axis=-1) * (h / v[m]) ** 2, q1, q2


_WHY = {1: "outside the joint limits", 2: "near the wrist singularity", 3: "colliding", 4: "below the clearance"}


def _explain(code: np.ndarray, m: int, s: np.ndarray, had_valid: bool) -> str:
    """Why the DP stops at sample m, plus every stretch of samples without a valid node."""
    where = f"sample {m} (s = {s[m] / MM:.0f} mm)"
    if had_valid:
        why = f"{where}: no joint-continuous way to get here from sample {m - 1} at the process speed"
    else:
        nodes = code[m][code[m] >= 0]
        if nodes.size == 0:
            why = f"{where}: no IK solution for any nozzle rotation"
        else:
            parts = [f"{int(np.sum(nodes == c))} {_WHY[c]}" for c in (1, 2, 3, 4) if np.any(nodes == c)]
            why = f"{where}: all {nodes.size} rotation x branch candidates fail: " + ", ".join(parts)
    dead = ~np.any(code == 0, axis=1)
    spans, start = [], None
    for i, d in enumerate(np.append(dead, False)):
        if d and start is None:
            start = i
        elif not d and start is not None:
            spans.append(f"{s[start] / MM:.0f}-{s[i - 1] / MM:.0f} mm")
            start = None
    if spans:
        why += f"; no valid candidate at s = {', '.join(spans[:5])}" + (" ..." if len(spans) > 5 else "")
    return why


def plan_search(wc, scene, max_rounds: int = 5) -> list[LegPlan]:
    chain = wc.chain
    angles = _angles(wc.cell.planner)
    lo, hi = wc.cell.planner.axis_rotation_deg
    full = hi - lo >= 360 - 1e-9 and abs(len(angles) * wc.cell.planner.axis_rotation_step_deg - 360) < 1e-6
    n_circle = len(angles) if full else 0
    Rz = np.zeros((len(angles), 4, 4))
    Rz[:, :3, :3] = rot_z(angles)
    Rz[:, 3, 3] = 1.0
    limits = Limits.from_cell(chain.robot, wc.cell.motion)
    out = []
    for leg in wc.legs:
        targets = leg.frames[:, None] @ Rz[None]  # (M, K, 4, 4)
        Q, kidx = _track_branches(chain, targets, leg.s)
        valid, code = _node_validity(wc, scene, Q)
        ds = np.diff(leg.s, prepend=0.0)
        dt = float(np.max(ds[1:] / leg.speed[1:])) if len(ds) > 1 else 0.0
        step_max = chain.robot.velocity * dt
        smooth = None
        if wc.cell.planner.smoothness_weight > 0:
            smooth = Smoothness(np.asarray(leg.s, float), np.asarray(leg.speed, float), limits.acceleration,
                                limits.jerk, wc.cell.planner.smoothness_weight)
        runup = (_runup_clear(wc, scene, leg, Q, kidx, Rz, outward=False),
                 _runup_clear(wc, scene, leg, Q, kidx, Rz, outward=True))
        args = (scene, Q, valid, code, kidx, chain.robot.velocity, wc.home, n_circle, smooth, leg.s, max_rounds,
                runup, wc.cell.motion.runup_mm * MM)
        path, reason, stuck = _dp_ends(step_max, *args)
        slowest = _slowest_share(wc.cell.process)
        if path is None and stuck and slowest < 1.0:
            # the dosing follows the speed: a stretch the joints cannot take at the process
            # speed may be taken slower (check times it), down to min_speed_pct
            path, _, _ = _dp_ends(step_max / slowest, *args)
        out.append(LegPlan(leg.id, None if path is None else Q[np.arange(len(path)), path], "" if path is not None else reason))
    return out


def _slowest_share(process) -> float:
    """The lowest speed the seam may be taken at, as a share of the process speed: 1 with
    constant dosing (the bead is right only at the process speed)."""
    if process.dosing != "speed_proportional" or process.min_speed_pct <= 0:
        return 1.0
    return min(1.0, process.min_speed_pct / 100.0)


def _dp_ends(step_max, scene, Q, valid, code, kidx, velocity, home, n_circle, smooth, s, max_rounds, runup, length):
    """`_dp_rounds` with each end node asked for a clear run-up past its seam end (runup:
    `_runup_clear` at the start and at the end): RUNUP_SHARES of `length` in turn, at each
    end capped at the most a valid node there has, the first share with a path wins. The
    last share (0) is the DP without the demand, and its reason is the one returned. A share
    that leaves the same end nodes as the one before is not run again (the same DP)."""
    best = [float(r[v].max(initial=0.0)) for r, v in zip(runup, (valid[0], valid[-1]))]
    tried = None
    for share in RUNUP_SHARES:
        v = valid.copy()
        v[0] &= runup[0] >= min(share * length, best[0]) - 1e-9
        v[-1] &= runup[1] >= min(share * length, best[1]) - 1e-9
        ends = (v[0].tobytes(), v[-1].tobytes())
        if ends == tried:
            continue
        tried = ends
        res = _dp_rounds(scene, Q, v, code, kidx, step_max, velocity, home, n_circle, smooth, s, max_rounds)
        if res[0] is not None:
            break
    return res


def _dp_rounds(scene, Q, valid, code, kidx, step_max, velocity, home, n_circle, smooth, s, max_rounds):
    """The DP, re-run with self-colliding nodes removed until a path is clear. Returns
    (node per sample or None, reason, stuck: the DP found nodes but no joint-continuous way
    between them)."""
    valid, code = valid.copy(), code.copy()
    reason, path = "", None
    for _ in range(max_rounds):
        path, m_fail = _dp(Q, valid, kidx, step_max, velocity, home, n_circle, smooth)
        if path is None:
            stuck = bool(valid[m_fail].any())
            return None, _explain(code, m_fail, s, stuck), stuck
        q = Q[np.arange(len(path)), path]
        hits = [m for m in range(len(q)) if scene.self_collisions(q[m])]
        if not hits:
            return path, "", False
        valid[hits, path[hits]] = False
        code[hits, path[hits]] = 3
        reason = f"sample {hits[0]}: only self-colliding paths found"
    return None, reason, False
