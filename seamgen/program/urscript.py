"""Universal Robots URScript post-processor: one NAME.script holding `def NAME():` ... `end`
and the call `NAME()` (optional when read back: a script sent to port 30002 must end with
`end`). movej to joint targets (home, via points, the pre-point of each
pass: UR has no configuration bits, the joints are the configuration), movel with a blend
radius while sealing, the gun by set_standard_digital_out. Poses are in the robot base
frame (URScript has no work-object frame in a program): lower() maps the motion list's
body-frame poses by inv(robroot) @ base. What is written and read, and what is assumed:
docs/formats/urscript.md.

The module protocol (see image.py): lower(ml, name) -> Doc, format(doc) -> {file: text},
render = format . lower, parse(files) -> Doc (lark grammar of exactly the emitted subset,
comments kept, ProgramError "FILE:LINE" otherwise), image(doc) -> ProgramImage."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from seamgen.errors import ProgramError, SeamgenError
from seamgen.program.fmt import num, sanitize_name
from seamgen.program.grammar import LineGrammar
from seamgen.program.image import GunSwitch, ProgramImage, Step
from seamgen.program import urdosing
from seamgen.program.motionlist import Lin, MotionList, Ptp
from seamgen.units import from_ms, to_deg, to_mm

# assumptions, each in one place (stated in the program's header comments)
GUN_OUTPUT = 0  # set_standard_digital_out(n, ..) that opens the sealing gun (0..7)
JOINT_SPEED_MAX = math.pi  # rad/s: movej v = vel_ptp_pct % of this (180 deg/s, a UR joint's limit) when the
JOINT_ACC_MAX = 2 * math.pi  # rad/s^2: movej a = vel_ptp_pct % of this  motion list does not know the robot's
LIN_ACC = 1.2  # m/s^2: movel a (UR's default tool acceleration)
PTP_BLEND = 0.01  # m: movej r of a blended (approximated) PTP via point
POS_DIGITS = 6  # m (1 um, as KRL's mm with 3 decimals)
ROT_DIGITS = 6  # rad (rotation vector and joints)
SPEED_DIGITS = 4  # m/s, rad/s, m/s^2, rad/s^2
N_JOINTS = 6
N_OUTPUTS = 8  # standard digital outputs 0..7

ROBROOT_RE = re.compile(r"^#\s*robroot\s*=\s*p\[([^\]]*)\]")
DELAY_RE = re.compile(r"\bdelay\s+(\S+)\s*ms\b")
MOTIONS = ("movej", "movel")


# -- the syntax tree -------------------------------------------------------------------------
@dataclass(frozen=True)
class Line:
    """One line of the program, numbers as written (strings).

    kind: blank | comment | def | end | call | movej | movel | set_tcp | dout, and the dosing
      lines of seamgen.program.urdosing (thread .. sync, run, kill, aout).
    args: def/call (name,); movej (q1..q6, a, v, r); movel (x, y, z, rx, ry, rz, a, v, r);
      set_tcp (x, y, z, rx, ry, rz); dout (n, 'True'|'False'); dosing: urdosing.stmt.
    comment: the comment ('#...' as written, without the separating blanks) or None."""

    kind: str
    args: tuple[str, ...] = ()
    comment: str | None = None


@dataclass(frozen=True)
class Doc:
    """A URScript program file: its name and lines (line i + 1 of the file is lines[i])."""

    file: str
    lines: tuple[Line, ...]

    @property
    def name(self) -> str:
        return next(ln.args[0] for ln in self.lines if ln.kind == "def")


# -- lower: motion list -> Doc -------------------------------------------------------------
def rotvec(R) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a rotation matrix."""
    return Rotation.from_matrix(np.asarray(R, float)[:3, :3]).as_rotvec()


def pose_args(T) -> tuple[str, ...]:
    """(x, y, z, rx, ry, rz) strings of a 4x4 pose: m and rotation vector (rad)."""
    T = np.asarray(T, float)
    return (*(num(v, POS_DIGITS) for v in T[:3, 3]), *(num(v, ROT_DIGITS) for v in rotvec(T)))


