"""Assemble the whole sealing program from the untimed joint paths along the seams.

    home -PTP-> pre-point of seam 1 -approach-> seam 1 (gun on) -retreat-> post-point
         -PTP-> pre-point of seam 2 ... -PTP-> home

One *Cartesian pass* per seam leg joins approach, seam and retreat into one path that is
timed as a whole (seamgen.motion.timing), so the nozzle is already at the process speed when
the gun opens and still at it when the gun closes:

* approach: a curve from the pre-point P0 = S + approach·n (S the seam start, n the surface
  normal there) that arrives at S along the seam's tangent and with the seam's curvature
  (a cubic Bezier through S, S - r t, S - 2r t (+ curvature term), P0 with r = runup): the
  speed need not drop at the junction and the joint accelerations do not jump there. Near
  S the curve runs along the extension of the seam and rises like (d / 3r)³ · approach.
* retreat: the mirror curve from the seam end E up to E + retreat·n.
* orientation along both curves: the seam's orientation at its end, its rate of turn
  continued and faded out over 2·runup, so the joint path has no kink at the junction
  either. Where the joints cannot follow a curve (a joint limit, the edge of the
  workspace), it is tried with a constant orientation, then lower.
* clearance: checked with the PTP planner's free space, a curve must keep clearance_mm
  from the body all along and end where a PTP may start (the pre- / post-point free for
  it); when the curves above are not, a wider search (`_wider_curves`) tries shorter
  run-ups, rises leaned sideways and a turn about the (axisymmetric) nozzle axis inside
  planner.axis_rotation_deg. A PTP whose start or end pose is not free is a MotionError
  before timing, never a move left direct into the body.

Joint waypoints on the curves come from warm-started IK that starts at the planned seam
configuration, so a pass stays on one solution branch from pre-point to post-point.

Before that, the planned seam path is conditioned for timing (`smooth_orientation`): a
planner's joint path follows the reference frames exactly, including the jitter of
mesh-estimated normals (a few tenths of a degree every few millimetres) and the discrete
steps of the rotation about the nozzle axis; at 100 mm/s that jitter alone asks for joint
accelerations beyond the limits. The TCP orientation is therefore averaged along the seam
(Gaussian weights, sigma motion.smoothing_mm; rotation mean = SVD projection of the weighted
sum of matrices) with the nozzle axis kept within `AXIS_SHARE` of the process's axis
tolerance of the reference axis (the averaging narrows locally where the reference turns),
TCP positions are kept, and the joints follow by IK seeded with the planned configuration of
each sample (same branch).

Size: over 500 lines: the end-curve candidates (positions, spins, the clearance-first
choice) share the private Bezier / pose / IK-walk helpers of the passes and stay with them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.errors import RunFolderError, SeamgenError
from seamgen.geometry.rotations import arclength, axis_angle_matrix, rotation_log, unit
from seamgen.units import DEG, MM

CURVE_SAMPLES = 400  # fine samples of a Bezier curve before resampling by arc length
IK_TOL = 1e-7  # m / rad: approach waypoints are exact poses, like the seam's
ZERO_MOVE_RAD = 1e-9  # a PTP shorter than this in every joint is left out
AXIS_SHARE = 0.75  # smoothing may tilt the nozzle axis by at most this share of the axis tolerance
RETRACT_M = (0.15, 0.3, 0.45)  # tool pull-back distances tried as a single PTP via point
END_FIT = 5  # seam samples fitted for the tangent / curvature at a seam end
CURVE_SCALES = (1.0, 0.6, 0.35)  # approach / retreat heights tried (x approach_mm / retreat_mm)
CURVE_LEANS = (0.0, 0.6, -0.6, 1.2)  # rise directions tried: normal + lean x the outward seam tangent
# when none of CURVE_LEANS x CURVE_SCALES is clear (`_wider_curves`): the same curves with a
# shorter run-up, rises leaned sideways and a turn about the nozzle axis, least change first
CURVE_RUNUPS = (1.0, 0.5, 0.25)  # run-up lengths tried, x motion.runup_mm, longest first ...
CURVE_LAST_RUNUP = 0.1  # ... and this one last, without a spin (it bends the path hard at the seam end)
CURVE_SIDE_LEANS = (0.0, 0.6, -0.6, 1.2, -1.2)  # normal + lean x (normal x outward tangent)
CURVE_WIDE_LEANS = (0.0, 0.6, -0.6, 1.2, -1.2)  # along the tangent, in the wider search
CURVE_SPINS_DEG = (30.0, 60.0)  # nozzle rotations (either way) reached at the curve's far end
CURVE_KEEP = 6  # clear curves of one kind collected before the best is taken
CURVE_MARGIN_MM = 5.0  # a kind's best curve keeps clearance_mm + this at its points (the timed path runs between them)
CURVE_ENOUGH_MM = 5.0  # clearance beyond clearance_mm + this does not count in the choice, path length does
CURVE_TRIES = 1000  # candidate curves tried at most in the wider search of one seam end
CLEAR_CHUNK = 3  # curve points solved and tested at a time (a candidate is dropped at its first point not clear)
SIGMA_STEPS = (1.0, 0.7, 0.5, 0.35, 0.25, 0.0)  # local smoothing widths tried, x motion.smoothing_mm
SMOOTH_BRANCH_RAD = 0.5  # a smoothed configuration farther than this from the planned one is a branch jump


class MotionError(SeamgenError):
    """The program cannot be built or timed (an approach point out of reach, ...): a failed
    quality gate of the run, not bad input."""

    exit_code = 1


@dataclass(frozen=True, eq=False)
class PtpMove:
    name: str
    q0: np.ndarray
    q1: np.ndarray


@dataclass(frozen=True, eq=False)
class EndSearch:
    """What the wider search for an approach / retreat curve (`_wider_curves`) may use:
    free_end(Q) -> (m,) bool: a PTP may start or end here (the pre- / post-point);
    distance(Q) -> (m,) arm and gun clearance in m (None: the curves are not ranked by it);
    clearance: the cell's clearance_mm in m; spin_range: planner.axis_rotation_deg in rad
    (None: no turn about the nozzle axis)."""

    free_end: object
    distance: object = None
    clearance: float = 0.0
    spin_range: tuple | None = None


@dataclass(frozen=True, eq=False)
class CartesianPass:
    """approach + seam + retreat as one path. s: path parameter = TCP arc length from the
    pre-point (m), strictly increasing; q: joint waypoints (W, n); the gun is on for
    s in [s_on, s_off]. speed(s) is the process speed (m/s): the seam's own profile on the
    seam, its first / last value on the approach / retreat."""

    name: str  # the seam leg id
    s: np.ndarray
    q: np.ndarray
    s_on: float
    s_off: float
    seam_length: float  # reference arc length of the seam leg (m)
    speed_s: np.ndarray  # seam arc length of the speed profile (m)
    speed_v: np.ndarray  # process speed (m/s)
    conditioning: dict  # what `smooth_orientation` did

    seam_knots: np.ndarray  # path s of the seam waypoints
    seam_ref: np.ndarray  # their arc length along the seam leg (the reference's s)

    def speed(self, s) -> np.ndarray:
        return np.interp(self.seam_arc(s), self.speed_s, self.speed_v)

    def seam_arc(self, s) -> np.ndarray:
        """Arc length along the seam leg (reference s) for path positions s, clipped to the
        seam: the TCP path (offset by the standoff along varying normals) and the reference
        are not equally long, so the waypoints are matched one to one."""
        return np.interp(np.asarray(s, float), self.seam_knots, self.seam_ref)


@dataclass(frozen=True, eq=False)
class Program:
    moves: tuple  # PtpMove | CartesianPass, in execution order
    home: np.ndarray

    @property
    def passes(self) -> tuple[CartesianPass, ...]:
        return tuple(m for m in self.moves if isinstance(m, CartesianPass))


def _bezier(ctrl: np.ndarray, spacing: float) -> np.ndarray:
    """Points on the Bezier curve with control points ctrl (k, 3), equally spaced by arc
    length, both ends included (at least 4 points)."""
    from math import comb

    k = len(ctrl) - 1
    u = np.linspace(0.0, 1.0, CURVE_SAMPLES)[:, None]
    B = sum(comb(k, i) * u**i * (1 - u) ** (k - i) * ctrl[i] for i in range(k + 1))
    L = arclength(B)
    m = max(4, int(np.ceil(L[-1] / spacing)) + 1)
    Ls = np.linspace(0.0, L[-1], m)
    return np.stack([np.interp(Ls, L, B[:, k]) for k in range(3)], axis=1)


def _turn_rate(R0, R1, ds) -> np.ndarray:
    """World-frame rotation vector per metre from R0 to R1 over ds (R1 = exp(w ds) R0)."""
    return rotation_log(R1 @ R0.T) / max(ds, 1e-12)


def _poses(points, R_end, omega, sigma) -> np.ndarray:
    """Poses at points (m, 3) with orientation exp(omega·sigma) R_end (sigma (m,) signed arc length)."""
    w = np.linalg.norm(omega)
    T = np.broadcast_to(np.eye(4), (len(points), 4, 4)).copy()
    if w < 1e-12:
        T[:, :3, :3] = R_end
    else:
        T[:, :3, :3] = axis_angle_matrix(omega / w, w * sigma) @ R_end
    T[:, :3, 3] = points
    return T


def _ik_walk(chain, targets, seed, what: str) -> np.ndarray:
    """Warm-started IK along targets (m, 4, 4), starting from `seed` (the seam end)."""
    out = np.empty((len(targets), chain.n))
    q = np.asarray(seed, float)
    for i, T in enumerate(targets):
        r = chain.ik(T, q, iters=60, tol_pos=IK_TOL, tol_rot=IK_TOL)
        if not bool(r.ok):
            raise MotionError(f"{what}: no joint solution {i + 1} of {len(targets)} along the curve "
                              f"(TCP {np.round(T[:3, 3] / MM, 1).tolist()} mm; miss {float(r.pos_err) / MM:.2f} mm) "
                              "- try smaller motion.approach_mm / retreat_mm / runup_mm")
        q = r.q
        out[i] = q
    return out


def _project_so3(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[:, :, 2] *= d[:, None]
    return U @ Vt


def _gauss_mean(R: np.ndarray, s: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Per-row Gaussian mean of rotations R (M, 3, 3) along s with row widths sigma (M,)
    (0: the row keeps its own rotation)."""
    sig = np.maximum(sigma, 1e-9)[:, None]
    W = np.exp(-0.5 * ((s[:, None] - s[None, :]) / sig) ** 2)
    return _project_so3(np.einsum("ij,jab->iab", W / W.sum(1, keepdims=True), R))


