"""`seamgen verify PROGRAM [--run RUN]`: read a robot program back, run it as a controller
would, check what it does and compare it with the checked trajectory of its run.

1. Reading: `read_program` finds the format (export.json, else the file suffixes), reads
   the program's files and asks the format's post-processor for its ProgramImage
   (seamgen.program.image: steps in execution order, SI units, 4x4 poses).
2. Interpreting (`interpret`), from the first step on (the robot stands at that step's axis
   target, or at the cell's home):
   * PTP: all joints on one straight line in joint space from the current joints to the
     target (phase-synchronised), a trapezoidal speed profile with the axes' velocity
     limits x the program's PTP scale and the cell's acceleration limits x the same scale.
     A Cartesian target is solved over all IK solutions; the one whose configuration label
     (KUKA S/T, ABB confdata) equals the written one is taken (nearest to the current
     joints among those); without a label, the solution nearest to the current joints.
   * LIN: position linear, orientation slerp, from the current TCP pose to the target at
     the programmed speed (slower if the orientation speed ORI_SPEED_DEG_S would be
     exceeded), sampled in equal steps no longer than the cell's interpolation cycle (so
     the end of the motion is a sample: its target, or the end of its blend), IK
     warm-started from the previous sample; a sample without a solution stops that motion
     ('unreachable'), a joint jump between two samples is a 'configuration flip'.
   * Blending (an approximation model, `Blend`): a LIN with approx_m = d > 0 followed by
     another LIN leaves its line d before the corner and joins the next one d after it
     (d clamped to half of either segment), on a quadratic Bezier curve with the corner as
     control point, at constant speed (arc length parameterised, sampled like the lines);
     the orientation goes from the one segment's slerp to the other's over the same stretch.
     The blend's samples belong to the LIN whose corner it cuts. PTP blending (C_PTP, a
     zone or r on a joint move) and LIN -> PTP corners stay exact.
   * Gun: on (off) from the start of the switching step + its delay; the start of a LIN
     whose start point is blended is the instant the TCP passes that corner (the middle
     of the blend).
3. Checking: the interpreted samples form a seamgen Trajectory (one leg per step, leg names
   "FILE:LINE"); the collision and clearance check of `seamgen check` (check_collisions)
   and its joint-limit and joint-velocity checks (check_samples) run on it. Acceleration
   and jerk are not checked: with LINs that start at full speed and no acceleration
   planning they are not what a controller does.
4. Comparing with the run (RUN/trajectory.npz, gun-on part): tracking (distance from every
   gun-on program sample to the checked gun-on TCP polyline), axis (angle between the
   nozzle axes there), coverage (every checked gun-on sample near the program's gun-on
   path), sealing speed (TCP speed while the gun is on vs the process speed).

Every violation names the motion statement (FILE:LINE) whose interpolation produced the
worst sample of that violation."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from seamgen import runfolder
from seamgen.errors import InputFileError, ProgramError, SeamgenError
from seamgen.geometry.rotations import angle_between, axis_angle_matrix, invert, rotation_log, slerp
from seamgen.motion.trajectory import Trajectory
from seamgen.program.image import ProgramImage, Step
from seamgen.units import DEG, MM

TRACK_MEAN_MM = 0.3  # gate: mean tracking error of the program against the checked path
TRACK_MAX_MM = 0.5  # gate: max tracking error (or the cell's position tolerance, if smaller)
FLIP_DEG = 5.0  # a joint step larger than this (and than the joint's velocity limit x cycle) is a configuration flip
ORI_SPEED_DEG_S = 200.0  # LIN orientation speed limit (KUKA $VEL.ORI1 default; seamgen writes none)
TOOL_TOL_MM = 0.05  # program tool / robot base vs the cell's: a difference beyond this is a violation
TOOL_TOL_DEG = 0.05
IK_ITERS = 100  # warm-started IK on a LIN sample
IK_TOL = 1e-8  # m, rad: FK of the solved joints repeats the commanded TCP to 10 nm (the speed from it to 0.01 %)
BLEND_MIN_M = 1e-6  # a blend distance below 1 um (after clamping to the segments) is an exact corner
MAX_PRINTED = 20
MAX_WRITTEN = 100
SUFFIXES = {"krl": (".src", ".dat"), "rapid": (".mod", ".modx"), "urscript": (".script",), "csv": (".csv",)}
# where a program states its tool / robot base (for the FILE:LINE of a frames violation)
FRAME_LINES = {"TOOL": {"krl": r"assumed\s+TOOL_DATA", "rapid": r"\btooldata\b", "urscript": r"\bset_tcp\s*\(",
                        "csv": r"^tool,"},
               "ROBROOT": {"krl": r"assumed\s+\$ROBROOT", "csv": r"^robroot,"}}
# printing order: root causes first
KIND_ORDER = ("frames", "unreachable", "configuration", "configuration flip", "tracking", "axis", "coverage",
              "speed", "collision", "nozzle", "self_collision", "clearance", "joint_limit", "velocity")


# -- results ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Violation:
    kind: str
    file: str
    line: int
    label: str  # the point's name as written ('' for an inline target)
    what: str  # e.g. "tracking error", "link_4 - body clearance"
    value: float
    limit: float
    unit: str
    t: float  # s, time of the worst sample in the interpretation
    detail: str = ""

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}" if self.line else self.file

    @property
    def message(self) -> str:
        """FILE:LINE: <point name>: <what> (<value> vs <limit>)"""
        u = f" {self.unit}" if self.unit else ""
        extra = f"; {self.detail}" if self.detail else ""
        return f"{self.where}: {self.label or '-'}: {self.what} ({_g(self.value)}{u} vs {_g(self.limit)}{u}){extra}"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "file": self.file, "line": self.line, "label": self.label, "what": self.what,
                "value": round(float(self.value), 4), "limit": round(float(self.limit), 4), "unit": self.unit,
                "t_s": round(float(self.t), 4), "message": self.message}


def _g(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) < 1e4 else f"{x:.0f}"


@dataclass(frozen=True, eq=False)
class Interpretation:
    """The program as the controller runs it: the samples (physical TCP: the cell's tool),
    the step index of each sample, and what went wrong while interpreting."""

    trajectory: Trajectory
    step_start: np.ndarray  # (S,) s, start time of each step
    step_end: np.ndarray
    gun_events: tuple[tuple[float, bool], ...]  # (time, on), sorted
    violations: tuple[Violation, ...]
    # (K,) path length / chord of the commanded path over the interval ending at each sample
    # (1 on lines and PTPs, > 1 across a blend's curve): chord speeds x this = path speeds
    arc_factor: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class VerifyResult:
    fmt: str
    folder: Path
    run: Path
    image: ProgramImage
    interpretation: Interpretation
    metrics: dict
    gates: dict
    violations: tuple[Violation, ...]
    wall_s: float = 0.0
    report: dict = field(default_factory=dict)  # the verify.json content

    @property
    def ok(self) -> bool:
        return all(self.gates.values())


# -- reading ------------------------------------------------------------------------------
def _format_of_folder(folder: Path) -> str:
    export = runfolder.read_export(folder)
    if export is not None:
        fmt = export.get("format")
        if fmt in SUFFIXES:
            return fmt
        raise InputFileError(f"{runfolder.EXPORT} names an unknown format {fmt!r}", folder / runfolder.EXPORT)
    found = [f for f, suf in SUFFIXES.items() if any(p.suffix.lower() in suf for p in folder.iterdir() if p.is_file())]
    if len(found) == 1:
        return found[0]
    if not found:
        raise InputFileError("no robot program in this folder (.src/.dat, .mod, .script or .csv)", folder)
    raise InputFileError(f"the folder holds programs of several formats ({', '.join(found)}): name a file", folder)


def _format_of_file(path: Path) -> str:
    for fmt, suf in SUFFIXES.items():
        if path.suffix.lower() in suf:
            return fmt
    raise InputFileError(f"unknown program file type {path.suffix or '(none)'!r}: .src/.dat (KRL), .mod (RAPID), "
                         ".script (URScript) or .csv", path)


def program_files(path: str | Path) -> tuple[str, Path, dict[str, str]]:
    """(format, program folder, {file name: text}) of a program folder or a file in it. All
    files of the format in the folder are read (a KRL program is all its .src/.dat pairs)."""
    path = Path(path)
    if not path.exists():
        raise InputFileError("program not found", path)
    if path.is_dir():
        folder, fmt = path, _format_of_folder(path)
    else:
        folder, fmt = path.parent, _format_of_file(path)
    files = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in SUFFIXES[fmt]:
            try:
                files[p.name] = p.read_text(encoding="utf-8")
            except UnicodeDecodeError as e:
                raise InputFileError(f"not a text file (byte {e.start} is not UTF-8)", p) from None
            except OSError as e:
                raise InputFileError(f"cannot read ({e.strerror})", p) from None
    if not files:
        raise InputFileError(f"no {fmt} program files ({'/'.join(SUFFIXES[fmt])}) in the folder", folder)
    return fmt, folder, files


def parser_of(fmt: str):
    """The post-processor module of fmt if it can read programs back (parse and image)."""
    from seamgen.program import format_module

    try:
        module = format_module(fmt)
    except ImportError as e:
        raise ProgramError(f"the {fmt} post-processor cannot be loaded ({e})", f"--format {fmt}") from None
    if not (callable(getattr(module, "parse", None)) and callable(getattr(module, "image", None))):
        raise ProgramError(f"reading {fmt} programs back is not implemented yet (no parse/image)", fmt)
    return module


def _read(path: str | Path) -> tuple[str, Path, dict[str, str], ProgramImage]:
    fmt, folder, files = program_files(path)
    module = parser_of(fmt)
    try:
        image = module.image(module.parse(files))
    except SeamgenError:
        raise
    except (ValueError, KeyError, IndexError, TypeError) as e:
        raise ProgramError(f"cannot read the {fmt} program ({type(e).__name__}: {e})", folder) from None
    if not image.steps:
        raise ProgramError("the program has no motion statement", folder)
    return fmt, folder, files, image


def read_program(path: str | Path) -> tuple[str, dict[str, str], ProgramImage]:
    """(format, {file: text}, ProgramImage) of a program folder or a file in it."""
    fmt, _, files, image = _read(path)
    return fmt, files, image


# -- kinematics helpers -------------------------------------------------------------------
def program_chain(wc, tool: np.ndarray):
    """The robot of the cell with the program's TCP (tool in the controller's flange frame,
    seamgen.program.motionlist.controller_tool convention)."""
    from seamgen.robots.kinematics import Chain

    tip = wc.chain.robot.tip
    F = np.eye(4)
    F[:3, 3] = tip[:3, 3]
    return Chain(wc.chain.robot, base=wc.chain.base, tcp=invert(tip) @ F @ np.asarray(tool, float))


def _frame_diff(A, B) -> tuple[float, float]:
    """(position difference m, rotation angle rad) between two 4x4 frames."""
    dp = float(np.linalg.norm(A[:3, 3] - B[:3, 3]))
    da = float(np.linalg.norm(rotation_log(A[:3, :3].T @ B[:3, :3])))
    return dp, da


def _turn_variants(chain, sols: np.ndarray) -> np.ndarray:
    """The solutions plus their +-2 pi variants on joints whose range allows it."""
    out = [s for s in sols]
    for j in range(chain.n):
        if chain.upper[j] - chain.lower[j] <= 2 * np.pi:
            continue
        more = []
        for s in out:
            for d in (2 * np.pi, -2 * np.pi):
                v = s.copy()
                v[j] += d
                if chain.lower[j] <= v[j] <= chain.upper[j]:
                    more.append(v)
        out += more
    return np.array(out).reshape(-1, chain.n)


def cartesian_solutions(chain, target: np.ndarray, q_now: np.ndarray) -> np.ndarray:
    """All joint solutions (k, n) of a world TCP pose: IK from the chain's seeds and from
    the current joints, with +-2 pi turns where the joint range allows."""
    sols = list(chain.ik_all(target))
    r = chain.ik(target, q_now)
    if bool(r.ok):
        sols.append(r.q)
    if not sols:
        return np.zeros((0, chain.n))
    S = _turn_variants(chain, np.array(sols))
    keep: list[np.ndarray] = []
    for s in S:
        if all(np.max(np.abs(s - o)) > 1e-3 for o in keep):
            keep.append(s)
    return np.array(keep)


def _ptp_profile(dq: np.ndarray, vmax: np.ndarray, amax: np.ndarray):
    """Synchronised trapezoid: s(t) in [0, 1] shared by all joints, set by the joint that
    needs longest at its velocity and acceleration limit. Returns (T, v_s, a_s)."""
    d = np.abs(dq)
    moving = d > 1e-12
    if not moving.any():
        return 0.0, 0.0, 0.0
    v_s = float(np.min(vmax[moving] / d[moving]))
    a_s = float(np.min(amax[moving] / d[moving]))
    if v_s * v_s / a_s >= 1.0:  # triangle: never reaches v_s
        v_s = math.sqrt(a_s)
        return 2.0 / v_s, v_s, a_s
    return 1.0 / v_s + v_s / a_s, v_s, a_s


def _ptp_eval(tau: np.ndarray, T: float, v_s: float, a_s: float):
    """s, s', s'' of the trapezoid at times tau in [0, T]."""
    ta = v_s / a_s
    s = np.empty_like(tau)
    sd = np.empty_like(tau)
    sdd = np.empty_like(tau)
    acc, dec = tau < ta, tau > T - ta
    mid = ~(acc | dec)
    s[acc], sd[acc], sdd[acc] = 0.5 * a_s * tau[acc] ** 2, a_s * tau[acc], a_s
    s[mid], sd[mid], sdd[mid] = 0.5 * a_s * ta**2 + v_s * (tau[mid] - ta), v_s, 0.0
    r = T - tau[dec]
    s[dec], sd[dec], sdd[dec] = 1.0 - 0.5 * a_s * r**2, a_s * r, -a_s
    return np.clip(s, 0.0, 1.0), sd, sdd


