"""The dosing signal in URScript (seamgen.program.urscript): URScript couples no output to the
path speed, so the program defines a thread that writes the standard analog output from the
TCP speed every control cycle, starts it before each seam pass and kills it after:

    thread SEAL_FLOW():                                 (once, after set_tcp)
      prev = 0.0000                                     (the signal at standstill: first cycle)
      while True:
        vel = get_target_tcp_speed()
        sig = 4.0000 * norm([vel[0], vel[1], vel[2]]) + 0.0000
        ahead = sig + 0.0300 * (sig - prev) / get_steptime()
        prev = sig
        if ahead < 0.000:
          ahead = 0.000
        end
        if ahead > 1.000:
          ahead = 1.000
        end
        set_standard_analog_out(0, ahead)
        sync()
      end
    end
    ...
    SEAL_FLOW_h = run SEAL_FLOW()                       (before the pass's first movel)
    ...
    kill SEAL_FLOW_h                                    (after its last movel)
    set_standard_analog_out(0, 0.0000)                  (kill leaves the output where it was)

The law: the thread cannot write early (there is no DELAY / ScaleLag on UR), so it writes the
signal the speed will ask for one lag ahead, extrapolated from this cycle's and the previous
cycle's reading: u = clamp(s + T * (s - s_prev) / cycle, minimum, maximum), s = F * |v| + c,
T = the cell's dosing lag (Dosing.lead_s). For the dosing unit's first-order lag tau,
u = s + tau * ds/dt is its exact inverse (the delivered flow is s itself), so T = tau
compensates the lag wherever the clamp does not cut. It reads the *target* TCP speed (the
trajectory generator's, what verify simulates), not the measured one: the difference over one
cycle is multiplied by T / cycle (15 at 2 ms), which would amplify measurement noise.
verify (seamgen.verify.bead) models the same law: FlowSwitch.extrapolate_s = T, cycle_s =
STEP_S, prev_signal = the first cycle's `prev`.

Constant dosing writes `set_standard_analog_out(n, value)  # SEAL_FLOW` before the pass and
the value 0 after it. Signal values: 0 .. 1 of the output's range; output n of the cell =
standard analog out n - 1 (0 or 1). This module builds and checks the lines as (kind, args,
comment) tuples / objects with .kind and .args; urscript.py owns the Line type, the grammar
and the layout."""

from __future__ import annotations

import math
import re

from seamgen.errors import ProgramError
from seamgen.program.fmt import num
from seamgen.program.image import FlowSwitch

N_ANALOG = 2  # standard analog outputs 0, 1
FACTOR_DIGITS = 4
VALUE_DIGITS = 4
CLAMP_DIGITS = 3
AHEAD_DIGITS = 4  # s (0.1 ms)
AHEAD_MAX_S = 1.0  # a look-ahead beyond this is refused (the thread would multiply each cycle's change by >= 125)
STEP_S = 0.008  # s: the controller cycle verify assumes for the thread (CB3 125 Hz; e-Series 500 Hz is finer)
VEL, SIG, PREV, AHEAD = "vel", "sig", "prev", "ahead"
# the kinds of the thread's lines, in order (the template the reader accepts)
TEMPLATE = ("thread", "let", "while", "speed", "law", "predict", "let_var", "if_lt", "let", "end", "if_gt", "let",
            "end", "aout_var", "sync", "end", "end")
GRAMMAR = r"""
thread_block: thread_line let_line while_line speed_line law_line predict_line letvar_line iflt_line let_line end_line iflt_line let_line end_line aout_var_line sync_line end_line end_line
thread_line: "thread" NAME "(" ")" ":" COMMENT? _NL
while_line: "while" "True" ":" COMMENT? _NL
speed_line: NAME "=" "get_target_tcp_speed" "(" ")" COMMENT? _NL
law_line: NAME "=" NUMBER "*" "norm" "(" "[" NAME "[" INT "]" "," NAME "[" INT "]" "," NAME "[" INT "]" "]" ")" "+" NUMBER COMMENT? _NL
predict_line: NAME "=" NAME "+" NUMBER "*" "(" NAME "-" NAME ")" "/" "get_steptime" "(" ")" COMMENT? _NL
letvar_line: NAME "=" NAME COMMENT? _NL
iflt_line: "if" NAME CMP NUMBER ":" COMMENT? _NL
let_line: NAME "=" NUMBER COMMENT? _NL
aout_var_line: "set_standard_analog_out" "(" INT "," NAME ")" COMMENT? _NL
sync_line: "sync" "(" ")" COMMENT? _NL
run: NAME "=" "run" NAME "(" ")"
kill: "kill" NAME
aout: "set_standard_analog_out" "(" INT "," NUMBER ")"
CMP: "<" | ">"
"""
RULES = {"thread_line": "thread", "while_line": "while", "speed_line": "speed", "law_line": "law",
         "predict_line": "predict", "letvar_line": "let_var", "let_line": "let", "aout_var_line": "aout_var",
         "sync_line": "sync"}
OPENS = ("def", "thread", "while", "if_lt", "if_gt")