def _tilt(R: np.ndarray, zr: np.ndarray) -> np.ndarray:
    z = R[:, :, 2]
    return np.arctan2(np.linalg.norm(np.cross(z, zr), axis=1), np.sum(z * zr, axis=1))


def smooth_orientation(chain, q: np.ndarray, ref_z: np.ndarray, sigma: float, max_tilt: float,
                       what: str) -> tuple[np.ndarray, dict]:
    """Joint path with the TCP orientation of `q` (M, n) averaged along its arc length
    (Gaussian, sigma m), the nozzle axis within `max_tilt` (rad) of `ref_z` (M, 3), TCP
    positions unchanged. Returns (q, info).

    Where the full-width mean would tilt the axis more than max_tilt (the reference itself
    turns there), the width is reduced locally: per sample the widest of sigma x
    `SIGMA_STEPS` that stays within max_tilt, its running minimum over ±3 sigma, smoothed —
    so the width, and with it the path, varies smoothly (a hard clamp of the axis would put
    kinks into the path that show up as joint jerk)."""
    T = chain.fk(q)
    if sigma <= 0 or len(q) < 3:
        return q, {"smoothing_mm": 0.0}
    P = T[:, :3, 3]
    s = arclength(P)
    R0, zr = T[:, :3, :3], unit(ref_z)
    width = np.zeros(len(q))
    for f in SIGMA_STEPS[::-1]:  # narrow to wide: the widest that keeps the axis inside wins
        ok = _tilt(_gauss_mean(R0, s, np.full(len(q), f * sigma)), zr) <= max_tilt
        width[ok] = f * sigma
    near = np.abs(s[:, None] - s[None, :]) <= 3 * sigma
    width = np.min(np.where(near, width[None, :], np.inf), axis=1)
    W = np.exp(-0.5 * ((s[:, None] - s[None, :]) / sigma) ** 2)
    width = np.minimum(width, (W @ width) / W.sum(1))
    R = _gauss_mean(R0, s, width)
    tilt = _tilt(R, zr)
    over = tilt > max_tilt
    if np.any(over):  # last resort: rotate the axis back to max_tilt
        ax = unit(np.cross(R[over][:, :, 2], zr[over]))
        R[over] = axis_angle_matrix(ax, tilt[over] - max_tilt) @ R[over]
    target = T.copy()
    target[:, :3, :3] = R
    r = chain.ik(target, q, iters=60, tol_pos=IK_TOL, tol_rot=IK_TOL)
    jump = np.max(np.abs(r.q - q), axis=1)
    if not np.all(r.ok) or np.any(jump > SMOOTH_BRANCH_RAD):
        i = int(np.argmax(~r.ok | (jump > SMOOTH_BRANCH_RAD)))
        raise MotionError(f"{what}: the smoothed tool orientation has no joint solution on the planned branch "
                          f"at sample {i} (s = {s[i] / MM:.0f} mm); set motion.smoothing_mm: 0 to time the path as planned")
    rot = np.linalg.norm(rotation_log(R @ np.swapaxes(R0, -1, -2)), axis=1)
    return r.q, {"smoothing_mm": round(sigma / MM, 3), "min_width_mm": round(float(width.min()) / MM, 3),
                 "max_rotation_deg": round(float(np.degrees(rot.max())), 3),
                 "max_axis_change_deg": round(float(np.degrees(_tilt(R, zr).max())), 3),
                 "clamped_samples": int(over.sum())}


