"""Lowering a motion list to the KRL tree (seamgen.program.krl.tree): a main program and one
subprogram per seam, each a NAME.src + NAME.dat pair, in expert KRL or, with
inline_forms=True, in the teach pendant's inline forms. KrlBuilder builds one pair;
lower() plans the motions (_plan: approximation flags, $VEL.CP and C_DIS where they change)
and assembles the programs; render() = format(lower(..)). The syntax written is the one
docs/formats/krl.md describes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seamgen.program.fmt import MAX_NAME, ang, frame_values, num, pos, sanitize_name, unique_names
from seamgen.program.krl.dosing import flow_nodes
from seamgen.program.krl.tree import (
    BASE_NO, TOOL_NO, Assign, Bas, Call, Comment, Decl, Def, DefDat, Doc, End, EndDat, Fold, Header, KrlFile, Motion,
    Num, Trigger, format,
)
from seamgen.program.motionlist import REDUCTION_BUDGET, Lin, MotionList, Ptp
from seamgen.units import to_deg, to_mm

GUN_OUTPUT = 17  # $OUT[n] that opens the sealing gun
HEADER = "&ACCESS RVP\n&REL 1\n"
ILF_VERSION = "8.3.31"  # the %R tag of the inline forms (KSS release that wrote them)
PTP_APO_PCT = "100.000"  # PDAT APO_DIST (%, APO_MODE #CPTP) of a PTP that does not blend into a LIN
LDAT_EXACT_APO = "100.000"  # LDAT APO_DIST (mm) of a LIN that is an exact stop (unused then)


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
class PlannedMove:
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


def _plan(ml: MotionList, moves, names, guns_at=None) -> list[PlannedMove]:
    """The shared plan of a motion sequence: C_PTP where a PTP blends (plus C_DIS when it
    blends into a LIN), C_DIS on blended LINs, $VEL.CP only on a change > 0.5 mm/s, the
    C_DIS distance wherever it changes (by its printed value). A PTP that blends into a LIN
    and finds no C_DIS distance in force uses the seam's first LIN blend, else the position
    tolerance."""
    out, speed, written, cdis = [], None, None, None
    guns_at = guns_at or {}
    lin_cdis = [num(to_mm(m.approx_m), 3) for m in moves if isinstance(m, Lin) and m.approx_m > 0]
    for i, (m, pname) in enumerate(zip(moves, names)):
        mv = PlannedMove(m, pname, guns=guns_at.get(i, []))
        nxt = moves[i + 1] if i + 1 < len(moves) else None
        if isinstance(m, Ptp):
            mv.comment = f" {m.comment or m.name}, t {num(m.t, 3)} s"
            if m.approx:
                mv.approx = ("C_PTP", "C_DIS") if isinstance(nxt, Lin) else ("C_PTP",)
            if "C_DIS" in mv.approx:
                want = cdis or (lin_cdis[0] if lin_cdis else num(to_mm(ml.tol_pos_m), 3))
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
                want = num(to_mm(m.approx_m), 3)
                mv.cdis_changed, cdis = want != cdis, want
            mv.cdis = cdis
        out.append(mv)
    return out


class KrlBuilder:
    """Builds the tree of one .src/.dat pair in either style: move() appends a planned
    motion to the body (and its points and data sets to the .dat), files() returns the pair."""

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
    def triggers(self, mv: PlannedMove):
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

    def move(self, mv: PlannedMove, first_cdis_at_top: bool = False):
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
        pg = KrlBuilder(ml, sub, inline_forms, gun_output)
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
                cut = num(to_mm((1 - REDUCTION_BUDGET) * ml.tol_pos_m), 3)
                pg.body.append(Assign(var="$APO.CDIS", value=Num(plan[first].cdis), comment=f" mm, corner cut <= {cut} mm"))
        flow = flow_nodes(ml.dosing) if ml.dosing is not None and sp.flow is not None else None
        if flow is not None:
            pg.decl.append(flow[0])
        for k, mv in enumerate(plan):
            if flow is not None and k == sp.flow[0]:
                pg.body += flow[1]
            pg.move(mv, first_cdis_at_top=k == first)
            if flow is not None and k == sp.flow[1]:
                pg.body += flow[2]
        lins = sp.lins
        comments = [f" seam {sp.seam}: {len(lins)} LIN points for {num(to_mm(sp.length_m), 1)} mm "
                    f"({num(len(lins) / sp.length_m if sp.length_m else 0, 1)} /m; a dense export has {sp.dense_points})",
                    f" interpolation within {num(to_mm(sp.max_pos_m), 3)} mm / {num(to_deg(sp.max_ang_rad), 3)} deg "
                    f"of the checked path (tolerance {num(st['tolerance_mm'], 3)} mm / {num(st['tolerance_deg'], 3)} deg)"]
        src, dat = pg.files(comments)
        doc.files[src.name], doc.files[dat.name] = src, dat
    # main program: home, the seam subprograms, the via points back, home
    pg = KrlBuilder(ml, main, inline_forms, gun_output)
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
                f" {st['lin_points']} LIN points for {num(to_mm(st['lin_length_m']), 1)} mm of passes: "
                f"{num(st['points_per_m'], 1)} /m (dense {num(st['dense_points_per_m'], 1)} /m)",
                f" gun: $OUT[{gun_output}]; PTP at {vel} % like the checked run"]
    src, dat = pg.files(comments)
    doc.files[src.name], doc.files[dat.name] = src, dat
    return doc


def render(ml: MotionList, name: str = "SEAMGEN", traj=None, inline_forms: bool = False,
           gun_output: int = GUN_OUTPUT) -> dict[str, str]:
    """{file name: text} for the main program and the seam subprograms (traj: unused)."""
    return format(lower(ml, name, inline_forms=inline_forms, gun_output=gun_output))