def stmt(kind: str, a: tuple) -> str | None:
    """The text of a dosing line (None: not one of them)."""
    return {
        "thread": lambda: f"thread {a[0]}():", "while": lambda: "while True:",
        "speed": lambda: f"{a[0]} = get_target_tcp_speed()",
        "law": lambda: f"{a[0]} = {a[1]} * norm([{a[2]}[{a[3]}], {a[4]}[{a[5]}], {a[6]}[{a[7]}]]) + {a[8]}",
        "predict": lambda: f"{a[0]} = {a[1]} + {a[2]} * ({a[3]} - {a[4]}) / get_steptime()",
        "let_var": lambda: f"{a[0]} = {a[1]}",
        "if_lt": lambda: f"if {a[0]} < {a[1]}:", "if_gt": lambda: f"if {a[0]} > {a[1]}:",
        "let": lambda: f"{a[0]} = {a[1]}", "aout_var": lambda: f"set_standard_analog_out({a[0]}, {a[1]})",
        "sync": lambda: "sync()", "run": lambda: f"{a[0]} = run {a[1]}()", "kill": lambda: f"kill {a[0]}",
        "aout": lambda: f"set_standard_analog_out({a[0]}, {a[1]})",
    }.get(kind, lambda: None)()


def line_kind(rule: str, toks: list[str]) -> str:
    if rule == "iflt_line":
        return "if_lt" if "<" in toks else "if_gt"
    return RULES[rule]


# -- lowering ------------------------------------------------------------------------------
def _port(dosing) -> str:
    n = dosing.output - 1
    if not 0 <= n < N_ANALOG:
        raise ValueError(f"flow signal output {dosing.output}: a UR controller has standard analog outputs 1 and 2 "
                         f"(set_standard_analog_out 0, 1)")
    return str(n)


def thread_lines(dosing) -> list[tuple]:
    """The thread definition (speed-proportional dosing) as (kind, args, comment) tuples; []
    for constant dosing. The look-ahead is dosing.lead_s (the cell's dosing lag)."""
    if dosing.mode == "constant":
        return []
    n, lo, hi = _port(dosing), num(dosing.minimum, CLAMP_DIGITS), num(dosing.maximum, CLAMP_DIGITS)
    if dosing.offset < 0:
        raise ValueError("a negative dosing offset is not written in URScript")
    if not 0 <= dosing.lead_s <= AHEAD_MAX_S:
        raise ValueError(f"dosing lead {dosing.lead_s:g} s: the URScript thread looks 0 .. {AHEAD_MAX_S:g} s ahead")
    ahead, c = num(dosing.lead_s, AHEAD_DIGITS), num(dosing.offset, VALUE_DIGITS)
    head = f"# dosing: the flow signal follows the TCP speed (m/s) {ahead} s ahead, clamped to {lo} .. {hi}"
    return [("thread", (dosing.signal,), head),
            ("let", (PREV, c), "# the signal at standstill (the first cycle's previous reading)"),
            ("while", (), None), ("speed", (VEL,), None),
            ("law", (SIG, num(dosing.factor, FACTOR_DIGITS), VEL, "0", VEL, "1", VEL, "2", c), None),
            ("predict", (AHEAD, SIG, ahead, SIG, PREV), f"# the signal {ahead} s ahead: compensates the dosing lag"),
            ("let_var", (PREV, SIG), None),
            ("if_lt", (AHEAD, lo), None), ("let", (AHEAD, lo), None), ("end", (), None),
            ("if_gt", (AHEAD, hi), None), ("let", (AHEAD, hi), None), ("end", (), None),
            ("aout_var", (n, AHEAD), None), ("sync", (), None), ("end", (), None), ("end", (), None)]


def pass_lines(dosing) -> tuple[list[tuple], list[tuple]]:
    """(before the pass's first movel, after its last)."""
    n, zero = _port(dosing), num(0.0, VALUE_DIGITS)
    if dosing.mode == "constant":
        value = num(float(dosing.command([dosing.nominal_speed_m_s])[0]), VALUE_DIGITS)
        return [("aout", (n, value), f"# {dosing.signal}: constant dosing over the pass")], \
            [("aout", (n, zero), f"# {dosing.signal} off")]
    h = f"{dosing.signal}_h"
    return [("run", (h, dosing.signal), f"# {dosing.signal} on over the pass")], \
        [("kill", (h,), f"# {dosing.signal} off"), ("aout", (n, zero), None)]