# -- LIN geometry: straight segments and the blends between them -------------------------
def _smoothstep(w) -> np.ndarray:
    w = np.clip(np.asarray(w, float), 0.0, 1.0)
    return w * w * (3.0 - 2.0 * w)


class LinSegment:
    """The programmed straight line of a LIN from pose A to pose B (4x4, world, m): position
    linear and orientation slerp on one parameter u in [0, 1] (u outside it extrapolates
    the line and the rotation, which a blend uses), run in T = max(L / v, angle / 200 deg/s)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, v: float):
        self.A, self.B, self.v = np.asarray(A, float), np.asarray(B, float), float(v)
        self.delta = self.B[:3, 3] - self.A[:3, 3]
        self.L = float(np.linalg.norm(self.delta))
        w = rotation_log(self.A[:3, :3].T @ self.B[:3, :3])
        self.th = float(np.linalg.norm(w))
        self.axis = w / self.th if self.th > 1e-12 else np.array([0.0, 0.0, 1.0])
        self.T = max(self.L / self.v, self.th / (ORI_SPEED_DEG_S * DEG))

    @property
    def speed(self) -> float:
        """The TCP speed along the segment (m/s): v, or less where the orientation limit rules."""
        return self.L / self.T if self.T > 0 else self.v

    def position(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        return self.A[:3, 3] + u[..., None] * self.delta

    def rotation(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        if self.th <= 1e-12:
            return np.broadcast_to(self.A[:3, :3], u.shape + (3, 3)).copy()
        return self.A[:3, :3] @ axis_angle_matrix(self.axis, u * self.th)

    def pose(self, u) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, float))
        P = np.tile(np.eye(4), (len(u), 1, 1))
        P[:, :3, :3] = self.rotation(u)
        P[:, :3, 3] = self.position(u)
        return P


class Blend:
    """The approximation (KRL C_DIS, RAPID zone, URScript r) of the corner between LIN
    segment a (ending at the corner) and b (starting there), as verify models it:

    * it starts where the TCP is d before the corner on a and ends d after it on b, with
      d = min(approximation distance, a.L / 2, b.L / 2) (blends of one segment never overlap);
    * the position follows the quadratic Bezier curve from that start to that end with the
      corner as control point: tangent to a at its start and to b at its end, closest to
      the corner at its middle, at d * sin(theta / 2) / 2 (theta: the turning angle);
    * the orientation goes from a's slerp (continued past the corner) to b's slerp (started
      before it), weighted with a smoothstep of the travelled fraction: equal to a's at the
      start, b's at the end, the rotation speed continuous at both;
    * the TCP runs along it at constant speed (arc length parameterised, the mean of the two
      segments' speeds; slower only if the orientation speed limit demands it), in T.

    An approximation of what a controller does (KUKA's C_DIS contour, ABB's corner zone and
    UR's blend are each their own curve), not a model of one."""

    TABLE = 256  # Simpson intervals of the arc-length table

    def __init__(self, a: LinSegment, b: LinSegment, d: float):
        self.a, self.b = a, b
        self.d = float(max(0.0, min(d, a.L / 2, b.L / 2)))
        self.ua = 1.0 - self.d / a.L if a.L > 0 else 1.0
        self.ub = self.d / b.L if b.L > 0 else 0.0
        self.start = a.position(self.ua)
        self.corner = a.B[:3, 3].copy()
        self.end = b.position(self.ub)
        n = self.TABLE
        tg = np.linspace(0.0, 1.0, n + 1)
        f, fm = self._speed(tg), self._speed((tg[:-1] + tg[1:]) / 2)
        self._t = tg
        self._s = np.concatenate([[0.0], np.cumsum((f[:-1] + 4 * fm + f[1:]) / (6 * n))])
        self.length = float(self._s[-1])
        R0, R1 = a.rotation(self.ua), b.rotation(self.ub)
        turn = float(np.linalg.norm(rotation_log(R0.T @ R1)))
        v = (a.speed + b.speed) / 2
        self.T = max(self.length / v, turn / (ORI_SPEED_DEG_S * DEG)) if v > 0 else 0.0

    def _speed(self, t) -> np.ndarray:
        """|dc/dt| of the Bezier curve."""
        t = np.asarray(t, float)[..., None]
        return np.linalg.norm(2 * (1 - t) * (self.corner - self.start) + 2 * t * (self.end - self.corner), axis=-1)

    def bezier(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None]
        return (1 - t) ** 2 * self.start + 2 * t * (1 - t) * self.corner + t**2 * self.end

    def t_of(self, s) -> np.ndarray:
        """The Bezier parameter at arc length s (m from the blend's start)."""
        return np.interp(np.asarray(s, float), self._s, self._t)

    def point(self, s) -> np.ndarray:
        return self.bezier(self.t_of(s))

    def tangent(self, s) -> np.ndarray:
        """Unit tangent at arc length s."""
        t = self.t_of(s)[..., None]
        d = 2 * (1 - t) * (self.corner - self.start) + 2 * t * (self.end - self.corner)
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)

    @property
    def corner_distance(self) -> float:
        """The blend's closest distance to the corner (at its middle): d * sin(theta / 2) / 2."""
        return float(np.linalg.norm(self.bezier(0.5) - self.corner))

    def rotation(self, s) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        if self.length <= 0:
            return self.b.rotation(np.full(len(s), self.ub))
        Ra = self.a.rotation(self.ua + s / self.a.L)
        Rb = self.b.rotation(self.ub - (self.length - s) / self.b.L)
        return slerp(Ra, Rb, _smoothstep(s / self.length))

    def pose(self, s) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        P = np.tile(np.eye(4), (len(s), 1, 1))
        P[:, :3, :3] = self.rotation(s)
        P[:, :3, 3] = self.point(s)
        return P


# -- interpretation -----------------------------------------------------------------------
def interpret(image: ProgramImage, wc) -> Interpretation:
    """Run the program's steps as a controller would (module docstring)."""
    from seamgen.motion.timing import Limits
    from seamgen.program.config import Configurations

    chain = wc.chain
    pchain = program_chain(wc, image.tool)
    mot = wc.cell.motion
    dt = mot.ipo_cycle_ms / 1000.0
    lim = Limits.from_cell(wc.robot, mot)
    v_full = np.asarray(wc.robot.velocity, float)
    a_full = lim.acceleration / mot.limit_scale
    conf = Configurations(chain)
    flip = np.maximum(FLIP_DEG * DEG, v_full * dt)
    base = np.asarray(image.base, float)
    steps = image.steps
    names = wc.robot.joint_names
    viol: list[Violation] = []

    def label_of(q):
        try:
            return conf.of(image.config_kind, q)
        except (ValueError, AttributeError, NotImplementedError):
            return None

    def add(kind, st: Step, what, value, limit, unit, tt, detail=""):
        viol.append(Violation(kind, st.file, st.line, st.label, what, float(value), float(limit), unit, float(tt), detail))

    s0 = steps[0]
    q_cur = np.array(s0.q, float) if s0.q is not None else np.asarray(wc.home, float).copy()
    T_list, Q, QD, QDD = [0.0], [q_cur.copy()], [np.zeros(chain.n)], [np.zeros(chain.n)]
    LEG, EXACT, ARC = [0], [True], [1.0]  # EXACT: qd, qdd known analytically (PTP); ARC: arc / chord
    t = 0.0
    start = np.zeros(len(steps))
    end = np.zeros(len(steps))
    ref = np.full(len(steps), np.nan)  # gun reference of each step: its start, or where it passes a blended start point
    carry = None  # (the next LIN's segment, its parameter where the blend ends) after a blend

    def lin_speed(s: Step) -> float:
        return s.speed_m_s if s.speed_m_s is not None and s.speed_m_s > 0 else wc.cell.process.speed_mm_s * MM

    def sample(tk, qk, leg, qdk=None, qddk=None, arc=1.0):
        T_list.append(tk)
        Q.append(qk)
        QD.append(np.zeros(chain.n) if qdk is None else qdk)
        QDD.append(np.zeros(chain.n) if qddk is None else qddk)
        LEG.append(leg)
        EXACT.append(qdk is not None)
        ARC.append(float(arc))

    for i, st in enumerate(steps):
        start[i] = t
        if np.isnan(ref[i]):
            ref[i] = t
        if st.kind == "ptp":
            if st.q is not None:
                q_t = np.asarray(st.q, float)
            elif st.pose is not None:
                target = base @ st.pose
                sols = cartesian_solutions(pchain, target, q_cur)
                if len(sols) == 0:
                    r = pchain.ik(target, q_cur)
                    add("unreachable", st, "PTP target out of reach", float(r.pos_err) / MM, 0.0, "mm", t,
                        "no joint solution (IK error of the nearest)")
                    end[i] = t
                    continue
                cand = sols
                if st.config is not None and image.config_kind is not None:
                    labels = [label_of(s) for s in sols]
                    match = [k for k, lb in enumerate(labels) if lb is not None and tuple(lb) == tuple(st.config)]
                    if match:
                        cand = sols[match]
                    elif any(lb is not None for lb in labels):
                        have = sorted({tuple(lb) for lb in labels if lb is not None})
                        add("configuration", st, f"no joint solution has the written configuration "
                            f"{_config_text(image.config_kind, st.config)}", 0, 1, "", t,
                            f"the {len(sols)} solutions have {'; '.join(_config_text(image.config_kind, h) for h in have)};"
                            " the nearest is taken")
                q_t = cand[int(np.argmin(np.linalg.norm(cand - q_cur, axis=1)))]
            else:
                raise ProgramError("a PTP without a target", st.where)
            dq = q_t - q_cur
            if st.joint_speed is not None:
                vmax, amax = np.minimum(v_full, float(st.joint_speed)), lim.acceleration
            else:
                scale = st.vel_scale if st.vel_scale is not None else mot.limit_scale
                vmax, amax = v_full * scale, a_full * scale
            T, v_s, a_s = _ptp_profile(dq, vmax, amax)
            if T > 0:
                n = max(1, math.ceil(T / dt - 1e-9))
                tau = T * np.arange(1, n + 1) / n
                s, sd, sdd = _ptp_eval(tau, T, v_s, a_s)
                for k in range(n):
                    sample(t + tau[k], q_t.copy() if k == n - 1 else q_cur + s[k] * dq, i, sd[k] * dq, sdd[k] * dq)
                t += T
            q_cur = q_t.copy()
        elif st.kind == "lin":
            if st.pose is None:
                raise ProgramError("a LIN without a Cartesian target", st.where)
            if not (st.speed_m_s is not None and st.speed_m_s > 0):
                add("speed", st, "LIN without a speed", 0.0, wc.cell.process.speed_mm_s, "mm/s", t)
            # the programmed line: from the current pose, or (start point blended by the
            # previous LIN) from that LIN's target, entered where its blend ended
            if carry is not None:
                seg, u0 = carry
            else:
                seg, u0 = LinSegment(pchain.fk(q_cur), base @ st.pose, lin_speed(st)), 0.0
            carry = None
            blend = None
            q_target = None  # joints at the programmed point when a blend passes it by (ABB ConfL)
            nxt = steps[i + 1] if i + 1 < len(steps) else None
            if st.approx_m > 0 and nxt is not None and nxt.kind == "lin" and nxt.pose is not None:
                b = Blend(seg, LinSegment(seg.B, base @ nxt.pose, lin_speed(nxt)), st.approx_m)
                if b.d > BLEND_MIN_M and b.T > 0:
                    blend = b
            u1 = blend.ua if blend is not None else 1.0
            T_lin = max(u1 - u0, 0.0) * seg.T
            T_bl = blend.T if blend is not None else 0.0
            T = T_lin + T_bl
            L_lin = max(u1 - u0, 0.0) * seg.L
            L = L_lin + (blend.length if blend is not None else 0.0)  # path of this step

            if T > 0:
                n = max(1, math.ceil(T / dt - 1e-9))
                tau = T * np.arange(1, n + 1) / n
                targets = np.empty((n, 4, 4))
                on_line = tau <= T_lin + 1e-12 if blend is not None else np.ones(n, bool)
                if on_line.any():
                    uu = u0 + (u1 - u0) * (tau[on_line] / T_lin if T_lin > 0 else np.ones(int(on_line.sum())))
                    targets[on_line] = seg.pose(np.minimum(uu, u1))
                if blend is not None and (~on_line).any():
                    ss = np.clip((tau[~on_line] - T_lin) / T_bl, 0.0, 1.0) * blend.length
                    targets[~on_line] = blend.pose(ss)
                targets[-1] = blend.b.pose(blend.ub)[0] if blend is not None else seg.B  # the end exactly
                # commanded path length over each sample interval vs its chord (the blend's curve)
                along = np.where(tau <= T_lin, L_lin * tau / T_lin if T_lin > 0 else L_lin,
                                 L_lin + (tau - T_lin) / (T_bl if T_bl > 0 else 1.0) * (blend.length if blend else 0.0))
                chord = np.linalg.norm(np.diff(np.vstack([seg.position(u0), targets[:, :3, 3]]), axis=0), axis=1)
                arc = np.where(chord > 1e-12, np.diff(np.r_[0.0, along]) / np.maximum(chord, 1e-12), 1.0)
                flipped, stop, q_prev = None, None, q_cur
                near = (math.inf, q_cur)  # the sample nearest the target (a blended one is not a sample)
                for k in range(n):
                    # warm start from the previous sample, extrapolated by one step (converges
                    # in fewer iterations to the same branch)
                    r = pchain.ik(targets[k], 2 * q_cur - q_prev, IK_ITERS, IK_TOL, IK_TOL)
                    if not bool(r.ok):
                        r = pchain.ik(targets[k], q_cur, IK_ITERS, IK_TOL, IK_TOL)
                    tk = t + tau[k]
                    if not bool(r.ok):  # the controller stops here; the program goes on from this pose
                        stop = (k, tk)
                        break
                    jump = np.abs(r.q - q_cur) / flip
                    j = int(np.argmax(jump))
                    if jump[j] > 1 and (flipped is None or abs(r.q[j] - q_cur[j]) > flipped[0]):
                        flipped = (float(abs(r.q[j] - q_cur[j])), j, tk)
                    sample(tk, r.q, i, arc=max(1.0, float(arc[k])))
                    q_prev, q_cur = q_cur, r.q
                    dk = float(np.linalg.norm(targets[k, :3, 3] - seg.B[:3, 3]))
                    if dk < near[0]:
                        near = (dk, r.q)
                if stop is not None:
                    ts = tau[stop[0]]  # how far along this motion's path it stopped
                    at = (L_lin * (ts / T_lin if T_lin > 0 else 1.0) if blend is None or ts <= T_lin
                          else L_lin + (ts - T_lin) / T_bl * blend.length)
                    far = pchain.ik(seg.B, q_cur, iters=2 * IK_ITERS)
                    if bool(far.ok):
                        add("unreachable", st, "LIN path leaves the workspace or the joint limits", at / MM,
                            0.0, "mm", stop[1], f"at {at / MM:.1f} of {L / MM:.1f} mm; the target itself "
                            "is reachable (another configuration?)")
                    else:
                        add("unreachable", st, "LIN target out of reach", float(far.pos_err) / MM, 0.0, "mm", stop[1],
                            f"the path leaves the workspace at {at / MM:.1f} of {L / MM:.1f} mm; value: "
                            "the target's IK position error")
                    T = tau[stop[0] - 1] if stop[0] > 0 else 0.0
                    blend = None  # stopped: the next motion starts from here, exactly
                if flipped is not None:
                    add("configuration flip", st, f"{names[flipped[1]]} jumps between two samples", flipped[0] / DEG,
                        flip[flipped[1]] / DEG, "deg", flipped[2])
                if blend is not None and image.config_kind == "abb" and st.config is not None:
                    # the configuration is that of the programmed point, which the blend passes by
                    rt = pchain.ik(seg.B, near[1], IK_ITERS, IK_TOL, IK_TOL)
                    q_target = rt.q if bool(rt.ok) else None
                if blend is not None:  # the next LIN goes on from the blend's end; its gun reference:
                    carry = (blend.b, blend.ub)  # the instant the TCP passes the blended corner
                    ref[i + 1] = t + T_lin + T_bl / 2
                t += T
            if image.config_kind == "abb" and st.config is not None:
                lb = label_of(q_cur if q_target is None else q_target)
                if lb is not None and tuple(lb) != tuple(st.config):
                    where = "ends" if q_target is None else "passes its (blended) target"
                    add("configuration", st, f"LIN {where} in configuration {_config_text(image.config_kind, lb)}, "
                        f"written {_config_text(image.config_kind, st.config)}", 0, 1, "", t)
        else:
            raise ProgramError(f"unknown motion kind {st.kind!r}", st.where)
        end[i] = t

    tt = np.array(T_list)
    q = np.array(Q)
    exact = np.array(EXACT)
    qd, qdd = np.array(QD), np.array(QDD)
    if len(tt) > 1:
        qd = np.where(exact[:, None], qd, np.gradient(q, tt, axis=0))
        qdd = np.where(exact[:, None], qdd, np.gradient(qd, tt, axis=0))
    leg = np.array(LEG, int)
    # gun
    events = []
    for gsw in image.guns:  # a switch after the last step (KRL DISTANCE=1 on it): at its end
        t_sw = ref[int(gsw.step)] if 0 <= gsw.step < len(steps) else (end[-1] if gsw.step >= len(steps) else 0.0)
        events.append((float(t_sw + gsw.delay_s), bool(gsw.on)))
    events.sort(key=lambda e: e[0])
    gun = np.zeros(len(tt), bool)
    for te, on in events:
        gun[tt >= te - 1e-12] = on
    on_t, off_t = _switch_times(events, float(tt[-1]))
    roles: list[str] = []
    for i, st in enumerate(steps):
        if st.kind == "ptp":
            roles.append("ptp")
        elif gun[leg == i].any() or any(on and start[i] - 1e-9 <= te <= end[i] + 1e-9 for te, on in events):
            roles.append("seal")
        else:
            last_ptp = max((n for n, r in enumerate(roles) if r == "ptp"), default=-1)
            roles.append("retreat" if "seal" in roles[last_ptp + 1:] else "approach")
    K = len(tt)
    traj = Trajectory(
        dt=dt, t=tt, q=q, qd=qd, qdd=qdd, tcp=chain.fk(q), gun=gun, leg=leg,
        seam_s=np.full(K, np.nan), v_ref=np.full(K, np.nan),
        leg_names=tuple(st.where for st in steps), leg_kinds=tuple(st.kind for st in steps), leg_roles=tuple(roles),
        leg_seams=tuple("" for _ in steps), leg_t=np.column_stack([start, end]),
        gun_on_t=np.array(on_t, float), gun_off_t=np.array(off_t, float))
    return Interpretation(traj, start, end, tuple(events), tuple(viol), np.array(ARC, float))


def _config_text(kind: str | None, label) -> str:
    label = tuple(int(x) for x in label)
    if kind == "kuka" and len(label) == 2:
        return f"S {label[0]}, T {label[1]}"
    if kind == "abb":
        return "[" + ",".join(str(x) for x in label) + "]"
    return str(label)


def _switch_times(events, t_end: float) -> tuple[list[float], list[float]]:
    """Gun on / off instants where the state changes; an open gun is closed at the end."""
    on_t, off_t, state = [], [], False
    for te, on in events:
        if on and not state:
            on_t.append(te)
        elif state and not on:
            off_t.append(te)
        state = on
    if state:
        off_t.append(max(t_end, on_t[-1]))
    return on_t, off_t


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


def _tcp_speed(traj: Trajectory, arc_factor: np.ndarray | None = None) -> np.ndarray:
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


# -- the whole verification ---------------------------------------------------------------
def frame_line(files: dict[str, str] | None, fmt: str, which: str) -> tuple[str, int] | None:
    """(file, line) of the first line stating the program's tool ('TOOL') or robot base
    ('ROBROOT'), or None."""
    import re

    pat = FRAME_LINES.get(which, {}).get(fmt)
    if not pat or not files:
        return None
    rx = re.compile(pat, re.I)
    for name in sorted(files):
        for n, line in enumerate(files[name].splitlines(), 1):
            if rx.search(line):
                return name, n
    return None


def verify_image(image: ProgramImage, wc, reference: Trajectory, scene=None,
                 files: dict[str, str] | None = None) -> tuple[Interpretation, dict, dict, list[Violation]]:
    """Interpret, check and compare a ProgramImage against the checked trajectory of its
    run (files: the program text, to name the line of a tool mismatch). Returns
    (interpretation, metrics, gates, violations in printing order)."""
    from seamgen.check.stage import CUTOFF_M, LIMIT_RTOL, _spans, check_collisions, check_samples
    from seamgen.collision.scene import CollisionScene
    from seamgen.motion.timing import Limits
    from seamgen.plan.evaluate import stats
    from seamgen.program.motionlist import controller_tool

    proc, mot = wc.cell.process, wc.cell.motion
    viol: list[Violation] = []
    steps = image.steps
    first_file = steps[0].file
    # frames: the program's tool and robot base against the cell's
    frames_ok = True
    for name, T_prog, T_cell in (("TOOL", image.tool, controller_tool(wc.chain)),
                                 ("ROBROOT", image.robroot, wc.chain.base)):
        if T_prog is None:
            continue
        file, line = frame_line(files, image.fmt, name) or (first_file, 0)
        dp, da = _frame_diff(np.asarray(T_prog, float), T_cell)
        if dp > TOOL_TOL_MM * MM or da > TOOL_TOL_DEG * DEG:
            frames_ok = False
            what = ("tool (TCP in the flange) differs from the cell's" if name == "TOOL"
                    else "robot base differs from the cell's")
            by_angle = da / (TOOL_TOL_DEG * DEG) > dp / (TOOL_TOL_MM * MM)
            value, limit, unit = (da / DEG, TOOL_TOL_DEG, "deg") if by_angle else (dp / MM, TOOL_TOL_MM, "mm")
            use = "tool is the real nozzle" if name == "TOOL" else "placement is used"
            viol.append(Violation("frames", file, line, name, what, value, limit, unit, 0.0,
                                  f"{dp / MM:.3f} mm and {da / DEG:.3f} deg; the cell's {use}"))
    interp = interpret(image, wc)
    viol += interp.violations
    traj = interp.trajectory
    K = traj.n_samples

    def step_at(k) -> Step:
        return steps[int(traj.leg[k])]

    def spans(kind, mask, score, value, limit, unit, what, detail=None):
        for i, j in _spans(mask):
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
    tol_max = min(TRACK_MAX_MM, proc.position_tolerance_mm)
    tol_mean = min(TRACK_MEAN_MM, proc.position_tolerance_mm)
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
    spans("tracking", g & (track > tol_max * MM), track, track / MM, tol_max, "mm",
          "tracking error (distance to the checked path)")
    spans("axis", g & (axis > proc.axis_tolerance_deg * DEG), axis, axis / DEG, proc.axis_tolerance_deg, "deg",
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
    for i, j in _spans(cov_bad):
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
    v = _tcp_speed(traj, interp.arc_factor)
    dev = np.where(g, np.abs(v - vref) / vref * 100.0, 0.0)
    spans("speed", g & (dev > mot.speed_tolerance_pct), dev, dev, mot.speed_tolerance_pct, "%",
          lambda k: f"sealing speed {v[k] / MM:.1f} mm/s, process {vref[k] / MM:g} mm/s"
          + (" (gun open during a PTP)" if step_at(k).kind == "ptp" else ""))
    finite_cov = cov_d[np.isfinite(cov_d)]
    metrics = {
        "tracking_error_mm": tr_stats,
        "axis_error_deg": ax_stats,
        "coverage": {"checked_samples": int(len(R)), "uncovered_samples": int(cov_bad.sum()),
                     "max_gap_mm": (round(float(finite_cov.max()) / MM, 4) if len(finite_cov) == len(R) and len(R)
                                    else None)},
        "speed_deviation_pct": ({"mean": round(float(dev[gi].mean()), 4), "max": round(float(dev[gi].max()), 4)}
                                if len(gi) else None),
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
                   "clearance_mm": proc.clearance_mm, "velocity_deg_s": np.round(limits.velocity / DEG, 3).tolist()},
    }
    interp_kinds = {x.kind for x in interp.violations}
    sd = metrics["speed_deviation_pct"]
    gates = {
        "frames": frames_ok,
        "reachable": not ({"unreachable", "configuration", "configuration flip"} & interp_kinds),
        "tracking": tr_stats is not None and tr_stats["mean"] <= tol_mean and tr_stats["max"] <= tol_max,
        "axis": ax_stats is not None and ax_stats["max"] <= proc.axis_tolerance_deg,
        "coverage": len(R) > 0 and not cov_bad.any(),
        "speed": sd is not None and sd["max"] <= mot.speed_tolerance_pct and "speed" not in interp_kinds,
        "collisions": v_c["collisions"] == 0,
        "clearance": v_c["min_clearance_mm"] >= proc.clearance_mm,
        "joint_limits": v_s["joint_limit_margin_deg"] >= 0,
        "joint_velocity": vel_use <= 1 + LIMIT_RTOL,
    }
    order = {k: n for n, k in enumerate(KIND_ORDER)}

    def severity(x: Violation) -> float:
        if not math.isfinite(x.value):
            return -math.inf
        return -(abs(x.value) / x.limit) if x.limit else -abs(x.value)

    viol.sort(key=lambda x: (order.get(x.kind, len(order)), severity(x), x.t))
    return interp, metrics, gates, viol


def verify_program(path: str | Path, run: str | Path | None = None, write: bool = True) -> VerifyResult:
    """Read, interpret, check and compare a program; write PROGRAM_FOLDER/verify.json."""
    t0 = time.perf_counter()
    fmt, folder, files, image = _read(path)
    run_dir = runfolder.program_run(folder, run)
    reference = runfolder.load_trajectory(run_dir)
    wc = runfolder.load_workcell(run_dir)
    interp, metrics, gates, viol = verify_image(image, wc, reference, files=files)
    wall = time.perf_counter() - t0
    report = {
        "format": fmt,
        "program": {name: _sha256_text(text) for name, text in sorted(files.items())},
        "reference": {**runfolder.input_hashes(run_dir), "check_failed_gates": runfolder.failed_gates(run_dir)},
        "ok": all(gates.values()),
        "gates": gates,
        "metrics": metrics,
        "n_violations": len(viol),
        "violations": [x.to_dict() for x in viol[:MAX_WRITTEN]],
        "interpretation": {"blending": "LIN-LIN blends simulated: quadratic Bezier from d before to d after the "
                                       "corner (d clamped to half of each segment), constant speed; PTP corners exact",
                           "ptp_profile": "synchronised trapezoid: velocity and acceleration limits x the PTP scale",
                           "not_checked": ["joint acceleration", "joint jerk"]},
    }
    if write:
        runfolder.write_verify(folder, report)
    return VerifyResult(fmt, folder, run_dir, image, interp, metrics, gates, tuple(viol), wall, report)


def _sha256_text(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode("utf-8")).hexdigest()
