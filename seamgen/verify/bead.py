"""The bead the program lays, from what it writes, and how its sealing speed agrees with the
checked run's.

* Flow signal (`program_bead`): on / off at the gun reference of the step each
  ProgramImage.flows switch belongs to (its start, or the instant the TCP passes its blended
  start point, as for the gun); while on, the switch's own terms (mode, factor per m/s,
  offset, clamp, lead: a seamgen.bead.Dosing) make the signal from the interpreted TCP
  speed; a switch of a controller that cannot write early (the URScript flow thread:
  FlowSwitch.cycle_s > 0) runs its own law on that cycle instead, the signal extrapolated
  by its look-ahead T: s + T * (s - s_prev) / cycle (`written_signal`). The dosing unit's
  lag is the *cell's* (`process.dosing_lag_ms`: the physical unit,
  not something a program states); the nominal bead is the *cell's* dosing at the process
  speed (Dosing.from_process), so a program whose factor is halved lays half the bead.
* A program without any flow switch lays no bead: every gun-on stretch is a 'bead'
  violation named at its first motion.
* Speed agreement (`speed_agreement`): |v_program - v_checked| / v_checked at equal TCP arc
  length from the gun-on instant of each bead, over the gun-on part."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from seamgen.bead import Dosing
from seamgen.bead.model import ahead_of, laid
from seamgen.program.image import FlowSwitch, ProgramImage
from seamgen.units import MM


def switch_dosing(fs: FlowSwitch, process) -> Dosing:
    """The Dosing a flow switch writes, with the cell's lag (the dosing unit's)."""
    constant = fs.mode == "constant"  # a constant signal is its offset (FlowSwitch)
    return Dosing(mode=fs.mode, factor=0.0 if constant else fs.factor, offset=fs.offset, minimum=fs.minimum,
                  maximum=fs.maximum, lag_s=process.dosing_lag_ms / 1000.0, lead_s=fs.lead_s, signal=fs.signal,
                  output=fs.output)


def written_signal(fs: FlowSwitch, d: Dosing, t: np.ndarray, v: np.ndarray, t_on: float) -> np.ndarray:
    """The signal switch fs (its Dosing d) writes at the samples t (K,) over the TCP speed v
    (K,), switched on at t_on. Without a cycle (fs.cycle_s 0): d.command(v(t + lead)). With
    one (the URScript thread, run once per control cycle c = fs.cycle_s): the cycle at
    t - c/2 (the output holds each cycle's value for one cycle, half a cycle late on
    average) reads s = factor * v + offset, extrapolates u = s + T * (s - s_prev) / c
    (T = fs.extrapolate_s) with s_prev the reading one cycle before (fs.prev_signal in the
    thread's first cycle) and clamps u to the switch's minimum .. maximum."""
    if fs.cycle_s <= 0 or fs.mode != "speed_proportional":
        return d.command(ahead_of(t, v, d.lead_s))
    c = fs.cycle_s
    te = np.maximum(t + d.lead_s - c / 2, t_on)
    s = d.factor * np.interp(te, t, v) + d.offset
    s_prev = np.where(te - c >= t_on - 1e-12, d.factor * np.interp(te - c, t, v) + d.offset, fs.prev_signal)
    return np.clip(s + fs.extrapolate_s * (s - s_prev) / c, d.minimum, d.maximum)


def _extrapolated(fs: FlowSwitch) -> str:
    return f" (extrapolated {fs.extrapolate_s * 1000:g} ms ahead)" if fs.cycle_s > 0 else ""


def flow_intervals(image: ProgramImage, ref: np.ndarray, t_end: float, signal: str = ""):
    """[(t_on, t_off, FlowSwitch)] of the flow signal (the cell's signal name if the program's
    switches name one): each on switch until the next switch of that signal, or the end."""
    flows = [f for f in image.flows if not signal or not f.signal or f.signal == signal]
    n = len(image.steps)

    def at(f):
        return float(ref[f.step]) if 0 <= f.step < n else (t_end if f.step >= n else 0.0)

    order = sorted(range(len(flows)), key=lambda k: (at(flows[k]), k))
    out = []
    for m, k in enumerate(order):
        f = flows[k]
        if not f.on:
            continue
        t_next = at(flows[order[m + 1]]) if m + 1 < len(order) else t_end
        out.append((at(f), t_next, f))
    return out


def program_bead(image: ProgramImage, wc, traj, ref: np.ndarray, v: np.ndarray, v_ref: np.ndarray):
    """The bead of the interpreted program. v (K,): TCP speed; v_ref (K,): process speed at
    the gun-on samples (NaN elsewhere). Returns (BeadProfile, intervals [(t_on, t_off,
    FlowSwitch)]). A program without flow switches lays no bead."""
    proc = wc.cell.process
    t = traj.t
    iv = flow_intervals(image, ref, float(t[-1]), proc.flow_signal.name)
    u = np.zeros(len(t))
    for a, b, fs in iv:
        d = switch_dosing(fs, proc)
        m = (t >= a - 1e-9) & (t < b - 1e-9)
        u[m] = written_signal(fs, d, t, v, a)[m]
    return laid(t, u, v, v_ref, Dosing.from_process(proc), proc.dosing_lag_ms / 1000.0), iv


def _along(traj, v_at) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per gun-on stretch: (TCP arc length from the gun-on instant, speed) at its samples."""
    out = []
    t, P = traj.t, traj.tcp[:, :3, 3]
    for a, b in zip(traj.gun_on_t, traj.gun_off_t):
        idx = np.flatnonzero((t > a) & (t < b))
        if len(idx) < 2:
            continue
        k = idx[0]
        w = (a - t[k - 1]) / (t[k] - t[k - 1]) if k > 0 and t[k] > t[k - 1] else 1.0
        p0 = (1 - w) * P[max(k - 1, 0)] + w * P[k]
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.vstack([p0, P[idx]]), axis=0), axis=1))])[1:]
        out.append((s, v_at(idx)))
    return out


