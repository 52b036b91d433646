"""The syntax tree of a RAPID module (seamgen.program.rapid) and how it is written: one Line
per line of the file, values (Num, Str, Name, Arr, Arg) with the numbers as written, and
format(), the layout rapidchecker's defaults accept. Also the names both the writer and the
reader know."""

from __future__ import annotations

from dataclasses import dataclass

PTP_SPEED = "vmax"  # free moves at the robot's maximum, scaled by VelSet to the checked %
ROBROOT_COMMENT = " assumed robot base in the world (base frame, system parameters):"
# the analog output of the dosing signal (it exists in the I/O configuration; its logical
# range there is the clamp); the reader parses this comment (rapid.image FLOW_RE)
FLOW_COMMENT = (" flow signal {name}: analog output {output}, logical {lo} .. {hi} (= the clamp; I/O configuration), "
                "1.0 = full scale")
INDENT = "  "  # rapidchecker's default indentation_size = 2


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
    """A RAPID program: its module files and their Lines."""

    files: tuple  # ((file name, (Line, ...)), ...)

    def lines(self):
        """(file, line number, Line) of every line."""
        for fname, lines in self.files:
            for i, ln in enumerate(lines):
                yield fname, i + 1, ln


# -- formatting --------------------------------------------------------------------------------
def value_text(v) -> str:
    """A value as RAPID writes it."""
    if isinstance(v, Num):
        return v.text
    if isinstance(v, Name):
        return v.text
    if isinstance(v, Str):
        return f'"{v.text}"'
    if isinstance(v, Arr):
        return "[" + ",".join(value_text(x) for x in v.items) + "]"
    raise TypeError(f"not a RAPID value: {v!r}")


def _args_text(args) -> str:
    out, first = "", True
    for a in args:
        if a.opt is not None:
            out += "\\" + a.opt + (":=" + value_text(a.value) if a.value is not None else "")
        else:
            out += (" " if first else ",") + value_text(a.value)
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
        val = f":={value_text(ln.value)}" if ln.value is not None else ""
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

