"""Reading RAPID back (seamgen.program.rapid): the lark grammar GRAMMAR of exactly the
subset the writer emits (comments kept), its parse tree flattened into the Lines of
seamgen.program.rapid.tree (one per physical line), and parse(), which runs every check of
the reader (seamgen.program.rapid.image.RapidReader) too. Errors are ProgramError
"FILE:LINE"."""

from __future__ import annotations

from seamgen.errors import ProgramError
from seamgen.program.grammar import LineGrammar
from seamgen.program.rapid.image import RapidReader
from seamgen.program.rapid.tree import Arg, Arr, Doc, Line, Name, Num, Str

GRAMMAR = r"""
start: filler* module filler*
module: MODULE NAME _NL mod_item* ENDMODULE _NL?
?mod_item: decl | proc | filler
filler: COMMENT? _NL
decl: STORAGE NAME NAME (":=" value)? ";" COMMENT? _NL
proc: PROC NAME "(" ")" _NL proc_item* ENDPROC _NL
?proc_item: stmt | filler
stmt: NAME args ";" COMMENT? _NL
args: (value optarg* ("," value optarg*)*)? | optarg+
optarg: "\\" NAME (":=" value)?
?value: NUMBER -> num
      | STRING -> str
      | NAME -> name
      | "[" value ("," value)* "]" -> arr

MODULE.2: /MODULE\b/i
ENDMODULE.2: /ENDMODULE\b/i
PROC.2: /PROC\b/i
ENDPROC.2: /ENDPROC\b/i
STORAGE.2: /(CONST|PERS|VAR)\b/i
NAME: /[A-Za-z][A-Za-z0-9_]*/
NUMBER: /[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?/
STRING: /"[^"\r\n]*"/
COMMENT: /![^\r\n]*/
_NL: /\r?\n/
%ignore /[ \t]+/
"""

_FRIENDLY = {"NAME": "a name", "NUMBER": "a number", "STRING": "a string", "COMMENT": "a comment",
             "_NL": "end of line", "$END": "end of file", "SEMICOLON": "';'", "COMMA": "','",
             "LSQB": "'['", "RSQB": "']'", "LPAR": "'('", "RPAR": "')'", "BACKSLASH": "'\\'",
             "__ANON_0": "':='", "MODULE": "MODULE", "ENDMODULE": "ENDMODULE", "PROC": "PROC",
             "ENDPROC": "ENDPROC", "STORAGE": "CONST/PERS/VAR"}
PARSER = LineGrammar(GRAMMAR, _FRIENDLY, "RAPID subset seamgen writes", "the module ends early (expected ENDPROC / ENDMODULE)")


def _value_of(tree):
    from lark import Token

    if isinstance(tree, Token):
        raise TypeError(tree)
    kind = tree.data
    if kind == "num":
        return Num(str(tree.children[0]))
    if kind == "str":
        return Str(str(tree.children[0])[1:-1])
    if kind == "name":
        return Name(str(tree.children[0]))
    return Arr(tuple(_value_of(c) for c in tree.children))


def _args_of(tree) -> tuple:
    out = []
    for c in tree.children:
        if getattr(c, "data", None) == "optarg":
            opt = str(c.children[0])
            out.append(Arg(_value_of(c.children[1]) if len(c.children) > 1 else None, opt))
        else:
            out.append(Arg(_value_of(c)))
    return tuple(out)


def flatten(tree) -> list[Line]:
    from lark import Token

    def comment_of(children):
        t = next((c for c in children if isinstance(c, Token) and c.type == "COMMENT"), None)
        return None if t is None else str(t)[1:]

    out: list[Line] = []

    def walk(t):
        kind = t.data
        if kind == "filler":
            c = comment_of(t.children)
            out.append(Line("blank") if c is None else Line("comment", comment=c))
        elif kind in ("module", "proc"):  # a block: its opening line, its contents, ENDMODULE / ENDPROC
            toks = [c for c in t.children if isinstance(c, Token)]
            out.append(Line(kind, str(toks[1])))
            for c in t.children:
                if not isinstance(c, Token):
                    walk(c)
            out.append(Line("end" + kind))
        elif kind == "decl":
            toks = [c for c in t.children if isinstance(c, Token)]
            vals = [c for c in t.children if not isinstance(c, Token)]
            out.append(Line("decl", str(toks[2]), str(toks[0]).upper(), str(toks[1]),
                            _value_of(vals[0]) if vals else None, comment=comment_of(t.children)))
        elif kind == "stmt":
            name = str(t.children[0])
            out.append(Line("stmt", name, args=_args_of(t.children[1]), comment=comment_of(t.children)))
        else:
            for c in t.children:
                if not isinstance(c, Token):
                    walk(c)

    walk(tree)
    return out


SUFFIXES = (".mod", ".modx")


def parse(files: dict[str, str]) -> Doc:
    """The Doc of a RAPID program: the .mod/.modx files of `files` (other files, e.g. export.json,
    are ignored). Raises ProgramError('...', 'FILE:LINE') for anything outside the subset
    seamgen writes, wrong data shapes, undeclared or mistyped names."""
    mods = {k: v for k, v in files.items() if str(k).lower().endswith(SUFFIXES)}
    if not mods:
        raise ProgramError(f"no .mod file among {sorted(files)}", "PROGRAM")
    out = []
    for fname in sorted(mods):
        text = mods[fname]
        tree = PARSER.parse(text, fname)
        lines = flatten(tree)
        n = len(text.splitlines())
        if len(lines) != n:  # one Line per physical line (the grammar is line based)
            raise ProgramError(f"read {len(lines)} lines of {n}", f"{fname}:1")
        out.append((fname, tuple(lines)))
    doc = Doc(tuple(out))
    RapidReader(doc)  # every check of image(); raises ProgramError
    return doc