def pose_literal(T) -> str:
    return "p[" + ", ".join(pose_args(T)) + "]"


def _joint_args(q) -> tuple[str, ...]:
    q = np.asarray(q, float)
    if len(q) != N_JOINTS:
        raise SeamgenError(f"URScript movej takes {N_JOINTS} joint values; this robot has {len(q)} axes", "--format")
    return tuple(num(v, ROT_DIGITS) for v in q)


def _blend_radii(ml: MotionList, moves) -> dict[int, float]:
    """movel r per move index: the motion list's blend distance, cut to half the shorter
    neighbouring segment (UR refuses overlapping blends)."""
    out, prev = {}, None
    for i, m in enumerate(moves):
        if isinstance(m, Ptp):
            prev = m.pose if m.cartesian else None
            continue
        r = float(m.approx_m)
        if r > 0:
            nxt = moves[i + 1] if i + 1 < len(moves) and isinstance(moves[i + 1], Lin) else None
            segs = [np.linalg.norm(m.pose[:3, 3] - P[:3, 3]) for P in (prev, None if nxt is None else nxt.pose)
                    if P is not None]
            if segs:
                r = min(r, 0.5 * min(segs))
        out[i] = r
        prev = m.pose
    return out


def lower(ml: MotionList, name: str = "SEAMGEN", gun_output: int = GUN_OUTPUT) -> Doc:
    """The Doc of a motion list (see the module docstring)."""
    if not 0 <= gun_output < N_OUTPUTS:
        raise ValueError(f"the gun output must be 0..{N_OUTPUTS - 1}, not {gun_output}")
    prog = sanitize_name(name, "SG")
    rb_T_body = np.linalg.inv(ml.robroot.T) @ ml.base.T  # body frame in the robot base frame
    st = ml.stats()
    pct = ml.vel_ptp_pct / 100.0
    vmax = ml.joint_speed_max or JOINT_SPEED_MAX  # the slowest axis' limit: no axis exceeds its own
    amax = ml.joint_acc_max or JOINT_ACC_MAX
    down = lambda x: num(math.floor(x * 10 ** SPEED_DIGITS) / 10 ** SPEED_DIGITS, SPEED_DIGITS)  # noqa: E731 (never above the limit)
    jv, ja = down(pct * vmax), down(pct * amax)
    la = num(LIN_ACC, SPEED_DIGITS)
    C = lambda text: Line("comment", (), "# " + text if text else "#")  # noqa: E731
    L: list[Line] = [
        Line("def", (prog,)),
        C(f"generated by seamgen export (URScript); robot {ml.robot}"),
        C(f"{st['lin_points']} movel points for {num(to_mm(st['lin_length_m']), 1)} mm of passes: "
          f"{num(st['points_per_m'], 1)} /m (dense {num(st['dense_points_per_m'], 1)} /m)"),
        C(f"robroot = {pose_literal(ml.robroot.T)}  (robot base in the world; seamgen verify reads this line)"),
        C("poses: p[x, y, z, rx, ry, rz] in the robot base frame, m, rotation vector rad"),
        C("tool: set_tcp below = TCP in the flange frame as seamgen assumed it"),
        C("movej: joint targets in rad; UR has no configuration bits, the joints are the configuration"),
        C(f"movej: v = {num(ml.vel_ptp_pct, 0)} % of {num(vmax, SPEED_DIGITS)} rad/s, "
          f"a = {num(ml.vel_ptp_pct, 0)} % of {num(amax, SPEED_DIGITS)} rad/s^2 (the slowest axis' limits), r = 0: exact stop"),
        C(f"movel: a = {la} m/s^2, v = TCP speed m/s, r = blend radius m (0: exact stop)"),
        C(f"gun: set_standard_digital_out({gun_output}, ..) before the movel it belongs to; the controller switches"),
        C("  when that move starts (after a blended movel: where the blend starts, up to r/v earlier);"),
        C("  the delay in its comment is the checked timing, informational: the controller does not wait"),
        Line("set_tcp", pose_args(ml.tool.T)),
    ]
    dosing = ml.dosing if any(sp.flow is not None for sp in ml.seams) else None
    if dosing is not None:
        L += [Line(k, a, c) for k, a, c in urdosing.thread_lines(dosing)]
        flow_on, flow_off = ([Line(k, a, c) for k, a, c in part] for part in urdosing.pass_lines(dosing))

    def movej(m_q, approx: bool, comment: str) -> Line:
        return Line("movej", (*_joint_args(m_q), ja, jv, num(PTP_BLEND if approx else 0.0, POS_DIGITS)), comment)

    L.append(movej(ml.home, False, "# home"))
    for sp in ml.seams:
        L.append(C(f"seam {sp.seam}: {len(sp.lins)} movel points for {num(to_mm(sp.length_m), 1)} mm; interpolation "
                   f"within {num(to_mm(sp.max_pos_m), 3)} mm / {num(to_deg(sp.max_ang_rad), 3)} deg of the checked path"))
        guns: dict[int, list] = {}
        for g in sp.guns:
            guns.setdefault(g.move, []).append(g)
        radii = _blend_radii(ml, sp.moves)
        for i, m in enumerate(sp.moves):
            if dosing is not None and sp.flow is not None and i == sp.flow[0]:
                L += flow_on
            for g in guns.get(i, []):
                L.append(Line("dout", (str(gun_output), "True" if g.on else "False"),
                              f"# gun {'on' if g.on else 'off'}, delay {num(g.delay_ms, 1)} ms, t {num(g.t, 3)} s"))
            if isinstance(m, Ptp):
                L.append(movej(m.q, m.approx, f"# {m.comment or m.name}, t {num(m.t, 3)} s"))
                continue
            L.append(Line("movel", (*pose_args(rb_T_body @ m.pose), la, num(m.speed_m_s, SPEED_DIGITS),
                                    num(radii[i], POS_DIGITS)), f"# {m.role}, t {num(m.t, 3)} s"))
            if dosing is not None and sp.flow is not None and i == sp.flow[1]:
                L += flow_off
    for m in ml.final:
        L.append(movej(m.q, m.approx, f"# {m.comment or m.name}, t {num(m.t, 3)} s"))
    L.append(movej(ml.home, False, "# home"))
    L += [Line("end"), Line("call", (prog,))]
    return Doc(f"{prog}.script", tuple(L))


