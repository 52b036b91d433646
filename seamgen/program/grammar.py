"""One lark grammar of an emitted program subset, with syntax errors turned into one-line
ProgramErrors naming FILE:LINE (shared by the RAPID and URScript parsers; KRL has its own
multi-start grammar in krl/parse.py)."""

from __future__ import annotations

from seamgen.errors import ProgramError

BASIC_NAMES = {"NAME": "a name", "NUMBER": "a number", "COMMENT": "a comment", "_NL": "end of line",
               "$END": "end of file"}


class LineGrammar:
    """grammar: lark LALR text; friendly: token name -> words for messages; subset: what
    the parser reads (for 'not in ...' messages); ends_early: the message when the text
    stops before its closing keyword."""

    def __init__(self, grammar: str, friendly: dict[str, str], subset: str, ends_early: str):
        self.grammar, self.friendly = grammar, {**BASIC_NAMES, **friendly}
        self.subset, self.ends_early = subset, ends_early
        self._lark = None

    @property
    def lark(self):
        if self._lark is None:
            from lark import Lark

            self._lark = Lark(self.grammar, parser="lalr", lexer="contextual", maybe_placeholders=False)
        return self._lark

    def parse(self, text: str, file: str):
        """The parse tree of text (a trailing newline added); ProgramError on bad syntax."""
        from lark.exceptions import UnexpectedInput

        src = text if text.endswith("\n") else text + "\n"
        try:
            return self.lark.parse(src)
        except UnexpectedInput as e:
            raise self.error(e, file, src) from None

    def expected(self, names) -> str:
        term = {t.name: t for t in self.lark.terminals}
        words = []
        for n in sorted(names):
            if n in self.friendly:
                words.append(self.friendly[n])
            elif n in term and term[n].pattern.type == "str":
                words.append(repr(term[n].pattern.value))
            else:
                words.append(n)
        return ", ".join(dict.fromkeys(words))

    def error(self, e, file: str, text: str) -> ProgramError:
        from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

        rows = text.splitlines()
        if isinstance(e, UnexpectedToken) and e.token.type != "$END":
            got = "end of line" if e.token.type == "_NL" else repr(str(e.token))
            return ProgramError(f"unexpected {got}; expected {self.expected(e.expected)}", f"{file}:{e.token.line}")
        if isinstance(e, UnexpectedCharacters):
            src = rows[e.line - 1] if 0 < e.line <= len(rows) else ""
            frag = src[e.column - 1:e.column + 19].strip()
            return ProgramError(f"cannot read {frag!r} (not in the {self.subset})", f"{file}:{e.line}")
        if isinstance(e, (UnexpectedToken, UnexpectedEOF)):
            return ProgramError(self.ends_early, f"{file}:{max(len(rows), 1)}")
        return ProgramError(str(e).splitlines()[0], f"{file}:1")
