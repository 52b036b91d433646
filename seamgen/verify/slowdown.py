"""The controller slows down where the axes cannot hold the programmed LIN speed.

`interpret` first runs every LIN at its programmed speed. Then each run of consecutive LIN
samples (one pass: approach, seal and retreat LINs between two PTPs) is judged with the
limits `seamgen check` times with (seamgen.motion.timing.Limits.from_cell: joint velocity,
acceleration and jerk x motion.limit_scale):

* the path is the run's joint samples over the commanded TCP arc length s; the timing path
  is the cubic spline through the samples at least `KNOT_M` (40 mm) apart. The program's
  polyline (chords within a few tenths of a mm of the checked path, blended by less than a
  mm) has corners the smooth checked path has not; through knots at the checked waypoint
  spacing (5 mm) their third derivative makes the path-shape jerk cap 2-3x too strict
  (door_inner: 77 mm/s feasible vs check's 128), at 10 mm still wheel_arch's retreat LINs
  cannot be run at 100 mm/s; at the knot spacing used every example program holds its
  speed, as it does in check, but the sill step and the hem corner hold it too where check
  slows down (docs/benchmarks.md, "check vs verify speed agreement"). The jerk cap is thus
  an approximation here; the velocity and acceleration bounds are not sensitive to the
  knot spacing;
* if the programmed speed is feasible at constant speed everywhere on it
  (seamgen.motion.timing.speed_margin >= 1 - HOLD_RTOL), the samples stay as they are
  (the controller holds $VEL.CP; the result is that of the plain interpretation);
* else the run is timed as `seamgen check` times a pass (seamgen.motion.timing.time_pass:
  TOPP-RA with the joint velocity and acceleration limits and the programmed speed as the
  TCP-speed bound, the path-shape jerk cap, the box filter; from rest to rest) and sampled
  again every interpolation cycle: s(t) from that timing, the joints interpolated (linear
  in s) between the first interpretation's samples, so the path is unchanged (to the chord
  error of a joint-space line over one sample step, well below a micrometre).

Every time after a re-timed run shifts by the time it gained (`TimeMap`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seamgen.units import MM

HOLD_RTOL = 1e-3  # the programmed speed holds if the joints allow at least (1 - this) of it everywhere
KNOT_M = 0.040  # timing knots every 40 mm of the run's path (module docstring)
MIN_KNOTS = 4  # a run with fewer timing knots is left as it is (too short to matter)
FINE = 20  # time map: the re-timed profile evaluated at cycle / FINE
VEL_SHARE = 0.999  # the dense velocity cap: this share of the limit (the sampled velocities are central differences)


@dataclass(frozen=True)
class RunTiming:
    """What was decided for one run of LIN samples (old sample indices k0..k1, k0 its start)."""

    k0: int
    k1: int
    first: str  # FILE:LINE of its first and last LIN
    last: str
    length_m: float
    margin: float  # speed_margin: feasible / programmed speed at the worst point (>= 1: holds)
    at_m: float  # arc length of that point from the run's start
    retimed: bool
    t_old: tuple[float, float]
    t_new: tuple[float, float]

    def to_dict(self) -> dict:
        return {"from": self.first, "to": self.last, "length_mm": round(self.length_m / MM, 1),
                "feasible_fraction": round(self.margin, 4), "at_mm": round(self.at_m / MM, 1),
                "retimed": self.retimed, "duration_s": round(self.t_new[1] - self.t_new[0], 4),
                "programmed_duration_s": round(self.t_old[1] - self.t_old[0], 4)}


class TimeMap:
    """Old (programmed-speed) interpretation time -> time after the re-timing."""

    def __init__(self):
        self.pieces: list[tuple[float, float, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def add(self, t0_old, t1_old, t0_new, t_run, s_run, t_fine, s_fine):
        self.pieces.append((t0_old, t1_old, t0_new, np.asarray(t_run), np.asarray(s_run), t_fine, s_fine))

    def __call__(self, x: float) -> float:
        shift = 0.0
        for t0, t1, t0n, t_run, s_run, t_fine, s_fine in self.pieces:
            if x < t0:
                break
            if x < t1:
                s = float(np.interp(x, t_run, s_run))
                return t0n + float(np.interp(s, s_fine, t_fine))
            shift = t0n + float(t_fine[-1]) - t1
        return x + shift


def _runs(leg: np.ndarray, lin_step: np.ndarray) -> list[tuple[int, int]]:
    """(k0, k1): maximal stretches of consecutive LIN samples k0+1..k1 and the sample before."""
    out, k, K = [], 1, len(leg)
    is_lin = lin_step[leg]
    while k < K:
        if is_lin[k]:
            j = k
            while j + 1 < K and is_lin[j + 1]:
                j += 1
            out.append((k - 1, j))
            k = j + 1
        else:
            k += 1
    return out


def dense_bounds(tp, s: np.ndarray, q: np.ndarray, v_cmd: np.ndarray, vel: np.ndarray, dt: float):
    """(t, s) of the re-timed profile on a fine time grid, its speed capped on the dense path
    (the interpretation's samples): ṡ <= the programmed speed and |Δq/Δs| ṡ <= the joint
    velocity limits of each sample interval. The timing path through the knots is smoother
    than the samples (its TCP speed per unit s and its joint derivatives are a few % off
    theirs where the LINs bend): capping with the samples' own first derivatives keeps the
    re-timed samples inside the programmed speed and the velocity limits."""
    t_f = np.arange(0.0, tp.duration + 1e-12, dt / FINE)
    s_f, sd_f = tp.s_at(t_f)[:2]
    s_f = np.clip(s_f, 0.0, s[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        sv = np.min(vel / np.abs(np.diff(q, axis=0) / np.diff(s)[:, None]), axis=1)
    cap = np.minimum(v_cmd, VEL_SHARE * sv)[np.clip(np.searchsorted(s, s_f, side="left") - 1, 0, len(sv) - 1)]
    sd_c = np.minimum(sd_f, cap)
    mid, mid_c = (sd_f[1:] + sd_f[:-1]) / 2, (sd_c[1:] + sd_c[:-1]) / 2
    stretch = np.where(mid_c > 1e-12, mid / np.maximum(mid_c, 1e-12), 1.0)
    t_new = np.r_[0.0, np.cumsum(np.diff(t_f) * stretch)]
    return t_new, s_f


def retime(wc, pchain, steps, t, q, leg, ds, gun_on_times):
    """Re-time the runs of LIN samples whose programmed speed the axes cannot hold (module
    docstring). t, q, leg: the samples of the plain interpretation; ds (K,): commanded path
    length over the interval ending at each sample; gun_on_times(t) -> bool mask of the gun
    state at times t. Returns (t, q, leg, src, arc, TimeMap, [RunTiming]): src (K',) the old
    sample each new one is (-1 for a re-timed sample), arc the path / chord of the re-timed
    ones (NaN for the others); t, q, leg are the inputs when nothing is re-timed."""
    from seamgen.motion.assembly import CartesianPass, MotionError
    from seamgen.motion.timing import Limits, speed_margin, time_pass

    mot = wc.cell.motion
    dt = mot.ipo_cycle_ms / 1000.0
    lim = Limits.from_cell(wc.robot, mot)
    h = KNOT_M
    lin_step = np.array([st.kind == "lin" for st in steps], bool)
    tmap = TimeMap()
    infos: list[RunTiming] = []
    T_, Q_, L_, A_, S_ = [t[:1]], [q[:1]], [leg[:1]], [np.full(1, np.nan)], [np.zeros(1, int)]
    done = 0  # samples up to this index are copied
    shift = 0.0
    for k0, k1 in _runs(leg, lin_step):
        seg_ds = ds[k0 + 1:k1 + 1]
        s = np.concatenate([[0.0], np.cumsum(seg_ds)])
        L = float(s[-1])
        knots = np.flatnonzero(np.diff(np.floor(s / h), prepend=-1.0) > 0)
        if knots[-1] != len(s) - 1:
            knots = np.r_[knots, len(s) - 1]
        where0, where1 = steps[int(leg[k0 + 1])].where, steps[int(leg[k1])].where
        if np.any(seg_ds <= 1e-9) or len(knots) < MIN_KNOTS:
            continue
        tr, qr = t[k0:k1 + 1], q[k0:k1 + 1]
        v_cmd = seg_ds / np.diff(tr)
        speed_v = v_cmd[np.maximum(knots - 1, 0)]
        g = gun_on_times(tr)
        s_on, s_off = (float(s[np.flatnonzero(g)[0]]), float(s[np.flatnonzero(g)[-1]])) if g.any() else (0.0, L)
        sk = s[knots]
        pas = CartesianPass(name=where0, s=sk, q=qr[knots], s_on=s_on, s_off=s_off, seam_length=L, speed_s=sk,
                            speed_v=speed_v, conditioning={}, seam_knots=sk, seam_ref=sk)
        margin, at = speed_margin(pchain, pas, lim)
        t_old = (float(tr[0]), float(tr[-1]))
        if margin >= 1.0 - HOLD_RTOL:
            infos.append(RunTiming(k0, k1, where0, where1, L, margin, at, False, t_old,
                                   (t_old[0] + shift, t_old[1] + shift)))
            continue
        try:
            tp = time_pass(pchain, pas, lim, dt)
        except MotionError:
            infos.append(RunTiming(k0, k1, where0, where1, L, margin, at, False, t_old,
                                   (t_old[0] + shift, t_old[1] + shift)))
            continue
        t_fine, s_fine = dense_bounds(tp, s, qr, v_cmd, lim.velocity, dt)
        n = max(1, int(np.ceil(t_fine[-1] / dt - 1e-9)))
        tau = dt * np.arange(1, n + 1)
        s_new = np.interp(tau, t_fine, s_fine)
        s_new[-1] = L
        q_new = np.column_stack([np.interp(s_new, s, qr[:, j]) for j in range(qr.shape[1])])
        idx = np.clip(np.searchsorted(s, s_new, side="left"), 1, len(s) - 1)
        leg_new = leg[k0:k1 + 1][idx]
        pos = pchain.fk(np.vstack([qr[:1], q_new]))[:, :3, 3]
        chord = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        dsn = np.diff(np.r_[0.0, s_new])
        arc = np.where(chord > 1e-12, dsn / np.maximum(chord, 1e-12), 1.0)
        t0n = t_old[0] + shift
        # copy the samples before the run (shifted), then the new ones
        T_.append(t[done + 1:k0 + 1] + shift); Q_.append(q[done + 1:k0 + 1]); L_.append(leg[done + 1:k0 + 1])
        A_.append(np.full(k0 - done, np.nan)); S_.append(np.arange(done + 1, k0 + 1))
        T_.append(t0n + tau); Q_.append(q_new); L_.append(leg_new); A_.append(np.maximum(arc, 1.0))
        S_.append(np.full(n, -1))
        s_u, first = np.unique(s_fine, return_index=True)
        tmap.add(t_old[0], t_old[1], t0n, tr, s, np.r_[t_fine[first], tau[-1]], np.r_[s_u, L + 1e-12])
        infos.append(RunTiming(k0, k1, where0, where1, L, margin, at, True, t_old, (t0n, t0n + float(tau[-1]))))
        shift = t0n + float(tau[-1]) - t_old[1]
        done = k1
    if not any(r.retimed for r in infos):
        return t, q, leg, np.arange(len(t)), np.full(len(t), np.nan), tmap, infos
    T_.append(t[done + 1:] + shift); Q_.append(q[done + 1:]); L_.append(leg[done + 1:])
    A_.append(np.full(len(t) - done - 1, np.nan)); S_.append(np.arange(done + 1, len(t)))
    return (np.concatenate(T_), np.vstack(Q_), np.concatenate(L_).astype(int), np.concatenate(S_), np.concatenate(A_),
            tmap, infos)
