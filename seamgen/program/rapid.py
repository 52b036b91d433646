"""ABB RAPID post-processor (IRC5 / OmniCore): one module NAME.mod with the tool (PERS
tooldata), the work object of the body (PERS wobjdata), the targets (CONST robtarget /
jointtarget), speeds and zones, PROC main() and one PROC per seam pass. MoveAbsJ to axis
targets (home, via points), MoveJ to the Cartesian pre-point of each pass, MoveL while
sealing, the gun switched time-accurately by TriggIO + TriggL. Facts:
/work/shared/design/FORMATS.md; docs: docs/formats/rapid.md.

The module protocol (see image.py): lower(ml, name) -> Doc, format(doc) -> {file: text},
render = format . lower, parse(files) -> Doc (a lark grammar of exactly the emitted subset,
comments kept, ProgramError "FILE:LINE" otherwise), image(doc) -> ProgramImage.

Gun timing (GunEvent: switch `delay_ms` after the start of move `move`):
  delay >= 0: `TriggIO T,0\\Start\\DOp:=doGun,1\\DODelay:=d;` before the TriggL of that
    move (distance 0 from its start point, then d seconds later);
  delay < 0:  `TriggIO T,t\\Time\\DOp:=doGun,1;` before the TriggL (TriggJ for the
    pre-point) of the move before it (t seconds before that move's end point).
image() maps both back to GunSwitch(step, delay_s); \\Start with a distance D > 0 is read
as D / (programmed speed) seconds after the start."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from seamgen.errors import ProgramError
from seamgen.program.fmt import ang, num, pos, sanitize_name, unique_names
from seamgen.program.grammar import LineGrammar
from seamgen.program.image import GunSwitch, ProgramImage, Step
from seamgen.program.motionlist import Lin, MotionList, Ptp

# assumptions, each in one place (stated in the program's comments)
MAX_NAME = 32  # RAPID identifiers: at most 32 characters
TOOL = "tGun"  # PERS tooldata
WOBJ = "wBody"  # PERS wobjdata: the body frame
HOME = "jHome"  # CONST jointtarget
GUN_SIGNAL = "doGun"  # digital output opening the gun (must exist in the I/O configuration)
TOOL_MASS_KG = 1.0  # assumed: seamgen has no load data of the gun (tooldata needs mass > 0)
PTP_SPEED = "vmax"  # free moves at the robot's maximum, scaled by VelSet to the checked %
PTP_ZONE = "z10"  # a blended (approximated) via point
VELSET_MAX = "5000"  # VelSet Max (mm/s)
V_ORI, V_LEAX, V_REAX = "500", "5000", "1000"  # speeddata rest, as the predefined vNNN
EXTAX = "9E+09"  # no external axis
QUAT_DIGITS = 7  # RAPID num is a 32-bit float: 7 decimals of a unit quaternion
SPEED_DIGITS = 3  # mm/s
ZONE_DIGITS = 3  # mm
ZONE_ORI_DIGITS = 3  # deg
TIME_DIGITS = 4  # s (TriggIO \Time, \DODelay)
BLEND_BUDGET = 0.2  # share of the angle tolerance a zone's reorientation may use (cf. motion)
INDENT = "  "  # rapidchecker's default indentation_size = 2
ROBROOT_COMMENT = " assumed robot base in the world (base frame, system parameters):"
PREDEFINED_ZONES_MM = {"z0": 0.3, "z1": 1, "z5": 5, "z10": 10, "z15": 15, "z20": 20, "z30": 30, "z40": 40,
                       "z50": 50, "z60": 60, "z80": 80, "z100": 100, "z150": 150, "z200": 200}
N_AX = 6
# RAPID reserved words (a module or routine must not be named so) and the names this module fixes
RESERVED = frozenset("""ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF
ENDMODULE ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF INOUT LOCAL MOD
MODULE NOSTEPIN NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN STEP SYSMODULE TEST THEN TO TRAP
TRUE TRYNEXT UNDO VAR VIEWONLY WHILE WITH XOR MAIN""".split())


# -- the syntax tree -------------------------------------------------------------------------
@dataclass(frozen=True)
class Num:
    text: str  # as written

    @property
    def value(self) -> float:
        return float(self.text)


@dataclass(frozen=True)
class Str:
    text: str  # without the quotes


@dataclass(frozen=True)
class Name:
    text: str


@dataclass(frozen=True)
class Arr:
    items: tuple


@dataclass(frozen=True)
class Arg:
    """A positional argument (opt None) or an optional one: \\opt or \\opt:=value."""

    value: object | None
    opt: str | None = None


@dataclass(frozen=True)
class Line:
    """One line of the module, numbers as written.

    kind: blank | comment | module | endmodule | decl | proc | endproc | stmt.
    name: module / proc / declared data / instruction (or called procedure) name.
    storage, dtype, value: a declaration (`CONST robtarget P:=[...]`; value None for VAR
      triggdata). args: a statement's arguments. comment: the comment text after '!'
      (whole-line comment, or the trailing comment of a declaration or statement)."""

    kind: str
    name: str = ""
    storage: str = ""
    dtype: str = ""
    value: object | None = None
    args: tuple = ()
    comment: str | None = None


@dataclass(frozen=True)
class Doc:
    files: tuple  # ((file name, (Line, ...)), ...)

    def lines(self):
        """(file, line number, Line) of every line."""
        for fname, lines in self.files:
            for i, ln in enumerate(lines):
                yield fname, i + 1, ln


# -- values ------------------------------------------------------------------------------------
def _n(s: str) -> Num:
    return Num(s)


def _arr(*items) -> Arr:
    return Arr(tuple(Num(x) if isinstance(x, str) else x for x in items))


def quaternion(R) -> np.ndarray:
    """Unit quaternion (q1 = scalar, q2, q3, q4) of a rotation matrix; sign fixed so that the
    first component that is not 0 to QUAT_DIGITS decimals is > 0 (q1 >= 0)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, float)[:3, :3]).as_quat()
    q = np.array([w, x, y, z])
    q /= np.linalg.norm(q)
    for c in q:
        if abs(c) >= 0.5 * 10.0 ** -QUAT_DIGITS:
            if c < 0:
                q = -q
            break
    return q