# -- format: Doc -> text ---------------------------------------------------------------------
def _stmt(ln: Line) -> str:
    a = ln.args
    if ln.kind == "movej":
        return f"movej([{', '.join(a[:-3])}], a={a[-3]}, v={a[-2]}, r={a[-1]})"
    if ln.kind == "movel":
        return f"movel(p[{', '.join(a[:6])}], a={a[6]}, v={a[7]}, r={a[8]})"
    if ln.kind == "set_tcp":
        return f"set_tcp(p[{', '.join(a)}])"
    if ln.kind == "dout":
        return f"set_standard_digital_out({a[0]}, {a[1]})"
    text = urdosing.stmt(ln.kind, a)
    if text is not None:
        return text
    raise ValueError(f"not a statement: {ln.kind}")


def format(doc: Doc) -> dict[str, str]:  # noqa: A001 (the module protocol's name)
    """{file name: text}: the canonical layout (body indented by two blanks, a trailing
    comment two blanks after its statement)."""
    out, depth = [], 0
    for ln in doc.lines:
        tail = f"  {ln.comment}" if ln.comment is not None else ""
        if ln.kind == "def":
            out.append(f"def {ln.args[0]}():{tail}")
        elif ln.kind == "end":
            depth = max(depth - 1, 0)
            out.append("  " * depth + f"end{tail}")
        elif ln.kind == "call":
            out.append(f"{ln.args[0]}(){tail}")
        elif ln.kind == "blank":
            out.append("")
        elif ln.kind == "comment":
            out.append("  " * depth + ln.comment)
        else:
            out.append("  " * depth + _stmt(ln) + tail)
        if ln.kind in urdosing.OPENS:
            depth += 1
    return {doc.file: "\n".join(out) + "\n"}


