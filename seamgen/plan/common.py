"""What the classical planners share: the result type and the reachability pre-check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.errors import UnreachableError
from seamgen.units import MM


@dataclass(frozen=True)
class LegPlan:
    leg_id: str
    q: np.ndarray | None  # (M, n) joint path, None when no path was found
    reason: str  # "" when the planner considers the leg feasible


def check_reachable(wc) -> None:
    """Bad input, not a planning failure: a seam point no joint solution reaches at all
    (the nozzle axis may rotate freely). Checks the start, middle and end of every leg."""
    chain = wc.chain
    for leg in wc.legs:
        for i in sorted({0, len(leg.s) // 2, len(leg.s) - 1}):
            T = leg.frames[i]
            S = chain.seeds(T)
            r = chain.ik(np.broadcast_to(T, (len(S), 4, 4)), S, iters=150, tol_pos=1e-5, tol_rot=1e-4, free_axis=True,
                         until_any=True)
            if not r.ok.any():
                d = float(np.linalg.norm(T[:3, 3] - chain.base[:3, 3]))
                raise UnreachableError(
                    f"seam {leg.id!r} is unreachable by robot {chain.robot.name!r}: no joint solution at "
                    f"s = {leg.s[i] / MM:.0f} mm (point {np.round(T[:3, 3] / MM, 1).tolist()} mm, "
                    f"{d:.2f} m from the robot base; best miss {r.pos_err.min() / MM:.0f} mm)", "seams")
