"""The per-sample checks of a timed trajectory: joint position, velocity, acceleration and
jerk against the limits it was timed with, TCP speed against the process speed, the wrist
on Cartesian samples, tracking and axis error against the seam reference. Each violation
becomes one `Failure` per span of consecutive violating samples (`spans`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.bead import Dosing, simulate, signal_spans
from seamgen.gates import LIMIT_RTOL
from seamgen.geometry.rotations import angle_between
from seamgen.motion.timing import Limits
from seamgen.motion.trajectory import Trajectory
from seamgen.gates import stats
from seamgen.units import DEG, MM


@dataclass(frozen=True)
class Failure:
    kind: str  # collision | clearance | nozzle | self_collision | joint_limit | velocity | acceleration | jerk | wrist | speed | bead | slow | tracking | axis
    t0: float  # s, first evaluated time of the span
    t1: float
    t: float  # s, the worst time
    leg: str  # leg name
    parts: tuple[str, ...]  # link pair, (link, "body"), (joint,), (seam,)
    value: float  # mm, deg, deg/s, ..., %
    limit: float
    unit: str
    message: str

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t0_s": round(self.t0, 4), "t1_s": round(self.t1, 4), "t_s": round(self.t, 4),
                "leg": self.leg, "parts": list(self.parts), "value": round(self.value, 4),
                "limit": round(self.limit, 4), "unit": self.unit, "message": self.message}


# -- checks on the samples ----------------------------------------------------------------
def spans(mask: np.ndarray, key=None):
    """(start, end) index ranges (inclusive) of consecutive True entries with the same key."""
    out, i, n = [], 0, len(mask)
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and mask[j + 1] and (key is None or key[j + 1] == key[i]):
            j += 1
        out.append((i, j))
        i = j + 1
    return out


def speed_profile(traj: Trajectory, chain) -> np.ndarray:
    J = chain.jacobian(traj.q)
    return np.linalg.norm(np.einsum("kij,kj->ki", J[:, :3], traj.qd), axis=1)


def flow_spans(traj: Trajectory) -> list[tuple[float, float]]:
    """When the dosing signal is on in a checked program: over each Cartesian pass, from the
    start of its approach to the end of its retreat (the program writes it around the pass),
    so the flow has settled before the gun opens."""
    start = {}
    out = []
    for role, seam, (a, b) in zip(traj.leg_roles, traj.leg_seams, traj.leg_t):
        if role == "approach":
            start[seam] = float(a)
        elif role == "retreat" and seam in start:
            out.append((start.pop(seam), float(b)))
    return out


def bead_profile(wc, traj: Trajectory, v: np.ndarray | None = None):
    """The bead of a checked trajectory with the cell's dosing (seamgen.bead.simulate): the
    ratio to the nominal bead at gun-on samples, NaN elsewhere."""
    v = speed_profile(traj, wc.chain) if v is None else v
    on = signal_spans(traj.t, flow_spans(traj))
    return simulate(Dosing.from_process(wc.cell.process), traj.t, v, on, np.where(traj.gun, traj.v_ref, np.nan))


def reference_errors(wc, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(K,) tracking error (m) and nozzle-axis error (rad) of the gun-on samples against the
    seam reference at the same arc length (the reference frames interpolated at the sample's
    seam_s), NaN elsewhere and on samples of a seam the cell does not define. The measure of
    the tracking / axis gates (metrics.json tracking_error_mm, axis_error_deg) and of the
    report's plots along the seam."""
    legs = {leg.id: leg for leg in wc.legs}
    seams = np.asarray(traj.leg_seams)[traj.leg]
    track = np.full(len(traj.t), np.nan)
    axis = np.full(len(traj.t), np.nan)
    for sid in sorted(set(seams[traj.gun])):
        leg = legs.get(sid)
        if leg is None:
            continue
        m = traj.gun & (seams == sid)
        s = traj.seam_s[m]
        p_ref = np.stack([np.interp(s, leg.s, leg.frames[:, c, 3]) for c in range(3)], axis=1)
        z_ref = np.stack([np.interp(s, leg.s, leg.frames[:, c, 2]) for c in range(3)], axis=1)
        track[m] = np.linalg.norm(traj.tcp[m, :3, 3] - p_ref, axis=1)
        axis[m] = angle_between(traj.tcp[m, :3, 2], z_ref)
    return track, axis