def pose_value(T) -> Arr:
    """[[x,y,z],[q1,q2,q3,q4]] (mm, scalar-first quaternion) of a 4x4 pose (m)."""
    T = np.asarray(T, float)
    return _arr(_arr(*(pos(v) for v in T[:3, 3])), _arr(*(num(c, QUAT_DIGITS) for c in quaternion(T))))


def robtarget_value(T, conf) -> Arr:
    p = pose_value(T)
    return Arr((*p.items, _arr(*(str(int(c)) for c in conf)), _arr(*[EXTAX] * 6)))


def jointtarget_value(q) -> Arr:
    q = np.asarray(q, float)
    return _arr(_arr(*(ang(v) for v in q[:N_AX])), _arr(*[EXTAX] * 6))


def _pct(p: float) -> str:
    return num(p, 0) if abs(p - round(p)) < 1e-9 else num(p, 1)


# -- configuration labels ----------------------------------------------------------------------


# -- lowering ----------------------------------------------------------------------------------
def _move_args(target: str, speed: str, zone: str, trigs=(), wobj: bool = True) -> tuple:
    args = [Arg(Name(target)), Arg(Name(speed))]
    if trigs:
        args.append(Arg(Name(trigs[0])))
        args += [Arg(Name(t), f"T{k + 2}") for k, t in enumerate(trigs[1:])]
    args += [Arg(Name(zone)), Arg(Name(TOOL))]
    if wobj:
        args.append(Arg(Name(WOBJ), "WObj"))
    return tuple(args)