def _ref_axis(leg, q_seam, chain) -> np.ndarray:
    """Reference nozzle axes at the samples of a planned path (interpolated by arc length
    when the path is not sampled like the leg)."""
    if len(q_seam) == len(leg.s):
        return leg.frames[:, :3, 2]
    P = chain.fk(q_seam)[:, :3, 3]
    s = arclength(P)
    s *= leg.length / max(s[-1], 1e-12)
    z = leg.frames[:, :3, 2]
    return unit(np.stack([np.interp(s, leg.s, z[:, k]) for k in range(3)], axis=1))


def _end_shape(P: np.ndarray, R: np.ndarray, outward: bool):
    """Tangent (unit, pointing away from the seam), curvature vector (1/m) and turn rate
    (rad/m, world rotation vector) at one end of a TCP path P (M, 3) with orientations R,
    from a quadratic fit of the last END_FIT samples by arc length. outward=False: the
    start of the path (the tangent then points backwards)."""
    k = min(END_FIT, len(P))
    Pe, Re = (P[:k][::-1], R[:k][::-1]) if not outward else (P[-k:], R[-k:])
    s = arclength(Pe)
    s = s - s[-1]  # 0 at the end, negative inside the seam
    deg = 2 if k >= 3 else 1
    c = np.polynomial.polynomial.polyfit(s, Pe, deg)  # (deg+1, 3)
    d = unit(c[1])
    kv = 2 * c[2] if deg == 2 else np.zeros(3)
    kv = kv - np.dot(kv, d) * d
    omega = _turn_rate(Re[-2], Re[-1], s[-1] - s[-2])
    return d, kv, omega


