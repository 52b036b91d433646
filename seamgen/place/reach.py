"""The reach score of one placement: how well the robot reaches every seam sample.

For each seam sample (its reference TCP pose, nozzle axis fixed, rotation about it free) a
set of IK seeds over the arm's branches gives candidate joint solutions. A solution is
*valid* when IK converged, every joint keeps the planner's limit margin, the wrist is off
its singularity by at least `wrist_min_deg`, and (when a collision scene is given) the arm
and gun keep `clearance_mm` from the body while the nozzle does not touch it. A sample is
reachable when one solution is valid; of its valid solutions the best one counts, rated by
four margins, each mapped onto 0..1:

  limits     smallest joint-limit margin / LIMIT_FULL_DEG
  wrist      (wrist angle - wrist_min) / WRIST_FULL_DEG
  dexterity  smallest / largest singular value of the Jacobian (linear rows scaled by
             the reach), / DEXTERITY_FULL
  clearance  (arm clearance - clearance_mm) / CLEARANCE_FULL_MM (1 without a scene)

score = reachable share x (1 + mean rating of the reachable samples) / 2, in 0..1: a
placement that reaches every sample with all margins full scores 1; one that reaches
none scores 0. What binds is the rating with the lowest mean, or the unreachable samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seamgen.units import DEG, MM

LIMIT_FULL_DEG = 30.0
WRIST_FULL_DEG = 40.0
DEXTERITY_FULL = 0.3
CLEARANCE_FULL_MM = 40.0
RATINGS = ("limits", "wrist", "dexterity", "clearance")
IK_POS_TOL = 1e-4  # m: an IK result this close counts as reaching the sample (the planners refine)
IK_AXIS_TOL = 1e-3  # rad


@dataclass(frozen=True)
class Requirements:
    """What a valid solution must keep (from the cell's process and planner sections)."""

    limit_margin: float  # rad
    wrist_min: float  # rad
    clearance: float  # m

    @classmethod
    def from_cell(cls, cell) -> "Requirements":
        return cls(cell.planner.limit_margin_deg * DEG, cell.planner.wrist_min_deg * DEG,
                   cell.process.clearance_mm * MM)


@dataclass(frozen=True, eq=False)
class ReachMap:
    """Per seam sample: reachable, the ratings of its best valid solution (NaN where none),
    why it is not reachable ('' where it is), the best joint solution (NaN where none)."""

    reachable: np.ndarray  # (K,) bool
    ratings: np.ndarray  # (K, 4) in 0..1, columns RATINGS
    reasons: tuple[str, ...]
    q: np.ndarray  # (K, n)
    margins: dict = field(default_factory=dict)  # raw values per sample: limit_deg, wrist_deg, clearance_mm

    @property
    def share(self) -> float:
        return float(self.reachable.mean()) if len(self.reachable) else 0.0

    @property
    def score(self) -> float:
        if not self.reachable.any():
            return 0.0
        return self.share * (1.0 + float(np.nanmean(self.ratings[self.reachable]))) / 2.0

    def binds(self) -> str:
        """What limits this placement, in words."""
        if not self.reachable.all():
            bad = int((~self.reachable).sum())
            kinds = sorted({r for r in self.reasons if r})
            return f"{bad} of {len(self.reachable)} samples unreachable ({', '.join(kinds)})"
        means = np.nanmean(self.ratings, axis=0)
        k = int(np.argmin(means))
        return f"{RATINGS[k]} (mean rating {means[k]:.2f})"


def _dexterity(chain, Q: np.ndarray, reach: float) -> np.ndarray:
    J = chain.jacobian(Q).copy()
    J[..., :3, :] /= reach
    s = np.linalg.svd(J, compute_uv=False)
    return s[..., -1] / np.maximum(s[..., 0], 1e-12)


def seed_set(chain, T: np.ndarray, coarse: bool) -> np.ndarray:
    """IK seeds for one target: all of `Chain.seeds` (every branch), or for the coarse pass
    the branches with the first joint aimed at the target and the wrist un-flipped."""
    S = chain.seeds(T)
    if not coarse:
        return S
    p = np.linalg.solve(chain.base, np.append(T[:3, 3], 1.0))[:3]
    a1 = np.arctan2(p[1], p[0])
    near = np.abs(np.angle(np.exp(1j * (S[:, 0] - a1)))) < 0.2
    sub = S[near] if near.any() else S
    return sub[np.abs(sub[:, 3]) < 1e-9] if (np.abs(sub[:, 3]) < 1e-9).any() else sub


def reach_map(chain, frames: np.ndarray, req: Requirements, scene=None, coarse: bool = False,
              iters: int = 60) -> ReachMap:
    """The ReachMap of the reference TCP poses `frames` (K, 4, 4) in the world frame."""
    K, n = len(frames), chain.n
    seeds = [seed_set(chain, T, coarse) for T in frames]
    sizes = np.array([len(s) for s in seeds])
    owner = np.repeat(np.arange(K), sizes)
    T_rep = frames[owner]
    res = chain.ik(T_rep, np.vstack(seeds), iters=iters, tol_pos=IK_POS_TOL / 10, tol_rot=IK_AXIS_TOL / 10,
                   free_axis=True)
    Q = res.q
    conv = (res.pos_err < IK_POS_TOL) & (res.rot_err < IK_AXIS_TOL)
    margin = np.minimum(Q - chain.lower, chain.upper - Q).min(1)
    wrist = chain.wrist_angle(Q)
    lim_ok = margin >= req.limit_margin
    wr_ok = wrist >= req.wrist_min
    clear = np.full(len(Q), np.inf)
    touch = np.zeros(len(Q), bool)
    if scene is not None and conv.any():
        idx = np.nonzero(conv & lim_ok & wr_ok)[0]
        if len(idx):
            cb = scene.clearance_batch(Q[idx])
            clear[idx], touch[idx] = cb[0], np.asarray(cb[2]) <= 0.0
    cl_ok = (clear >= req.clearance) & ~touch
    valid = conv & lim_ok & wr_ok & cl_ok
    reach = float(np.linalg.norm(chain.flange(np.zeros(n))[:3, 3] - chain.base[:3, 3])) or 1.0
    dext = _dexterity(chain, Q, reach)
    cap = np.where(np.isfinite(clear), clear, req.clearance + CLEARANCE_FULL_MM * MM)
    rate = np.stack([np.clip((margin - req.limit_margin) / (LIMIT_FULL_DEG * DEG), 0, 1),
                     np.clip((wrist - req.wrist_min) / (WRIST_FULL_DEG * DEG), 0, 1),
                     np.clip(dext / DEXTERITY_FULL, 0, 1),
                     np.clip((cap - req.clearance) / (CLEARANCE_FULL_MM * MM), 0, 1)], axis=1)
    quality = np.where(valid, rate.mean(1), -1.0)
    reachable = np.zeros(K, bool)
    ratings = np.full((K, len(RATINGS)), np.nan)
    best_q = np.full((K, n), np.nan)
    reasons = []
    raw = {"limit_deg": np.full(K, np.nan), "wrist_deg": np.full(K, np.nan), "clearance_mm": np.full(K, np.nan)}
    start = 0
    for k, size in enumerate(sizes):
        sl = slice(start, start + size)
        start += size
        if valid[sl].any():
            i = start - size + int(np.argmax(quality[sl]))
            reachable[k] = True
            ratings[k] = rate[i]
            best_q[k] = Q[i]
            raw["limit_deg"][k], raw["wrist_deg"][k] = margin[i] / DEG, wrist[i] / DEG
            raw["clearance_mm"][k] = clear[i] / MM if np.isfinite(clear[i]) else np.nan
            reasons.append("")
        elif not conv[sl].any():
            reasons.append("out of reach")
        elif not (conv[sl] & lim_ok[sl]).any():
            reasons.append("joint limits")
        elif not (conv[sl] & lim_ok[sl] & wr_ok[sl]).any():
            reasons.append("wrist singularity")
        else:
            reasons.append("collision")
    return ReachMap(reachable, ratings, tuple(reasons), best_q, raw)