def lower(ml: MotionList, name: str = "SEAMGEN", gun_signal: str = GUN_SIGNAL) -> Doc:
    """The Doc of the motion list (numbers formatted as they will be written)."""
    mod = sanitize_name(name, "SG", MAX_NAME)
    if mod.upper() in RESERVED or mod.upper() in (TOOL.upper(), WOBJ.upper(), HOME.upper(), gun_signal.upper()):
        mod = ("SG_" + mod)[:MAX_NAME]
    fixed = [mod, "main", TOOL, WOBJ, HOME, gun_signal, PTP_SPEED, PTP_ZONE, "fine"]
    procs = unique_names([f"SEAM_{s.seam}" for s in ml.seams], "SEAM", MAX_NAME, taken=fixed)
    conf = ml.confdata
    st = ml.stats()
    tol_ang_deg = math.degrees(ml.tol_ang_rad)

    # speeds and zones: one declaration per distinct value as written
    speeds: dict[str, str] = {}
    zones: dict[str, str] = {}
    for sp in ml.seams:
        for m in sp.lins:
            speeds.setdefault(num(m.speed_m_s * 1000.0, SPEED_DIGITS), "")
            if m.approx_m > 0:
                zones.setdefault(num(m.approx_m * 1000.0, ZONE_DIGITS), "")
    # every generated data name in one call: unique (case-insensitive) and <= 32 characters
    raws, keys = [], []
    for k, v in enumerate(speeds):
        keys.append(("v", v))
        raws.append(f"V_SEAL_{k + 1}")
    for k, z in enumerate(zones):
        keys.append(("z", z))
        raws.append(f"Z_SEAL_{k + 1}")
    for si, sp in enumerate(ml.seams):
        S = sanitize_name(sp.seam, "S", 24)
        n_lin = 0
        for i, m in enumerate(sp.moves):
            if isinstance(m, Lin):
                n_lin += 1
                raws.append(f"{S}_P{n_lin}")
            elif m.cartesian:
                raws.append(f"{S}_PRE")
            else:
                raws.append(f"{S}_VIA{i + 1}")
            keys.append(("m", si, i))
        for gi, g in enumerate(sp.guns):
            raws.append(f"{S}_{'ON' if g.on else 'OFF'}")
            keys.append(("g", si, gi))
    for n, _ in enumerate(ml.final):
        raws.append(f"HOME_VIA{n + 1}")
        keys.append(("f", n))
    names = dict(zip(keys, unique_names(raws, "P", MAX_NAME, taken=fixed + procs)))
    for v in speeds:
        speeds[v] = names[("v", v)]
    for z in zones:
        zones[z] = names[("z", z)]

    M = [Line("module", mod)]
    C = lambda text: Line("comment", comment=text)  # noqa: E731
    M += [C(" generated by seamgen export (RAPID)"),
          C(f" {st['lin_points']} MoveL points for {num(st['lin_length_m'] * 1000, 1)} mm of passes: "
            f"{num(st['points_per_m'], 1)} /m (dense {num(st['dense_points_per_m'], 1)} /m)"),
          C(f" gun: digital output {gun_signal} by TriggIO + TriggL; free moves {PTP_SPEED} at VelSet "
            f"{_pct(ml.vel_ptp_pct)} % like the checked run"),
          C(ROBROOT_COMMENT + " " + _value_text(pose_value(ml.robroot.T))),
          C(f" {TOOL}: TCP in the flange frame; mass {num(TOOL_MASS_KG, 1)} kg at half the TCP offset is ASSUMED "
            "(no load data known): correct it"),
          Line("decl", TOOL, "PERS", "tooldata", _tooldata(ml.tool.T)),
          C(f" {WOBJ}: user frame = the body frame in the world frame (wobj frames are relative to the world)"),
          Line("decl", WOBJ, "PERS", "wobjdata", Arr((Name("FALSE"), Name("TRUE"), Str(""), pose_value(ml.base.T),
                                                      _arr(_arr("0", "0", "0"), _arr("1", "0", "0", "0"))))),
          Line("decl", HOME, "CONST", "jointtarget", jointtarget_value(ml.home))]
    for v, vname in speeds.items():
        M.append(Line("decl", vname, "CONST", "speeddata", _arr(v, V_ORI, V_LEAX, V_REAX)))
    zo = num(BLEND_BUDGET * tol_ang_deg, ZONE_ORI_DIGITS)
    for z, zname in zones.items():
        M.append(Line("decl", zname, "CONST", "zonedata", _arr(Name("FALSE"), z, z, z, zo, z, zo)))

    bodies = []
    for si, (proc, sp) in enumerate(zip(procs, ml.seams)):
        decl = [C(f" seam {sp.seam}")]
        trig_decl = []
        # triggers per move index: (trigdata name, GunEvent)
        at: dict[int, list] = {}
        for gi, g in enumerate(sp.guns):
            idx = g.move if g.delay_ms >= 0 else g.move - 1
            if not 0 <= idx < len(sp.moves) or (isinstance(sp.moves[idx], Ptp) and not sp.moves[idx].cartesian):
                raise ValueError(f"seam {sp.seam}: a gun event at move {g.move} ({g.delay_ms} ms) cannot be "
                                 "tied to a Cartesian move")
            at.setdefault(idx, []).append((names[("g", si, gi)], g))
            trig_decl.append(Line("decl", names[("g", si, gi)], "VAR", "triggdata"))
        body = [C(f" seam {sp.seam}: {len(sp.lins)} MoveL points for {num(sp.length_m * 1000, 1)} mm "
                  f"({num(len(sp.lins) / sp.length_m if sp.length_m else 0, 1)} /m; a dense export has "
                  f"{sp.dense_points})"),
                C(f" interpolation within {num(sp.max_pos_m * 1000, 3)} mm / {num(np.degrees(sp.max_ang_rad), 3)} deg "
                  f"of the checked path (tolerance {num(st['tolerance_mm'], 3)} mm / "
                  f"{num(st['tolerance_deg'], 3)} deg)"),
                Line("stmt", "ConfJ", args=(Arg(None, "On"),)),
                Line("stmt", "ConfL", args=(Arg(None, "On"),))]
        mode = None
        for i, m in enumerate(sp.moves):
            pname = names[("m", si, i)]
            want = "lin" if isinstance(m, Lin) else "ptp"
            if want != mode:
                pct = "100" if want == "lin" else _pct(ml.vel_ptp_pct)
                body.append(Line("stmt", "VelSet", args=(Arg(_n(pct)), Arg(_n(VELSET_MAX)))))
                mode = want
            trigs = []
            for tname, g in sorted(at.get(i, []), key=lambda e: e[1].t):
                trigs.append(tname)
                body.append(_triggio(tname, g, gun_signal))
            if isinstance(m, Ptp):
                zone = PTP_ZONE if m.approx else "fine"
                if m.cartesian:
                    decl.append(Line("decl", pname, "CONST", "robtarget", robtarget_value(m.pose, conf(m.q))))
                    decl.append(C(f" {pname}: joint solution {_value_text(jointtarget_value(m.q).items[0])} deg"))
                    body.append(Line("stmt", "TriggJ" if trigs else "MoveJ", args=_move_args(pname, PTP_SPEED, zone,
                                                                                                trigs)))
                else:
                    decl.append(Line("decl", pname, "CONST", "jointtarget", jointtarget_value(m.q)))
                    body.append(Line("stmt", "MoveAbsJ", args=_move_args(pname, PTP_SPEED, zone, wobj=False)))
                continue
            assert isinstance(m, Lin)
            decl.append(Line("decl", pname, "CONST", "robtarget", robtarget_value(m.pose, conf(m.q))))
            speed = speeds[num(m.speed_m_s * 1000.0, SPEED_DIGITS)]
            zone = zones[num(m.approx_m * 1000.0, ZONE_DIGITS)] if m.approx_m > 0 else "fine"
            body.append(Line("stmt", "TriggL" if trigs else "MoveL", args=_move_args(pname, speed, zone, trigs)))
        M += decl + trig_decl
        bodies.append((proc, body))

    main = [Line("stmt", "ConfJ", args=(Arg(None, "On"),)), Line("stmt", "ConfL", args=(Arg(None, "On"),))]
    velset = Line("stmt", "VelSet", args=(Arg(_n(_pct(ml.vel_ptp_pct))), Arg(_n(VELSET_MAX))))
    home = Line("stmt", "MoveAbsJ", args=_move_args(HOME, PTP_SPEED, "fine", wobj=False))
    main += [velset, home]
    main += [Line("stmt", proc) for proc in procs]
    main.append(velset)
    for n, m in enumerate(ml.final):
        M.append(Line("decl", names[("f", n)], "CONST", "jointtarget", jointtarget_value(m.q)))
        main.append(Line("stmt", "MoveAbsJ", args=_move_args(names[("f", n)], PTP_SPEED,
                                                              PTP_ZONE if m.approx else "fine", wobj=False)))
    main.append(home)
    for proc, body in [("main", main), *bodies]:
        M += [Line("blank"), Line("proc", proc), *body, Line("endproc")]
    M.append(Line("endmodule"))
    return Doc(((f"{mod}.mod", tuple(M)),))