def seam_extension(P: np.ndarray, R: np.ndarray, length: float, spacing: float, outward: bool) -> np.ndarray:
    """Points (m, 3), every ~`spacing` up to `length` (m), that continue a TCP path P (M, 3)
    (orientations R (M, 3, 3)) beyond its end (outward) or before its start: X + σ d + ½ σ² κ,
    the tangent and curvature the approach / retreat curve leaves the seam with
    (`_end_shape`; within (σ / 3 r)³ · approach_mm of every end curve over its run-up r).
    The planner checks the clearance there, so a seam end is not planned into a pose no
    end curve can leave without a hard bend."""
    if length <= 0 or len(P) < 2:
        return np.zeros((0, 3))
    d, kv, _ = _end_shape(P, R, outward)
    n = max(1, round(length / spacing))
    sig = length * np.arange(1, n + 1) / n
    X = P[-1] if outward else P[0]
    return X + sig[:, None] * d + 0.5 * sig[:, None] ** 2 * kv


def _turn_profile(sig: np.ndarray, rho: float) -> np.ndarray:
    """Signed 'orientation arc length' g(σ) for continuing a turn rate: g' = (1 - (σ/ρ)²)²
    for σ < ρ, 0 beyond; g'' = 0 at both ends, so the angular acceleration is continuous."""
    x = np.minimum(sig, rho)
    return x - 2 * x**3 / (3 * rho**2) + x**5 / (5 * rho**4)


def _curve_points(X, d, kv, rise, h, r, spacing):
    """Points of the end curve (excluding X) and their arc length from X: a cubic Bezier
    X, X + r d, X + 2 r d + 1.5 r² κ, X + h · rise."""
    ctrl = np.array([X, X + r * d, X + 2 * r * d + 1.5 * r**2 * kv, X + h * rise])
    pts = _bezier(ctrl, spacing)[1:]
    sig = np.cumsum(np.linalg.norm(np.diff(np.vstack([X, pts]), axis=0), axis=1))
    return pts, sig


def _curve_poses(pts, sig, R_end, omega, turn: bool, rho: float, spin: float = 0.0) -> np.ndarray:
    """Poses along an end curve: the seam's turn rate continued over rho (turn) or the end
    orientation, then turned about the nozzle axis (tool z) by spin x a septic
    smoothstep of the arc length (0 at the seam end with zero rate, acceleration and jerk,
    so the seam end keeps its speed)."""
    g = _turn_profile(sig, rho) if turn else np.zeros_like(sig)
    T = _poses(pts, R_end, omega, g)
    if spin:
        x = sig / max(float(sig[-1]), 1e-12)
        T[:, :3, :3] = T[:, :3, :3] @ axis_angle_matrix(np.array([0.0, 0.0, 1.0]), spin * x**4 * (35 - 84 * x + 70 * x**2 - 20 * x**3))
    return T


