"""Per-sample evaluation of a joint path along a seam leg: tracking, axis error, clearance,
limits, wrist, self-collision. One function serves every planner (and later the RL rollout),
so their numbers are comparable."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.gates import PLAN, Tolerances, stats
from seamgen.gates import gates as gate_table
from seamgen.geometry.rotations import angle_between
from seamgen.geometry.seam import SeamLeg
from seamgen.units import DEG, MM


@dataclass(frozen=True)
class PathEval:
    leg: SeamLeg
    q: np.ndarray  # (M, n)
    tcp: np.ndarray  # (M, 4, 4)
    tracking: np.ndarray  # (M,) m, TCP to reference point
    axis_error: np.ndarray  # (M,) rad, nozzle axis to reference axis
    clearance: np.ndarray  # (M,) m, arm + gun vs body (capped at the scene's cutoff)
    closest_link: tuple[str, ...]
    nozzle_clearance: np.ndarray  # (M,) m
    limit_margin: np.ndarray  # (M,) rad, smallest distance of any joint to its limit
    limit_joint: np.ndarray  # (M,) index of that joint
    wrist: np.ndarray  # (M,) rad
    self_pairs: tuple[tuple[int, str, str], ...]  # (sample, link a, link b)

    @property
    def collisions(self) -> int:
        """Samples where anything touches: arm/gun or nozzle vs body, or self-collision."""
        bad = (self.clearance <= 0) | (self.nozzle_clearance <= 0)
        bad[[i for i, _, _ in self.self_pairs]] = True
        return int(bad.sum())


def evaluate_leg(wc, scene, leg: SeamLeg, q: np.ndarray, check_self: bool = True) -> PathEval:
    chain = wc.chain
    tcp = chain.fk(q)
    tracking = np.linalg.norm(tcp[:, :3, 3] - leg.frames[:, :3, 3], axis=1)
    axis_error = angle_between(tcp[:, :3, 2], leg.frames[:, :3, 2])
    dist, link_idx, nozzle = scene.clearance_batch(q)
    names = tuple(scene.link_names[i] for i in link_idx)
    margins = np.minimum(q - chain.lower, chain.upper - q)
    pairs = []
    if check_self:
        for i in range(len(q)):
            pairs.extend((i, a, b) for a, b in scene.self_collisions(q[i]))
    return PathEval(leg, q, tcp, tracking, axis_error, np.asarray(dist), names, np.asarray(nozzle),
                    margins.min(1), margins.argmin(1), chain.wrist_angle(q), tuple(pairs))


def first_failure(ev: PathEval, wc) -> tuple[int, str] | None:
    """The first sample that breaks a gate, and why (one line, mm/deg)."""
    p, pl = wc.cell.process, wc.cell.planner
    joint = wc.robot.joint_names
    self_at = {i: (a, b) for i, a, b in ev.self_pairs}
    for i in range(len(ev.q)):
        s = f"sample {i} (s = {ev.leg.s[i] / MM:.0f} mm)"
        if ev.tracking[i] > p.position_tolerance_mm * MM:
            why = f"TCP {ev.tracking[i] / MM:.2f} mm from the reference"
            if ev.limit_margin[i] < 1e-3:
                why += f" with {joint[ev.limit_joint[i]]} at its limit"
            return i, f"{s}: {why}"
        if ev.axis_error[i] > p.axis_tolerance_deg * DEG:
            return i, f"{s}: nozzle axis {ev.axis_error[i] / DEG:.2f} deg off the reference"
        if ev.clearance[i] <= 0:
            return i, f"{s}: {ev.closest_link[i]} collides with the body"
        if ev.nozzle_clearance[i] <= 0:
            return i, f"{s}: nozzle touches the body"
        if i in self_at:
            return i, f"{s}: self-collision {self_at[i][0]} - {self_at[i][1]}"
        if ev.clearance[i] < p.clearance_mm * MM:
            return i, (f"{s}: {ev.closest_link[i]} {ev.clearance[i] / MM:.1f} mm from the body "
                       f"(clearance {p.clearance_mm:g} mm)")
        if ev.limit_margin[i] < 0:
            return i, f"{s}: {joint[ev.limit_joint[i]]} outside its limits"
        if ev.wrist[i] < pl.wrist_min_deg * DEG:
            return i, f"{s}: wrist {ev.wrist[i] / DEG:.1f} deg from singular (min {pl.wrist_min_deg:g} deg)"
    return None


def feasible_speed(wc, ev: PathEval) -> dict:
    """Highest constant TCP speed the joints allow along the planned path of one leg
    (`seamgen.motion.timing.path_feasible_speed`: velocity, acceleration and path-shape
    jerk at constant speed, the limits `seamgen check` times with), on the path as check
    conditions it (`smooth_orientation`, motion.smoothing_mm) and on the raw path. Keys:
    feasible_speed_mm_s (conditioned; the raw one where conditioning fails),
    feasible_speed_raw_mm_s, feasible_limit {limit, joint, at_seam_mm}."""
    from seamgen.motion.assembly import AXIS_SHARE, MotionError, smooth_orientation
    from seamgen.motion.timing import Limits, path_feasible_speed

    chain, cell = wc.chain, wc.cell
    limits = Limits.from_cell(wc.robot, cell.motion)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ev.tcp[:, :3, 3], axis=0), axis=1))])
    if len(s) < 3 or np.any(np.diff(s) <= 1e-9):
        return {"feasible_speed_mm_s": None, "feasible_speed_raw_mm_s": None, "feasible_limit": None}
    raw = path_feasible_speed(chain, s, ev.q, limits)
    out = raw
    if len(ev.q) == len(ev.leg.s):
        try:
            qc, _ = smooth_orientation(chain, ev.q, ev.leg.frames[:, :3, 2], cell.motion.smoothing_mm * MM,
                                       AXIS_SHARE * cell.process.axis_tolerance_deg * DEG, f"seam {ev.leg.id!r}")
            out = path_feasible_speed(chain, s, qc, limits)
        except MotionError:
            pass
    at = float(np.interp(out["at_path_s"], s, ev.leg.s)) if len(s) == len(ev.leg.s) else out["at_path_s"]
    return {"feasible_speed_mm_s": out["speed_mm_s"], "feasible_speed_raw_mm_s": raw["speed_mm_s"],
            "feasible_limit": {"limit": out["limit"], "joint": out["joint"], "at_seam_mm": round(at / MM, 1)}}


def metrics(wc, evals: list[PathEval], planner: str, reasons: dict[str, str]) -> dict:
    """The contract's metrics.json keys for an untimed path (speed and cycle time stay null
    until `seamgen check` times it; per seam the feasible constant speed of the path)."""
    cat = lambda f: np.concatenate([getattr(e, f) for e in evals])  # noqa: E731
    seams = [{"id": e.leg.id, "length_mm": round(e.leg.length / MM, 2), "ok": reasons.get(e.leg.id, "") == "",
              "reason": reasons.get(e.leg.id, ""), **feasible_speed(wc, e)} for e in evals]
    for leg in wc.legs:  # legs without a path at all
        if leg.id not in {e.leg.id for e in evals}:
            seams.append({"id": leg.id, "length_mm": round(leg.length / MM, 2), "ok": False, "reason": reasons.get(leg.id, "no path")})
    m = {"planner": planner}
    if evals:
        m.update({
            "tracking_error_mm": stats(cat("tracking"), MM),
            "axis_error_deg": stats(cat("axis_error"), DEG),
            "speed_deviation_pct": None,
            "min_clearance_mm": round(float(cat("clearance").min() / MM), 3),
            "min_nozzle_clearance_mm": round(float(cat("nozzle_clearance").min() / MM), 3),
            "collisions": int(sum(e.collisions for e in evals)),
            "joint_limit_margin_deg": round(float(cat("limit_margin").min() / DEG), 3),
            "min_wrist_angle_deg": round(float(cat("wrist").min() / DEG), 3),
            "cycle_time_s": None,
        })
    m["seams"] = seams
    return m


def gates(wc, m: dict) -> dict[str, bool]:
    """Quality gates of an untimed path (seamgen.gates.PLAN); every one must hold for exit 0."""
    if "tracking_error_mm" not in m:  # no path for any seam
        return {"all_seams_ok": False}
    return gate_table(m, Tolerances.from_cell(wc.cell), PLAN)
