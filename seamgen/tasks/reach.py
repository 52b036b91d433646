"""Is a task's placement one the robot reaches? Two tests on a resolved Workcell:

- the placement test of `seamgen place` (seamgen.place.reach.reach_map with the collision
  scene) on up to SCORED_SAMPLES samples spread over the seams: every one reached by a
  valid solution (converged IK, joint-limit margin, wrist off its singularity, arm and gun
  `clearance_mm` from the body, the nozzle off it), rotation about the nozzle axis free;
- every seam sample has an IK solution at its nozzle pose (what `seamgen plan` checks at
  the start, middle and end of each leg, seamgen.plan.common.check_reachable, at every
  sample, with its tolerances), warm-started from the scored samples' solutions.

A family's nominal placement that fails the first test is replaced by the placement search
of `seamgen place` (seamgen.place, the same rule and score)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.units import MM

SCORED_SAMPLES = 40
IK_ITERS, IK_TOL_POS, IK_TOL_ROT = 150, 1e-5, 1e-4  # as check_reachable


@dataclass(frozen=True)
class Reach:
    scored: int  # samples the placement test rated
    reached: int  # of them reached by a valid solution
    score: float  # the reach score of seamgen place (docs/placement.md)
    binds: str
    samples: int  # every seam sample
    ik_ok: int  # of them with an IK solution
    missed: tuple[str, ...]  # 'leg s = .. mm' of samples without one (at most 8)
    lowest_mm: float  # the body's lowest point in the world (the floor is z = 0)

    @property
    def placement_ok(self) -> bool:
        return self.reached == self.scored and self.lowest_mm >= 0.0

    @property
    def ok(self) -> bool:
        return self.placement_ok and self.ik_ok == self.samples

    def summary(self) -> dict:
        return {"scored_samples": self.scored, "reached": self.reached, "score": round(self.score, 4),
                "binds": self.binds, "samples": self.samples, "samples_with_ik": self.ik_ok,
                "body_lowest_z_mm": round(self.lowest_mm, 1)}


def assess(wc) -> Reach:
    """Both tests on the workcell (its body placed, its seams resolved)."""
    from seamgen.collision.scene import CollisionScene
    from seamgen.place.reach import Requirements, reach_map
    from seamgen.place.search import evenly

    chain = wc.chain
    frames = np.concatenate([leg.frames for leg in wc.legs])
    labels = [(leg.id, float(s)) for leg in wc.legs for s in leg.s]
    idx = evenly(len(frames), SCORED_SAMPLES)
    scene = CollisionScene(chain, wc.body, wc.cell.tool)
    m = reach_map(chain, frames[idx], Requirements.from_cell(wc.cell), scene=scene)
    # every sample, warm-started from the nearest scored sample that has a solution
    have = np.nonzero(~np.isnan(m.q[:, 0]))[0]
    if len(have):
        near = have[np.argmin(np.abs(idx[have][None, :] - np.arange(len(frames))[:, None]), axis=1)]
        q0 = m.q[near]
        r = chain.ik(frames, q0, iters=IK_ITERS, tol_pos=IK_TOL_POS, tol_rot=IK_TOL_ROT, free_axis=True)
        ok = np.asarray(r.ok).copy()
    else:
        ok = np.zeros(len(frames), bool)
    rest = np.nonzero(~ok)[0]
    if len(rest):  # the rest from every branch, as check_reachable does, in one batch
        S = [chain.seeds(frames[i]) for i in rest]
        owner = np.repeat(rest, [len(x) for x in S])
        r = chain.ik(frames[owner], np.vstack(S), iters=IK_ITERS, tol_pos=IK_TOL_POS, tol_rot=IK_TOL_ROT,
                     free_axis=True)
        ok[np.unique(owner[np.asarray(r.ok)])] = True
    missed = tuple(f"{labels[i][0]} s = {labels[i][1] / MM:.0f} mm" for i in np.nonzero(~ok)[0][:8])
    return Reach(len(idx), int(m.reachable.sum()), float(m.score), m.binds(), len(frames), int(ok.sum()), missed,
                 float(wc.body.vertices[:, 2].min() / MM))