# -- checking and reading ------------------------------------------------------------------
def check_thread(lines, i: int, where) -> dict:
    """The thread starting at lines[i] as seamgen writes it: {name, output, factor, offset,
    ahead (s), prev (the first cycle's previous signal), minimum, maximum, end (index of its
    last line)}; ProgramError naming the line otherwise."""
    kinds = tuple(ln.kind for ln in lines[i:i + len(TEMPLATE)])
    if kinds != TEMPLATE:
        raise ProgramError("the flow thread is not the one seamgen writes (speed, law, look-ahead, clamp, "
                           "set_standard_analog_out, sync)", where(i))
    t, init, sp, law, pred, keep, lt, let1, gt, let2, out = (lines[i + k] for k in (0, 1, 3, 4, 5, 6, 7, 8, 10, 11, 13))
    vel, sig, prev, ahead = sp.args[0], law.args[0], init.args[0], pred.args[0]
    if len({vel, sig, prev, ahead}) < 4:
        raise ProgramError(f"the flow thread needs four different variables (speed {vel}, signal {sig}, previous "
                           f"{prev}, look-ahead {ahead})", where(i + 5))
    if (law.args[2], law.args[4], law.args[6]) != (vel,) * 3 or (law.args[3], law.args[5], law.args[7]) != \
            ("0", "1", "2"):
        raise ProgramError(f"the flow law must take the norm of [{vel}[0], {vel}[1], {vel}[2]] (the TCP speed)",
                           where(i + 4))
    if (pred.args[1], pred.args[3], pred.args[4]) != (sig, sig, prev):
        raise ProgramError(f"the look-ahead must extrapolate the signal: {ahead} = {sig} + T * ({sig} - {prev}) / "
                           "get_steptime()", where(i + 5))
    t_ahead, first = float(pred.args[2]), float(init.args[1])
    if not math.isfinite(first):
        raise ProgramError(f"{prev} = {init.args[1]}: a number out of range", where(i + 1))
    if not 0 <= t_ahead <= AHEAD_MAX_S:
        raise ProgramError(f"look-ahead {pred.args[2]} s: must be 0 .. {AHEAD_MAX_S:g} s (the dosing lag)",
                           where(i + 5))
    if keep.args != (prev, sig):
        raise ProgramError(f"{prev} = {sig} must follow the look-ahead (this cycle's signal is the next one's "
                           "previous)", where(i + 6))
    for k, ln in ((7, lt), (8, let1), (10, gt), (11, let2), (13, out)):
        name = ln.args[1] if ln.kind == "aout_var" else ln.args[0]
        if name != ahead:
            raise ProgramError(f"{name}: the flow thread clamps and writes {ahead}", where(i + k))
    if lt.args[1] != let1.args[1] or gt.args[1] != let2.args[1] or lt.kind != "if_lt" or gt.kind != "if_gt":
        raise ProgramError("the clamp must set the bound it tests", where(i + 8))
    lo, hi, n = float(lt.args[1]), float(gt.args[1]), int(out.args[0])
    if not 0 <= lo < hi <= 1:
        raise ProgramError(f"the clamp {lt.args[1]} .. {gt.args[1]} must lie within 0 .. 1 (low < high)", where(i + 7))
    if not 0 <= n < N_ANALOG:
        raise ProgramError(f"standard analog output {n} does not exist (0..{N_ANALOG - 1})", where(i + 13))
    return {"name": t.args[0], "output": n + 1, "factor": float(law.args[1]), "offset": float(law.args[8]),
            "ahead": t_ahead, "prev": first, "minimum": lo, "maximum": hi, "end": i + len(TEMPLATE) - 1}


def check_aout(ln, where: str) -> None:
    n, v = int(ln.args[0]), float(ln.args[1])
    if not 0 <= n < N_ANALOG:
        raise ProgramError(f"standard analog output {n} does not exist (0..{N_ANALOG - 1})", where)
    if not 0 <= v <= 1:
        raise ProgramError(f"set_standard_analog_out({n}, {ln.args[1]}): the value must be 0 .. 1", where)


def flow_switch(ln, file: str, line: int, step: int, threads: dict, handles: dict) -> FlowSwitch | None:
    """The FlowSwitch of a run / kill / constant set_standard_analog_out line; threads: {name:
    check_thread()}, handles: {handle: thread name} (updated by run). A run writes lead 0 (the
    thread cannot write early) and extrapolate_s = its look-ahead over cycles of STEP_S."""
    if ln.kind == "run":
        handle, name = ln.args
        if name not in threads:
            raise ProgramError(f"run {name}(): no thread {name} is defined before", f"{file}:{line}")
        handles[handle] = name
        t = threads[name]
        return FlowSwitch(file, line, True, step, name, t["output"], "speed_proportional", t["factor"], t["offset"],
                          0.0, t["minimum"], t["maximum"], extrapolate_s=t["ahead"], cycle_s=STEP_S,
                          prev_signal=t["prev"])
    if ln.kind == "kill":
        name = handles.pop(ln.args[0], None)
        if name is None:
            raise ProgramError(f"kill {ln.args[0]}: no thread was started as {ln.args[0]}", f"{file}:{line}")
        return FlowSwitch(file, line, False, step, name, threads[name]["output"])
    if ln.kind == "aout":
        n, v = int(ln.args[0]), float(ln.args[1])
        m = re.match(r"#\s*([A-Za-z]\w*)", ln.comment or "")
        name = m.group(1) if m else f"analog_out[{n}]"
        if v == 0:
            return FlowSwitch(file, line, False, step, name, n + 1)
        return FlowSwitch(file, line, True, step, name, n + 1, "constant", 0.0, v, 0.0, 0.0, 1.0)
    return None
