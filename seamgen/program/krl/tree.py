"""The syntax tree of a KRL program (seamgen.program.krl) and how it is written back.

`Doc` keeps every number as the text written (Num), the comments, folds, indentation and
the spacing of the few places the exporter writes unusually (`BAS (#INITMOV,0 )`,
`DEF NAME( )`), so format(parse(files)) == files byte for byte for whatever the exporter
wrote. Other inner spacing and the case of keywords are normalised. Each Node is one line
and renders itself; a Fold holds the lines between ;FOLD and ;ENDFOLD."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import PurePath

from seamgen.errors import ProgramError

TOOL_NO = 1  # TOOL_DATA[n] / BASE_DATA[m] selected by the programs
BASE_NO = 1


@dataclass(frozen=True)
class Num:
    """A number exactly as written."""

    text: str

    @property
    def value(self) -> float:
        return float(self.text)

    def __str__(self) -> str:
        return self.text


def value_text(x) -> str:
    """The text of a value as written: a Num, or the text of a symbol."""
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
    $ORI_TYPE=#VAR, $BWDSTART=FALSE, PDAT_ACT=PPDAT1, LDAT_ACT=.., FDAT_ACT=.., $ANOUT[1]=0.4000;
    value: Num, or the text of a symbol (#BASE, TRUE, PPDAT1, TOOL_DATA[1])."""

    var: str
    value: Num | str
    eq: str = "="

    def stmt(self):
        return f"{self.var}{self.eq}{value_text(self.value)}"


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
class Signal(Node):
    """SIGNAL NAME $ANOUT[n] in a .dat: the name of an analog output."""

    name: str
    output: Num

    def stmt(self):
        return f"SIGNAL {self.name} $ANOUT[{self.output}]"


@dataclass(kw_only=True)
class AnoutOn(Node):
    """ANOUT ON NAME = factor * $VEL_ACT [+|- offset] [DELAY=s] [MINIMUM=u] [MAXIMUM=u]: the
    cyclic analog output following the path velocity (m/s); None: not written."""

    signal: str
    factor: Num
    element: str = "$VEL_ACT"
    sign: str | None = None  # '+' | '-' before the offset
    offset: Num | None = None
    delay: Num | None = None
    minimum: Num | None = None
    maximum: Num | None = None

    def stmt(self):
        s = f"ANOUT ON {self.signal} = {self.factor} * {self.element}"
        if self.offset is not None:
            s += f" {self.sign} {self.offset}"
        for key, v in (("DELAY", self.delay), ("MINIMUM", self.minimum), ("MAXIMUM", self.maximum)):
            if v is not None:
                s += f" {key}={v}"
        return s


@dataclass(kw_only=True)
class AnoutOff(Node):
    signal: str

    def stmt(self):
        return f"ANOUT OFF {self.signal}"


@dataclass(kw_only=True)
class Decl(Node):
    """DECL TYPE NAME={KEY value,...} in a .dat (E6POS, E6AXIS, FDAT, PDAT, LDAT); a field
    value is a Num or the text of a symbol / string (#CDIS, FALSE, " ")."""

    type: str
    name: str
    fields: tuple[tuple[str, Num | str], ...]

    def stmt(self):
        return f"DECL {self.type} {self.name}={{" + ",".join(f"{k} {value_text(v)}" for k, v in self.fields) + "}"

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


# -- writing ------------------------------------------------------------------------------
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


# -- reading the tree (parse and image) --------------------------------------------------
def walk(items):
    """All nodes of a body, folds opened (in order)."""
    for n in items:
        yield n
        if isinstance(n, Fold):
            yield from walk(n.body)


def modules(doc: Doc) -> dict:
    """{STEM: (src KrlFile | None, dat KrlFile | None)} (stems upper case)."""
    out: dict = {}
    for f in doc.files.values():
        s, d = out.get(f.stem.upper(), (None, None))
        out[f.stem.upper()] = (f, d) if f.is_src else (s, f)
    return out


def signals(dat: KrlFile | None) -> dict:
    """{NAME: Signal} of the SIGNAL declarations of a .dat (names upper case)."""
    return {} if dat is None else {n.name.upper(): n for n in walk(dat.lines) if isinstance(n, Signal)}


def declarations(dat: KrlFile | None) -> dict:
    """{NAME: Decl} of a .dat (names upper case; {} without a .dat); ProgramError for a name
    declared twice."""
    out = {}
    if dat is None:
        return out
    for n in walk(dat.lines):
        if isinstance(n, Decl):
            if n.name.upper() in out:
                raise ProgramError(f"{n.name} is declared twice (first in line {out[n.name.upper()].line})",
                                   f"{dat.name}:{n.line}")
            out[n.name.upper()] = n
    return out