def _clear_walk(chain, targets, seed, what, clear):
    """_ik_walk that stops at the first curve point whose joints are not clear, or whose
    joint midpoint with the previous point is not (checked CLEAR_CHUNK points at a time, the
    step from the seam end included): the joints (m, n), or None."""
    out, q = [], np.asarray(seed, float)
    for i in range(0, len(targets), CLEAR_CHUNK):
        try:
            Q = _ik_walk(chain, targets[i:i + CLEAR_CHUNK], q, what)
        except MotionError:
            return None
        prev = np.vstack([q[None], Q[:-1]])
        if not bool(np.all(clear(np.vstack([Q, (prev + Q) / 2])))):
            return None
        out.append(Q)
        q = Q[-1]
    return np.vstack(out)


def _end_free(free_end, q) -> bool:
    return free_end is None or bool(free_end(q[-1:])[0])


def _wider_kinds(spins) -> list[tuple[float, tuple]]:
    """(run-up factor, spins) in the order `_wider_curves` tries them: per run-up of
    CURVE_RUNUPS (longest first: the seam end keeps its speed) no spin, then each spin size
    (both ways) allowed; then the shortest run-up CURVE_LAST_RUNUP without a spin."""
    kinds = []
    for f in CURVE_RUNUPS:
        kinds.append((f, (0.0,)))
        for size in np.radians(CURVE_SPINS_DEG):
            ws = tuple(w for w in spins if abs(abs(w) - size) < 1e-9)
            kinds += [(f, ws)] if ws else []
    return kinds + [(CURVE_LAST_RUNUP, (0.0,))]


def _wider_curves(chain, q_end, T_end, shape, normal, height, runup, spacing, what, clear, ends, spins):
    """The wider search of `_end_curve` when no curve of CURVE_LEANS x CURVE_SCALES is
    clear, least change first (`_wider_kinds`): the rise leaned along the tangent
    (CURVE_WIDE_LEANS) and sideways (CURVE_SIDE_LEANS, along normal x tangent) at a run-up
    of CURVE_RUNUPS, then turned about the nozzle axis by `spins` (rad; the cell's
    axis_rotation_deg permitting) with sideways leans, then the shortest run-up; every
    height, with and without the turn. Clearance is the constraint: every point clear and
    every joint midpoint between them, the far end free for the PTP (`ends`, EndSearch).
    Of the first CURVE_KEEP clear curves of a kind the one with the most clearance wins
    (counted up to clearance_mm + CURVE_ENOUGH_MM; ends.distance), then the highest rise,
    the least spin, the shortest path; a kind whose best keeps less than clearance_mm +
    CURVE_MARGIN_MM gives way to the next (and is taken when no kind does better). None
    when nothing is clear within CURVE_TRIES curves."""
    X = T_end[:3, 3]
    d, kv, omega = shape
    side = unit(np.cross(normal, d))
    tries, best = 0, None
    for f, ws in _wider_kinds(spins):
        r = runup * f
        found = []
        todo = [(0.0, a, b) for a in CURVE_WIDE_LEANS for b in CURVE_SIDE_LEANS
                if not (f == 1.0 and b == 0.0 and a in CURVE_LEANS)] if ws == (0.0,) else \
            [(w, 0.0, b) for w in ws for b in CURVE_SIDE_LEANS[:3]]
        for spin, lean, side_lean in todo:
            rise = unit(normal + lean * d + side_lean * side)
            for scale in CURVE_SCALES:
                pts, sig = _curve_points(X, d, kv, rise, height * scale, r, spacing)
                for turn in (True, False):
                    if tries >= CURVE_TRIES or len(found) >= CURVE_KEEP:
                        break
                    tries += 1
                    q = _clear_walk(chain, _curve_poses(pts, sig, T_end[:3, :3], omega, turn, 2 * r, spin), q_end,
                                    what, clear)
                    if q is None or not _end_free(ends and ends.free_end, q):
                        continue
                    dmin = float(np.min(ends.distance(q))) if ends is not None and ends.distance else np.inf
                    enough = ends.clearance + CURVE_ENOUGH_MM * MM if ends is not None else np.inf
                    found.append(((-min(dmin, enough), -scale, abs(spin), float(sig[-1])), dmin, pts, q,
                                  {"height_mm": round(height * scale / MM, 2), "turn": turn, "lean": lean,
                                   "side_lean": side_lean, "spin_deg": round(float(np.degrees(spin)), 1),
                                   "runup_mm": round(r / MM, 2), "min_clearance_mm": round(dmin / MM, 2)
                                   if np.isfinite(dmin) else None, "tried": tries}))
        if found:
            top = min(found, key=lambda c: c[0])
            if ends is None or top[1] >= ends.clearance + CURVE_MARGIN_MM * MM:
                return top[2], top[3], top[4]
            if best is None or top[1] > best[1]:
                best = top
        if tries >= CURVE_TRIES:
            break
    return None if best is None else (best[2], best[3], best[4])


