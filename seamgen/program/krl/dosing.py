"""The dosing signal in KRL (seamgen.program.krl): what lower() writes around each seam pass,
how parse() reads the statements and what image() makes of them (FlowSwitch).

    SIGNAL SEAL_FLOW $ANOUT[1]                        (in the seam subprogram's .dat)
    ANOUT ON SEAL_FLOW = 4.0000 * $VEL_ACT DELAY=-0.030 MINIMUM=0.000 MAXIMUM=1.000
    ...  LIN approach .. LIN retreat
    ANOUT OFF SEAL_FLOW

Constant dosing writes the static output instead: `$ANOUT[1]=0.4000` before the pass and
`$ANOUT[1]=0.0000` after it. Signal values are fractions of full scale (KRL: -1 .. 1 =
-10 .. 10 V); $VEL_ACT is the path velocity in m/s, so the factor is signal per m/s;
DELAY (s) < 0 writes the value earlier: lead_s = -DELAY. docs/formats/krl.md."""

from __future__ import annotations

import math
import re

from seamgen.program.fmt import num
from seamgen.program.image import FlowSwitch
from seamgen.program.krl.tree import AnoutOff, AnoutOn, Assign, Num, Signal

FACTOR_DIGITS = 4  # signal per m/s
VALUE_DIGITS = 4  # signal (fraction of full scale)
DELAY_DIGITS = 3  # s
CLAMP_DIGITS = 3
RANGE = (-1.0, 1.0)  # the KRL analog output range (+-10 V)
ELEMENT = "$VEL_ACT"


# -- lowering ------------------------------------------------------------------------------
def flow_nodes(dosing) -> tuple[Signal, list, list]:
    """(the SIGNAL declaration, the lines before a pass, the lines after it) of a Dosing."""
    sig = Signal(name=dosing.signal, output=Num(str(dosing.output)))
    if dosing.mode == "constant":
        value = float(dosing.command([dosing.nominal_speed_m_s])[0])
        port = f"$ANOUT[{dosing.output}]"
        return sig, [Assign(var=port, value=Num(num(value, VALUE_DIGITS)),
                            comment=f" {dosing.signal}: constant dosing over the pass")], \
            [Assign(var=port, value=Num(num(0.0, VALUE_DIGITS)), comment=f" {dosing.signal} off")]
    off = dosing.offset
    on = AnoutOn(signal=dosing.signal, factor=Num(num(dosing.factor, FACTOR_DIGITS)),
                 sign=None if off == 0 else ("-" if off < 0 else "+"),
                 offset=None if off == 0 else Num(num(abs(off), VALUE_DIGITS)),
                 delay=Num(num(-dosing.lead_s, DELAY_DIGITS)), minimum=Num(num(dosing.minimum, CLAMP_DIGITS)),
                 maximum=Num(num(dosing.maximum, CLAMP_DIGITS)))
    return sig, [on], [AnoutOff(signal=dosing.signal)]


# -- parsing ---------------------------------------------------------------------------------
def anout_index(text: str, err, line: int) -> int:
    """n of `$ANOUT[n]` (1..32)."""
    n = int(re.search(r"\d+", text).group(0))
    if not 1 <= n <= 32:
        raise err(f"analog output $ANOUT[{n}] does not exist (1..32)", line)
    return n


def check_static(key: str, v, err, line: int) -> None:
    """A static `$ANOUT[n]=value`: a number within the output's range."""
    if not isinstance(v, Num):
        raise err(f"{key}= needs a number (signal, -1 .. 1), not {v}", line)
    if not (math.isfinite(v.value) and RANGE[0] <= v.value <= RANGE[1]):
        raise err(f"{key}={v.text}: an analog output takes -1.0 .. 1.0", line)


def convert_anout(conv, tree, line: int):
    """The AnoutOn / AnoutOff of an `anout_on` / `anout_off` parse tree (conv: the
    converter, for names and errors)."""
    k = [c for c in tree.children if c is not None]
    if tree.data == "anout_off":
        return AnoutOff(signal=conv.name(k[2], line))
    name, factor, element = conv.name(k[2], line), Num(str(k[4])), str(k[6]).upper()
    if element != ELEMENT:
        raise conv.err(f"ANOUT ON {name} = .. * {k[6]}: this reader knows {ELEMENT} (the path velocity) only", line)
    if not math.isfinite(factor.value):
        raise conv.err(f"ANOUT ON {name}: bad factor {factor.text}", line)
    node = AnoutOn(signal=name, factor=factor, element=ELEMENT)
    rest, i = k[7:], 0
    while i < len(rest):
        t = rest[i]
        if t.type == "PLUSMINUS":
            node.sign, node.offset = str(t), Num(str(rest[i + 1]))
            if node.offset.text[0] in "+-":
                raise conv.err(f"ANOUT ON {name}: bad offset {t}{node.offset.text}", line)
            i += 2
            continue
        key, val = str(t).upper(), Num(str(rest[i + 2]))
        setattr(node, key.lower(), val)
        i += 3
    lo, hi = (node.minimum.value if node.minimum else RANGE[0]), (node.maximum.value if node.maximum else RANGE[1])
    for key, v in (("MINIMUM", lo), ("MAXIMUM", hi)):
        if not RANGE[0] <= v <= RANGE[1]:
            raise conv.err(f"ANOUT ON {name}: {key}={v:g} outside the analog range -1.0 .. 1.0", line)
    if not lo < hi:
        raise conv.err(f"ANOUT ON {name}: MINIMUM={lo:g} must be below MAXIMUM={hi:g}", line)
    return node


# -- image -----------------------------------------------------------------------------------
def flow_switch(n, file: str, step: int, sigs: dict) -> FlowSwitch | None:
    """The FlowSwitch of an ANOUT ON / OFF or static $ANOUT[n]= line (None for another
    statement); sigs: {NAME: Signal} of the program's .dat."""
    if isinstance(n, AnoutOn):
        s = sigs[n.signal.upper()]
        off = 0.0 if n.offset is None else (-1.0 if n.sign == "-" else 1.0) * n.offset.value
        return FlowSwitch(file, n.line, True, step, s.name, int(s.output.text), "speed_proportional",
                          n.factor.value, off, -n.delay.value if n.delay else 0.0,
                          n.minimum.value if n.minimum else RANGE[0], n.maximum.value if n.maximum else RANGE[1])
    if isinstance(n, AnoutOff):
        s = sigs[n.signal.upper()]
        return FlowSwitch(file, n.line, False, step, s.name, int(s.output.text))
    if isinstance(n, Assign) and n.var.upper().startswith("$ANOUT["):
        out = int(re.search(r"\d+", n.var).group(0))
        name = next((s.name for s in sigs.values() if int(s.output.text) == out), n.var)
        v = n.value.value
        if v == 0:
            return FlowSwitch(file, n.line, False, step, name, out)
        return FlowSwitch(file, n.line, True, step, name, out, "constant", 0.0, v, 0.0, 0.0, 1.0)
    return None
