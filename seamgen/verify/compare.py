"""Checking the interpreted program and comparing it with its run.

* Checking: the interpreted samples form a seamgen Trajectory (one leg per step, leg names
  "FILE:LINE"); the collision and clearance check of `seamgen check` (check_collisions) and
  its joint-limit and joint-velocity checks (check_samples) run on it. Acceleration and
  jerk are not checked: with LINs that start at full speed and no acceleration planning
  they are not what a controller does.
* Comparing with the run (RUN/trajectory.npz, gun-on part): tracking (distance from every
  gun-on program sample to the checked gun-on TCP polyline, `beads`,
  `nearest_on_polylines`), axis (angle between the nozzle axes there), coverage (every
  checked gun-on sample near the program's gun-on path), sealing speed (TCP speed while
  the gun is on, `tcp_speed`, vs the process speed), the bead (seamgen.verify.bead: the
  flow signal the program writes, the cell's dosing unit, vs the cell's nominal bead).
* Frames: the program's tool and robot base against the cell's (`frame_violations`).

The gates are seamgen.gates.VERIFY (`bead` in the place of `speed` with speed-proportional
dosing, gates.for_dosing), with the tracking tolerances of a program against its checked
path (Tolerances.against_path)."""

from __future__ import annotations

import dataclasses

import numpy as np

from seamgen.gates import VERIFY, Tolerances, for_dosing, gates
from seamgen.geometry.rotations import angle_between, rotation_log
from seamgen.motion.trajectory import Trajectory
from seamgen.program.image import ProgramImage, Step
from seamgen.units import DEG, MM
from seamgen.verify.bead import bead_violations
from seamgen.verify.controller import Interpretation
from seamgen.verify.read import frame_line
from seamgen.verify.violation import Violation, in_printing_order

TOOL_TOL_MM = 0.05  # program tool / robot base vs the cell's: a difference beyond this is a violation
TOOL_TOL_DEG = 0.05


def frame_diff(A, B) -> tuple[float, float]:
    """(position difference m, rotation angle rad) between two 4x4 frames."""
    dp = float(np.linalg.norm(A[:3, 3] - B[:3, 3]))
    da = float(np.linalg.norm(rotation_log(A[:3, :3].T @ B[:3, :3])))
    return dp, da