def _end_curve(chain, q_end, T_end, shape, normal, height, runup, spacing, what, clear=None, ends=None,
               spins=()):
    """The curve leaving a seam end (pose T_end, configuration q_end) and rising to
    T_end + height · normal, excluding the seam end itself: (points (m, 3) outward,
    joints (m, n), what was used).

    Position: a cubic Bezier X, X + r d, X + 2 r d + 1.5 r² κ, X + h n (r = runup, d the
    outward tangent, κ the path's curvature vector at the end): it continues the seam
    with the same tangent and the same curvature (G2), so neither the speed nor the joint
    accelerations jump at the junction. Orientation: the seam's turn rate continued and
    faded out over 2 r (`_turn_profile`). When the joints cannot follow (a limit, the edge
    of the workspace), the curve is tried with a constant orientation and then lower
    (CURVE_SCALES; the run-up along the seam keeps its length). With `clear` (joints (m, n)
    -> (m,) bool: far enough from the body), a curve whose joints are not all clear, or
    whose far end (the pre- / post-point) is not free for the PTP (`ends`, EndSearch), is
    passed over for the next one, rising along the normal leaned towards or
    away from the seam direction (CURVE_LEANS) too, then for the wider search
    (`_wider_curves`: shorter run-ups, sideways leans, spins about the nozzle axis by
    `spins` rad); when none is clear the first the joints can follow is returned (the
    check then names where it hits) — so a cell whose first curve is clear gets exactly
    that curve."""
    X = T_end[:3, 3]
    d, kv, omega = shape
    err, fallback = None, None
    r = runup  # kept: a shorter run-up bends the path harder at the seam end (jerk-limited speed)
    for lean in CURVE_LEANS if clear is not None else CURVE_LEANS[:1]:
        rise = unit(normal + lean * d)
        for scale in CURVE_SCALES:
            h = height * scale
            pts, sig = _curve_points(X, d, kv, rise, h, r, spacing)
            for turn in (True, False):
                g = _turn_profile(sig, 2 * r) if turn else np.zeros_like(sig)
                try:
                    q = _ik_walk(chain, _poses(pts, T_end[:3, :3], omega, g), q_end, what)
                except MotionError as e:
                    err = err or e
                    continue
                used = (pts, q, {"height_mm": round(h / MM, 2), "turn": turn, "lean": lean})
                if clear is None or (bool(np.all(clear(q))) and _end_free(ends and ends.free_end, q)):
                    return used
                fallback = fallback or used
    if clear is not None:
        wider = _wider_curves(chain, q_end, T_end, shape, normal, height, runup, spacing, what, clear, ends, spins)
        if wider is not None:
            return wider
    if fallback is not None:
        return fallback[0], fallback[1], {**fallback[2], "clear": False}
    raise err


def _spins(R_ref, R_end, spin_range) -> tuple:
    """CURVE_SPINS_DEG either way (rad) that keep the rotation about the nozzle axis of R_end against the
    reference frame R_ref inside spin_range (lo, hi rad; a whole turn or more: all); none
    without a range."""
    if spin_range is None:
        return ()
    lo, hi = spin_range
    spins = tuple(float(sign * w) for w in np.radians(CURVE_SPINS_DEG) for sign in (1, -1))
    if hi - lo >= 2 * np.pi - 1e-9:
        return spins
    M = R_ref.T @ R_end
    a0 = float(np.arctan2(M[1, 0], M[0, 0]))
    starts = [a0 + k * 2 * np.pi for k in (-1, 0, 1) if lo - 1e-9 <= a0 + k * 2 * np.pi <= hi + 1e-9]
    return tuple(w for w in spins if any(lo - 1e-9 <= a + w <= hi + 1e-9 for a in starts))