def _tooldata(T) -> Arr:
    T = np.asarray(T, float)
    cog = _arr(*(pos(v / 2.0) for v in T[:3, 3]))
    load = _arr(num(TOOL_MASS_KG, 1), cog, _arr("1", "0", "0", "0"), "0", "0", "0")
    return Arr((Name("TRUE"), pose_value(T), load))


def _triggio(tname: str, g, signal: str) -> Line:
    val = Arg(_n("1" if g.on else "0"))
    if g.delay_ms >= 0:
        args = [Arg(Name(tname)), Arg(_n("0")), Arg(None, "Start"), Arg(Name(signal), "DOp"), val]
        if g.delay_ms > 0:
            args.append(Arg(_n(num(g.delay_ms / 1000.0, TIME_DIGITS)), "DODelay"))
    else:
        args = [Arg(Name(tname)), Arg(_n(num(-g.delay_ms / 1000.0, TIME_DIGITS))), Arg(None, "Time"),
                Arg(Name(signal), "DOp"), val]
    return Line("stmt", "TriggIO", args=tuple(args))


# -- formatting --------------------------------------------------------------------------------
def _value_text(v) -> str:
    if isinstance(v, Num):
        return v.text
    if isinstance(v, Name):
        return v.text
    if isinstance(v, Str):
        return f'"{v.text}"'
    if isinstance(v, Arr):
        return "[" + ",".join(_value_text(x) for x in v.items) + "]"
    raise TypeError(f"not a RAPID value: {v!r}")


def _args_text(args) -> str:
    out, first = "", True
    for a in args:
        if a.opt is not None:
            out += "\\" + a.opt + (":=" + _value_text(a.value) if a.value is not None else "")
        else:
            out += (" " if first else ",") + _value_text(a.value)
            first = False
    return out


def _line_text(ln: Line, depth: int) -> str:
    ind = INDENT * depth
    tail = f" !{ln.comment}" if ln.comment is not None and ln.kind in ("decl", "stmt") else ""
    if ln.kind == "blank":
        return ""
    if ln.kind == "comment":
        return f"{ind}!{ln.comment}"
    if ln.kind == "module":
        return f"MODULE {ln.name}"
    if ln.kind == "endmodule":
        return "ENDMODULE"
    if ln.kind == "proc":
        return f"{INDENT}PROC {ln.name}()"
    if ln.kind == "endproc":
        return f"{INDENT}ENDPROC"
    if ln.kind == "decl":
        val = f":={_value_text(ln.value)}" if ln.value is not None else ""
        return f"{ind}{ln.storage} {ln.dtype} {ln.name}{val};{tail}"
    if ln.kind == "stmt":
        return f"{ind}{ln.name}{_args_text(ln.args)};{tail}"
    raise ValueError(f"unknown line kind {ln.kind!r}")


def format(doc: Doc) -> dict[str, str]:  # noqa: A001 (the module protocol's name)
    """{file name: text}: two spaces per block level, no blanks inside statements, '\\n' ends
    every line (the layout rapidchecker's defaults accept)."""
    out = {}
    for fname, lines in doc.files:
        depth, text = 0, []
        for ln in lines:
            if ln.kind in ("endmodule",):
                depth = 0
            elif ln.kind == "endproc":
                depth = 1
            text.append(_line_text(ln, depth))
            if ln.kind == "module":
                depth = 1
            elif ln.kind == "proc":
                depth = 2
        out[fname] = "\n".join(text) + "\n"
    return out


def render(ml: MotionList, name: str = "SEAMGEN", traj=None, gun_signal: str = GUN_SIGNAL,
           **_options) -> dict[str, str]:
    """{NAME.mod: text} of the motion list (traj: unused)."""
    return format(lower(ml, name, gun_signal))


# -- parsing -----------------------------------------------------------------------------------
GRAMMAR = r"""
start: filler* module filler*
module: MODULE NAME _NL mod_item* ENDMODULE _NL?
?mod_item: decl | proc | filler
filler: COMMENT? _NL
decl: STORAGE NAME NAME (":=" value)? ";" COMMENT? _NL
proc: PROC NAME "(" ")" _NL proc_item* ENDPROC _NL
?proc_item: stmt | filler
stmt: NAME args ";" COMMENT? _NL
args: (value optarg* ("," value optarg*)*)? | optarg+
optarg: "\\" NAME (":=" value)?
?value: NUMBER -> num
      | STRING -> str
      | NAME -> name
      | "[" value ("," value)* "]" -> arr

MODULE.2: /MODULE\b/i
ENDMODULE.2: /ENDMODULE\b/i
PROC.2: /PROC\b/i
ENDPROC.2: /ENDPROC\b/i
STORAGE.2: /(CONST|PERS|VAR)\b/i
NAME: /[A-Za-z][A-Za-z0-9_]*/
NUMBER: /[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?/
STRING: /"[^"\r\n]*"/
COMMENT: /![^\r\n]*/
_NL: /\r?\n/
%ignore /[ \t]+/
"""

_FRIENDLY = {"NAME": "a name", "NUMBER": "a number", "STRING": "a string", "COMMENT": "a comment",
             "_NL": "end of line", "$END": "end of file", "SEMICOLON": "';'", "COMMA": "','",
             "LSQB": "'['", "RSQB": "']'", "LPAR": "'('", "RPAR": "')'", "BACKSLASH": "'\\'",
             "__ANON_0": "':='", "MODULE": "MODULE", "ENDMODULE": "ENDMODULE", "PROC": "PROC",
             "ENDPROC": "ENDPROC", "STORAGE": "CONST/PERS/VAR"}