def speed_agreement(wc, reference, interp) -> dict | None:
    """max / median of |v_program - v_checked| / v_checked (%) at equal TCP arc length from
    each bead's gun-on instant, over the checked gun-on samples both beads cover; the
    program's speed of an interval is placed at its middle. None without a common bead."""
    from seamgen.check.samples import speed_profile
    from seamgen.verify.compare import tcp_speed

    traj = interp.trajectory
    v_prog = tcp_speed(traj, interp.arc_factor)
    v_chk = speed_profile(reference, wc.chain)
    prog = _along(traj, lambda idx: v_prog[idx])
    chk = _along(reference, lambda idx: v_chk[idx])
    devs = []
    for (s_p, vp), (s_c, vc) in zip(prog, chk):
        ds = np.diff(np.r_[0.0, s_p])
        mid = s_p - ds / 2  # an interval's speed at its middle
        inside = (s_c >= mid[0]) & (s_c <= mid[-1])
        devs.append(np.abs(np.interp(s_c[inside], mid, vp) - vc[inside]) / vc[inside] * 100.0)
    if not devs or not sum(len(d) for d in devs):
        return None
    d = np.concatenate(devs)
    return {"max_pct": round(float(d.max()), 4), "median_pct": round(float(np.median(d)), 4), "samples": int(len(d)),
            "v_min_mm_s": round(float(min(np.min(v) for _, v in prog)) / MM, 2)}


