"""Parsing ``.task`` text into lark trees, with every syntax error located (all errors, no traceback).

A file is cut into *declarations* at every line that starts with a top-level
keyword (``program task include params pose skill state success failure``);
each declaration is parsed on its own with the LALR parser of
:mod:`forceskills.skills.grammar`. A syntax error therefore costs only its
declaration: the other declarations are still parsed and checked, and the
checker is told which names the broken ones declared (so that a broken
``state stop:`` does not also produce "transition to undefined state 'stop'").
Lark's exceptions are turned into ``FILE:LINE:COL: message`` diagnostics here
and never escape.

The work is linear in the size of the text: each declaration is parsed from
its own text and its tokens' line numbers are shifted afterwards, no regular
expression can backtrack more than once over a line, and a
:class:`~forceskills.skills.checker.limits.Budget`, when given, is consulted
every few hundred tokens, so a pathological file stops within the budget.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Iterable, Protocol

from lark import Token, Tree
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from forceskills.skills.diagnostics import Diagnostic
from forceskills.skills.grammar import TOP_LEVEL, parser
from forceskills.skills.vocabulary import LANGUAGE_SKILLS

_TOP_RE = re.compile(r"^[ \t]*(" + "|".join(TOP_LEVEL) + r")(?![A-Za-z0-9_.])", re.M)
_HEAD_RE = re.compile(r"^\s*(" + "|".join(TOP_LEVEL) + r")(?:\s+([A-Za-z_][A-Za-z0-9_]*))?")
#: tokens between two consultations of the budget
_TICK = 256
#: declarations shorter than this (characters) parse in milliseconds: no need to consult the budget inside
_SMALL = 8192


class Deadline(Protocol):
    """What the parser needs of a time budget: ``check()`` raises when it is spent."""

    def check(self) -> None: ...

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


def _expected(names: Iterable[str] | None) -> str:
    items = sorted({_terminal_text(n) for n in (names or ())})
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
        if tok.type == "SIGNED_NAME" and tok[1:] in LANGUAGE_SKILLS:
            msg += f" (write ' - {tok[1:]}' with spaces: '{tok}' reads as a signed axis)"
        return msg
    if isinstance(exc, UnexpectedEOF):
        return "syntax error: unexpected end of the declaration" + _expected(exc.expected)
    return f"syntax error: {exc}"  # pragma: no cover


def _line_col(text: str, offset: int) -> tuple[int, int]:
    line = text.count("\n", 0, offset) + 1
    col = offset - (text.rfind("\n", 0, offset) + 1) + 1
    return line, col


def _only_comments(piece: str) -> bool:
    """True when ``piece`` holds nothing but whitespace and comments."""
    for ln in piece.split("\n"):
        s = ln.lstrip()
        if s and not s.startswith("#"):
            return False
    return True


def chunks(text: str) -> list[tuple[int, int, str]]:
    """(start offset, first line, text) of every declaration; the text before the
    first one is its own chunk (empty or comments are dropped). Each chunk starts
    at the beginning of a line."""
    starts = [m.start() for m in _TOP_RE.finditer(text)]
    if not starts or starts[0] != 0:
        starts = [0] + starts
    out = []
    line, prev = 1, 0
    for k, s in enumerate(starts):
        line += text.count("\n", prev, s)
        prev = s
        e = starts[k + 1] if k + 1 < len(starts) else len(text)
        piece = text[s:e]
        if _only_comments(piece):
            continue
        out.append((s, line, piece))
    return out


def _shift_lines(tree: Tree, by: int) -> None:
    """Add ``by`` to the line numbers of every token and node of ``tree`` (no recursion)."""
    seen: set[int] = set()
    stack: list[object] = [tree]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, Token):
            if node.line is not None:
                node.line += by
            if node.end_line is not None:
                node.end_line += by
        elif isinstance(node, Tree):
            meta = node.meta
            if not getattr(meta, "empty", True) and id(meta) not in seen:
                seen.add(id(meta))
                meta.line += by
                meta.end_line += by
            stack.extend(c for c in node.children if c is not None)


def _parse_piece(piece: str, budget: Deadline | None) -> Tree:
    """Parse one declaration, consulting ``budget`` every few hundred tokens."""
    if budget is None or len(piece) < _SMALL:
        return parser().parse(piece)
    ip = parser().parse_interactive(piece)
    last = None
    for k, tok in enumerate(ip.iter_parse()):
        last = tok
        if k % _TICK == 0:
            budget.check()
    return ip.feed_eof(last)


_LONE_CR = re.compile(r"\r(?!\n)")


def parse_text(text: str, file: str, budget: Deadline | None = None,
               max_errors: int | None = None) -> ParsedFile:
    """Parse every declaration of ``text``; never raises on bad input (only the
    budget's own exception, when it is spent). Parsing stops after
    ``max_errors`` syntax errors (the declarations after them are not read)."""
    pf = ParsedFile(file)
    text = _LONE_CR.sub("\n", text.removeprefix("\ufeff"))  # a BOM is not text; a CR alone ends a line
    for start, line, piece in chunks(text):
        if budget is not None:
            budget.check()
        if max_errors is not None and len(pf.errors) >= max_errors:
            break
        try:
            tree = _parse_piece(piece, budget)
        except UnexpectedInput as exc:
            el, ec = exc.line, exc.column
            if isinstance(el, int) and el >= 1:
                el += line - 1
            else:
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
        if line > 1:
            _shift_lines(tree, line - 1)
        pf.items.extend(tree.children)  # type: ignore[arg-type]
    return pf


__all__ = ["ParsedFile", "chunks", "parse_text"]
