"""The free-space test of the PTP planner (seamgen.motion.assembly.plan_ptp): a joint-space
segment is free when the arm and gun keep clearance_mm + PTP_MARGIN_M from the body, the
nozzle keeps PTP_MARGIN_M and no checked link pair is in contact, checked densely enough
along the segment by the motion bound of seamgen.collision.certify: no part moves more
than 2 PTP_MARGIN_M between checked points, so a part that keeps PTP_MARGIN_M at both ends
of such a step cannot touch the body in between (the nozzle included: a nozzle that only
"does not touch" at the points could graze the body between them)."""

from __future__ import annotations

import numpy as np

from seamgen.collision.certify import MotionBound, self_measure
from seamgen.units import MM

PTP_MARGIN_M = 0.005  # PTP planning keeps this much more than clearance_mm, checked every 2x this of motion


class FreeSpace:
    """The collision test `plan_ptp` uses: arm and gun at least clearance_mm + PTP_MARGIN_M
    from the body (boolean FCL tests of inflated hulls), the nozzle at least PTP_MARGIN_M,
    no link pair in contact. A segment is bisected until no part moves more than
    2 PTP_MARGIN_M between neighbouring checked points (MotionBound), level by level, and
    rejected at the first point that is not free."""

    def __init__(self, wc, scene, pairs):
        self.scene = scene
        self.clear = wc.cell.process.clearance_mm * MM + PTP_MARGIN_M
        self.bound = MotionBound(wc.chain, scene.parts, [list(range(len(scene.parts)))])
        self._self = self_measure(scene, pairs) if pairs else None
        self.evaluations = 0

    def free(self, Q, clear: float | None = None, nozzle: float = PTP_MARGIN_M) -> np.ndarray:
        """(N,) bool: arm and gun at least `clear` (default clearance_mm + PTP_MARGIN_M) from
        the body, the nozzle at least `nozzle` (a curve into the seam passes 0: it ends at
        the standoff), no link pair in contact."""
        Q = np.atleast_2d(Q)
        self.evaluations += len(Q)
        ok = self.scene.within(Q, self.clear if clear is None else clear, nozzle_margin=nozzle)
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
