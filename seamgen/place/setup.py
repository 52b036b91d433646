"""From a bare body and its seams to a placed body: the seam samples in the body frame,
the placement search, the samples no placement reaches, and the reach map as rows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.errors import PlacementError
from seamgen.place.reach import RATINGS
from seamgen.place.search import Constraints, Placement, place
from seamgen.units import MM

MAX_NAMED = 8  # unreachable samples named in the error message


@dataclass(frozen=True, eq=False)
class BodySetup:
    placement: Placement
    labels: tuple[tuple[str, float], ...]  # (leg id, s m) of every concatenated seam sample

    def sample_rows(self) -> list[dict]:
        """The reach map: one row per scored seam sample (leg, s, reachable, why not,
        ratings and raw margins of its best solution)."""
        p = self.placement
        m = p.reach
        rows = []
        for j, i in enumerate(p.samples):
            leg, s = self.labels[i]
            r = {"leg": leg, "s_mm": round(s / MM, 1), "reachable": bool(m.reachable[j]), "reason": m.reasons[j]}
            for k, name in enumerate(RATINGS):
                v = m.ratings[j, k]
                r[name] = None if np.isnan(v) else round(float(v), 4)
            for k, v in m.margins.items():
                r[k] = None if np.isnan(v[j]) else round(float(v[j]), 2)
            rows.append(r)
        return rows

    def summary(self) -> dict:
        """What RUN/metrics.json keeps of the placement (setup.placement): score, reachable
        share, what binds, the side rule, wall time, the reach map rows."""
        p = self.placement
        return {"score": round(p.score, 4), "reachable": round(p.reach.share, 4), "binds": p.binds, "side": p.side,
                "candidates": p.candidates, "rejected": dict(p.rejected), "wall_s": round(p.wall_s, 2),
                "map": self.sample_rows()}

    def unreachable(self) -> list[dict]:
        return [r for r in self.sample_rows() if not r["reachable"]]


def seam_samples(seams, mesh_body, process):
    """(frames (N, 4, 4), normals (N, 3), labels) of every seam sample in the body frame."""
    from seamgen.geometry.seam import build_legs

    legs = [leg for s in seams for leg in build_legs(s, mesh_body, np.eye(4), process)]
    frames = np.concatenate([leg.frames for leg in legs])
    normals = np.concatenate([leg.normal for leg in legs])
    labels = tuple((leg.id, float(s)) for leg in legs for s in leg.s)
    return frames, normals, labels


def place_body(chain, mesh_body, seams, cell, constraints: Constraints = Constraints(),
               require: bool = True, body_R: np.ndarray | None = None) -> BodySetup:
    """Place the body for `chain` (body_R: its roll and pitch, kept); with require, a
    placement that leaves seam samples out of reach is a PlacementError naming them (exit 1)."""
    frames, normals, labels = seam_samples(seams, mesh_body, cell.process)
    setup = BodySetup(place(chain, frames, normals, mesh_body, cell, cell.tool, constraints, body_R), labels)
    bad = setup.unreachable()
    if require and bad:
        named = ", ".join(f"{r['leg']} s = {r['s_mm']:.0f} mm ({r['reason']})" for r in bad[:MAX_NAMED])
        more = f" and {len(bad) - MAX_NAMED} more" if len(bad) > MAX_NAMED else ""
        hint = ""
        if all(r["reason"] == "collision" for r in bad):
            hint = ("; every pose that reaches them brings the arm, gun or nozzle into the body: the tool may "
                    "need another shape (give the cell's tool with `seamgen place --template CELL` or a cell file)")
        raise PlacementError(f"no placement lets robot {chain.robot.name!r} reach every seam sample: "
                             f"{len(bad)} of {len(setup.placement.samples)} scored samples are not reached at the best "
                             f"one (score {setup.placement.score:.2f}): {named}{more}{hint}", "seams")
    return setup
