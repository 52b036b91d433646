"""What a KRL program means (seamgen.program.krl): image() interprets the tree of
seamgen.program.krl.tree like the controller, from the main program with its subprogram
calls expanded, and returns the ProgramImage (SI units, steps in execution order) that
`seamgen verify` runs. The mapping is tabled in docs/formats/krl.md ("Reading a program
back")."""

from __future__ import annotations

import math
import re

import numpy as np

from seamgen.errors import ProgramError
from seamgen.program.fmt import frame_matrix
from seamgen.program.image import FlowSwitch, GunSwitch, ProgramImage, Step
from seamgen.program.krl.dosing import flow_switch
from seamgen.program.krl.parse import ACT_VARS
from seamgen.program.krl.tree import (
    BASE_NO, TOOL_NO, AnoutOff, AnoutOn, Assign, Bas, Call, Comment, Decl, Def, Doc, Fold, Motion, Trigger,
    declarations, modules, signals, walk,
)
from seamgen.units import from_deg, from_mm, from_ms

_ASSUMED = re.compile(r"^\s*assumed\s+(TOOL_DATA\[(\d+)\]|BASE_DATA\[(\d+)\]|\$ROBROOT)[^=]*=\s*\{(.*)\}\s*$", re.I)
_FRAME_FIELD = re.compile(r"^\s*([XYZABC])\s+([+-]?(?:\d+\.?\d*|\.\d+)(?:[Ee][+-]?\d+)?)\s*$", re.I)
_ILF = re.compile(r"^\s*(PTP|LIN)\s+(\w+)(\s+CONT)?\s+Vel=\s*([+-]?[\d.]+)\s*(%|m/s)\s+(\w+)"
                  r"(?:\s+Tool\[(\d+)\](?::\S*)?\s+Base\[(\d+)\])?", re.I)


def _frame(text: str, where: str) -> np.ndarray:
    """The 4x4 pose (m) of the `X ..,Y ..,Z ..,A ..,B ..,C ..` of an `assumed` comment."""
    vals = {}
    for part in text.split(","):
        m = _FRAME_FIELD.match(part)
        if not m:
            raise ProgramError(f"bad frame field {part.strip()!r} (X, Y, Z in mm, A, B, C in deg)", where)
        vals[m.group(1).upper()] = float(m.group(2))
    if sorted(vals) != sorted("XYZABC"):
        raise ProgramError("a frame needs X, Y, Z, A, B, C", where)
    return frame_matrix(*(vals[k] for k in "XYZABC"))


def _pose(d: Decl) -> tuple[np.ndarray, tuple[int, int]]:
    """The pose (4x4, m, BASE frame) and (S, T) of an E6POS."""
    g = {k.upper(): v for k, v in d.fields}
    return frame_matrix(*(g[k].value for k in "XYZABC")), (int(g["S"].text), int(g["T"].text))


def _axes(d: Decl) -> np.ndarray:
    """The axis values (rad) of an E6AXIS."""
    g = {k.upper(): v for k, v in d.fields}
    return from_deg([g[f"A{i}"].value for i in range(1, 7)])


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
    `$ROBROOT` comment lines of the TOOL_DATA/BASE_DATA numbers the program selects.
    Dosing: each ANOUT ON / ANOUT OFF / static $ANOUT[n]= a FlowSwitch at the next motion
    (krl.dosing.flow_switch)."""
    mods = modules(doc)
    srcs = {k: s for k, (s, _) in mods.items() if s is not None}
    if not srcs:
        raise ProgramError("no .src file", next(iter(doc.files), "program"))
    called = {n.name.upper() for s in srcs.values() for n in walk(s.lines) if isinstance(n, Call)}
    roots = sorted(k for k in srcs if k not in called)
    if len(roots) > 1:  # a subprogram nobody calls (any more): the main program is the one that calls
        callers = [k for k in roots if any(isinstance(n, Call) for n in walk(srcs[k].lines))]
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
        comments[s.name] = [(n.line, n.text) for n in walk(s.lines) if isinstance(n, Comment)]
        folds[s.name] = [(n.line, n.title) for n in walk(s.lines) if isinstance(n, Fold)]
        for n in walk(s.lines):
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
            comments[f.name] = [(n.line, n.text) for n in walk(f.lines) if isinstance(n, Comment)]

    st = {"vel_cp": None, "cdis": None, "vel_ptp": None, "tool": None, "base": None, "ipo": None,
          "pdat": None, "ldat": None, "fdat": None, "ori": None, "gun": None}
    steps: list[Step] = []
    guns: list[GunSwitch] = []
    flows: list[FlowSwitch] = []
    blend: list[str] = []
    styles: set[str] = set()
    tools_used: dict = {}

    def frames_of(fd: Decl):
        st["tool"], st["base"] = int(fd.get("TOOL_NO").text), int(fd.get("BASE_NO").text)
        st["ipo"] = str(fd.get("IPO_FRAME")).upper()

    def run(stem: str, stack: tuple):
        src, dat = mods[stem]
        decls = declarations(dat)
        sigs = signals(dat)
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
                elif isinstance(n, (AnoutOn, AnoutOff)) or (isinstance(n, Assign) and n.var.startswith("$ANOUT[")):
                    flows.append(flow_switch(n, src.name, len(steps), sigs))
                elif isinstance(n, Assign):
                    var = n.var.upper()
                    if var == "$VEL.CP":
                        st["vel_cp"] = n.value.value
                    elif var == "$APO.CDIS":
                        st["cdis"] = from_mm(n.value.value)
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
                            st["cdis"] = from_mm(pd.get("APO_DIST").value)
                        frames_of(st["fdat"])
                    elif n.kind == "CP_PARAMS":
                        if st["ldat"] is None or st["fdat"] is None:
                            raise ProgramError("BAS(#CP_PARAMS,..) before LDAT_ACT= and FDAT_ACT=", where)
                        st["vel_cp"] = n.arg.value
                        st["cdis"] = from_mm(st["ldat"].get("APO_DIST").value)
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
                                      from_ms(float(trig.delay.text))))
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
        steps=tuple(steps), guns=tuple(guns), flows=tuple(flows),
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
