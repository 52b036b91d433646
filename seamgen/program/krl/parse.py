"""Reading KRL back (seamgen.program.krl): the lark grammar GRAMMAR of exactly what the
exporter writes (both styles, one statement per line), the conversion of its parse tree
into the tree of seamgen.program.krl.tree with line numbers and layout, and parse(), which
also checks what the grammar cannot say (declared points and data sets, called programs,
DEF = file name, balanced folds). Every error is one ProgramError naming FILE:LINE."""

from __future__ import annotations

import re

from seamgen.errors import ProgramError
from seamgen.program.fmt import MAX_NAME
from seamgen.program.krl.dosing import anout_index, check_static, convert_anout
from seamgen.program.krl.tree import (
    AnoutOff, AnoutOn, Assign, Bas, Blank, Call, Comment, Decl, Def, DefDat, Doc, End, EndDat, Fold, Header, KrlFile,
    Motion, Node, Num, Signal, Trigger, declarations, modules, signals, value_text, walk,
)

GRAMMAR = r"""
// exactly what the exporter writes (both styles), one statement per line
src_file: _pre def_line _body end_line _post
dat_file: _pre defdat_line _dbody enddat_line _post

_pre: (header_line | comment_line | blank_line)*
_post: (comment_line | blank_line)*
_body: (stmt_line | comment_line | blank_line | fold)*
_dbody: (decl_line | signal_line | comment_line | blank_line | dat_fold)*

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
signal_line: SIGNAL NAME ANOUT_VAR [COMMENT] NL

_stmt: bas | assign | motion | trigger | call | anout_on | anout_off
bas: BAS LPAR ENUM "," value RPAR
assign: (SYSVAR | NAME | ANOUT_VAR) EQ value
motion: MOVE NAME APPROX*
trigger: TRIGGER WHEN DISTANCE EQ NUMBER DELAY EQ NUMBER DO SYSVAR "[" NUMBER "]" EQ BOOL
call: NAME PARENS
anout_on: ANOUT ON NAME EQ NUMBER STAR SYSVAR [PLUSMINUS NUMBER] [DELAY EQ NUMBER] [MINIMUM EQ NUMBER] [MAXIMUM EQ NUMBER]
anout_off: ANOUT OFF NAME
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
SIGNAL.2: /SIGNAL\b/i
ANOUT.2: /ANOUT\b/i
ON.2: /ON\b/i
OFF.2: /OFF\b/i
MINIMUM.2: /MINIMUM\b/i
MAXIMUM.2: /MAXIMUM\b/i
ANOUT_VAR.3: /\$ANOUT\[[ \t]*\d+[ \t]*\]/i
STAR: "*"
PLUSMINUS: /[+-]/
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
        if d == "signal_line":
            line = kids[0].line
            return self.layout(Signal(name=self.name(kids[1], line), output=Num(str(anout_index(str(kids[2]), self.err, line)))),
                               tree)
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
            if lhs.type == "ANOUT_VAR":
                check_static(key, v, self.err, line)
                var = f"$ANOUT[{anout_index(key, self.err, line)}]"
            elif key in SYSVARS:
                want = SYSVARS[key]
                ok = {"number": isinstance(v, Num), "enum": isinstance(v, str) and v.startswith("#"),
                      "bool": v in ("TRUE", "FALSE")}.get(want)
                if ok is None:
                    ok = isinstance(v, str) and re.fullmatch(rf"{want}\[\d+\]", v, re.I) is not None
                if not ok:
                    raise self.err(f"{var}= needs {'a number' if want == 'number' else want}, not {value_text(v)!r}",
                                   line)
            elif key in ACT_VARS:
                if not isinstance(v, str) or v.startswith("#") or "[" in v or v in ("TRUE", "FALSE"):
                    raise self.err(f"{var}= needs the name of a {ACT_VARS[key]} data set, not {value_text(v)!r}", line)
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
        if tree.data in ("anout_on", "anout_off"):
            return convert_anout(self, tree, line)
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
    by_stem = modules(doc)
    for stem, (src, dat) in by_stem.items():
        decls = declarations(dat)
        if src is None:
            continue
        for n in walk(src.lines):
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
            elif isinstance(n, (AnoutOn, AnoutOff)) and n.signal.upper() not in signals(dat):
                raise ProgramError(f"ANOUT {'ON' if isinstance(n, AnoutOn) else 'OFF'} {n.signal}: the signal is not "
                                   f"declared (SIGNAL {n.signal} $ANOUT[n] in {stem}.dat)", f"{src.name}:{n.line}")
            elif isinstance(n, Call):
                if n.name.upper() not in by_stem or by_stem[n.name.upper()][0] is None:
                    raise ProgramError(f"call of {n.name}( ): there is no {n.name}.src", f"{src.name}:{n.line}")
    return doc