def bead_violations(image: ProgramImage, wc, traj, ref: np.ndarray, v: np.ndarray, vref: np.ndarray,
                    report: bool = True) -> dict:
    """The bead of the interpreted program against the cell's nominal bead over the gun-on
    samples. Returns {"violations" (with report: 'bead' beyond process.bead_tolerance_pct,
    'slow' below process.min_speed_pct), "deviation" {mean, max} %, "min_speed_pct", "flow"}.
    A bead violation names what makes it: no flow signal while the gun is open -> the first
    gun-on motion of the span; a signal unlike the cell's dosing -> the flow switch that
    writes it (FILE:LINE); else the motion of the worst sample (speed change, lag)."""
    from seamgen.check import spans
    from seamgen.verify.violation import Violation

    proc = wc.cell.process
    cell = Dosing.from_process(proc)
    g = traj.gun
    gi = np.flatnonzero(g)
    bead, iv = program_bead(image, wc, traj, ref, v, np.where(g, vref, np.nan))
    u, ratio = bead.u, bead.ratio
    bdev = np.where(g, np.nan_to_num(bead.deviation_pct, nan=100.0), 0.0)
    slow = np.where(g, v / vref * 100.0, 100.0)
    t = traj.t
    u_cell = cell.command(ahead_of(t, v, cell.lead_s))
    for a, b, fs in iv:  # a switch that extrapolates is held to the cell's dosing written by its own law
        if fs.cycle_s > 0 and fs.mode == "speed_proportional" and cell.mode == "speed_proportional":
            m = (t >= a - 1e-9) & (t < b - 1e-9)
            own = replace(fs, extrapolate_s=cell.lead_s)
            u_cell[m] = written_signal(own, replace(cell, lead_s=0.0), t, v, a)[m]
    steps = image.steps
    out: list[Violation] = []

    def active(k):
        for a, b, fs in iv:
            if a - 1e-9 <= t[k] < b - 1e-9:
                return fs
        return None

    tol, vmin = proc.bead_tolerance_pct, proc.min_speed_pct
    for i, j in (spans(g & (bdev > tol)) if report else []):
        k = i + int(np.argmax(bdev[i:j + 1]))
        st = steps[int(traj.leg[k])]
        fs = active(k)
        r = ratio[k] * 100 if np.isfinite(ratio[k]) else 0.0
        at = f"t {t[i]:.3f}-{t[j]:.3f} s, TCP speed {v[k] / MM:.1f} mm/s"
        if fs is None:
            first = steps[int(traj.leg[i])]
            out.append(Violation("bead", first.file, first.line, first.label,
                                 f"no flow signal {proc.flow_signal.name} while the gun is open", bdev[k], tol, "%",
                                 float(t[k]), f"{at}; the dosing signal is not switched on (ANOUT ON / TriggSpeed "
                                 "deleted?)"))
        elif u_cell[k] > 0 and abs(u[k] / u_cell[k] - 1.0) * 100.0 > tol / 2:
            out.append(Violation("bead", fs.file, fs.line, fs.signal or proc.flow_signal.name,
                                 f"bead {r:.1f} % of nominal: the flow signal written is "
                                 f"{u[k] / u_cell[k] * 100:.1f} % of the cell's dosing", bdev[k], tol, "%", float(t[k]),
                                 f"{at}; written: {fs.mode}, factor {fs.factor:g} per m/s, offset {fs.offset:g}, lead "
                                 f"{fs.lead_s * 1000:g} ms{_extrapolated(fs)}; the cell: factor {cell.factor:g} per "
                                 f"m/s, lead {cell.lead_s * 1000:g} ms"))
        else:
            ptp = " (gun open during a PTP)" if st.kind == "ptp" else ""
            out.append(Violation("bead", st.file, st.line, st.label, f"bead {r:.1f} % of nominal{ptp}", bdev[k], tol, "%",
                                 float(t[k]), f"{at}, process {vref[k] / MM:g} mm/s, dosing lag "
                                 f"{proc.dosing_lag_ms:g} ms"))
    for i, j in (spans(g & (slow < vmin)) if report else []):
        k = i + int(np.argmin(slow[i:j + 1]))
        st = steps[int(traj.leg[k])]
        ptp = " (gun open during a PTP)" if st.kind == "ptp" else ""
        out.append(Violation("slow", st.file, st.line, st.label,
                             f"TCP speed {v[k] / MM:.1f} mm/s is {slow[k]:.0f} % of the process speed "
                             f"{vref[k] / MM:g} mm/s, below min_speed_pct{ptp}", slow[k], vmin, "%", float(t[k]),
                             f"t {t[i]:.3f}-{t[j]:.3f} s"))
    return {"violations": out,
            "deviation": ({"mean": round(float(bdev[gi].mean()), 4), "max": round(float(bdev[gi].max()), 4)}
                          if len(gi) else None),
            "min_speed_pct": round(float(slow[gi].min()), 3) if len(gi) else None,
            "flow": {"switches": len(image.flows),
                     "on_s": [round(a, 4) for a, _, _ in iv], "off_s": [round(b, 4) for _, b, _ in iv]}}