# -- comparison with the checked path -----------------------------------------------------
def beads(traj: Trajectory) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The gun-on stretches of a trajectory as polylines: (positions (N, 3), unit nozzle
    axes (N, 3), sample index, -1 for the interpolated switching points), each from the
    exact gun-on instant to the exact gun-off instant."""
    out = []
    t, P, Z = traj.t, traj.tcp[:, :3, 3], traj.tcp[:, :3, 2]
    if len(t) < 2:
        return out

    def at(x):
        k = int(np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2))
        w = float(np.clip((x - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)) if t[k + 1] > t[k] else 0.0
        z = (1 - w) * Z[k] + w * Z[k + 1]
        return (1 - w) * P[k] + w * P[k + 1], z / np.linalg.norm(z)

    for a, b in zip(traj.gun_on_t, traj.gun_off_t):
        idx = np.flatnonzero((t > a) & (t < b))
        pa, za = at(a)
        pb, zb = at(b)
        out.append((np.vstack([pa, P[idx], pb]), np.vstack([za, Z[idx], zb]), np.concatenate([[-1], idx, [-1]])))
    return out


def nearest_on_polylines(X: np.ndarray, lines, chunk: int = 256):
    """For points X (M, 3): distance to the union of polylines, the interpolated unit axis
    at the nearest point, the polyline and the segment of it."""
    A, B, ZA, ZB, own, si = [], [], [], [], [], []
    for n, (pts, zs, _) in enumerate(lines):
        if len(pts) == 1:
            pts, zs = np.vstack([pts, pts]), np.vstack([zs, zs])
        A.append(pts[:-1])
        B.append(pts[1:])
        ZA.append(zs[:-1])
        ZB.append(zs[1:])
        own.append(np.full(len(pts) - 1, n))
        si.append(np.arange(len(pts) - 1))
    M = len(X)
    if not A or M == 0:
        return np.full(M, np.inf), np.full((M, 3), np.nan), np.full(M, -1), np.full(M, -1)
    A, B, ZA, ZB = np.vstack(A), np.vstack(B), np.vstack(ZA), np.vstack(ZB)
    own, si = np.concatenate(own), np.concatenate(si)
    D = B - A
    L2 = np.maximum((D * D).sum(1), 1e-30)
    dist, best, frac = np.empty(M), np.empty(M, int), np.empty(M)
    for c in range(0, M, chunk):
        x = X[c:c + chunk]
        w = np.clip(np.einsum("msk,sk->ms", x[:, None, :] - A[None], D) / L2, 0.0, 1.0)
        d2 = ((A[None] + w[..., None] * D[None] - x[:, None, :]) ** 2).sum(-1)
        k = d2.argmin(1)
        r = np.arange(len(x))
        best[c:c + chunk], dist[c:c + chunk], frac[c:c + chunk] = k, np.sqrt(d2[r, k]), w[r, k]
    z = (1 - frac)[:, None] * ZA[best] + frac[:, None] * ZB[best]
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
    return dist, z, own[best], si[best]


def tcp_speed(traj: Trajectory, arc_factor: np.ndarray | None = None) -> np.ndarray:
    """(K,) TCP speed over the interval ending at each sample (m/s; 0 for the first): the
    chord between two samples / their time, x arc_factor (Interpretation.arc_factor: the
    commanded path's length over that interval / its chord, so that a blend's curve is not
    read as a slow-down of the chords cutting it)."""
    v = np.zeros(len(traj.t))
    if len(traj.t) > 1:
        v[1:] = np.linalg.norm(np.diff(traj.tcp[:, :3, 3], axis=0), axis=1) / np.diff(traj.t)
    if arc_factor is not None and len(arc_factor) == len(v):
        v = v * arc_factor
    return v


def frame_violations(image: ProgramImage, wc, files: dict[str, str] | None) -> tuple[bool, list[Violation]]:
    """The program's tool and robot base against the cell's: (within TOOL_TOL_MM / TOOL_TOL_DEG,
    a 'frames' violation for each that is not)."""
    from seamgen.program.motionlist import controller_tool

    viol: list[Violation] = []
    first_file = image.steps[0].file
    frames_ok = True
    for name, T_prog, T_cell in (("TOOL", image.tool, controller_tool(wc.chain)),
                                 ("ROBROOT", image.robroot, wc.chain.base)):
        if T_prog is None:
            continue
        file, line = frame_line(files, image.fmt, name) or (first_file, 0)
        dp, da = frame_diff(np.asarray(T_prog, float), T_cell)
        if dp > TOOL_TOL_MM * MM or da > TOOL_TOL_DEG * DEG:
            frames_ok = False
            what = ("tool (TCP in the flange) differs from the cell's" if name == "TOOL"
                    else "robot base differs from the cell's")
            by_angle = da / (TOOL_TOL_DEG * DEG) > dp / (TOOL_TOL_MM * MM)
            value, limit, unit = (da / DEG, TOOL_TOL_DEG, "deg") if by_angle else (dp / MM, TOOL_TOL_MM, "mm")
            use = "tool is the real nozzle" if name == "TOOL" else "placement is used"
            viol.append(Violation("frames", file, line, name, what, value, limit, unit, 0.0,
                                  f"{dp / MM:.3f} mm and {da / DEG:.3f} deg; the cell's {use}"))
    return frames_ok, viol


def compare(image: ProgramImage, wc, reference: Trajectory, interp: Interpretation, scene=None,
            files: dict[str, str] | None = None) -> tuple[dict, dict, list[Violation]]:
    """Check the interpretation of a ProgramImage and compare it with the checked trajectory
    of its run (files: the program text, to name the line of a tool mismatch). Returns
    (metrics, gates, violations in printing order)."""
    from seamgen.check import CUTOFF_M, check_collisions, check_samples, spans
    from seamgen.collision.scene import CollisionScene
    from seamgen.motion.timing import Limits
    from seamgen.gates import stats

    proc, mot = wc.cell.process, wc.cell.motion
    tol = Tolerances.from_cell(wc.cell).against_path()
    steps = image.steps
    frames_ok, viol = frame_violations(image, wc, files)
    viol += interp.violations
    traj = interp.trajectory
    K = traj.n_samples

    def step_at(k) -> Step:
        return steps[int(traj.leg[k])]

    def add_spans(kind, mask, score, value, limit, unit, what, detail=None):
        for i, j in spans(mask):
            k = i + int(np.argmax(score[i:j + 1]))
            st = step_at(k)
            viol.append(Violation(kind, st.file, st.line, st.label, what(k) if callable(what) else what,
                                  float(value[k]), float(limit), unit, float(traj.t[k]), detail(i, j) if detail else ""))

    # the checks of `seamgen check` on the interpreted samples
    limits = Limits.from_cell(wc.robot, mot)
    if scene is None:
        scene = CollisionScene(wc.chain, wc.body, wc.cell.tool, cutoff=CUTOFF_M)
    quiet = dataclasses.replace(traj, gun=np.zeros(K, bool))  # speed and tracking are compared below
    v_s, f_s = check_samples(wc, quiet, limits, {"passes": []})
    v_c, f_c = check_collisions(wc, traj, scene)
    whats = {"collision": "{} - body collision", "clearance": "{} - body clearance", "nozzle": "nozzle - body contact",
             "self_collision": "self-collision {}", "joint_limit": "{} beyond its limit", "velocity": "{} velocity"}
    for f in f_s + f_c:
        if f.kind not in whats:  # acceleration, jerk: no acceleration planning here; wrist: not a gate
            continue
        k = int(np.clip(np.searchsorted(traj.t, f.t + 1e-12, side="right") - 1, 0, K - 1))
        st = step_at(k)
        parts = " - ".join(f.parts) if f.kind == "self_collision" else (f.parts[0] if f.parts else "")
        viol.append(Violation(f.kind, st.file, st.line, st.label, whats[f.kind].format(parts), f.value, f.limit,
                              f.unit, float(traj.t[k]), f"t {f.t0:.3f}-{f.t1:.3f} s"))
    vel_use = float(np.max(np.abs(traj.qd) / limits.velocity)) if K else 0.0
    # comparison with the checked gun-on path
    tol_max, tol_mean = tol.tracking_max_mm, tol.tracking_mean_mm
    ref_beads = beads(reference)
    g = traj.gun
    gi = np.flatnonzero(g)
    track = np.zeros(K)
    axis = np.zeros(K)
    vref = np.full(K, proc.speed_mm_s * MM)
    if len(gi):
        d, z, own, seg = nearest_on_polylines(traj.tcp[gi, :3, 3], ref_beads)
        none = ~np.isfinite(d)
        track[gi] = np.where(none, 1.0, d)  # no checked bead at all: 1 m
        axis[gi] = np.where(none, np.pi, angle_between(traj.tcp[gi, :3, 2], np.nan_to_num(z)))
        for m, k in enumerate(gi):  # the process speed of the nearest checked samples (per-point speeds)
            if own[m] < 0:
                continue
            idx = ref_beads[own[m]][2]
            vals = [reference.v_ref[x] for x in (idx[seg[m]], idx[seg[m] + 1]) if x >= 0 and np.isfinite(reference.v_ref[x])]
            if vals:
                vref[k] = float(np.mean(vals))
    add_spans("tracking", g & (track > tol_max * MM), track, track / MM, tol_max, "mm",
          "tracking error (distance to the checked path)")
    add_spans("axis", g & (axis > proc.axis_tolerance_deg * DEG), axis, axis / DEG, proc.axis_tolerance_deg, "deg",
          "nozzle axis error (vs the checked path)")
    tr_stats = stats(track[gi], MM) if len(gi) else None
    ax_stats = stats(axis[gi], DEG) if len(gi) else None
    if tr_stats and tr_stats["mean"] > tol_mean:
        k = int(gi[np.argmax(track[gi])])
        st = step_at(k)
        viol.append(Violation("tracking", st.file, st.line, st.label, "mean tracking error", tr_stats["mean"], tol_mean,
                              "mm", float(traj.t[k]), "over all gun-on samples; the worst sample's motion is named"))
    # coverage: every checked gun-on sample near the program's gun-on path
    prog_beads = beads(traj)
    R = np.vstack([b[0] for b in ref_beads]) if ref_beads else np.zeros((0, 3))
    R_t = np.concatenate([np.where(b[2] >= 0, reference.t[np.maximum(b[2], 0)], np.nan) for b in ref_beads]) \
        if ref_beads else np.zeros(0)
    cov_d, _, cov_own, cov_seg = nearest_on_polylines(R, prog_beads)
    cov_bad = cov_d > tol_max * MM
    for i, j in spans(cov_bad):
        score = np.where(np.isfinite(cov_d[i:j + 1]), cov_d[i:j + 1], 1e9)
        k = i + int(np.argmax(score))
        if cov_own[k] >= 0:
            # the motion of the nearest gun-on segment, or the one before it (whose target
            # is that motion's start point), whichever has its target nearer the worst
            # uncovered sample: a moved point names its own LIN, a gap the LIN that bridges it
            idx = prog_beads[cov_own[k]][2]
            ks = idx[cov_seg[k] + 1] if idx[cov_seg[k] + 1] >= 0 else idx[cov_seg[k]]
            if ks < 0:
                ks = int(gi[0]) if len(gi) else 0
            s_near = int(traj.leg[ks])
            ends = [int(np.flatnonzero(traj.leg == s)[-1]) for s in (s_near, s_near - 1)
                    if s >= 0 and (traj.leg == s).any()]
            ks = min(ends, key=lambda e: float(np.linalg.norm(traj.tcp[e, :3, 3] - R[k])))
        else:  # no gun-on program path at all: the motion that passes nearest to the missing point
            ks = int(np.argmin(np.linalg.norm(traj.tcp[:, :3, 3] - R[k], axis=1)))
        st = step_at(int(ks))
        tt = R_t[i:j + 1][np.isfinite(R_t[i:j + 1])]
        span = f" (t {tt[0]:.3f}-{tt[-1]:.3f} s of the checked run)" if len(tt) else ""
        viol.append(Violation("coverage", st.file, st.line, st.label, "checked bead not covered by the gun-on path",
                              float(cov_d[k] / MM) if np.isfinite(cov_d[k]) else float("inf"), tol_max, "mm",
                              float(traj.t[int(ks)]), f"{int(cov_bad[i:j + 1].sum())} checked gun-on samples{span} "
                              f"farther than {tol_max:g} mm from it"))
    # sealing speed while the gun is on
    v = tcp_speed(traj, interp.arc_factor)
    dev = np.where(g, np.abs(v - vref) / vref * 100.0, 0.0)
    proportional = proc.dosing == "speed_proportional"
    if not proportional:  # constant dosing: the bead is right only at the process speed
        add_spans("speed", g & (dev > mot.speed_tolerance_pct), dev, dev, mot.speed_tolerance_pct, "%",
                  lambda k: f"sealing speed {v[k] / MM:.1f} mm/s, process {vref[k] / MM:g} mm/s"
                  + (" (gun open during a PTP)" if step_at(k).kind == "ptp" else ""))
    # the bead from the flow signal the program writes
    ref_t = interp.step_ref if interp.step_ref is not None else interp.step_start
    bead = bead_violations(image, wc, traj, ref_t, v, vref, report=proportional)
    viol += bead["violations"]
    finite_cov = cov_d[np.isfinite(cov_d)]
    metrics = {
        "tracking_error_mm": tr_stats,
        "axis_error_deg": ax_stats,
        "coverage": {"checked_samples": int(len(R)), "uncovered_samples": int(cov_bad.sum()),
                     "max_gap_mm": (round(float(finite_cov.max()) / MM, 4) if len(finite_cov) == len(R) and len(R)
                                    else None)},
        "speed_deviation_pct": ({"mean": round(float(dev[gi].mean()), 4), "max": round(float(dev[gi].max()), 4)}
                                if len(gi) else None),
        "bead_deviation_pct": bead["deviation"],
        "min_speed_pct": bead["min_speed_pct"],
        "flow": bead["flow"],
        "speed_runs": [r.to_dict() for r in interp.runs],
        "min_clearance_mm": v_c["min_clearance_mm"],
        "min_clearance_link": v_c["min_clearance_link"],
        "min_nozzle_clearance_mm": v_c["min_nozzle_clearance_mm"],
        "min_self_distance_mm": v_c["min_self_distance_mm"],
        "collisions": v_c["collisions"],
        "joint_limit_margin_deg": v_s["joint_limit_margin_deg"],
        "velocity_use": round(vel_use, 4),
        "min_wrist_angle_deg": v_s["min_wrist_angle_deg"],
        "cycle_time_s": round(traj.duration, 3),
        "reference_cycle_time_s": round(reference.duration, 3),
        "gun_on_s": [round(float(x), 4) for x in traj.gun_on_t],
        "gun_off_s": [round(float(x), 4) for x in traj.gun_off_t],
        "steps": {"ptp": sum(s.kind == "ptp" for s in steps), "lin": sum(s.kind == "lin" for s in steps),
                  "gun_switches": len(image.guns)},
        "samples": K,
        "ipo_cycle_ms": mot.ipo_cycle_ms,
        "collision_check": v_c["collision_check"],
        "limits": {"tracking_mean_mm": tol_mean, "tracking_max_mm": tol_max, "coverage_mm": tol_max,
                   "axis_deg": proc.axis_tolerance_deg, "speed_pct": mot.speed_tolerance_pct,
                   "bead_pct": proc.bead_tolerance_pct, "min_speed_pct": proc.min_speed_pct,
                   "clearance_mm": proc.clearance_mm, "velocity_deg_s": np.round(limits.velocity / DEG, 3).tolist()},
    }
    interp_kinds = {x.kind for x in interp.violations}
    passed = gates({**metrics, "velocity_use": vel_use}, tol, for_dosing(VERIFY, proc.dosing),  # the unrounded use
                   frames=frames_ok,
                   reachable=not ({"unreachable", "configuration", "configuration flip"} & interp_kinds),
                   coverage=len(R) > 0 and not cov_bad.any(),
                   speed="speed" not in interp_kinds, bead="speed" not in interp_kinds)
    return metrics, passed, in_printing_order(viol)
