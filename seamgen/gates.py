"""The quality gates of every stage, written once: a gate is a predicate over the stage's
metrics (the metrics.json / verify.json values, in mm, deg, %) and the cell's tolerances.

`gates(metrics, tol, names, **facts)` evaluates the gates `names` in that order (the order
of metrics.json "gates" and verify.json "gates"). A fact is a boolean the metrics do not
hold (the program's frames match, every seam was timed): a fact named like a predicate is
AND-ed with it, a fact without a predicate is the gate itself.

| stage | gates (`PLAN`, `CHECK`, `VERIFY`) |
|---|---|
| plan (untimed path) | tracking, axis, collisions, clearance, joint_limits, wrist, all_seams_ok |
| check (timed trajectory) | speed, collisions, clearance, joint_limits, joint_dynamics, wrist, tracking, axis, all_seams_timed |
| verify (program vs run) | frames, reachable, tracking, axis, coverage, speed, collisions, clearance, joint_limits, joint_velocity |

With speed-proportional dosing (the cell's `process.dosing`, the default) the gate `bead`
takes the place of `speed` (`for_dosing`): the bead within `bead_tolerance_pct` of the
nominal and the TCP speed never below `min_speed_pct` of the process speed while sealing.
`dosing: constant` keeps the constant-speed gate.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

LIMIT_RTOL = 1e-6  # relative slack on the joint limits (floating point)
TRACK_MEAN_MM = 0.3  # verify: mean tracking error of the program against the checked path
TRACK_MAX_MM = 0.5  # verify: max tracking error (or the cell's position tolerance, if smaller)


def stats(x: np.ndarray, scale: float) -> dict | None:
    """mean / p95 / max of x in units of `scale` (None for no samples): the metrics.json form."""
    x = np.asarray(x) / scale
    if x.size == 0:
        return None
    return {"mean": round(float(x.mean()), 4), "p95": round(float(np.percentile(x, 95)), 4), "max": round(float(x.max()), 4)}


PLAN = ("tracking", "axis", "collisions", "clearance", "joint_limits", "wrist", "all_seams_ok")
CHECK = ("speed", "collisions", "clearance", "joint_limits", "joint_dynamics", "wrist", "tracking", "axis",
         "all_seams_timed")
VERIFY = ("frames", "reachable", "tracking", "axis", "coverage", "speed", "collisions", "clearance", "joint_limits",
          "joint_velocity")


def for_dosing(names: tuple[str, ...], dosing: str) -> tuple[str, ...]:
    """The gate names of a stage for the cell's dosing: `bead` in the place of `speed` when
    the dosing follows the speed."""
    return tuple("bead" if n == "speed" and dosing == "speed_proportional" else n for n in names)


@dataclass(frozen=True)
class Tolerances:
    """The gate tolerances of a cell (mm, deg, %). tracking_max_mm is the position tolerance;
    tracking_mean_mm, when set, bounds the mean tracking error too (verify)."""

    tracking_max_mm: float
    axis_deg: float
    clearance_mm: float
    speed_pct: float
    wrist_min_deg: float
    tracking_mean_mm: float | None = None
    bead_pct: float = 5.0
    min_speed_pct: float = 50.0

    @classmethod
    def from_cell(cls, cell) -> "Tolerances":
        p = cell.process
        return cls(tracking_max_mm=p.position_tolerance_mm, axis_deg=p.axis_tolerance_deg,
                   clearance_mm=p.clearance_mm, speed_pct=cell.motion.speed_tolerance_pct,
                   wrist_min_deg=cell.planner.wrist_min_deg, bead_pct=p.bead_tolerance_pct,
                   min_speed_pct=p.min_speed_pct)

    def against_path(self) -> "Tolerances":
        """The tolerances of a program against the checked path it was made from: tracking
        mean <= TRACK_MEAN_MM and max <= TRACK_MAX_MM (the position tolerance if smaller)."""
        return dataclasses.replace(self, tracking_max_mm=min(TRACK_MAX_MM, self.tracking_max_mm),
                                   tracking_mean_mm=min(TRACK_MEAN_MM, self.tracking_max_mm))


def _tracking(m: dict, tol: Tolerances) -> bool:
    s = m["tracking_error_mm"]
    return s is not None and s["max"] <= tol.tracking_max_mm and (
        tol.tracking_mean_mm is None or s["mean"] <= tol.tracking_mean_mm)


def _max_within(key: str, limit: Callable[[Tolerances], float]) -> Callable[[dict, Tolerances], bool]:
    """metrics[key] is a {mean, ..., max} and its max is within the limit."""
    return lambda m, tol: m[key] is not None and m[key]["max"] <= limit(tol)


PREDICATES: dict[str, Callable[[dict, Tolerances], bool]] = {
    "tracking": _tracking,
    "axis": _max_within("axis_error_deg", lambda tol: tol.axis_deg),
    "speed": _max_within("speed_deviation_pct", lambda tol: tol.speed_pct),
    "bead": lambda m, tol: (m["bead_deviation_pct"] is not None and m["bead_deviation_pct"]["max"] <= tol.bead_pct
                            and m["min_speed_pct"] is not None and m["min_speed_pct"] >= tol.min_speed_pct),
    "collisions": lambda m, tol: m["collisions"] == 0,
    "clearance": lambda m, tol: m["min_clearance_mm"] >= tol.clearance_mm,
    "joint_limits": lambda m, tol: m["joint_limit_margin_deg"] >= 0,
    "joint_dynamics": lambda m, tol: all(u <= 1 + LIMIT_RTOL for u in m["limit_utilisation"].values()),
    "joint_velocity": lambda m, tol: m["velocity_use"] <= 1 + LIMIT_RTOL,
    # on Cartesian samples; none (a program of PTPs only) is no wrist to check
    "wrist": lambda m, tol: m["min_wrist_angle_deg"] is None or m["min_wrist_angle_deg"] >= tol.wrist_min_deg,
    "all_seams_ok": lambda m, tol: all(s["ok"] for s in m["seams"]),
}


def gates(metrics: dict, tol: Tolerances, names: tuple[str, ...], **facts: bool) -> dict[str, bool]:
    """{gate: passed} for the gates `names`, in that order (module docstring)."""
    out = {}
    for name in names:
        ok = PREDICATES[name](metrics, tol) if name in PREDICATES else True
        if name in facts:
            ok = ok and bool(facts[name])
        elif name not in PREDICATES:
            raise KeyError(f"gate {name!r} has no predicate and no fact")
        out[name] = bool(ok)
    return out