def render(ml: MotionList, name: str = "SEAMGEN", traj=None, gun_output: int = GUN_OUTPUT) -> dict[str, str]:
    """{NAME.script: text} (traj: unused)."""
    return format(lower(ml, name, gun_output))


# -- parse: text -> Doc ----------------------------------------------------------------------
GRAMMAR = r"""
start: outer* def_line (inner | thread_block)* end_line outer* (call_line outer*)?

outer: COMMENT? _NL
inner: stmt? COMMENT? _NL
def_line: "def" NAME "(" ")" ":" COMMENT? _NL
end_line: "end" COMMENT? _NL
call_line: NAME "(" ")" COMMENT? _NL

?stmt: movej | movel | set_tcp | dout | run | kill | aout
movej: "movej" "(" "[" NUMBER ("," NUMBER)* "]" "," "a" "=" NUMBER "," "v" "=" NUMBER "," "r" "=" NUMBER ")"
movel: "movel" "(" pose "," "a" "=" NUMBER "," "v" "=" NUMBER "," "r" "=" NUMBER ")"
set_tcp: "set_tcp" "(" pose ")"
dout: "set_standard_digital_out" "(" INT "," BOOL ")"
pose: "p" "[" NUMBER "," NUMBER "," NUMBER "," NUMBER "," NUMBER "," NUMBER "]"

BOOL: "True" | "False"
NAME: /[A-Za-z_][A-Za-z0-9_]*/
NUMBER: /-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?/
INT: /\d+/
COMMENT: /#[^\r\n]*/
_NL: /\r?\n/
%ignore /[ \t]+/
""" + urdosing.GRAMMAR

_FRIENDLY = {"NAME": "a name", "NUMBER": "a number", "INT": "an output number", "BOOL": "True or False",
             "COMMENT": "a comment", "_NL": "end of line", "$END": "end of file"}
PARSER = LineGrammar(GRAMMAR, _FRIENDLY, "URScript subset seamgen writes: movej, movel, set_tcp, "
                     "set_standard_digital_out, comments", "the program ends early: expected `end`")


def _line_of(tree) -> Line:
    from lark import Token

    kind = tree.data
    toks = [c for c in tree.children if isinstance(c, Token)]
    comment = next((str(t) for t in toks if t.type == "COMMENT"), None)
    if kind in urdosing.RULES or kind == "iflt_line":
        vals = [str(t) for t in toks if t.type in ("NAME", "NUMBER", "INT")]
        return Line(urdosing.line_kind(kind, [str(t) for t in toks]), tuple(vals), comment)
    if kind in ("outer", "inner"):
        stmts = [c for c in tree.children if not isinstance(c, Token)]
        if stmts:
            s = stmts[0]
            if s.data in ("movel", "set_tcp"):  # p[...] first, then a, v, r
                pose = [str(t) for t in s.children[0].children]
                return Line(str(s.data), (*pose, *(str(t) for t in s.children[1:])), comment)
            return Line(str(s.data), tuple(str(t) for t in s.children), comment)
        return Line("comment" if comment is not None else "blank", (), comment)
    names = [str(t) for t in toks if t.type == "NAME"]
    return Line({"def_line": "def", "end_line": "end", "call_line": "call"}[kind], tuple(names), comment)


