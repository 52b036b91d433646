"""Lowering a motion list to the RAPID tree (seamgen.program.rapid.tree): one module with
the tool, the work object, the targets, speeds and zones, PROC main() and one PROC per seam
pass; render() = format(lower(..)). The assumptions of the writer are the named constants
below (docs/formats/rapid.md)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from seamgen.program.fmt import ang, num, pos, sanitize_name, unique_names
from seamgen.program.motionlist import Lin, MotionList, Ptp
from seamgen.program.rapid.tree import (
    FLOW_COMMENT, PTP_SPEED, ROBROOT_COMMENT, Arg, Arr, Doc, Line, Name, Num, Str, format, value_text,
)
from seamgen.units import from_ms, to_deg, to_mm

# assumptions, each in one place (stated in the program's comments)
MAX_NAME = 32  # RAPID identifiers: at most 32 characters
TOOL = "tGun"  # PERS tooldata
WOBJ = "wBody"  # PERS wobjdata: the body frame
HOME = "jHome"  # CONST jointtarget
GUN_SIGNAL = "doGun"  # digital output opening the gun (must exist in the I/O configuration)
TOOL_MASS_KG = 1.0  # assumed: seamgen has no load data of the gun (tooldata needs mass > 0)
PTP_ZONE = "z10"  # a blended (approximated) via point
VELSET_MAX = "5000"  # VelSet Max (mm/s)
V_ORI, V_LEAX, V_REAX = "500", "5000", "1000"  # speeddata rest, as the predefined vNNN
EXTAX = "9E+09"  # no external axis
QUAT_DIGITS = 7  # RAPID num is a 32-bit float: 7 decimals of a unit quaternion
SPEED_DIGITS = 3  # mm/s
ZONE_DIGITS = 3  # mm
ZONE_ORI_DIGITS = 3  # deg
TIME_DIGITS = 4  # s (TriggIO \Time, \DODelay, TriggSpeed ScaleLag)
SCALE_DIGITS = 8  # TriggSpeed ScaleValue (signal per mm/s)
VALUE_DIGITS = 4  # SetAO value (signal, fraction of full scale)
CLAMP_DIGITS = 3
BLEND_BUDGET = 0.2  # share of the angle tolerance a zone's reorientation may use (cf. motion)
N_AX = 6
# RAPID reserved words (a module or routine must not be named so) and the names this module fixes
RESERVED = frozenset("""ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF
ENDMODULE ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF INOUT LOCAL MOD
MODULE NOSTEPIN NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN STEP SYSMODULE TEST THEN TO TRAP
TRUE TRYNEXT UNDO VAR VIEWONLY WHILE WITH XOR MAIN""".split())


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
    dosing = ml.dosing
    if dosing is not None and dosing.offset != 0:
        raise ValueError(f"RAPID TriggSpeed has no offset: dosing offset {dosing.offset} cannot be written")
    fixed = [mod, "main", TOOL, WOBJ, HOME, gun_signal, PTP_SPEED, PTP_ZONE, "fine"] + \
        ([dosing.signal] if dosing is not None else [])
    procs = unique_names([f"SEAM_{s.seam}" for s in ml.seams], "SEAM", MAX_NAME, taken=fixed)
    conf = ml.confdata
    st = ml.stats()
    tol_ang_deg = to_deg(ml.tol_ang_rad)

    # speeds and zones: one declaration per distinct value as written
    speeds: dict[str, str] = {}
    zones: dict[str, str] = {}
    for sp in ml.seams:
        for m in sp.lins:
            speeds.setdefault(num(to_mm(m.speed_m_s), SPEED_DIGITS), "")
            if m.approx_m > 0:
                zones.setdefault(num(to_mm(m.approx_m), ZONE_DIGITS), "")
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
        raws += [f"{S}_FLOW_ON", f"{S}_FLOW_OFF"]
        keys += [("flow", si, True), ("flow", si, False)]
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
          C(f" {st['lin_points']} MoveL points for {num(to_mm(st['lin_length_m']), 1)} mm of passes: "
            f"{num(st['points_per_m'], 1)} /m (dense {num(st['dense_points_per_m'], 1)} /m)"),
          C(f" gun: digital output {gun_signal} by TriggIO + TriggL; free moves {PTP_SPEED} at VelSet "
            f"{_pct(ml.vel_ptp_pct)} % like the checked run"),
          C(ROBROOT_COMMENT + " " + value_text(pose_value(ml.robroot.T))),
          *([C(FLOW_COMMENT.format(name=dosing.signal, output=dosing.output, lo=num(dosing.minimum, CLAMP_DIGITS),
                                   hi=num(dosing.maximum, CLAMP_DIGITS)))] if dosing is not None else []),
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
        body = [C(f" seam {sp.seam}: {len(sp.lins)} MoveL points for {num(to_mm(sp.length_m), 1)} mm "
                  f"({num(len(sp.lins) / sp.length_m if sp.length_m else 0, 1)} /m; a dense export has "
                  f"{sp.dense_points})"),
                C(f" interpolation within {num(to_mm(sp.max_pos_m), 3)} mm / {num(to_deg(sp.max_ang_rad), 3)} deg "
                  f"of the checked path (tolerance {num(st['tolerance_mm'], 3)} mm / "
                  f"{num(st['tolerance_deg'], 3)} deg)"),
                Line("stmt", "ConfJ", args=(Arg(None, "On"),)),
                Line("stmt", "ConfL", args=(Arg(None, "On"),))]
        flow = _flow_lines(dosing, sp.flow, names, si, trig_decl)
        mode = None
        for i, m in enumerate(sp.moves):
            pname = names[("m", si, i)]
            want = "lin" if isinstance(m, Lin) else "ptp"
            if want != mode:
                pct = "100" if want == "lin" else _pct(ml.vel_ptp_pct)
                body.append(Line("stmt", "VelSet", args=(Arg(_n(pct)), Arg(_n(VELSET_MAX)))))
                mode = want
            trigs = []
            before, flow_trigs, after = flow.get(i, ([], [], []))
            body += before
            for tname, g in sorted(at.get(i, []), key=lambda e: e[1].t):
                trigs.append(tname)
                body.append(_triggio(tname, g, gun_signal))
            trigs += flow_trigs
            if isinstance(m, Ptp):
                zone = PTP_ZONE if m.approx else "fine"
                if m.cartesian:
                    decl.append(Line("decl", pname, "CONST", "robtarget", robtarget_value(m.pose, conf(m.q))))
                    decl.append(C(f" {pname}: joint solution {value_text(jointtarget_value(m.q).items[0])} deg"))
                    body.append(Line("stmt", "TriggJ" if trigs else "MoveJ", args=_move_args(pname, PTP_SPEED, zone,
                                                                                                trigs)))
                else:
                    decl.append(Line("decl", pname, "CONST", "jointtarget", jointtarget_value(m.q)))
                    body.append(Line("stmt", "MoveAbsJ", args=_move_args(pname, PTP_SPEED, zone, wobj=False)))
                continue
            assert isinstance(m, Lin)
            decl.append(Line("decl", pname, "CONST", "robtarget", robtarget_value(m.pose, conf(m.q))))
            speed = speeds[num(to_mm(m.speed_m_s), SPEED_DIGITS)]
            zone = zones[num(to_mm(m.approx_m), ZONE_DIGITS)] if m.approx_m > 0 else "fine"
            body.append(Line("stmt", "TriggL" if trigs else "MoveL", args=_move_args(pname, speed, zone, trigs)))
            body += after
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


def _flow_lines(dosing, span, names, si: int, trig_decl: list) -> dict:
    """{move index: (lines before it, its flow triggdata, lines after it)}: TriggSpeed on at the
    start of the pass's first move (0\\Start) and off (ScaleValue 0) at the end point of its
    last; constant dosing: SetAO before and after. Appends the VAR triggdata to trig_decl."""
    if dosing is None or span is None:
        return {}
    a, b = span
    out: dict = {a: ([], [], []), b: ([], [], [])}
    sig = Arg(Name(dosing.signal))
    if dosing.mode == "constant":
        value = float(dosing.command([dosing.nominal_speed_m_s])[0])
        out[a][0].append(Line("stmt", "SetAO", args=(sig, Arg(Num(num(value, VALUE_DIGITS))))))
        out[b][2].append(Line("stmt", "SetAO", args=(sig, Arg(Num("0")))))
        return out
    on, off = names[("flow", si, True)], names[("flow", si, False)]
    lag = Arg(Num(num(dosing.lead_s, TIME_DIGITS)))
    scale = Arg(Num(num(dosing.factor / 1000.0, SCALE_DIGITS)))  # signal per mm/s
    trig_decl += [Line("decl", on, "VAR", "triggdata"), Line("decl", off, "VAR", "triggdata")]
    out[a][0].append(Line("stmt", "TriggSpeed", args=(Arg(Name(on)), Arg(Num("0")), Arg(None, "Start"), lag, sig,
                                                      scale)))
    out[a][1].append(on)
    out[b][0].append(Line("stmt", "TriggSpeed", args=(Arg(Name(off)), Arg(Num("0")), lag, sig, Arg(Num("0")))))
    out[b][1].append(off)
    return out


def _triggio(tname: str, g, signal: str) -> Line:
    val = Arg(_n("1" if g.on else "0"))
    if g.delay_ms >= 0:
        args = [Arg(Name(tname)), Arg(_n("0")), Arg(None, "Start"), Arg(Name(signal), "DOp"), val]
        if g.delay_ms > 0:
            args.append(Arg(_n(num(from_ms(g.delay_ms), TIME_DIGITS)), "DODelay"))
    else:
        args = [Arg(Name(tname)), Arg(_n(num(from_ms(-g.delay_ms), TIME_DIGITS))), Arg(None, "Time"),
                Arg(Name(signal), "DOp"), val]
    return Line("stmt", "TriggIO", args=tuple(args))


def render(ml: MotionList, name: str = "SEAMGEN", traj=None, gun_signal: str = GUN_SIGNAL,
           **_options) -> dict[str, str]:
    """{NAME.mod: text} of the motion list (traj: unused)."""
    return format(lower(ml, name, gun_signal))

