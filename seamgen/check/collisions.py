"""The continuous collision checks of a timed trajectory (seamgen.collision.certify: body
clearance of the arm, gun and nozzle, and the checked link pairs, proven between samples),
turned into `Failure`s and the collision metrics."""

from __future__ import annotations

import time

import numpy as np

from seamgen.check.samples import Failure, spans
from seamgen.collision.certify import MotionBound, body_measure, certify, self_measure
from seamgen.collision.scene import CUTOFF_M
from seamgen.motion.trajectory import Trajectory
from seamgen.units import MM


def _leg_at(traj: Trajectory, t) -> np.ndarray:
    i = np.clip(np.searchsorted(traj.t, t, side="right") - 1, 0, len(traj.t) - 1)
    return traj.leg[i]


def check_collisions(wc, traj: Trajectory, scene) -> tuple[dict, list[Failure]]:
    """Continuous body and self-collision checks (seamgen.collision.certify). Returns
    (values, failures)."""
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
        for i, j in spans(mask, legs):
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