def _check(doc: Doc) -> None:
    """What the grammar cannot say: joint count, positive speeds, output numbers, one TCP
    set before the first motion, the robroot comment, the call (if any) names the program."""
    f = doc.file
    where = lambda i: f"{f}:{i + 1}"  # noqa: E731
    name = doc.name
    tcp, robroot, pending_out = None, None, None
    threads: dict = {}
    skip = -1
    for i, ln in enumerate(doc.lines):
        if i <= skip:
            continue
        if ln.kind == "thread":
            t = urdosing.check_thread(doc.lines, i, where)
            threads[t["name"]] = t
            skip = t["end"]
            continue
        if ln.kind == "run" and ln.args[1] not in threads:
            raise ProgramError(f"run {ln.args[1]}(): no thread {ln.args[1]} is defined before", where(i))
        if ln.kind == "kill":
            nxt = doc.lines[i + 1] if i + 1 < len(doc.lines) else None
            if nxt is None or nxt.kind != "aout" or float(nxt.args[1]) != 0:
                raise ProgramError(f"kill {ln.args[0]} leaves the analog output at its last value: "
                                   "set_standard_analog_out(n, 0) must follow", where(i))
        if ln.kind == "aout":
            urdosing.check_aout(ln, where(i))
        if ln.kind == "call" and ln.args[0] != name:
            raise ProgramError(f"the file calls {ln.args[0]}() but defines {name}()", where(i))
        if ln.kind == "comment" and ROBROOT_RE.match(ln.comment):
            vals = ROBROOT_RE.match(ln.comment).group(1).split(",")
            try:
                if len(vals) != 6:
                    raise ValueError
                [_finite(v) for v in vals]
            except ValueError:
                raise ProgramError("the robroot comment needs p[x, y, z, rx, ry, rz] with six numbers", where(i)) from None
            if robroot is not None and robroot[1] != ln.comment:
                raise ProgramError(f"a second, different robroot comment (first on line {robroot[0] + 1})", where(i))
            robroot = (i, ln.comment)
        if ln.kind in ("movej", "movel", "set_tcp"):
            try:
                vals = [_finite(v) for v in ln.args]
            except ValueError:
                raise ProgramError("a number out of range", where(i)) from None
        if ln.kind == "set_tcp":
            if tcp is not None and tcp[1] != ln.args:
                raise ProgramError(f"the program changes the TCP (first set_tcp on line {tcp[0] + 1}); "
                                   "seamgen reads one tool per program", where(i))
            tcp = (i, ln.args)
        elif ln.kind in MOTIONS:
            if ln.kind == "movej" and len(ln.args) - 3 != N_JOINTS:
                raise ProgramError(f"movej needs {N_JOINTS} joint values, not {len(ln.args) - 3}", where(i))
            a, v, r = vals[-3:]
            if a <= 0 or v <= 0:
                raise ProgramError(f"{ln.kind} needs a > 0 and v > 0 (a={ln.args[-3]}, v={ln.args[-2]})", where(i))
            if r < 0:
                raise ProgramError(f"{ln.kind} blend radius r must be >= 0, not {ln.args[-1]}", where(i))
            if tcp is None:
                raise ProgramError("a motion before set_tcp: the TCP the poses refer to is unknown", where(i))
            pending_out = None
        elif ln.kind == "dout":
            if not 0 <= int(ln.args[0]) < N_OUTPUTS:
                raise ProgramError(f"standard digital output {ln.args[0]} does not exist (0..{N_OUTPUTS - 1})", where(i))
            pending_out = i if pending_out is None else pending_out
        elif ln.kind == "end" and pending_out is not None:
            raise ProgramError("the gun switch has no motion after it (it must stand before the move it belongs to)",
                               where(pending_out))
    if robroot is None:
        d = next(i for i, ln in enumerate(doc.lines) if ln.kind == "def")
        raise ProgramError("no '# robroot = p[...]' comment: the robot base the poses are relative to is unknown",
                           where(d))


def _finite(s: str) -> float:
    x = float(s)
    if not math.isfinite(x):
        raise ValueError(s)
    return x