def build_pass(chain, leg, q_seam: np.ndarray, motion, spacing: float, axis_tolerance: float = np.radians(2.0),
               clear=None, ends: EndSearch | None = None) -> CartesianPass:
    """The Cartesian pass of one seam leg (SeamLeg `leg`) planned as `q_seam` (M, n); clear,
    ends: see `_end_curve` and `EndSearch`."""
    if len(q_seam) < 2:
        raise MotionError(f"seam {leg.id!r}: the planned path has fewer than 2 samples")
    P = chain.fk(q_seam)[:, :3, 3]
    ds = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.any(ds <= 1e-9):
        raise MotionError(f"seam {leg.id!r}: the planned path repeats a TCP position (sample "
                          f"{int(np.argmin(ds)) + 1}); it cannot be timed along its arc length")
    q_seam, smooth = smooth_orientation(chain, q_seam, _ref_axis(leg, q_seam, chain), motion.smoothing_mm * MM,
                                        AXIS_SHARE * axis_tolerance, f"seam {leg.id!r}")
    T = chain.fk(q_seam)
    # approach: built outward from the seam start S (backwards along the seam), then reversed
    A, qA, used_a = _end_curve(chain, q_seam[0], T[0], _end_shape(P, T[:, :3, :3], outward=False),
                               unit(leg.normal[0]), motion.approach_mm * MM, motion.runup_mm * MM, spacing,
                               f"approach to seam {leg.id!r}", clear, ends,
                               _spins(leg.frames[0][:3, :3], T[0, :3, :3], ends and ends.spin_range))
    A, qA = A[::-1], qA[::-1]
    # retreat: from the seam end E, continuing the seam, up to E + retreat n
    B, qB, used_r = _end_curve(chain, q_seam[-1], T[-1], _end_shape(P, T[:, :3, :3], outward=True),
                               unit(leg.normal[-1]), motion.retreat_mm * MM, motion.runup_mm * MM, spacing,
                               f"retreat from seam {leg.id!r}", clear, ends,
                               _spins(leg.frames[-1][:3, :3], T[-1, :3, :3], ends and ends.spin_range))
    smooth = {**smooth, "approach": used_a, "retreat": used_r}
    q = np.vstack([qA, q_seam, qB])
    pts = np.vstack([A, P, B])
    s = arclength(pts)
    s_on, s_off = float(s[len(A)]), float(s[len(A) + len(P) - 1])
    knots = s[len(A):len(A) + len(P)]
    if len(P) == len(leg.s):
        ref = np.asarray(leg.s, float)
    else:  # a path not sampled like the leg: proportional arc length
        ref = (knots - knots[0]) / max(knots[-1] - knots[0], 1e-12) * leg.length
    return CartesianPass(leg.id, s, q, s_on, s_off, float(leg.length), np.asarray(leg.s, float),
                         np.asarray(leg.speed, float), smooth, knots, ref)


def split_path(path: dict) -> list[tuple[str, np.ndarray]]:
    """(leg id, joint path) per leg of an untimed path (the arrays `plan` writes: q, leg, leg_ids)."""
    try:
        q, leg, ids = np.asarray(path["q"], float), np.asarray(path["leg"], int), [str(x) for x in path["leg_ids"]]
    except KeyError as e:
        raise RunFolderError(f"trajectory.npz lacks the untimed path array {e.args[0]!r}") from None
    if q.ndim != 2 or len(leg) != len(q):
        raise RunFolderError("trajectory.npz: q and leg do not match")
    if len(leg) and (leg.min() < 0 or leg.max() >= len(ids)):
        raise RunFolderError("trajectory.npz: leg index outside leg_ids")
    return [(ids[i], q[leg == i]) for i in range(len(ids)) if np.any(leg == i)]


def free_segment(space, qa, qb) -> bool:
    """Is the straight joint-space segment qa -> qb free in `space`?"""
    return bool(space.segment(qa, qb))


def plan_ptp(space, chain, q0, q1, seed: int = 0, search=None) -> list[np.ndarray] | None:
    """Joint-space via points q0, ..., q1 whose straight segments are free in `space`
    (an object with free(Q) -> (N,) bool and segment(qa, qb) -> bool): the direct move when
    it is free, else one via point that pulls the tool back along its axis (or up) from
    either end (`_retract_vias`), else a search: `search(space, chain, q0, q1, seed)` with
    the same contract, by default OMPL's RRT-Connect then BKPIECE1
    (seamgen.motion.omplptp.ompl_search; measured against the home-made RRT-Connect it
    replaced in docs/benchmarks.md). None if no path is found. PTP moves are
    phase-synchronised, so the robot moves on these straight segments."""
    if free_segment(space, q0, q1):
        return [q0, q1]
    if not (space.free(q0[None])[0] and space.free(q1[None])[0]):
        return None
    for via in _retract_vias(chain, q0, q1):  # pull the gun out along its axis / up first
        if free_segment(space, q0, via) and free_segment(space, via, q1):
            return [q0, via, q1]
    if search is None:
        from seamgen.motion.omplptp import ompl_search as search
    return search(space, chain, q0, q1, seed)


def _retract_vias(chain, q0, q1):
    """Candidate via points: the TCP of either end moved back along the nozzle axis, or up,
    by RETRACT_M (joints by IK from that end), nearest first."""
    out = []
    for d in RETRACT_M:
        for q in (q1, q0):
            T = chain.fk(q)
            for direction in (-T[:3, 2], np.array([0.0, 0.0, 1.0])):
                G = T.copy()
                G[:3, 3] += d * direction
                r = chain.ik(G, q, iters=100)
                if bool(r.ok):
                    out.append(r.q)
    return out


