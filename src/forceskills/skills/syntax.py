"""Parsing ``.task`` text into lark trees, with every syntax error located (issue contract: all errors, no traceback).

A file is cut into *declarations* at every line that starts with a top-level
keyword (``program task include params pose skill state success failure``);
each declaration is parsed on its own with the LALR parser of
:mod:`forceskills.skills.grammar`. A syntax error therefore costs only its
declaration: the other declarations are still parsed and checked, and the
checker is told which names the broken ones declared (so that a broken
``state stop:`` does not also produce "transition to undefined state 'stop'").
Lark's exceptions are turned into ``FILE:LINE:COL: message`` diagnostics here
and never escape.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from lark import Token, Tree
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from forceskills.skills.diagnostics import Diagnostic
from forceskills.skills.grammar import BUILTIN_SKILLS, TOP_LEVEL, parser

_TOP_RE = re.compile(r"^[ \t]*(" + "|".join(TOP_LEVEL) + r")(?![A-Za-z0-9_.])", re.M)
_HEAD_RE = re.compile(r"^\s*(" + "|".join(TOP_LEVEL) + r")(?:\s+([A-Za-z_][A-Za-z0-9_]*))?")
_ONLY_COMMENTS = re.compile(r"^(\s|#[^\n]*)*$")

_READABLE = {
    "NAME": "a name",
    "SIGNED_NAME": "a signed axis or parameter (+z, -ins.speed)",
    "QUANTITY": "a number with its unit",
    "COMPARATOR": "a comparison (>=, <=, >, <)",
    "STRING": 'a quoted file name ("...")',
    "$END": "the end of the declaration",
}


@dataclass
class ParsedFile:
    """The declarations of one file that parsed, and what the broken ones declared."""

    file: str
    items: list[Tree] = field(default_factory=list)
    errors: list[Diagnostic] = field(default_factory=list)
    #: (keyword, name) of declarations that did not parse, e.g. ("state", "stop")
    broken: list[tuple[str, str]] = field(default_factory=list)


def _terminal_text(name: str) -> str:
    if name in _READABLE:
        return _READABLE[name]
    for t in parser().terminals:
        if t.name == name and t.pattern.type == "str":
            return f"'{t.pattern.value}'"
    return name.lower()


_TOP_TEXT = {f"'{k}'" for k in TOP_LEVEL}


def _expected(names: object) -> str:
    items = sorted({_terminal_text(n) for n in (names or ())})  # type: ignore[union-attr]
    if not items:
        return ""
    if sum(i in _TOP_TEXT for i in items) > 2:  # the next declaration could start here
        items = sorted({i for i in items if i not in _TOP_TEXT} | {"a new declaration"})
    if len(items) > 8:
        items = items[:8] + ["..."]
    return "; expected " + (items[0] if len(items) == 1 else "one of " + ", ".join(items))


def _describe_token(tok: Token) -> str:
    if tok.type == "$END":
        return "end of the declaration"
    if tok.type == "QUANTITY":
        return f"number '{tok}'"
    if tok.type in ("NAME", "SIGNED_NAME"):
        return f"name '{tok}'"
    return f"'{tok}'"


def _syntax_message(exc: UnexpectedInput) -> str:
    if isinstance(exc, UnexpectedCharacters):
        ch = exc.char
        shown = repr(ch) if (not ch.isprintable() or ch.isspace()) else f"'{ch}'"
        return f"syntax error: unexpected character {shown}" + _expected(exc.allowed)
    if isinstance(exc, UnexpectedToken):
        msg = f"syntax error: unexpected {_describe_token(exc.token)}" + _expected(exc.expected)
        tok = exc.token
        if tok.type == "SIGNED_NAME" and tok[1:] in BUILTIN_SKILLS:
            msg += f" (write ' - {tok[1:]}' with spaces: '{tok}' reads as a signed axis)"
        return msg
    if isinstance(exc, UnexpectedEOF):
        return "syntax error: unexpected end of the declaration" + _expected(exc.expected)
    return f"syntax error: {exc}"  # pragma: no cover


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    col = offset - (text.rfind("\n", 0, offset) + 1) + 1
    return line, col


def chunks(text: str) -> list[tuple[int, str]]:
    """(start offset, text) of every declaration; the text before the first one
    is its own chunk (empty or comments are dropped)."""
    starts = [m.start() for m in _TOP_RE.finditer(text)]
    if not starts or starts[0] != 0:
        starts = [0] + starts
    out = []
    for k, s in enumerate(starts):
        e = starts[k + 1] if k + 1 < len(starts) else len(text)
        piece = text[s:e]
        if _ONLY_COMMENTS.match(piece):
            continue
        out.append((s, piece))
    return out


def parse_text(text: str, file: str) -> ParsedFile:
    """Parse every declaration of ``text``; never raises on bad input."""
    pf = ParsedFile(file)
    p = parser()
    for start, piece in chunks(text):
        line, _ = _line_col(text, start)
        padded = "\n" * (line - 1) + piece
        try:
            tree = p.parse(padded)
        except UnexpectedInput as exc:
            el, ec = exc.line, exc.column
            if not isinstance(el, int) or el < 1:
                el, ec = _line_col(text, start + len(piece.rstrip()))
            pf.errors.append(Diagnostic(file, el, max(1, int(ec)), _syntax_message(exc)))
            m = _HEAD_RE.match(piece)
            if m:
                # "*": a broken declaration whose name is unknown too
                kw, nm = m.group(1), m.group(2) or "*"
                pf.broken.append((kw, nm))
                # a placeholder keeps the broken declaration's place in the file
                pf.items.append(Tree("broken_decl", [Token("NAME", kw), Token("NAME", nm)]))
            continue
        except LarkError as exc:  # pragma: no cover - defensive
            pf.errors.append(Diagnostic(file, line, 1, f"syntax error: {exc}"))
            continue
        pf.items.extend(tree.children)  # type: ignore[arg-type]
    return pf


__all__ = ["ParsedFile", "chunks", "parse_text"]