def parse(files: dict[str, str]) -> Doc:
    """The Doc of the one *.script file in files (other files, e.g. export.json, are
    ignored). Raises ProgramError('...', 'FILE:LINE')."""
    scripts = sorted(f for f in files if f.endswith(".script"))
    if len(scripts) != 1:
        raise ProgramError(f"expected one .script file, found {len(scripts)}"
                           + (f" ({', '.join(scripts)})" if scripts else ""), ", ".join(sorted(files)) or "(no files)")
    file = scripts[0]
    text = files[file]
    tree = PARSER.parse(text, file)
    rows = [c for t in tree.children for c in (t.children if t.data == "thread_block" else [t])]
    doc = Doc(file, tuple(_line_of(t) for t in rows))
    _check(doc)
    return doc


# -- image: Doc -> ProgramImage --------------------------------------------------------------
def pose_matrix(vals) -> np.ndarray:
    """4x4 of (x, y, z, rx, ry, rz) (m, rotation vector)."""
    v = [float(x) for x in vals]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(v[3:6]).as_matrix()
    T[:3, 3] = v[:3]
    return T


def image(doc: Doc) -> ProgramImage:
    """The program's motion: tool from set_tcp, base = robroot = the '# robroot = p[..]'
    comment (poses are in the robot base frame), movej -> ptp steps with joint_speed,
    movel -> lin steps, every set_standard_digital_out -> a GunSwitch at the start of the
    next motion with delay_s from its comment ('delay X ms', informational); run / kill of the
    flow thread and a constant set_standard_analog_out -> FlowSwitch at the next motion
    (seamgen.program.urdosing; lead 0: the thread cannot write early, it extrapolates the
    target speed's signal by its look-ahead instead: FlowSwitch.extrapolate_s)."""
    f = doc.file
    steps, guns, pending, comments, acc = [], [], [], [], []
    flows, threads, handles, skip = [], {}, {}, -1
    tool = robroot = None
    for i, ln in enumerate(doc.lines):
        line = i + 1
        if ln.comment is not None:
            comments.append((line, ln.comment))
        if i <= skip:
            continue
        if ln.kind == "thread":
            t = urdosing.check_thread(doc.lines, i, lambda k: f"{f}:{k + 1}")
            threads[t["name"]], skip = t, t["end"]
            continue
        if ln.kind in ("run", "kill", "aout"):
            if not (ln.kind == "aout" and i > 0 and doc.lines[i - 1].kind == "kill"):  # the zeroing after a kill
                flows.append(urdosing.flow_switch(ln, f, line, len(steps), threads, handles))
            continue
        if ln.kind == "comment" and ROBROOT_RE.match(ln.comment) and robroot is None:
            robroot = pose_matrix(ROBROOT_RE.match(ln.comment).group(1).split(","))
        elif ln.kind == "set_tcp" and tool is None:
            tool = pose_matrix(ln.args)
        elif ln.kind == "movej":
            a = ln.args
            steps.append(Step(f, line, "ptp", q=np.array([float(x) for x in a[:-3]]), joint_speed=float(a[-2]),
                              approx_m=float(a[-1])))
            acc.append(float(a[-3]))
        elif ln.kind == "movel":
            a = ln.args
            steps.append(Step(f, line, "lin", pose=pose_matrix(a[:6]), speed_m_s=float(a[7]), approx_m=float(a[8])))
            acc.append(float(a[6]))
        elif ln.kind == "dout":
            m = DELAY_RE.search(ln.comment or "")
            try:
                delay = from_ms(float(m.group(1))) if m else 0.0
            except ValueError:
                raise ProgramError(f"cannot read the gun delay {m.group(1)!r} ms in the comment", f"{f}:{line}") from None
            pending.append((line, ln.args[1] == "True", delay))
            continue
        if ln.kind in MOTIONS:
            for pl, on, delay in pending:
                guns.append(GunSwitch(f, pl, on, len(steps) - 1, delay))
            pending = []
    if tool is None:  # a program without motion: no set_tcp needed
        tool = np.eye(4)
    return ProgramImage("urscript", tool, robroot, robroot.copy(), None, tuple(steps), tuple(guns), tuple(flows),
                        {"name": doc.name, "comments": comments, "acceleration": acc,
                         "gun_delay": "informational: the controller switches at the start of the next move"})