def _not_clear(space, q) -> str:
    """Why a pose is not free in `space`, from its collision scene when it has one (the
    closest part and its distance, the nozzle, link pairs in contact)."""
    scene, need = getattr(space, "scene", None), getattr(space, "clear", None)
    bits = []
    if scene is not None:
        c = scene.clearance(q)
        if c.link is not None:
            bits.append(f"{c.link} {c.distance / MM:.1f} mm from the body"
                        + (f" (PTP moves keep {need / MM:g} mm)" if need is not None else ""))
        if c.nozzle_distance < c.distance:
            bits.append(f"nozzle {c.nozzle_distance / MM:.1f} mm")
        pairs = scene.self_collisions(q)
        if pairs:
            bits.append("in contact: " + ", ".join(f"{a} - {b}" for a, b in pairs))
    return "; ".join(bits) or "not free"


def _ptp_moves(space, name, q0, q1, chain) -> list[PtpMove]:
    """The PTP move(s) from q0 to q1: direct, or through plan_ptp's via points in `space`.
    A start or end pose that is not free is an error (before timing), never a move left
    direct into the body; a move with free ends but no path found is left direct (named so)."""
    if space is None:
        return [PtpMove(name, q0, q1)]
    vias = plan_ptp(space, chain, q0, q1)
    if vias is None:
        ends = space.free(np.array([q0, q1]))
        if not ends.all():
            which, q = ("start", q0) if not ends[0] else ("end", q1)
            raise MotionError(f"{name}: the {which} pose is not clear ({_not_clear(space, q)}; joints "
                              f"{np.round(np.degrees(q), 1).tolist()} deg), so no collision-free PTP leaves "
                              f"{'it' if which == 'start' else 'for it'} - no clear approach / retreat curve "
                              "was found at that seam end; try smaller motion.approach_mm / retreat_mm / runup_mm "
                              "or re-plan the seam")
        return [PtpMove(f"{name} (no collision-free path found)", q0, q1)]
    if len(vias) == 2:
        return [PtpMove(name, q0, q1)]
    return [PtpMove(f"{name} ({k + 1}/{len(vias) - 1})", a, b) for k, (a, b) in enumerate(zip(vias[:-1], vias[1:]))]


def end_search(wc, space) -> EndSearch | None:
    """The EndSearch of a cell in `space` (its scene's distances when it has one)."""
    if space is None:
        return None
    scene = getattr(space, "scene", None)
    return EndSearch(space.free, None if scene is None else (lambda Q: scene.clearance_batch(Q).distance),
                     wc.cell.process.clearance_mm * MM, tuple(a * DEG for a in wc.cell.planner.axis_rotation_deg))


def build_program(wc, path: dict, space=None) -> Program:
    """The program for workcell `wc` from an untimed path (see `split_path`). With a `space`
    (see `plan_ptp`), PTP moves that would hit something go through via points."""
    legs = {leg.id: leg for leg in wc.legs}
    motion = wc.cell.motion
    spacing = wc.cell.process.spacing_mm * MM
    passes = []
    for leg_id, q in split_path(path):
        if leg_id not in legs:
            raise RunFolderError(f"trajectory.npz has a path for seam leg {leg_id!r}, which the cell does not define")
        if q.shape[1] != wc.chain.n:
            raise RunFolderError(f"trajectory.npz: joint path has {q.shape[1]} joints, the robot {wc.chain.n}")
        clear = None if space is None else (lambda Q: space.free(Q, wc.cell.process.clearance_mm * MM, nozzle=0.0))
        passes.append(build_pass(wc.chain, legs[leg_id], q, motion, spacing, wc.cell.process.axis_tolerance_deg * DEG,
                                 clear, end_search(wc, space)))
    if not passes:
        raise MotionError("no seam has a joint path: nothing to time (see the plan's seam reasons)")
    moves: list = []
    here, where = np.asarray(wc.home, float), "home"
    for p in passes:
        if np.max(np.abs(p.q[0] - here)) > ZERO_MOVE_RAD:
            moves.extend(_ptp_moves(space, f"PTP {where} -> {p.name}", here, p.q[0], wc.chain))
        moves.append(p)
        here, where = p.q[-1], p.name
    if np.max(np.abs(wc.home - here)) > ZERO_MOVE_RAD:
        moves.extend(_ptp_moves(space, f"PTP {where} -> home", here, np.asarray(wc.home, float), wc.chain))
    return Program(tuple(moves), np.asarray(wc.home, float))