PARSER = LineGrammar(GRAMMAR, _FRIENDLY, "RAPID subset seamgen writes", "the module ends early (expected ENDPROC / ENDMODULE)")


def _value_of(tree):
    from lark import Token

    if isinstance(tree, Token):
        raise TypeError(tree)
    kind = tree.data
    if kind == "num":
        return Num(str(tree.children[0]))
    if kind == "str":
        return Str(str(tree.children[0])[1:-1])
    if kind == "name":
        return Name(str(tree.children[0]))
    return Arr(tuple(_value_of(c) for c in tree.children))


def _args_of(tree) -> tuple:
    out = []
    for c in tree.children:
        if getattr(c, "data", None) == "optarg":
            opt = str(c.children[0])
            out.append(Arg(_value_of(c.children[1]) if len(c.children) > 1 else None, opt))
        else:
            out.append(Arg(_value_of(c)))
    return tuple(out)


def _flatten(tree) -> list[Line]:
    from lark import Token

    def comment_of(children):
        t = next((c for c in children if isinstance(c, Token) and c.type == "COMMENT"), None)
        return None if t is None else str(t)[1:]

    out: list[Line] = []

    def walk(t):
        kind = t.data
        if kind == "filler":
            c = comment_of(t.children)
            out.append(Line("blank") if c is None else Line("comment", comment=c))
        elif kind in ("module", "proc"):  # a block: its opening line, its contents, ENDMODULE / ENDPROC
            toks = [c for c in t.children if isinstance(c, Token)]
            out.append(Line(kind, str(toks[1])))
            for c in t.children:
                if not isinstance(c, Token):
                    walk(c)
            out.append(Line("end" + kind))
        elif kind == "decl":
            toks = [c for c in t.children if isinstance(c, Token)]
            vals = [c for c in t.children if not isinstance(c, Token)]
            out.append(Line("decl", str(toks[2]), str(toks[0]).upper(), str(toks[1]),
                            _value_of(vals[0]) if vals else None, comment=comment_of(t.children)))
        elif kind == "stmt":
            name = str(t.children[0])
            out.append(Line("stmt", name, args=_args_of(t.children[1]), comment=comment_of(t.children)))
        else:
            for c in t.children:
                if not isinstance(c, Token):
                    walk(c)

    walk(tree)
    return out


SUFFIXES = (".mod", ".modx")


def parse(files: dict[str, str]) -> Doc:
    """The Doc of a RAPID program: the .mod/.modx files of `files` (other files, e.g. export.json,
    are ignored). Raises ProgramError('...', 'FILE:LINE') for anything outside the subset
    seamgen writes, wrong data shapes, undeclared or mistyped names."""
    mods = {k: v for k, v in files.items() if str(k).lower().endswith(SUFFIXES)}
    if not mods:
        raise ProgramError(f"no .mod file among {sorted(files)}", "PROGRAM")
    out = []
    for fname in sorted(mods):
        text = mods[fname]
        tree = PARSER.parse(text, fname)
        lines = _flatten(tree)
        n = len(text.splitlines())
        if len(lines) != n:  # one Line per physical line (the grammar is line based)
            raise ProgramError(f"read {len(lines)} lines of {n}", f"{fname}:1")
        out.append((fname, tuple(lines)))
    doc = Doc(tuple(out))
    _Program(doc)  # every check of image(); raises ProgramError
    return doc


# -- meaning -----------------------------------------------------------------------------------
def _num(v, where: str, what: str) -> float:
    if not isinstance(v, Num):
        raise ProgramError(f"{what}: expected a number, not {_value_text(v)}", where)
    x = v.value
    if not math.isfinite(x):
        raise ProgramError(f"{what}: {v.text} is not a finite number", where)
    return x


def _int(v, where: str, what: str) -> int:
    x = _num(v, where, what)
    if x != int(x):
        raise ProgramError(f"{what}: expected an integer, not {v.text}", where)
    return int(x)


def _bool(v, where: str, what: str) -> bool:
    if not (isinstance(v, Name) and v.text.upper() in ("TRUE", "FALSE")):
        raise ProgramError(f"{what}: expected TRUE or FALSE", where)
    return v.text.upper() == "TRUE"


def _nums(v, n: int, where: str, what: str) -> list[float]:
    if not (isinstance(v, Arr) and len(v.items) == n):
        raise ProgramError(f"{what}: expected [{n} numbers]", where)
    return [_num(x, where, what) for x in v.items]


def _shape(v, n: int, where: str, what: str) -> tuple:
    if not (isinstance(v, Arr) and len(v.items) == n):
        raise ProgramError(f"{what}: expected a list of {n} components", where)
    return v.items


def _pose(v, where: str, what: str) -> np.ndarray:
    """[[x,y,z],[q1..q4]] (mm, scalar-first unit quaternion) -> 4x4 (m)."""
    p, q = _shape(v, 2, where, what)
    xyz = _nums(p, 3, where, f"{what} position")
    qq = np.array(_nums(q, 4, where, f"{what} quaternion"))
    nq = float(np.linalg.norm(qq))
    if abs(nq - 1.0) > 1e-4:
        raise ProgramError(f"{what}: the quaternion is not normalised (norm {nq:.6f})", where)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.array([qq[1], qq[2], qq[3], qq[0]]) / nq).as_matrix()
    T[:3, 3] = np.array(xyz) / 1000.0
    return T


