"""What a RAPID module means (seamgen.program.rapid): RapidReader checks a parsed Doc and
executes PROC main() like the controller; image() returns its ProgramImage (SI units,
steps in execution order) that `seamgen verify` runs. Gun timing: see the package
docstring."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from seamgen.errors import ProgramError
from seamgen.program.image import FlowSwitch, GunSwitch, ProgramImage, Step
from seamgen.program.rapid.tree import PTP_SPEED, ROBROOT_COMMENT, Arr, Doc, Line, Name, Num, Str, value_text
from seamgen.units import from_deg, from_mm

PREDEFINED_ZONES_MM = {"z0": 0.3, "z1": 1, "z5": 5, "z10": 10, "z15": 15, "z20": 20, "z30": 30, "z40": 40,
                       "z50": 50, "z60": 60, "z80": 80, "z100": 100, "z150": 150, "z200": 200}  # the controller's zNN
DATA_TYPES = ("robtarget", "jointtarget", "tooldata", "wobjdata", "speeddata", "zonedata", "triggdata")
MOTIONS = ("movel", "movej", "moveabsj", "triggl", "triggj")
FLOW_RE = re.compile(r"^ flow signal ([A-Za-z]\w*): analog output (\d+), logical ([-+]?[\d.]+) \.\. ([-+]?[\d.]+)\b")


def _num(v, where: str, what: str) -> float:
    if not isinstance(v, Num):
        raise ProgramError(f"{what}: expected a number, not {value_text(v)}", where)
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
    T[:3, 3] = from_mm(np.array(xyz))
    return T


@dataclass
class Declaration:
    """A declared data item: its type, where it is declared, what it means."""

    dtype: str
    where: str
    value: object  # the meaning: 4x4, (T, conf), q, v_tcp, approx, ...


class RapidReader:
    """Reads a Doc as the controller would: checks every declaration and statement, then
    executes PROC main() (procedure calls expanded) into steps, gun switches, tool and work
    object. ProgramError("..", "FILE:LINE") for anything it cannot read."""

    def __init__(self, doc: Doc):
        self.doc = doc
        self.data: dict[str, Declaration] = {}
        self.procs: dict[str, tuple[str, list]] = {}  # upper name -> (name, [(file, line, Line)])
        self.comments: list[tuple[str, str]] = []
        self.robroot = None
        self.module = None
        self.flow_signals: dict[str, tuple] = {}  # upper name -> (name, output, minimum, maximum)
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
                    elif ln.kind == "comment" and FLOW_RE.match(ln.comment):
                        self._flow_signal(FLOW_RE.match(ln.comment), where)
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

        # imported here: parse.py imports this module (parse() runs the reader's checks)
        from seamgen.program.rapid.parse import PARSER, flatten

        try:
            tree = PARSER.lark.parse(f"MODULE M\nCONST pose p:={text.strip()};\nENDMODULE\n")
            v = flatten(tree)[1].value
        except (UnexpectedInput, IndexError, AttributeError):
            raise ProgramError("the robot base comment needs [[x,y,z],[q1,q2,q3,q4]]", where) from None
        self.robroot = _pose(v, where, "robot base")

    def _flow_signal(self, m, where: str):
        name, out, lo, hi = m.group(1), int(m.group(2)), float(m.group(3)), float(m.group(4))
        if not (out >= 1 and lo < hi):
            raise ProgramError(f"flow signal {name}: needs an output >= 1 and logical minimum < maximum", where)
        self.flow_signals[name.upper()] = (name, out, lo, hi)

    def _signal(self, v, where: str, what: str) -> tuple:
        """(name, output, minimum, maximum) of the analog output named v."""
        if not isinstance(v, Name):
            raise ProgramError(f"{what}: expected the name of an analog output", where)
        sig = self.flow_signals.get(v.text.upper())
        if sig is None:
            raise ProgramError(f"{what}: no '! flow signal {v.text}: analog output n, logical lo .. hi' comment "
                               "(its output and clamp are unknown)", where)
        return sig

    def _declare(self, ln: Line, where: str):
        t = ln.dtype.lower()
        if t not in DATA_TYPES:
            raise ProgramError(f"data type {ln.dtype} is not one seamgen writes ({', '.join(DATA_TYPES)})", where)
        if ln.name.upper() in self.data:
            raise ProgramError(f"{ln.name} is declared twice (first at {self.data[ln.name.upper()].where})", where)
        if t == "triggdata":
            if ln.storage != "VAR" or ln.value is not None:
                raise ProgramError("triggdata must be declared `VAR triggdata NAME;`", where)
            self.data[ln.name.upper()] = Declaration(t, where, None)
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
            val = from_deg(_nums(rax, 6, where, f"{what} robax"))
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
            val = from_mm(vals[0])
        else:  # zonedata
            items = _shape(v, 7, where, what)
            finep = _bool(items[0], where, f"{what} finep")
            zs = [_num(x, where, what) for x in items[1:]]
            if min(zs) < 0:
                raise ProgramError(f"{what}: zone sizes must be >= 0", where)
            val = 0.0 if finep else from_mm(zs[0])
        self.data[ln.name.upper()] = Declaration(t, where, val)

    def _ref(self, v, dtype: str, where: str, what: str) -> Declaration:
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
            return "tcp", from_mm(int(v.text[1:]))
        return "tcp", self._ref(v, "speeddata", where, "speed").value

    def _zone(self, v, where: str) -> float:
        if isinstance(v, Name) and v.text.upper() not in self.data:
            if v.text.lower() == "fine":
                return 0.0
            if v.text.lower() in PREDEFINED_ZONES_MM:
                return from_mm(PREDEFINED_ZONES_MM[v.text.lower()])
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
        elif name == "triggspeed":
            if len(pos_args) != 5 or set(opts) - {"start"} or ("start" in opts and opts["start"].value is not None):
                raise ProgramError("seamgen reads TriggSpeed triggdata, distance [\\Start], ScaleLag (s), analog "
                                   "output, ScaleValue (per mm/s) and no other option", where)
            self._ref(pos_args[0], "triggdata", where, "TriggSpeed")
            if _num(pos_args[1], where, "TriggSpeed distance") != 0:
                raise ProgramError("seamgen reads TriggSpeed at distance 0 (\\Start: the start point, else the end "
                                   "point)", where)
            if _num(pos_args[2], where, "TriggSpeed ScaleLag") < 0:
                raise ProgramError("TriggSpeed ScaleLag must be >= 0 (s)", where)
            self._signal(pos_args[3], where, "TriggSpeed")
            if _num(pos_args[4], where, "TriggSpeed ScaleValue") < 0:
                raise ProgramError("TriggSpeed ScaleValue must be >= 0 (signal per mm/s)", where)
        elif name == "setao":
            if len(pos_args) != 2 or opts:
                raise ProgramError("SetAO takes an analog output and a value", where)
            self._signal(pos_args[0], where, "SetAO")
            _num(pos_args[1], where, "SetAO value")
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
                               "TriggJ, TriggIO, TriggSpeed, SetAO, VelSet, ConfJ, ConfL) nor a PROC of the module", where)

    def _run(self):
        """Execute main(): steps, gun switches, tool and work object."""
        self.steps: list[Step] = []
        self.guns: list[GunSwitch] = []
        self.flows: list[FlowSwitch] = []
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
            elif name in ("triggio", "triggspeed"):
                state["trig"][pos_args[0].text.upper()] = (f, n, ln)
            elif name == "setao":
                sig, out, _, _ = self._signal(pos_args[0], where, "SetAO")
                v = pos_args[1].value
                self.flows.append(FlowSwitch(f, n, v != 0, len(self.steps), sig, out,
                                             *(("constant", 0.0, v, 0.0, 0.0, 1.0) if v != 0 else ())))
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
                if src[2].name.lower() == "triggspeed":
                    self.flows.append(self._flow(src, k))
                else:
                    self.guns.append(self._gun(src, k, step, where))

    def _flow(self, src, k: int) -> FlowSwitch:
        """TriggSpeed at distance 0: from the start point (\\Start, step k) or the end point (the
        start of step k + 1); ScaleValue per mm/s -> factor per m/s; ScaleValue 0 switches off."""
        f, n, ln = src
        pos_args = [a.value for a in ln.args if a.opt is None]
        start = any(a.opt is not None and a.opt.lower() == "start" for a in ln.args)
        sig, out, lo, hi = self._signal(pos_args[3], f"{f}:{n}", "TriggSpeed")
        step, scale = k if start else k + 1, pos_args[4].value
        if scale == 0:
            return FlowSwitch(f, n, False, step, sig, out)
        return FlowSwitch(f, n, True, step, sig, out, "speed_proportional", scale * 1000.0, 0.0, pos_args[2].value,
                          lo, hi)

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
            delay += from_mm(d) / step.speed_m_s
        return GunSwitch(f, n, on, k, delay)


def image(doc: Doc) -> ProgramImage:
    """What the program does, in SI units: steps in execution order from PROC main()
    (procedure calls expanded), poses in the work object (body) frame, confdata as written."""
    p = RapidReader(doc)
    if p.tool is None:
        raise ProgramError("the program has no motion", "PROGRAM")
    base = p.wobj if p.wobj is not None else np.eye(4)
    return ProgramImage(
        fmt="rapid", tool=p.tool, base=base, robroot=p.robroot, config_kind="abb", steps=tuple(p.steps),
        guns=tuple(p.guns), flows=tuple(p.flows),
        meta={"module": p.module, "comments": p.comments, "tool": p.tool_name, "wobj": p.wobj_name,
              "files": [f for f, _ in doc.files]},
    )