def check_samples(wc, traj: Trajectory, limits: Limits, timing: dict) -> tuple[dict, list[Failure]]:
    """Limits, speed, wrist, tracking on the samples. Returns (values, failures)."""
    chain, proc, mot, pl = wc.chain, wc.cell.process, wc.cell.motion, wc.cell.planner
    names = wc.robot.joint_names
    fails: list[Failure] = []
    legname = lambda k: traj.leg_names[traj.leg[k]]  # noqa: E731

    def report(kind, mask, score, value_of, limit, unit, parts_of, text, key=None):
        for i, j in spans(mask, key):
            k = i + int(np.argmax(score[i:j + 1]))
            v = float(value_of(k))
            parts = parts_of(k)
            fails.append(Failure(kind, float(traj.t[i]), float(traj.t[j]), float(traj.t[k]), legname(k), parts, v,
                                 float(limit(k)), unit,
                                 f"t {traj.t[i]:.3f}-{traj.t[j]:.3f} s, {legname(k)}: {text(k, v)}"))

    # joint position
    margin = np.minimum(traj.q - chain.lower, chain.upper - traj.q)
    mj = margin.argmin(axis=1)
    mmin = margin.min(axis=1)
    report("joint_limit", mmin < 0, -mmin, lambda k: -mmin[k] / DEG, lambda k: 0.0, "deg",
           lambda k: (names[mj[k]],), lambda k, v: f"{names[mj[k]]} {v:.3f} deg beyond its limit", key=mj)
    # velocity, acceleration, jerk
    jerk = np.vstack([np.diff(traj.qdd, axis=0) / np.diff(traj.t)[:, None], np.zeros((1, chain.n))])
    util = {}
    for kind, x, lim, unit in (("velocity", traj.qd, limits.velocity, "deg/s"),
                               ("acceleration", traj.qdd, limits.acceleration, "deg/s^2"),
                               ("jerk", jerk, limits.jerk, "deg/s^3")):
        r = np.abs(x) / lim
        util[kind] = round(float(r.max()), 4)
        rj, rmax = r.argmax(axis=1), r.max(axis=1)
        report(kind, rmax > 1 + LIMIT_RTOL, rmax, lambda k, x=x, rj=rj: abs(x[k, rj[k]]) / DEG,
               lambda k, lim=lim, rj=rj: lim[rj[k]] / DEG, unit, lambda k, rj=rj: (names[rj[k]],),
               lambda k, v, lim=lim, rj=rj, unit=unit: f"{names[rj[k]]} {v:.1f} {unit} (limit {lim[rj[k]] / DEG:.1f})",
               key=rj)
    # wrist on Cartesian samples
    wrist = chain.wrist_angle(traj.q)
    lin = traj.kind == "lin"
    wmin = pl.wrist_min_deg * DEG
    report("wrist", lin & (wrist < wmin), -wrist, lambda k: wrist[k] / DEG, lambda k: pl.wrist_min_deg, "deg",
           lambda k: ("joint_a5",) if "joint_a5" in names else (), lambda k, v: f"wrist {v:.1f} deg from singular (min {pl.wrist_min_deg:g} deg)")
    # speed over gun-on samples
    v = speed_profile(traj, chain)
    g = traj.gun
    dev = np.where(g, np.abs(v - np.nan_to_num(traj.v_ref)) / np.where(g, traj.v_ref, 1.0) * 100, 0.0)
    feas = {p["name"]: p["feasible_speed"] for p in timing["passes"]}
    seam_of = lambda k: traj.leg_seams[traj.leg[k]]  # noqa: E731

    def feasible_hint(k):
        f = feas.get(seam_of(k), {})
        if not f:
            return ""
        return (f"; highest feasible constant speed {f['speed_mm_s']:g} mm/s "
                f"({(f['joint'] + ' ') if f['joint'] else 'path-shape '}{f['limit']} limit at s = {f['at_seam_mm']:g} mm"
                f" with limit_scale {mot.limit_scale:g})")

    def speed_text(k, val):
        i, j = next((a, b) for a, b in spans(g & (dev > mot.speed_tolerance_pct)) if a <= k <= b)
        return (f"seam {seam_of(k)!r}: TCP speed {v[k] / MM:.1f} mm/s at s = {traj.seam_s[i] / MM:.0f}-"
                f"{traj.seam_s[j] / MM:.0f} mm, process speed {traj.v_ref[k] / MM:.0f} mm/s ({val:.1f} % off)"
                f"{feasible_hint(k)}")
    proportional = proc.dosing == "speed_proportional"
    if not proportional:  # constant dosing: the bead is right only at the process speed
        report("speed", g & (dev > mot.speed_tolerance_pct), dev, lambda k: dev[k], lambda k: mot.speed_tolerance_pct,
               "%", lambda k: (seam_of(k),), speed_text)
    # the bead (with either dosing), and the lowest speed it may see
    bead = bead_profile(wc, traj, v)
    bdev = np.where(g, np.nan_to_num(bead.deviation_pct, nan=100.0), 0.0)
    slow = np.where(g, v / np.where(g, traj.v_ref, 1.0) * 100, 100.0)

    def slow_text(k, val):
        i, j = next((a, b) for a, b in spans(g & (slow < proc.min_speed_pct)) if a <= k <= b)
        return (f"seam {seam_of(k)!r}: TCP speed down to {v[k] / MM:.1f} mm/s at s = {traj.seam_s[i] / MM:.0f}-"
                f"{traj.seam_s[j] / MM:.0f} mm, {val:.0f} % of the process speed, below min_speed_pct "
                f"{proc.min_speed_pct:g} %{feasible_hint(k)}")

    if proportional:
        report("bead", g & (bdev > proc.bead_tolerance_pct), bdev, lambda k: bdev[k], lambda k: proc.bead_tolerance_pct,
               "%", lambda k: (seam_of(k),), lambda k, val: (
                   f"seam {seam_of(k)!r} at s = {traj.seam_s[k] / MM:.0f} mm: bead {bead.ratio[k] * 100:.1f} % of nominal "
                   f"({val:.1f} % off, tolerance {proc.bead_tolerance_pct:g} %) at TCP speed {v[k] / MM:.1f} mm/s "
                   f"with a dosing lag of {proc.dosing_lag_ms:g} ms"))
        report("slow", g & (slow < proc.min_speed_pct), -slow, lambda k: slow[k], lambda k: proc.min_speed_pct, "%",
               lambda k: (seam_of(k),), slow_text)
    # tracking and axis against the reference at the same arc length
    track, axis = reference_errors(wc, traj)
    for kind, x, tol, unit, scale in (("tracking", track, proc.position_tolerance_mm, "mm", MM),
                                      ("axis", axis, proc.axis_tolerance_deg, "deg", DEG)):
        bad = g & (np.nan_to_num(x) > tol * scale)
        report(kind, bad, np.nan_to_num(x), lambda k, x=x, scale=scale: x[k] / scale, lambda k, tol=tol: tol, unit,
               lambda k: (seam_of(k),), lambda k, val, kind=kind, tol=tol, unit=unit:
               f"seam {seam_of(k)!r} at s = {traj.seam_s[k] / MM:.0f} mm: {kind} error {val:.3f} {unit} (tolerance {tol:g} {unit})")
    values = {
        "speed_deviation_pct": ({"mean": round(float(dev[g].mean()), 4), "max": round(float(dev[g].max()), 4)}
                                if g.any() else None),
        "joint_limit_margin_deg": round(float(mmin.min()) / DEG, 3),
        "min_wrist_angle_deg": round(float(wrist[lin].min()) / DEG, 3) if lin.any() else None,
        "min_wrist_angle_ptp_deg": round(float(wrist[~lin].min()) / DEG, 3) if (~lin).any() else None,
        "tracking_error_mm": stats(track[g], MM),
        "axis_error_deg": stats(axis[g], DEG),
        "limit_utilisation": util,
        "min_speed_mm_s": round(float(v[g].min()) / MM, 3) if g.any() else None,
        "min_speed_pct": round(float(slow[g].min()), 3) if g.any() else None,
        "bead_deviation_pct": ({"mean": round(float(bdev[g].mean()), 4), "max": round(float(bdev[g].max()), 4)}
                               if g.any() else None),
    }
    return values, fails
