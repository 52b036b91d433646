"""KUKA KRL post-processor (KSS 8.x): a main program and one subprogram per seam, each a
NAME.src + NAME.dat pair. PTP to axis targets (E6AXIS) and to the pre-points (E6POS with
S and T from the checked joint solution), LIN with C_DIS while sealing, the gun switched
by path-synchronous TRIGGER WHEN DISTANCE lines. Facts: /work/shared/design/FORMATS.md.

Two styles of the same motion: expert KRL (`PTP XP1`, `$VEL.CP=..`) and, with
inline_forms=True, the teach pendant's inline forms (`;FOLD PTP P1 Vel=80 % PDAT1 ...;%{PE}`
with the PDAT/LDAT/FDAT data sets in the .dat).

The module protocol of seamgen.program.image:

    lower(ml, name, inline_forms=False) -> Doc     # the syntax tree of the program
    format(doc) -> {file name: text}
    render(ml, name, ...) == format(lower(ml, name, ...))
    parse(files) -> Doc                            # lark grammar GRAMMAR; ProgramError("..", "FILE:LINE")
    image(doc) -> ProgramImage                     # SI units, steps in execution order

`Doc` keeps every number as the text written (Num), the comments, folds, indentation and
the spacing of the few places the exporter writes unusually (`BAS (#INITMOV,0 )`,
`DEF NAME( )`), so format(parse(files)) == files byte for byte for whatever the exporter
wrote. Other inner spacing and the case of keywords are normalised."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import PurePath

import numpy as np

from seamgen.errors import ProgramError
from seamgen.program.fmt import MAX_NAME, ang, frame_values, matrix_from_abc, num, pos, sanitize_name, unique_names
from seamgen.program.image import GunSwitch, ProgramImage, Step
from seamgen.program.motionlist import REDUCTION_BUDGET, Lin, MotionList, Ptp

GUN_OUTPUT = 17  # $OUT[n] that opens the sealing gun
TOOL_NO = 1  # TOOL_DATA[n] / BASE_DATA[m] selected by the programs
BASE_NO = 1
HEADER = "&ACCESS RVP\n&REL 1\n"
ILF_VERSION = "8.3.31"  # the %R tag of the inline forms (KSS release that wrote them)
PTP_APO_PCT = "100.000"  # PDAT APO_DIST (%, APO_MODE #CPTP) of a PTP that does not blend into a LIN
LDAT_EXACT_APO = "100.000"  # LDAT APO_DIST (mm) of a LIN that is an exact stop (unused then)


# ==========================================================================================
# the syntax tree
# ==========================================================================================
@dataclass(frozen=True)
class Num:
    """A number exactly as written."""

    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    def __str__(self) -> str:
        return self.text


def _v(x) -> str:
    return str(x)


@dataclass(kw_only=True)
class Node:
    """One line. line: 1-based line in its file (0 when lowered, not compared); indent: the
    leading white space; comment: a trailing comment (the text after ';') written after
    `gap`; tail: white space at the end of a line without a trailing comment."""

    line: int = field(default=0, compare=False)
    indent: str = ""
    comment: str | None = None
    gap: str = "  "
    tail: str = ""

    def stmt(self) -> str:  # the line without indent and trailing comment
        raise NotImplementedError

    def render(self) -> str:
        s = self.indent + self.stmt()
        return s + (self.gap + ";" + self.comment if self.comment is not None else self.tail)


@dataclass(kw_only=True)
class Header(Node):
    text: str  # &ACCESS RVP

    def stmt(self):
        return self.text


@dataclass(kw_only=True)
class Comment(Node):
    text: str  # after ';'

    def stmt(self):
        return ";" + self.text


@dataclass(kw_only=True)
class Blank(Node):
    def stmt(self):
        return ""


@dataclass(kw_only=True)
class Def(Node):
    name: str
    parens: str = "( )"

    def stmt(self):
        return f"DEF {self.name}{self.parens}"


@dataclass(kw_only=True)
class End(Node):
    def stmt(self):
        return "END"


@dataclass(kw_only=True)
class DefDat(Node):
    name: str
    public: bool = False

    def stmt(self):
        return f"DEFDAT {self.name}" + (" PUBLIC" if self.public else "")


@dataclass(kw_only=True)
class EndDat(Node):
    def stmt(self):
        return "ENDDAT"


@dataclass(kw_only=True)
class Fold(Node):
    """;FOLD<title> ... ;ENDFOLD<close>. An inline form is a fold whose title starts with
    PTP / LIN / SYN OUT; its body is what the controller executes."""

    title: str  # everything after ';FOLD' (" INI", " PTP P1 Vel=80 % PDAT1 ...;%{PE}...")
    body: list = field(default_factory=list)
    close: str = ""  # everything after ';ENDFOLD' (" (INI)")
    close_indent: str = ""
    end_line: int = field(default=0, compare=False)

    def stmt(self):
        return ";FOLD" + self.title


@dataclass(kw_only=True)
class Bas(Node):
    """BAS (#KIND,arg): #INITMOV, #VEL_PTP, #ACC_PTP, #PTP_PARAMS, #CP_PARAMS."""

    kind: str  # without '#'
    arg: Num
    open: str = "BAS ("
    close: str = ")"

    def stmt(self):
        return f"{self.open}#{self.kind},{self.arg}{self.close}"


@dataclass(kw_only=True)
class Assign(Node):
    """$VEL.CP=0.100, $APO.CDIS=.., $TOOL=TOOL_DATA[1], $BASE=.., $IPO_MODE=#BASE,
    $ORI_TYPE=#VAR, $BWDSTART=FALSE, PDAT_ACT=PPDAT1, LDAT_ACT=.., FDAT_ACT=..;
    value: Num, or the text of a symbol (#BASE, TRUE, PPDAT1, TOOL_DATA[1])."""

    var: str
    value: Num | str
    eq: str = "="

    def stmt(self):
        return f"{self.var}{self.eq}{_v(self.value)}"


@dataclass(kw_only=True)
class Call(Node):
    name: str
    parens: str = "( )"

    def stmt(self):
        return f"{self.name}{self.parens}"


@dataclass(kw_only=True)
class Motion(Node):
    kind: str  # PTP | LIN
    target: str  # XP1
    approx: tuple[str, ...] = ()  # ('C_PTP',), ('C_DIS',), ('C_PTP', 'C_DIS')

    def stmt(self):
        return " ".join((self.kind, self.target, *self.approx))


@dataclass(kw_only=True)
class Trigger(Node):
    """TRIGGER WHEN DISTANCE=d DELAY=ms DO $OUT[n]=TRUE|FALSE."""

    distance: Num
    delay: Num
    output: Num
    value: str  # TRUE | FALSE

    def stmt(self):
        return (f"TRIGGER WHEN DISTANCE={self.distance} DELAY={self.delay} DO $OUT[{self.output}]="
                f"{self.value}")


@dataclass(kw_only=True)
class Decl(Node):
    """DECL TYPE NAME={KEY value,...} in a .dat (E6POS, E6AXIS, FDAT, PDAT, LDAT); a field
    value is a Num or the text of a symbol / string (#CDIS, FALSE, " ")."""

    type: str
    name: str
    fields: tuple[tuple[str, Num | str], ...]

    def stmt(self):
        return f"DECL {self.type} {self.name}={{" + ",".join(f"{k} {_v(v)}" for k, v in self.fields) + "}"

    def get(self, key: str):
        for k, v in self.fields:
            if k.upper() == key.upper():
                return v
        return None


@dataclass
class KrlFile:
    """One .src or .dat file: its lines in order (headers, DEF/DEFDAT, body, END/ENDDAT,
    trailing comments), eol the line ending, final_eol whether the last line ends with it."""

    name: str  # the file name as given (SEAMGEN.src)
    lines: list
    eol: str = "\n"
    final_eol: bool = True

    @property
    def stem(self) -> str:
        return PurePath(self.name).stem

    @property
    def is_src(self) -> bool:
        return self.name.lower().endswith(".src")


@dataclass
class Doc:
    """A KRL program: its .src/.dat files (in the order given) and any other files, kept
    verbatim (export.json)."""

    files: dict[str, KrlFile]
    others: dict[str, str] = field(default_factory=dict)


# ==========================================================================================
# formatting
# ==========================================================================================
def _rows(items) -> list[str]:
    out = []
    for it in items:
        out.append(it.render())
        if isinstance(it, Fold):
            out += _rows(it.body)
            out.append(it.close_indent + ";ENDFOLD" + it.close)
    return out


def format(doc: Doc) -> dict[str, str]:  # noqa: A001 (the module protocol's name)
    """{file name: text} of a Doc (format(parse(files)) == files)."""
    out = {}
    for name, f in doc.files.items():
        rows = _rows(f.lines)
        out[name] = f.eol.join(rows) + (f.eol if f.final_eol else "")
    out.update(doc.others)
    return out


# ==========================================================================================
# lowering a motion list
# ==========================================================================================
def frame_literal(T) -> str:
    """{X ..,Y ..,Z ..,A ..,B ..,C ..} of a 4x4 pose (m) in mm and deg."""
    x, y, z, a, b, c = frame_values(T)
    return f"{{X {pos(x)},Y {pos(y)},Z {pos(z)},A {ang(a)},B {ang(b)},C {ang(c)}}}"


_E = (("E1", Num("0.0")), ("E2", Num("0.0")), ("E3", Num("0.0")), ("E4", Num("0.0")), ("E5", Num("0.0")),
      ("E6", Num("0.0")))


def e6pos_fields(T, s: int, t: int) -> tuple:
    x, y, z, a, b, c = frame_values(T)
    return (("X", Num(pos(x))), ("Y", Num(pos(y))), ("Z", Num(pos(z))), ("A", Num(ang(a))), ("B", Num(ang(b))),
            ("C", Num(ang(c))), ("S", Num(str(s))), ("T", Num(str(t))), *_E)


def e6axis_fields(q) -> tuple:
    return (*((f"A{i + 1}", Num(ang(v))) for i, v in enumerate(np.asarray(q, float)[:6])), *_E)


def e6pos(T, s: int, t: int) -> str:
    return "{" + ",".join(f"{k} {v}" for k, v in e6pos_fields(T, s, t)) + "}"


def e6axis(q) -> str:
    return "{" + ",".join(f"{k} {v}" for k, v in e6axis_fields(q)) + "}"


def _frames_block(ml: MotionList) -> list:
    return [
        Comment(text=f"  assumed TOOL_DATA[{TOOL_NO}] (TCP in the flange frame) = {frame_literal(ml.tool.T)}"),
        Comment(text=f"  assumed BASE_DATA[{BASE_NO}] (body frame in $WORLD)      = {frame_literal(ml.base.T)}"),
        Comment(text=f"  assumed $ROBROOT (robot base in $WORLD)               = {frame_literal(ml.robroot.T)}"),
        Assign(var="$TOOL", value=f"TOOL_DATA[{TOOL_NO}]"),
        Assign(var="$BASE", value=f"BASE_DATA[{BASE_NO}]"),
        Assign(var="$IPO_MODE", value="#BASE"),
    ]


def _point_name(m, i: int) -> str:
    """PRE (the PTP pre-point), VIA.. (PTP via points), P<i> (LIN points); the .dat name is
    X + this (at most 24 characters)."""
    if isinstance(m, Ptp):
        return "PRE" if m.cartesian else f"VIA{i + 1}"
    return f"P{i}"


@dataclass
class _Move:
    """One motion as both styles write it: the point name (without X), the approximation
    flags, the LIN speed and the C_DIS distance in force (text), and which of them changed."""

    m: object
    pname: str
    approx: tuple = ()
    speed: str | None = None
    speed_changed: bool = False
    cdis: str | None = None  # mm, in force for this move when it blends with C_DIS
    cdis_changed: bool = False
    guns: list = field(default_factory=list)
    comment: str = ""


def _plan(ml: MotionList, moves, names, guns_at=None) -> list[_Move]:
    """The shared plan of a motion sequence: C_PTP where a PTP blends (plus C_DIS when it
    blends into a LIN), C_DIS on blended LINs, $VEL.CP only on a change > 0.5 mm/s, the
    C_DIS distance wherever it changes (by its printed value). A PTP that blends into a LIN
    and finds no C_DIS distance in force uses the seam's first LIN blend, else the position
    tolerance."""
    out, speed, written, cdis = [], None, None, None
    guns_at = guns_at or {}
    lin_cdis = [num(m.approx_m * 1000, 3) for m in moves if isinstance(m, Lin) and m.approx_m > 0]
    for i, (m, pname) in enumerate(zip(moves, names)):
        mv = _Move(m, pname, guns=guns_at.get(i, []))
        nxt = moves[i + 1] if i + 1 < len(moves) else None
        if isinstance(m, Ptp):
            mv.comment = f" {m.comment or m.name}, t {num(m.t, 3)} s"
            if m.approx:
                mv.approx = ("C_PTP", "C_DIS") if isinstance(nxt, Lin) else ("C_PTP",)
            if "C_DIS" in mv.approx:
                want = cdis or (lin_cdis[0] if lin_cdis else num(ml.tol_pos_m * 1000, 3))
                mv.cdis_changed, cdis = want != cdis, want
                mv.cdis = cdis
        else:
            assert isinstance(m, Lin)
            mv.comment = f" {m.role}, t {num(m.t, 3)} s"
            if speed is None or abs(m.speed_m_s - speed) > 5e-4:
                speed, written, mv.speed_changed = m.speed_m_s, num(m.speed_m_s, 3), True
            mv.speed = written
            if m.approx_m > 0:
                mv.approx = ("C_DIS",)
                want = num(m.approx_m * 1000, 3)
                mv.cdis_changed, cdis = want != cdis, want
            mv.cdis = cdis
        out.append(mv)
    return out


class _Program:
    """Builds one .src/.dat pair in either style."""

    def __init__(self, ml: MotionList, name: str, inline: bool, gun_output: int):
        self.ml, self.name, self.inline, self.gun_output = ml, name, inline, gun_output
        self.body: list = []
        self.decl: list = []
        self.declared: set[str] = set()
        self.n_pdat = self.n_ldat = 0

    # -- .dat ----------------------------------------------------------------------------
    def point(self, m, pname: str):
        if f"X{pname}" in self.declared:
            return
        self.declared.add(f"X{pname}")
        if isinstance(m, Lin) or m.cartesian:
            s, t = self.ml.status_turn(m.q)
            self.decl.append(Decl(type="E6POS", name=f"X{pname}", fields=e6pos_fields(m.pose, s, t)))
            if isinstance(m, Ptp):
                self.decl.append(Comment(text=f"  {pname}: joint solution {e6axis(m.q)}"))
        else:
            self.decl.append(Decl(type="E6AXIS", name=f"X{pname}", fields=e6axis_fields(m.q)))

    def fdat(self, pname: str):
        if f"F{pname}" in self.declared:
            return
        self.declared.add(f"F{pname}")
        self.decl.append(Decl(type="FDAT", name=f"F{pname}", fields=(
            ("TOOL_NO", Num(str(TOOL_NO))), ("BASE_NO", Num(str(BASE_NO))), ("IPO_FRAME", "#BASE"),
            ("POINT2[]", '" "'), ("TQ_STATE", "FALSE"))))

    # -- motions -------------------------------------------------------------------------
    def triggers(self, mv: _Move):
        for g in mv.guns:
            state = "TRUE" if g.on else "FALSE"
            delay = str(int(round(g.delay_ms)))
            note = f" gun {'on' if g.on else 'off'} at t {num(g.t, 3)} s"
            trig = Trigger(distance=Num("0"), delay=Num(delay), output=Num(str(self.gun_output)), value=state)
            if self.inline:
                self.body.append(Comment(text=note))
                self.body.append(Fold(title=f" SYN OUT {self.gun_output} 'gun' State={state} at START Delay={delay} ms"
                                      f";%{{PE}}%R {ILF_VERSION},%MKUKATPBASIS,%COUT,%VSYN_OUT,%P 2:{self.gun_output}, "
                                      f"3:gun, 5:{state}, 6:, 7:START, 8:{delay}", body=[trig]))
            else:
                trig.comment = note
                self.body.append(trig)

    def move(self, mv: _Move, first_cdis_at_top: bool = False):
        m, pname = mv.m, mv.pname
        self.point(m, pname)
        self.triggers(mv)
        is_ptp = isinstance(m, Ptp)
        kind = "PTP" if is_ptp else "LIN"
        if not self.inline:
            if not is_ptp and mv.speed_changed:
                self.body.append(Assign(var="$VEL.CP", value=Num(mv.speed), comment=" m/s"))
            if mv.cdis_changed and not first_cdis_at_top:
                self.body.append(Assign(var="$APO.CDIS", value=Num(mv.cdis), comment=" mm"))
            self.body.append(Motion(kind=kind, target=f"X{pname}", approx=mv.approx, comment=mv.comment))
            return
        # inline form
        self.fdat(pname)
        cont = " CONT" if mv.approx else ""
        vel_pct = num(self.ml.vel_ptp_pct, 0)
        if is_ptp:
            self.n_pdat += 1
            ds = f"PDAT{self.n_pdat}"
            title = (f" PTP {pname}{cont} Vel={vel_pct} % {ds} Tool[{TOOL_NO}] Base[{BASE_NO}];%{{PE}}%R {ILF_VERSION},"
                     f"%MKUKATPBASIS,%CMOVE,%VPTP,%P 1:PTP, 2:{pname}, 3:{' '.join(mv.approx)}, 5:{vel_pct}, 7:{ds}")
            blend_dis = "C_DIS" in mv.approx
            self.decl.append(Decl(type="PDAT", name=f"P{ds}", fields=(
                ("VEL", Num(num(self.ml.vel_ptp_pct, 3))), ("ACC", Num(num(self.ml.vel_ptp_pct, 3))),
                ("APO_DIST", Num(mv.cdis if blend_dis else PTP_APO_PCT)),
                ("APO_MODE", "#CDIS" if blend_dis else "#CPTP"), ("GEAR_JERK", Num("100.000")),
                ("EXAX_IGN", Num("0")))))
            body = [Assign(var="$BWDSTART", value="FALSE"), Assign(var="PDAT_ACT", value=f"P{ds}"),
                    Assign(var="FDAT_ACT", value=f"F{pname}"), Bas(kind="PTP_PARAMS", arg=Num(vel_pct), open="BAS(")]
        else:
            self.n_ldat += 1
            ds = f"CPDAT{self.n_ldat}"
            title = (f" LIN {pname}{cont} Vel={mv.speed} m/s {ds} Tool[{TOOL_NO}] Base[{BASE_NO}];%{{PE}}%R "
                     f"{ILF_VERSION},%MKUKATPBASIS,%CMOVE,%VLIN,%P 1:LIN, 2:{pname}, 3:{' '.join(mv.approx)}, "
                     f"5:{mv.speed}, 7:{ds}")
            self.decl.append(Decl(type="LDAT", name=f"L{ds}", fields=(
                ("VEL", Num(mv.speed)), ("ACC", Num("100.000")),
                ("APO_DIST", Num(mv.cdis if mv.cdis is not None else LDAT_EXACT_APO)), ("APO_FAC", Num("50.0000")),
                ("AXIS_VEL", Num("100.000")), ("AXIS_ACC", Num("100.000")), ("ORI_TYP", "#VAR"),
                ("CIRC_TYP", "#BASE"), ("JERK_FAC", Num("50.0000")), ("GEAR_JERK", Num("100.000")),
                ("EXAX_IGN", Num("0")))))
            body = [Assign(var="$BWDSTART", value="FALSE"), Assign(var="LDAT_ACT", value=f"L{ds}"),
                    Assign(var="FDAT_ACT", value=f"F{pname}"), Bas(kind="CP_PARAMS", arg=Num(mv.speed), open="BAS(")]
        body.append(Motion(kind=kind, target=f"X{pname}", approx=mv.approx))
        self.body.append(Comment(text=mv.comment))
        self.body.append(Fold(title=title, body=body))

    # -- files ---------------------------------------------------------------------------
    def files(self, comments: list[str]) -> tuple[KrlFile, KrlFile]:
        head = [Header(text=h) for h in HEADER.splitlines()]
        src = [*head, Def(name=self.name), *[Comment(text=c) for c in comments],
               Fold(title=" INI", body=[Bas(kind="INITMOV", arg=Num("0"), close=" )", indent="  ")], close=" (INI)"),
               *self.body, End()]
        dat = [*head, DefDat(name=self.name), *self.decl, EndDat()]
        return KrlFile(f"{self.name}.src", src), KrlFile(f"{self.name}.dat", dat)


def lower(ml: MotionList, name: str = "SEAMGEN", inline_forms: bool = False, gun_output: int = GUN_OUTPUT) -> Doc:
    """The Doc of a motion list: the main program `name` and one subprogram per seam."""
    main = sanitize_name(name, "SG")
    subs = unique_names([f"SEAM_{s.seam}" for s in ml.seams], "SEAM", taken=[main])
    st = ml.stats()
    vel = num(ml.vel_ptp_pct, 0)
    doc = Doc({})
    for sub, sp in zip(subs, ml.seams):
        pg = _Program(ml, sub, inline_forms, gun_output)
        pg.body = _frames_block(ml)
        names = unique_names([_point_name(m, i) for i, m in enumerate(sp.moves)], "P", max_len=MAX_NAME - 1)
        guns: dict = {}
        for g in sp.guns:
            guns.setdefault(g.move, []).append(g)
        plan = _plan(ml, sp.moves, names, guns)
        first = next((k for k, mv in enumerate(plan) if mv.cdis_changed), None)
        if not inline_forms:
            pg.body += [Assign(var="$ORI_TYPE", value="#VAR", comment=" orientation interpolated between the points"),
                        Bas(kind="VEL_PTP", arg=Num(vel)), Bas(kind="ACC_PTP", arg=Num(vel))]
            if first is not None:
                cut = num((1 - REDUCTION_BUDGET) * ml.tol_pos_m * 1000, 3)
                pg.body.append(Assign(var="$APO.CDIS", value=Num(plan[first].cdis), comment=f" mm, corner cut <= {cut} mm"))
        for k, mv in enumerate(plan):
            pg.move(mv, first_cdis_at_top=k == first)
        lins = sp.lins
        comments = [f" seam {sp.seam}: {len(lins)} LIN points for {num(sp.length_m * 1000, 1)} mm "
                    f"({num(len(lins) / sp.length_m if sp.length_m else 0, 1)} /m; a dense export has {sp.dense_points})",
                    f" interpolation within {num(sp.max_pos_m * 1000, 3)} mm / {num(np.degrees(sp.max_ang_rad), 3)} deg "
                    f"of the checked path (tolerance {num(st['tolerance_mm'], 3)} mm / {num(st['tolerance_deg'], 3)} deg)"]
        src, dat = pg.files(comments)
        doc.files[src.name], doc.files[dat.name] = src, dat
    # main program: home, the seam subprograms, the via points back, home
    pg = _Program(ml, main, inline_forms, gun_output)
    pg.body = _frames_block(ml)
    if not inline_forms:
        pg.body += [Bas(kind="VEL_PTP", arg=Num(vel)), Bas(kind="ACC_PTP", arg=Num(vel))]
    home = Ptp("home", np.asarray(ml.home, float), None, False, False, 0.0, "home")
    vias = [m for m in ml.final if isinstance(m, Ptp)]
    seq = [home, *vias, home]
    names = ["HOME", *[f"VIA_HOME_{n + 1}" for n in range(len(vias))], "HOME"]
    plan = _plan(ml, seq, names)
    for mv in plan:
        if mv.m is home:
            mv.comment = " home"
    pg.move(plan[0])
    for sub in subs:
        pg.body.append(Call(name=sub))
    for mv in plan[1:]:
        pg.move(mv)
    comments = [" generated by seamgen export (KRL)",
                f" {st['lin_points']} LIN points for {num(st['lin_length_m'] * 1000, 1)} mm of passes: "
                f"{num(st['points_per_m'], 1)} /m (dense {num(st['dense_points_per_m'], 1)} /m)",
                f" gun: $OUT[{gun_output}]; PTP at {vel} % like the checked run"]
    src, dat = pg.files(comments)
    doc.files[src.name], doc.files[dat.name] = src, dat
    return doc


def render(ml: MotionList, name: str = "SEAMGEN", traj=None, inline_forms: bool = False,
           gun_output: int = GUN_OUTPUT) -> dict[str, str]:
    """{file name: text} for the main program and the seam subprograms (traj: unused)."""
    return format(lower(ml, name, inline_forms=inline_forms, gun_output=gun_output))


# ==========================================================================================
# parsing
# ==========================================================================================
GRAMMAR = r"""
// exactly what the exporter writes (both styles), one statement per line
src_file: _pre def_line _body end_line _post
dat_file: _pre defdat_line _dbody enddat_line _post

_pre: (header_line | comment_line | blank_line)*
_post: (comment_line | blank_line)*
_body: (stmt_line | comment_line | blank_line | fold)*
_dbody: (decl_line | comment_line | blank_line | dat_fold)*

header_line: HEADER NL
comment_line: COMMENT NL
blank_line: NL
def_line: DEF NAME PARENS [COMMENT] NL
end_line: END [COMMENT] NL
defdat_line: DEFDAT NAME [PUBLIC] [COMMENT] NL
enddat_line: ENDDAT [COMMENT] NL
fold: FOLD_OPEN NL _body FOLD_CLOSE NL
dat_fold: FOLD_OPEN NL _dbody FOLD_CLOSE NL
stmt_line: _stmt [COMMENT] NL
decl_line: DECL TYPE NAME EQ struct [COMMENT] NL

_stmt: bas | assign | motion | trigger | call
bas: BAS LPAR ENUM "," value RPAR
assign: (SYSVAR | NAME) EQ value
motion: MOVE NAME APPROX*
trigger: TRIGGER WHEN DISTANCE EQ NUMBER DELAY EQ NUMBER DO SYSVAR "[" NUMBER "]" EQ BOOL
call: NAME PARENS
value: NUMBER | ENUM | BOOL | NAME | index
index: NAME "[" NUMBER "]"
struct: "{" field ("," field)* "}"
field: KEY (NUMBER | ENUM | BOOL | STRING)

HEADER: /&[^\n]*/
FOLD_OPEN.3: /;FOLD\b[^\n]*/i
FOLD_CLOSE.3: /;ENDFOLD\b[^\n]*/i
COMMENT: /;[^\n]*/
NL: /\n/
DEF.2: /DEF\b/i
END.2: /END\b/i
DEFDAT.2: /DEFDAT\b/i
ENDDAT.2: /ENDDAT\b/i
PUBLIC.2: /PUBLIC\b/i
DECL.2: /DECL\b/i
TYPE.2: /(E6POS|E6AXIS|FDAT|PDAT|LDAT)\b/i
BAS.2: /BAS\b/i
MOVE.2: /(PTP|LIN)\b/i
APPROX.2: /(C_PTP|C_DIS)\b/i
TRIGGER.2: /TRIGGER\b/i
WHEN.2: /WHEN\b/i
DISTANCE.2: /DISTANCE\b/i
DELAY.2: /DELAY\b/i
DO.2: /DO\b/i
BOOL.2: /(TRUE|FALSE)\b/i
PARENS: /\([ \t]*\)/
LPAR: "("
RPAR: ")"
EQ: "="
SYSVAR: /\$[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*/
NAME: /[A-Za-z_][A-Za-z0-9_]*/
KEY: /[A-Za-z_][A-Za-z0-9_]*(\[\])?/
ENUM: /#[A-Za-z_][A-Za-z0-9_]*/
NUMBER: /[+-]?(\d+\.?\d*|\.\d+)([Ee][+-]?\d+)?/
STRING: /"[^"\n]*"/
%ignore /[ \t\f]+/
"""

_PARSERS: dict = {}

# what a statement may assign (and which values are meaningful)
SYSVARS = {"$VEL.CP": "number", "$APO.CDIS": "number", "$TOOL": "TOOL_DATA", "$BASE": "BASE_DATA",
           "$IPO_MODE": "enum", "$ORI_TYPE": "enum", "$BWDSTART": "bool"}
ACT_VARS = {"PDAT_ACT": "PDAT", "LDAT_ACT": "LDAT", "FDAT_ACT": "FDAT"}
BAS_KINDS = {"INITMOV", "VEL_PTP", "ACC_PTP", "PTP_PARAMS", "CP_PARAMS"}
FIELDS = {
    "E6POS": ("X", "Y", "Z", "A", "B", "C", "S", "T", "E1", "E2", "E3", "E4", "E5", "E6"),
    "E6AXIS": ("A1", "A2", "A3", "A4", "A5", "A6", "E1", "E2", "E3", "E4", "E5", "E6"),
    "FDAT": ("TOOL_NO", "BASE_NO", "IPO_FRAME", "POINT2[]", "TQ_STATE"),
    "PDAT": ("VEL", "ACC", "APO_DIST", "APO_MODE", "GEAR_JERK", "EXAX_IGN"),
    "LDAT": ("VEL", "ACC", "APO_DIST", "APO_FAC", "AXIS_VEL", "AXIS_ACC", "ORI_TYP", "CIRC_TYP", "JERK_FAC",
             "GEAR_JERK", "EXAX_IGN"),
}
REQUIRED = {"E6POS": ("X", "Y", "Z", "A", "B", "C", "S", "T"), "E6AXIS": ("A1", "A2", "A3", "A4", "A5", "A6"),
            "FDAT": ("TOOL_NO", "BASE_NO", "IPO_FRAME"), "PDAT": ("VEL", "ACC", "APO_DIST", "APO_MODE"),
            "LDAT": ("VEL", "ACC", "APO_DIST")}
INTEGER_FIELDS = {"S", "T", "TOOL_NO", "BASE_NO", "EXAX_IGN"}


def _parser(start: str):
    if start not in _PARSERS:
        from lark import Lark

        _PARSERS[start] = Lark(GRAMMAR, start=start, parser="lalr", lexer="contextual", propagate_positions=False,
                               maybe_placeholders=True)
    return _PARSERS[start]


_NICE = {"NL": "end of line", "$END": "end of file", "COMMENT": "a comment", "NAME": "a name", "NUMBER": "a number",
         "EQ": "'='", "PARENS": "'( )'", "END": "END", "ENDDAT": "ENDDAT", "FOLD_CLOSE": ";ENDFOLD",
         "MOVE": "PTP/LIN", "APPROX": "C_PTP/C_DIS", "STRUCT": "{", "LBRACE": "'{'", "RBRACE": "'}'", "COMMA": "','"}


def _expected(exp) -> str:
    names = sorted({_NICE.get(e, e) for e in exp})
    return ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")


def _syntax_error(e, fname: str, text: str, is_src: bool) -> ProgramError:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

    n_lines = text.count("\n")
    end_kw = "END" if is_src else "ENDDAT"
    if isinstance(e, UnexpectedEOF) or (isinstance(e, UnexpectedToken) and e.token.type == "$END"):
        exp = getattr(e, "expected", None) or getattr(e, "accepts", None) or ()
        if _open_fold(text, n_lines + 1) is not None:
            return ProgramError("this ;FOLD has no ;ENDFOLD", f"{fname}:{_open_fold(text, n_lines + 1)}")
        what = f"missing {end_kw}" if end_kw in exp else "the file ends too early"
        return ProgramError(what, f"{fname}:{max(n_lines, 1)}")
    line = getattr(e, "line", None)
    if isinstance(e, UnexpectedToken):
        tok = e.token
        line = tok.line
        exp = e.expected or e.accepts or ()
        src_line = text.splitlines()[line - 1] if 0 < line <= n_lines else ""
        stmt = src_line.split(";")[0].strip().upper()
        if stmt in ("END", "ENDDAT") and _open_fold(text, line) is not None:
            return ProgramError(f"this ;FOLD has no ;ENDFOLD before {stmt} (line {line})",
                                f"{fname}:{_open_fold(text, line)}")
        if tok.type == "NUMBER" or ("NUMBER" in exp and tok.type != "NL"):
            return ProgramError(f"bad number or syntax near {str(tok)!r} in {_snip(src_line, tok.column)!r}",
                                f"{fname}:{line}")
        what = str(tok).strip() or _NICE.get(tok.type, tok.type)
        return ProgramError(f"unknown statement or syntax error: unexpected {what!r} in "
                            f"{_snip(src_line, tok.column)!r} (expected {_expected(exp)})", f"{fname}:{line}")
    if isinstance(e, UnexpectedCharacters):
        src_line = text.splitlines()[e.line - 1] if 0 < e.line <= n_lines else ""
        return ProgramError(f"cannot read {src_line[e.column - 1:].strip()[:20]!r} in {_snip(src_line, e.column)!r} "
                            "(unknown statement, bad number or character)", f"{fname}:{e.line}")
    return ProgramError(f"cannot parse ({e})", f"{fname}:{line or 1}")


def _snip(row: str, column: int | None, width: int = 60) -> str:
    """The line around `column` (1-based), at most about `width` characters."""
    row = row.strip() if len(row.strip()) <= width else row
    if len(row) <= width:
        return row
    c = max((column or 1) - 1 - width // 2, 0)
    return ("..." if c else "") + row[c:c + width].strip() + ("..." if c + width < len(row) else "")


def _open_fold(text: str, before: int) -> int | None:
    """The line of the innermost ;FOLD still open before line `before` (None: all closed)."""
    stack = []
    for i, row in enumerate(text.split("\n")[:before - 1], 1):
        r = row.lstrip().upper()
        if r.startswith(";FOLD"):
            stack.append(i)
        elif r.startswith(";ENDFOLD") and stack:
            stack.pop()
    return stack[-1] if stack else None


class _Converter:
    """The lark tree of one file -> its Nodes (with line numbers and layout)."""

    def __init__(self, fname: str, text: str):
        self.fname = fname
        self.rows = text.split("\n")

    def where(self, line: int) -> str:
        return f"{self.fname}:{line}"

    def err(self, msg: str, line: int):
        return ProgramError(msg, self.where(line))

    def name(self, tok, line: int) -> str:
        s = str(tok)
        if len(s) > MAX_NAME:
            raise self.err(f"name {s!r} has {len(s)} characters (KRL allows at most {MAX_NAME})", line)
        return s

    @staticmethod
    def toks(tree):
        from lark import Token

        return [t for t in tree.scan_values(lambda v: isinstance(v, Token))]

    def layout(self, node: Node, tree) -> Node:
        """indent, trailing comment (with its gap) or trailing white space of a line."""
        toks = self.toks(tree)
        nl = toks[-1]
        line = nl.line
        row = self.rows[line - 1]
        node.line = line
        body = [t for t in toks if t.type not in ("NL",)]
        comments = [t for t in body if t.type == "COMMENT"]
        if comments and not isinstance(node, Comment):
            c = comments[-1]
            body = [t for t in body if t is not c]
            node.comment = str(c)[1:]
            before = row[:c.column - 1]
            node.gap = before[len(before.rstrip()):]
        first = body[0] if body else None
        node.indent = row[:first.column - 1] if first is not None else row
        if node.comment is None and body:
            node.tail = row[len(row.rstrip()):]
        return node

    def value(self, tree, line: int):
        (v,) = tree.children
        if hasattr(v, "data"):  # index
            nm, n = v.children
            return f"{nm}[{n}]"
        if v.type == "NUMBER":
            return Num(str(v))
        if v.type == "BOOL":
            return str(v).upper()
        return str(v)

    def items(self, children) -> list:
        out = []
        for ch in children:
            if not hasattr(ch, "data"):
                continue
            out.append(self.item(ch))
        return out

    def item(self, tree):
        d = tree.data
        kids = [c for c in tree.children]
        if d == "header_line":
            return self.layout(Header(text=str(kids[0])), tree)
        if d == "comment_line":
            node = self.layout(Comment(text=str(kids[0])[1:]), tree)
            return node
        if d == "blank_line":
            return self.layout(Blank(), tree)
        if d in ("fold", "dat_fold"):
            open_tok = kids[0]
            line = open_tok.line
            row = self.rows[line - 1]
            body = self.items(kids[2:-2])
            close_tok = kids[-2]
            return Fold(title=str(open_tok)[5:], body=body, close=str(close_tok)[8:], line=line,
                        indent=row[:open_tok.column - 1],
                        close_indent=self.rows[close_tok.line - 1][:close_tok.column - 1], end_line=close_tok.line)
        if d == "def_line":
            line = kids[0].line
            return self.layout(Def(name=self.name(kids[1], line), parens=str(kids[2])), tree)
        if d == "end_line":
            return self.layout(End(), tree)
        if d == "defdat_line":
            line = kids[0].line
            return self.layout(DefDat(name=self.name(kids[1], line), public=kids[2] is not None), tree)
        if d == "enddat_line":
            return self.layout(EndDat(), tree)
        if d == "decl_line":
            return self.layout(self.decl(tree), tree)
        if d == "stmt_line":
            st = kids[0]
            return self.layout(self.stmt(st), tree)
        raise AssertionError(d)

    def stmt(self, tree):
        k = tree.children
        toks = self.toks(tree)
        line = toks[0].line
        row = self.rows[line - 1]
        if tree.data == "bas":
            bas, lpar, kind, value, rpar = k
            vtoks = self.toks(value)
            kind_s = str(kind)[1:].upper()
            if kind_s not in BAS_KINDS:
                raise self.err(f"unknown BAS (#{kind_s},..); this reader knows {', '.join(sorted(BAS_KINDS))}", line)
            v = self.value(value, line)
            if not isinstance(v, Num):
                raise self.err(f"BAS (#{kind_s},..) needs a number, not {v!r}", line)
            return Bas(kind=kind_s, arg=v, open=row[bas.column - 1:lpar.end_column - 1],
                       close=row[vtoks[-1].end_column - 1:rpar.end_column - 1])
        if tree.data == "assign":
            lhs, eq, value = k
            vtoks = self.toks(value)
            var = str(lhs)
            key = var.upper()
            v = self.value(value, line)
            if key in SYSVARS:
                want = SYSVARS[key]
                ok = {"number": isinstance(v, Num), "enum": isinstance(v, str) and v.startswith("#"),
                      "bool": v in ("TRUE", "FALSE")}.get(want)
                if ok is None:
                    ok = isinstance(v, str) and re.fullmatch(rf"{want}\[\d+\]", v, re.I) is not None
                if not ok:
                    raise self.err(f"{var}= needs {'a number' if want == 'number' else want}, not {_v(v)!r}", line)
            elif key in ACT_VARS:
                if not isinstance(v, str) or v.startswith("#") or "[" in v or v in ("TRUE", "FALSE"):
                    raise self.err(f"{var}= needs the name of a {ACT_VARS[key]} data set, not {_v(v)!r}", line)
                self.name(v, line)
            else:
                raise self.err(f"unknown statement: assignment to {var} (this reader knows "
                               f"{', '.join([*SYSVARS, *ACT_VARS])})", line)
            return Assign(var=var, value=v, eq=row[lhs.end_column - 1:vtoks[0].column - 1])
        if tree.data == "motion":
            kind, target, *approx = k
            ap = tuple(str(a).upper() for a in approx)
            if len(set(ap)) != len(ap) or ap not in ((), ("C_PTP",), ("C_DIS",), ("C_PTP", "C_DIS")):
                raise self.err(f"bad approximation {' '.join(ap)!r} (C_PTP, C_DIS or C_PTP C_DIS)", line)
            if str(kind).upper() == "LIN" and "C_PTP" in ap:
                raise self.err("a LIN blends with C_DIS, not C_PTP", line)
            return Motion(kind=str(kind).upper(), target=self.name(target, line), approx=ap)
        if tree.data == "trigger":
            nums = [t for t in k if t.type == "NUMBER"]
            sysv = [t for t in k if t.type == "SYSVAR"][0]
            if str(sysv).upper() != "$OUT":
                raise self.err(f"a TRIGGER here switches $OUT[n], not {sysv}", line)
            d, dl, o = nums
            if str(d) not in ("0", "1"):
                raise self.err(f"TRIGGER WHEN DISTANCE={d}: 0 (start of the next motion) or 1 (its end)", line)
            if not re.fullmatch(r"[+-]?\d+", str(dl)):
                raise self.err(f"bad number: DELAY={dl} must be whole milliseconds", line)
            if not re.fullmatch(r"\d+", str(o)) or int(str(o)) < 1:
                raise self.err(f"bad output number $OUT[{o}]", line)
            b = [t for t in k if t.type == "BOOL"][0]
            return Trigger(distance=Num(str(d)), delay=Num(str(dl)), output=Num(str(o)), value=str(b).upper())
        if tree.data == "call":
            nm, parens = k
            return Call(name=self.name(nm, line), parens=str(parens))
        raise AssertionError(tree.data)

    def decl(self, tree):
        k = [c for c in tree.children]
        line = k[0].line
        typ = str(k[1]).upper()
        name = self.name(k[2], line)
        struct = k[4]
        fields = []
        allowed = FIELDS[typ]
        for f in struct.children:
            key_tok, val = f.children
            key = str(key_tok).upper()
            if key not in allowed:
                raise self.err(f"{typ} {name} has no field {str(key_tok)!r} (fields: {', '.join(allowed)})", line)
            if any(key == kk.upper() for kk, _ in fields):
                raise self.err(f"{typ} {name}: field {key} given twice", line)
            if val.type == "NUMBER":
                v = Num(str(val))
                if key in INTEGER_FIELDS and not re.fullmatch(r"\d+", v.text):
                    raise self.err(f"bad number: {typ} {name} field {key} must be a whole number >= 0, not {v.text}",
                                   line)
            elif val.type == "BOOL":
                v = str(val).upper()
            else:
                v = str(val)
            fields.append((str(key_tok), v))
        have = {kk.upper() for kk, _ in fields}
        missing = [r for r in REQUIRED[typ] if r not in have]
        if missing:
            raise self.err(f"{typ} {name} lacks {', '.join(missing)}", line)
        return Decl(type=typ, name=name, fields=tuple(fields))


def _parse_file(fname: str, raw: str) -> KrlFile:
    from lark.exceptions import UnexpectedInput

    eol = "\r\n" if "\r\n" in raw else "\n"
    text = raw.replace("\r\n", "\n") if eol == "\r\n" else raw
    final = text.endswith("\n")
    if not final:
        text += "\n"
    is_src = fname.lower().endswith(".src")
    try:
        tree = _parser("src_file" if is_src else "dat_file").parse(text)
    except UnexpectedInput as e:
        raise _syntax_error(e, fname, text, is_src) from None
    conv = _Converter(fname, text)
    lines = conv.items(tree.children)
    f = KrlFile(fname, lines, eol, final)
    kw = Def if is_src else DefDat
    d = next(n for n in lines if isinstance(n, kw))
    if d.name.upper() != f.stem.upper():
        raise ProgramError(f"{'DEF' if is_src else 'DEFDAT'} {d.name} does not match the file name {fname} "
                           "(file name = program name)", f"{fname}:{d.line}")
    _check_folds(f, lines)
    return f


def _check_folds(f: KrlFile, items):
    """A ;FOLD / ;ENDFOLD read as a plain comment (where no fold can open or close) is unbalanced."""
    for n in items:
        if isinstance(n, Comment) and re.match(r"(END)?FOLD\b", n.text, re.I):
            raise ProgramError(f"unbalanced ;{n.text.split()[0]}", f"{f.name}:{n.line}")
        if isinstance(n, Fold):
            _check_folds(f, n.body)


def _walk(items):
    """All nodes of a body, folds opened (in order)."""
    for n in items:
        yield n
        if isinstance(n, Fold):
            yield from _walk(n.body)


def parse(files: dict[str, str]) -> Doc:
    """The Doc of a KRL program {file name: text} (.src and .dat; other files are kept
    verbatim and ignored). Raises ProgramError(.., "FILE:LINE") for what the exporter would
    not write: an unknown statement, an undeclared point or data set, a bad number, a
    missing END/ENDDAT/;ENDFOLD, a name longer than 24 characters, a DEF that does not
    match its file, a call of a program that is not there."""
    doc = Doc({})
    for fname, text in files.items():
        if fname.lower().endswith((".src", ".dat")):
            doc.files[fname] = _parse_file(fname, text)
        else:
            doc.others[fname] = text
    by_stem = _modules(doc)
    for stem, (src, dat) in by_stem.items():
        decls = _decls(dat)
        if src is None:
            continue
        for n in _walk(src.lines):
            if isinstance(n, Motion):
                d = decls.get(n.target.upper())
                if d is None or d.type not in ("E6POS", "E6AXIS"):
                    raise ProgramError(f"{n.kind} {n.target}: the point {n.target} is not declared (DECL E6POS/E6AXIS "
                                       f"{n.target}=.. in {stem}.dat)", f"{src.name}:{n.line}")
            elif isinstance(n, Assign) and n.var.upper() in ACT_VARS:
                want = ACT_VARS[n.var.upper()]
                d = decls.get(str(n.value).upper())
                if d is None or d.type != want:
                    raise ProgramError(f"{n.var}={n.value}: no DECL {want} {n.value} in {stem}.dat",
                                       f"{src.name}:{n.line}")
            elif isinstance(n, Call):
                if n.name.upper() not in by_stem or by_stem[n.name.upper()][0] is None:
                    raise ProgramError(f"call of {n.name}( ): there is no {n.name}.src", f"{src.name}:{n.line}")
    return doc


def _modules(doc: Doc) -> dict:
    """{STEM: (src KrlFile | None, dat KrlFile | None)} (stems upper case)."""
    out: dict = {}
    for f in doc.files.values():
        s, d = out.get(f.stem.upper(), (None, None))
        out[f.stem.upper()] = (f, d) if f.is_src else (s, f)
    return out


def _decls(dat: KrlFile | None) -> dict:
    out = {}
    if dat is None:
        return out
    for n in _walk(dat.lines):
        if isinstance(n, Decl):
            if n.name.upper() in out:
                raise ProgramError(f"{n.name} is declared twice (first in line {out[n.name.upper()].line})",
                                   f"{dat.name}:{n.line}")
            out[n.name.upper()] = n
    return out


# ==========================================================================================
# the program's meaning
# ==========================================================================================
_ASSUMED = re.compile(r"^\s*assumed\s+(TOOL_DATA\[(\d+)\]|BASE_DATA\[(\d+)\]|\$ROBROOT)[^=]*=\s*\{(.*)\}\s*$", re.I)
_FRAME_FIELD = re.compile(r"^\s*([XYZABC])\s+([+-]?(?:\d+\.?\d*|\.\d+)(?:[Ee][+-]?\d+)?)\s*$", re.I)
_ILF = re.compile(r"^\s*(PTP|LIN)\s+(\w+)(\s+CONT)?\s+Vel=\s*([+-]?[\d.]+)\s*(%|m/s)\s+(\w+)"
                  r"(?:\s+Tool\[(\d+)\](?::\S*)?\s+Base\[(\d+)\])?", re.I)


def _frame(text: str, where: str) -> np.ndarray:
    vals = {}
    for part in text.split(","):
        m = _FRAME_FIELD.match(part)
        if not m:
            raise ProgramError(f"bad frame field {part.strip()!r} (X, Y, Z in mm, A, B, C in deg)", where)
        vals[m.group(1).upper()] = float(m.group(2))
    if sorted(vals) != sorted("XYZABC"):
        raise ProgramError("a frame needs X, Y, Z, A, B, C", where)
    T = np.eye(4)
    T[:3, :3] = matrix_from_abc(*np.radians([vals["A"], vals["B"], vals["C"]]))
    T[:3, 3] = np.array([vals["X"], vals["Y"], vals["Z"]]) / 1000.0
    return T


def _pose(d: Decl) -> tuple[np.ndarray, tuple[int, int]]:
    g = {k.upper(): v for k, v in d.fields}
    T = np.eye(4)
    T[:3, :3] = matrix_from_abc(*np.radians([g["A"].value, g["B"].value, g["C"].value]))
    T[:3, 3] = np.array([g["X"].value, g["Y"].value, g["Z"].value]) / 1000.0
    return T, (int(g["S"].text), int(g["T"].text))


def _axes(d: Decl) -> np.ndarray:
    g = {k.upper(): v for k, v in d.fields}
    return np.radians([g[f"A{i}"].value for i in range(1, 7)])


def _index(value: str) -> int:
    return int(re.search(r"\[(\d+)\]", value).group(1))


def image(doc: Doc) -> ProgramImage:
    """What the program does, in SI units: the main program's motions with its subprogram
    calls expanded, in execution order.

    PTP to an E6AXIS point -> Step.q; to an E6POS point -> Step.pose (the BASE frame) and
    config (S, T), config_kind 'kuka'. LIN speed = $VEL.CP (expert) or the BAS(#CP_PARAMS,v)
    of its inline form (m/s); approx_m = $APO.CDIS in force (or the LDAT/PDAT APO_DIST of an
    inline form) when the motion has C_DIS, 0 without; a PTP with C_PTP only blends by
    $APO.CPTP (% of the axis range, no distance): approx_m = inf. PTP vel_scale =
    BAS (#VEL_PTP,p) / 100 or BAS(#PTP_PARAMS,p) / 100. Gun: each TRIGGER WHEN DISTANCE=0
    (at the start) or 1 (at the end) of the next motion statement of its program. Tool,
    base and robroot: the `;  assumed TOOL_DATA[n] .. = {..}`, `BASE_DATA[m]` and
    `$ROBROOT` comment lines of the TOOL_DATA/BASE_DATA numbers the program selects."""
    mods = _modules(doc)
    srcs = {k: s for k, (s, _) in mods.items() if s is not None}
    if not srcs:
        raise ProgramError("no .src file", next(iter(doc.files), "program"))
    called = {n.name.upper() for s in srcs.values() for n in _walk(s.lines) if isinstance(n, Call)}
    roots = sorted(k for k in srcs if k not in called)
    if len(roots) > 1:  # a subprogram nobody calls (any more): the main program is the one that calls
        callers = [k for k in roots if any(isinstance(n, Call) for n in _walk(srcs[k].lines))]
        roots = callers if len(callers) == 1 else roots
    if len(roots) != 1:
        where = srcs[roots[0]].name if roots else next(iter(srcs.values())).name
        why = f"{', '.join(roots)} are called by no other program" if roots else "every program is called by another"
        raise ProgramError(f"cannot tell the main program ({why})", f"{where}:1")
    main = roots[0]

    # assumed frames (comments) of all .src files: they must agree
    assumed: dict = {}
    comments: dict = {}
    folds: dict = {}
    for s in srcs.values():
        comments[s.name] = [(n.line, n.text) for n in _walk(s.lines) if isinstance(n, Comment)]
        folds[s.name] = [(n.line, n.title) for n in _walk(s.lines) if isinstance(n, Fold)]
        for n in _walk(s.lines):
            if isinstance(n, Comment):
                m = _ASSUMED.match(n.text)
                if m:
                    key = ("TOOL", int(m.group(2))) if m.group(2) else ("BASE", int(m.group(3))) if m.group(3) \
                        else ("ROBROOT", 0)
                    where = f"{s.name}:{n.line}"
                    T = _frame(m.group(4), where)
                    if key in assumed and not np.allclose(assumed[key][0], T, atol=1e-9):
                        raise ProgramError(f"assumed {m.group(1)} differs from {assumed[key][1]}", where)
                    assumed.setdefault(key, (T, where))
    for f in doc.files.values():
        if not f.is_src:
            comments[f.name] = [(n.line, n.text) for n in _walk(f.lines) if isinstance(n, Comment)]

    st = {"vel_cp": None, "cdis": None, "vel_ptp": None, "tool": None, "base": None, "ipo": None,
          "pdat": None, "ldat": None, "fdat": None, "ori": None, "gun": None}
    steps: list[Step] = []
    guns: list[GunSwitch] = []
    blend: list[str] = []
    styles: set[str] = set()
    tools_used: dict = {}

    def frames_of(fd: Decl):
        st["tool"], st["base"] = int(fd.get("TOOL_NO").text), int(fd.get("BASE_NO").text)
        st["ipo"] = str(fd.get("IPO_FRAME")).upper()

    def run(stem: str, stack: tuple):
        src, dat = mods[stem]
        decls = _decls(dat)
        pending: list = []  # (Trigger, where)
        ilf = None  # the inline form being executed

        def exec_items(items, fold=None):
            nonlocal ilf
            for n in items:
                where = f"{src.name}:{n.line}"
                if isinstance(n, Fold):
                    m = _ILF.match(n.title)
                    prev = ilf
                    ilf = (n, m) if m else ilf
                    exec_items(n.body, n)
                    ilf = prev
                elif isinstance(n, Assign):
                    var = n.var.upper()
                    if var == "$VEL.CP":
                        st["vel_cp"] = n.value.value
                    elif var == "$APO.CDIS":
                        st["cdis"] = n.value.value / 1000.0
                    elif var == "$TOOL":
                        st["tool"] = _index(n.value)
                    elif var == "$BASE":
                        st["base"] = _index(n.value)
                    elif var == "$IPO_MODE":
                        st["ipo"] = str(n.value).upper()
                    elif var == "$ORI_TYPE":
                        st["ori"] = str(n.value).upper()
                    elif var in ACT_VARS:
                        st[ACT_VARS[var].lower()] = decls[str(n.value).upper()]
                elif isinstance(n, Bas):
                    if n.kind == "VEL_PTP":
                        st["vel_ptp"] = n.arg.value / 100.0
                    elif n.kind == "PTP_PARAMS":
                        if st["pdat"] is None or st["fdat"] is None:
                            raise ProgramError("BAS(#PTP_PARAMS,..) before PDAT_ACT= and FDAT_ACT=", where)
                        st["vel_ptp"] = n.arg.value / 100.0
                        pd = st["pdat"]
                        if str(pd.get("APO_MODE")).upper() == "#CDIS":
                            st["cdis"] = pd.get("APO_DIST").value / 1000.0
                        frames_of(st["fdat"])
                    elif n.kind == "CP_PARAMS":
                        if st["ldat"] is None or st["fdat"] is None:
                            raise ProgramError("BAS(#CP_PARAMS,..) before LDAT_ACT= and FDAT_ACT=", where)
                        st["vel_cp"] = n.arg.value
                        st["cdis"] = st["ldat"].get("APO_DIST").value / 1000.0
                        ori = st["ldat"].get("ORI_TYP")
                        if ori is not None:
                            st["ori"] = str(ori).upper()
                        frames_of(st["fdat"])
                elif isinstance(n, Trigger):
                    pending.append((n, where))
                elif isinstance(n, Call):
                    if n.name.upper() in stack:
                        raise ProgramError(f"{n.name}( ) calls itself (recursion)", where)
                    if pending:
                        raise ProgramError("TRIGGER not followed by a motion in its program", pending[0][1])
                    run(n.name.upper(), stack + (n.name.upper(),))
                elif isinstance(n, Motion):
                    motion(n, where, fold)
            return None

        def motion(n: Motion, where: str, fold):
            d = decls[n.target.upper()]
            for key, label in (("tool", "$TOOL=TOOL_DATA[n]"), ("base", "$BASE=BASE_DATA[m]")):
                if st[key] is None:
                    raise ProgramError(f"{n.kind} {n.target} before any {label}", where)
            if st["ipo"] not in (None, "#BASE"):
                raise ProgramError(f"$IPO_MODE {st['ipo']}: this reader models #BASE (tool on the flange) only",
                                   where)
            tools_used.setdefault((st["tool"], st["base"]), where)
            if len(tools_used) > 1:
                raise ProgramError(f"{n.kind} {n.target} with TOOL_DATA[{st['tool']}]/BASE_DATA[{st['base']}]; the "
                                   f"program used other ones before ({next(iter(tools_used.values()))}): one tool "
                                   "and base per program", where)
            styles.add("inline" if fold is not None and ilf is not None else "expert")
            if ilf is not None and fold is ilf[0]:
                _check_ilf(ilf, n, src.name, st["fdat"])
            q = pose = config = None
            if d.type == "E6AXIS":
                q = _axes(d)
            else:
                pose, config = _pose(d)
            if n.kind == "PTP":
                if "C_DIS" in n.approx:
                    approx = st["cdis"] if st["cdis"] is not None else math.inf
                else:
                    approx = math.inf if "C_PTP" in n.approx else 0.0
                step = Step(src.name, n.line, "ptp", q=q, pose=pose, config=config, vel_scale=st["vel_ptp"],
                            approx_m=approx, label=n.target)
            else:
                if st["vel_cp"] is None:
                    raise ProgramError(f"LIN {n.target} without a $VEL.CP (m/s) before it", where)
                if "C_DIS" in n.approx and st["cdis"] is None:
                    raise ProgramError(f"LIN {n.target} C_DIS without a $APO.CDIS (mm) before it", where)
                step = Step(src.name, n.line, "lin", q=q, pose=pose, config=config, speed_m_s=st["vel_cp"],
                            approx_m=st["cdis"] if "C_DIS" in n.approx else 0.0, label=n.target)
            k = len(steps)
            steps.append(step)
            blend.append(" ".join(n.approx))
            for trig, twhere in pending:
                out = int(trig.output.text)
                if st["gun"] is not None and st["gun"] != out:
                    raise ProgramError(f"$OUT[{out}]: the program switches the gun on $OUT[{st['gun']}] elsewhere",
                                       twhere)
                st["gun"] = out
                f, ln = twhere.rsplit(":", 1)
                guns.append(GunSwitch(f, int(ln), trig.value == "TRUE", k + int(trig.distance.text),
                                      float(trig.delay.text) / 1000.0))
            pending.clear()

        exec_items(src.lines)
        if pending:
            raise ProgramError("TRIGGER not followed by a motion in its program", pending[0][1])

    run(main, (main,))
    for g in guns:
        if g.step >= len(steps):
            raise ProgramError("TRIGGER WHEN DISTANCE=1 after the last motion of the program", f"{g.file}:{g.line}")
    main_src = srcs[main]
    main_where = f"{main_src.name}:{next(n.line for n in main_src.lines if isinstance(n, Def))}"
    tool_no, base_no = next(iter(tools_used), (TOOL_NO, BASE_NO))
    frames = {}
    for key, label in ((("TOOL", tool_no), f"TOOL_DATA[{tool_no}]"), (("BASE", base_no), f"BASE_DATA[{base_no}]"),
                       (("ROBROOT", 0), "$ROBROOT")):
        if key not in assumed:
            raise ProgramError(f"no ';  assumed {label} .. = {{X ..,Y ..,Z ..,A ..,B ..,C ..}}' comment: the program "
                               "does not say which frame it was written for", main_where)
        frames[key[0]] = assumed[key][0]
    return ProgramImage(
        fmt="krl", tool=frames["TOOL"], base=frames["BASE"], robroot=frames["ROBROOT"], config_kind="kuka",
        steps=tuple(steps), guns=tuple(guns),
        meta={"main": main_src.stem, "programs": sorted(s.stem for s in srcs.values()), "comments": comments,
              "folds": folds, "blend": tuple(blend), "gun_output": st["gun"],
              "style": "+".join(sorted(styles)) or None, "tool_no": tool_no, "base_no": base_no,
              "ori_type": st["ori"]})


def _check_ilf(ilf, n: Motion, fname: str, fdat: Decl | None):
    """The title of an inline form must say what its body does (the pendant shows the title)."""
    fold, m = ilf
    where = f"{fname}:{fold.line}"
    kind, point, cont, vel, unit, _, tool, base = m.groups()
    if tool is not None and fdat is not None and (int(tool), int(base)) != (int(fdat.get("TOOL_NO").text),
                                                                           int(fdat.get("BASE_NO").text)):
        raise ProgramError(f"inline form says Tool[{tool}] Base[{base}] but its {fdat.name} has TOOL_NO "
                           f"{fdat.get('TOOL_NO')}, BASE_NO {fdat.get('BASE_NO')}: edit both", where)
    if kind.upper() != n.kind or f"X{point}".upper() != n.target.upper():
        raise ProgramError(f"inline form {kind} {point} but its body moves {n.kind} {n.target}", where)
    if bool(cont) != bool(n.approx):
        raise ProgramError(f"inline form {'with' if cont else 'without'} CONT but its body has "
                           f"{' '.join(n.approx) or 'no approximation'}", where)
    bas = [b for b in fold.body if isinstance(b, Bas) and b.kind in ("PTP_PARAMS", "CP_PARAMS")]
    want = "PTP_PARAMS" if n.kind == "PTP" else "CP_PARAMS"
    if len(bas) != 1 or bas[0].kind != want:
        raise ProgramError(f"inline form {kind} {point} needs one BAS(#{want},..)", where)
    try:
        v = float(vel)
    except ValueError:
        raise ProgramError(f"bad number Vel={vel}", where) from None
    if abs(v - bas[0].arg.value) > 1e-9 or (unit == "%") != (n.kind == "PTP"):
        raise ProgramError(f"inline form says Vel={vel} {unit} but its body has BAS(#{want},{bas[0].arg}): edit "
                           "both", where)