@dataclass
class _Data:
    dtype: str
    where: str
    value: object  # the meaning: 4x4, (T, conf), q, v_tcp, approx, ...


DATA_TYPES = ("robtarget", "jointtarget", "tooldata", "wobjdata", "speeddata", "zonedata", "triggdata")
MOTIONS = ("movel", "movej", "moveabsj", "triggl", "triggj")


class _Program:
    """A checked reading of a Doc: declarations, procedures, and the executed steps."""

    def __init__(self, doc: Doc):
        self.doc = doc
        self.data: dict[str, _Data] = {}
        self.procs: dict[str, tuple[str, list]] = {}  # upper name -> (name, [(file, line, Line)])
        self.comments: list[tuple[str, str]] = []
        self.robroot = None
        self.module = None
        first = None
        for fname, lines in doc.files:
            cur = None
            for i, ln in enumerate(lines):
                where = f"{fname}:{i + 1}"
                first = first or where
                if ln.kind == "comment" or (ln.comment is not None and ln.kind in ("decl", "stmt")):
                    self.comments.append((where, ln.comment))
                    if ln.kind == "comment" and ln.comment.startswith(ROBROOT_COMMENT):
                        self._robroot(ln.comment[len(ROBROOT_COMMENT):], where)
                if ln.kind == "module":
                    self.module = self.module or ln.name
                elif ln.kind == "decl":
                    self._declare(ln, where)
                elif ln.kind == "proc":
                    if ln.name.upper() in self.procs or ln.name.upper() in self.data:
                        raise ProgramError(f"{ln.name} is defined twice", where)
                    cur = []
                    self.procs[ln.name.upper()] = (ln.name, cur)
                elif ln.kind == "endproc":
                    cur = None
                elif ln.kind == "stmt":
                    cur.append((fname, i + 1, ln))
        if "MAIN" not in self.procs:
            raise ProgramError("the module has no PROC main()", first or "PROGRAM")
        for _, body in self.procs.values():
            for f, n, ln in body:
                self._check_stmt(ln, f"{f}:{n}")
        self._run()

    # declarations
    def _robroot(self, text: str, where: str):
        from lark.exceptions import UnexpectedInput

        try:
            tree = PARSER.lark.parse(f"MODULE M\nCONST pose p:={text.strip()};\nENDMODULE\n")
            v = _flatten(tree)[1].value
        except (UnexpectedInput, IndexError, AttributeError):
            raise ProgramError("the robot base comment needs [[x,y,z],[q1,q2,q3,q4]]", where) from None
        self.robroot = _pose(v, where, "robot base")

    def _declare(self, ln: Line, where: str):
        t = ln.dtype.lower()
        if t not in DATA_TYPES:
            raise ProgramError(f"data type {ln.dtype} is not one seamgen writes ({', '.join(DATA_TYPES)})", where)
        if ln.name.upper() in self.data:
            raise ProgramError(f"{ln.name} is declared twice (first at {self.data[ln.name.upper()].where})", where)
        if t == "triggdata":
            if ln.storage != "VAR" or ln.value is not None:
                raise ProgramError("triggdata must be declared `VAR triggdata NAME;`", where)
            self.data[ln.name.upper()] = _Data(t, where, None)
            return
        if ln.value is None:
            raise ProgramError(f"{ln.dtype} {ln.name} has no value", where)
        v, what = ln.value, f"{ln.dtype} {ln.name}"
        if t == "robtarget":
            p, q, cf, ex = _shape(v, 4, where, what)
            T = _pose(Arr((p, q)), where, what)
            conf = tuple(_int(x, where, f"{what} confdata") for x in _shape(cf, 4, where, f"{what} confdata"))
            _nums(ex, 6, where, f"{what} extax")
            val = (T, conf)
        elif t == "jointtarget":
            rax, ex = _shape(v, 2, where, what)
            val = np.radians(_nums(rax, 6, where, f"{what} robax"))
            _nums(ex, 6, where, f"{what} extax")
        elif t == "tooldata":
            robhold, tframe, load = _shape(v, 3, where, what)
            if not _bool(robhold, where, f"{what} robhold"):
                raise ProgramError(f"{what}: a stationary tool (robhold FALSE) is not supported", where)
            T = _pose(tframe, where, f"{what} tframe")
            mass, cog, aom, ix, iy, iz = _shape(load, 6, where, f"{what} tload")
            if _num(mass, where, f"{what} mass") <= 0:
                raise ProgramError(f"{what}: the tool mass must be > 0", where)
            _nums(cog, 3, where, f"{what} cog")
            _nums(aom, 4, where, f"{what} aom")
            for x in (ix, iy, iz):
                _num(x, where, f"{what} inertia")
            val = T
        elif t == "wobjdata":
            robhold, ufprog, ufmec, uframe, oframe = _shape(v, 5, where, what)
            if _bool(robhold, where, f"{what} robhold") or not _bool(ufprog, where, f"{what} ufprog"):
                raise ProgramError(f"{what}: only a fixed work object (FALSE,TRUE,...) is supported", where)
            if not isinstance(ufmec, Str):
                raise ProgramError(f"{what}: ufmec must be a string", where)
            if ufmec.text:
                raise ProgramError(f"{what}: a mechanical unit coordinated user frame is not supported", where)
            val = _pose(uframe, where, f"{what} uframe") @ _pose(oframe, where, f"{what} oframe")
        elif t == "speeddata":
            vals = _nums(v, 4, where, what)
            if vals[0] <= 0:
                raise ProgramError(f"{what}: the TCP speed must be > 0", where)
            val = vals[0] / 1000.0
        else:  # zonedata
            items = _shape(v, 7, where, what)
            finep = _bool(items[0], where, f"{what} finep")
            zs = [_num(x, where, what) for x in items[1:]]
            if min(zs) < 0:
                raise ProgramError(f"{what}: zone sizes must be >= 0", where)
            val = 0.0 if finep else zs[0] / 1000.0
        self.data[ln.name.upper()] = _Data(t, where, val)

    def _ref(self, v, dtype: str, where: str, what: str) -> _Data:
        if not isinstance(v, Name):
            raise ProgramError(f"{what}: expected the name of a {dtype}", where)
        d = self.data.get(v.text.upper())
        if d is None:
            raise ProgramError(f"{what}: {v.text} is not declared", where)
        if d.dtype != dtype:
            raise ProgramError(f"{what}: {v.text} is a {d.dtype}, not a {dtype}", where)
        return d

    def _speed(self, v, where: str, lin: bool):
        """('vmax', None) | ('tcp', m/s)."""
        if isinstance(v, Name) and v.text.lower() == PTP_SPEED and not lin:
            return PTP_SPEED, None
        if isinstance(v, Name) and re.fullmatch(r"v\d+", v.text, re.I) and v.text.upper() not in self.data:
            return "tcp", int(v.text[1:]) / 1000.0
        return "tcp", self._ref(v, "speeddata", where, "speed").value

    def _zone(self, v, where: str) -> float:
        if isinstance(v, Name) and v.text.upper() not in self.data:
            if v.text.lower() == "fine":
                return 0.0
            if v.text.lower() in PREDEFINED_ZONES_MM:
                return PREDEFINED_ZONES_MM[v.text.lower()] / 1000.0
        return self._ref(v, "zonedata", where, "zone").value

    # statements
    def _check_stmt(self, ln: Line, where: str):
        name = ln.name.lower()
        pos_args = [a.value for a in ln.args if a.opt is None]
        opts = {a.opt.lower(): a for a in ln.args if a.opt is not None}
        if name in ("confj", "confl"):
            if pos_args or set(opts) - {"on", "off"} or len(opts) != 1 or next(iter(opts.values())).value is not None:
                raise ProgramError(f"{ln.name} takes \\On or \\Off", where)
        elif name == "velset":
            if len(pos_args) != 2 or opts:
                raise ProgramError("VelSet takes override (%) and max (mm/s)", where)
            if _num(pos_args[0], where, "VelSet override") <= 0 or _num(pos_args[1], where, "VelSet max") <= 0:
                raise ProgramError("VelSet override and max must be > 0", where)
        elif name == "triggio":
            if len(pos_args) != 3:
                raise ProgramError("TriggIO takes triggdata, distance or time, value", where)
            self._ref(pos_args[0], "triggdata", where, "TriggIO")
            d = _num(pos_args[1], where, "TriggIO distance")
            if set(opts) - {"start", "time", "dop", "dodelay"} or "dop" not in opts:
                raise ProgramError("seamgen reads TriggIO with \\Start or \\Time, \\DOp:=signal and "
                                   "optionally \\DODelay", where)
            if ("start" in opts) == ("time" in opts):
                raise ProgramError("TriggIO needs exactly one of \\Start (distance from the start point) or "
                                   "\\Time (s before the end point)", where)
            for k in ("start", "time"):
                if k in opts and opts[k].value is not None:
                    raise ProgramError(f"\\{opts[k].opt} takes no value", where)
            if d < 0:
                raise ProgramError("the TriggIO distance or time must be >= 0", where)
            if not isinstance(opts["dop"].value, Name):
                raise ProgramError("\\DOp:= needs the name of a digital output", where)
            if _num(pos_args[2], where, "TriggIO value") not in (0.0, 1.0):
                raise ProgramError("the TriggIO value of a digital output is 0 or 1", where)
            if "dodelay" in opts and _num(opts["dodelay"].value, where, "\\DODelay") < 0:
                raise ProgramError("\\DODelay must be >= 0 (s)", where)
        elif name in MOTIONS:
            trig = name.startswith("trigg")
            n_pos = 5 if trig else 4
            if len(pos_args) != n_pos:
                want = "target, speed, triggdata, zone, tool" if trig else "target, speed, zone, tool"
                wobj = "" if name == "moveabsj" else " and \\WObj"
                raise ProgramError(f"{ln.name} takes {want}{wobj}, not {len(pos_args)} arguments", where)
            target = "jointtarget" if name == "moveabsj" else "robtarget"
            self._ref(pos_args[0], target, where, ln.name)
            self._speed(pos_args[1], where, lin=name in ("movel", "triggl"))
            allowed = {"wobj"} if name != "moveabsj" else set()
            if trig:
                self._ref(pos_args[2], "triggdata", where, f"{ln.name} trigger")
                allowed |= {f"t{k}" for k in range(2, 9)}
                for k in range(2, 9):
                    if f"t{k}" in opts:
                        self._ref(opts[f"t{k}"].value, "triggdata", where, f"{ln.name} \\T{k}")
            if set(opts) - allowed:
                extra = sorted(set(opts) - allowed)[0]
                raise ProgramError(f"{ln.name}: optional argument \\{extra} is not read", where)
            self._zone(pos_args[-2], where)
            self._ref(pos_args[-1], "tooldata", where, "tool")
            if name != "moveabsj":
                if "wobj" not in opts:
                    raise ProgramError(f"{ln.name} needs \\WObj:= (the targets are in the body frame)", where)
                self._ref(opts["wobj"].value, "wobjdata", where, "\\WObj")
        elif ln.name.upper() in self.procs:
            if ln.args:
                raise ProgramError(f"PROC {ln.name} takes no arguments", where)
        else:
            raise ProgramError(f"{ln.name} is not an instruction seamgen reads (MoveAbsJ, MoveJ, MoveL, TriggL, "
                               "TriggJ, TriggIO, VelSet, ConfJ, ConfL) nor a PROC of the module", where)

    def _run(self):
        """Execute main(): steps, gun switches, tool and work object."""
        self.steps: list[Step] = []
        self.guns: list[GunSwitch] = []
        self.tool = self.wobj = None
        self.tool_name = self.wobj_name = None
        state = {"override": 100.0, "trig": {}, "pending": []}
        self._call("MAIN", [], state)
        for g in self.guns:
            if g.step >= len(self.steps):
                raise ProgramError("the gun switches after the last motion", f"{g.file}:{g.line}")
        self.guns.sort(key=lambda g: (g.step, g.delay_s))

    def _call(self, proc: str, stack: list, state: dict):
        for f, n, ln in self.procs[proc][1]:
            where = f"{f}:{n}"
            name = ln.name.lower()
            pos_args = [a.value for a in ln.args if a.opt is None]
            opts = {a.opt.lower(): a for a in ln.args if a.opt is not None}
            if name == "velset":
                state["override"] = pos_args[0].value
            elif name == "triggio":
                state["trig"][pos_args[0].text.upper()] = (f, n, ln)
            elif name in MOTIONS:
                self._motion(f, n, ln, name, pos_args, opts, state)
            elif ln.name.upper() in self.procs:
                chain = stack + [proc]
                if ln.name.upper() in chain:
                    raise ProgramError(f"PROC {ln.name} is called recursively "
                                       f"({' -> '.join(self.procs[c][0] for c in chain)})", where)
                self._call(ln.name.upper(), chain, state)

    def _same(self, attr: str, v: Name, where: str):
        name, meaning = v.text.upper(), self.data[v.text.upper()].value
        if getattr(self, attr + "_name") is None:
            setattr(self, attr + "_name", name)
            setattr(self, attr, meaning)
        elif getattr(self, attr + "_name") != name:
            raise ProgramError(f"a second {'tool' if attr == 'tool' else 'work object'} {v.text}: seamgen reads "
                               f"programs with one ({getattr(self, attr + '_name')})", where)

    def _motion(self, f: str, n: int, ln: Line, name: str, pos_args, opts, state):
        where = f"{f}:{n}"
        lin = name in ("movel", "triggl")
        self._same("tool", pos_args[-1], where)
        if name != "moveabsj":
            self._same("wobj", opts["wobj"].value, where)
        kind, v = self._speed(pos_args[1], where, lin)
        ov = state["override"] / 100.0
        approx = self._zone(pos_args[-2], where)
        target = self.data[pos_args[0].text.upper()].value
        label = pos_args[0].text
        if name == "moveabsj":
            step = Step(f, n, "ptp", q=np.asarray(target, float).copy(), vel_scale=ov if kind == PTP_SPEED else None,
                        approx_m=approx, label=label)
        elif lin:
            step = Step(f, n, "lin", pose=target[0].copy(), config=target[1], speed_m_s=v * ov, approx_m=approx,
                        label=label)
        else:
            step = Step(f, n, "ptp", pose=target[0].copy(), config=target[1],
                        vel_scale=ov if kind == PTP_SPEED else None, approx_m=approx, label=label)
        k = len(self.steps)
        self.steps.append(step)
        if name.startswith("trigg"):
            trigs = [pos_args[2]] + [opts[f"t{j}"].value for j in range(2, 9) if f"t{j}" in opts]
            for t in trigs:
                src = state["trig"].get(t.text.upper())
                if src is None:
                    raise ProgramError(f"triggdata {t.text} is not set by a TriggIO before this move", where)
                self.guns.append(self._gun(src, k, step, where))

    def _gun(self, src, k: int, step: Step, where: str) -> GunSwitch:
        f, n, ln = src
        pos_args = [a.value for a in ln.args if a.opt is None]
        opts = {a.opt.lower(): a for a in ln.args if a.opt is not None}
        d = pos_args[1].value
        delay = opts["dodelay"].value.value if "dodelay" in opts else 0.0
        on = pos_args[2].value != 0.0
        if "time" in opts:  # d s before the end point of this move = the start of the next one
            return GunSwitch(f, n, on, k + 1, delay - d)
        if d > 0:
            if not step.speed_m_s:
                raise ProgramError("a TriggIO distance on a joint move: use 0\\Start (or \\Time)", f"{f}:{n}")
            delay += d / 1000.0 / step.speed_m_s
        return GunSwitch(f, n, on, k, delay)


def image(doc: Doc) -> ProgramImage:
    """What the program does, in SI units: steps in execution order from PROC main()
    (procedure calls expanded), poses in the work object (body) frame, confdata as written."""
    p = _Program(doc)
    if p.tool is None:
        raise ProgramError("the program has no motion", "PROGRAM")
    base = p.wobj if p.wobj is not None else np.eye(4)
    return ProgramImage(
        fmt="rapid", tool=p.tool, base=base, robroot=p.robroot, config_kind="abb", steps=tuple(p.steps),
        guns=tuple(p.guns),
        meta={"module": p.module, "comments": p.comments, "tool": p.tool_name, "wobj": p.wobj_name,
              "files": [f for f, _ in doc.files]},
    )
