"""The declarations of a program and of what it includes, by name (the checker's symbol table).

:meth:`Declarations.register` walks the parsed declarations of one file:
parameter blocks, poses and skill definitions of every file; the ``program``
and ``task`` names and the states of the main file only. Includes are read
(:class:`~forceskills.skills.checker.sources.Includes`) and registered in
place. Duplicates and dotted names are reported here; values are evaluated
later, on demand (:mod:`.quantities`, :mod:`.poses`, :mod:`.calls`).

Names a broken declaration (a syntax error, a refused include) may have
declared are kept in ``broken``, so that their uses are not reported again.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any

from lark import Tree

from forceskills.skills.checker.limits import Budget, paced
from forceskills.skills.checker.reporting import Loc, Reporter, at, loc_of
from forceskills.skills.checker.sources import IncludeRefused, Includes
from forceskills.skills.diagnostics import Diagnostic
from forceskills.skills.grammar import KEYWORDS
from forceskills.skills.program import Pose
from forceskills.skills.syntax import ParsedFile, parse_text
from forceskills.skills.units import Dimension
from forceskills.skills.vocabulary import LANGUAGE_SKILLS, Skill


class Resolution(Enum):
    """Evaluation state of a definition that may refer to others (cycles are errors)."""

    NEW = "new"
    BUSY = "busy"
    DONE = "done"


@dataclass
class ParamDef:
    loc: Loc
    file: str
    tree: Any
    value: float | None = None
    dimension: Dimension | None = None
    state: Resolution = Resolution.NEW


@dataclass
class SkillDef:
    name: str
    loc: Loc
    tree: Tree
    file: str
    skill: Skill | None = None
    state: Resolution = Resolution.NEW


@dataclass
class PoseDef:
    name: str
    loc: Loc
    tree: Tree
    file: str
    from_cell: bool
    pose: Pose | None = None
    done: bool = False


#: what a refused include may have declared: its uses are not reported
_ANY_DEFINITION = (("params", "*"), ("pose", "*"), ("skill", "*"))


def reserved(report: Reporter, loc: Loc, name: str, what: str) -> bool:
    """True (and an error at ``loc``) when ``name`` is one of the language's reserved words."""
    if name in KEYWORDS:
        report.error(loc, f"'{name}' is a reserved word: it cannot name a {what}")
        return True
    return False


class Declarations:
    """Every declaration of one program, with the main file's states in order."""

    def __init__(self, file: str, reporter: Reporter, budget: Budget | None) -> None:
        self.file = file
        self.report = reporter
        self.budget = budget
        self.includes = Includes(file)
        self.params: dict[str, ParamDef] = {}
        self.param_blocks: dict[str, Loc] = {}
        self.poses: dict[str, PoseDef] = {}
        self.skills: dict[str, SkillDef] = {}
        self.broken: set[tuple[str, str]] = set()
        self.program_name: tuple[str, Loc] | None = None
        self.task: tuple[str, Loc] | None = None
        self.state_trees: list[tuple[str, Tree]] = []

    @property
    def primary_task(self) -> str:
        """The task bare axis names belong to (``task NAME``, default ``rel``)."""
        return self.task[0] if self.task else "rel"

    def is_broken(self, kind: str, name: str) -> bool:
        """True when a broken declaration may have declared ``name`` (do not report its use)."""
        return (kind, name) in self.broken or (kind, "*") in self.broken

    def plain_name(self, tok: Any, file: str, what: str) -> bool:
        """A name without dots that is not a reserved word (else an error at ``tok``)."""
        name = str(tok)
        if "." in name:
            self.report.error(loc_of(tok, file), f"{what} names cannot contain '.', got '{name}'")
            return False
        if reserved(self.report, loc_of(tok, file), name, what):
            # its uses are not reported again (as an unknown skill, pose, ...)
            self.broken.add(({"parameter block": "params"}.get(what, what), name))
            return False
        return True

    def register(self, pf: ParsedFile, main: bool) -> None:
        """Register the declarations of one parsed file (``main``: the program itself)."""
        self.report.extend(pf.errors)
        self.broken.update(pf.broken)
        f = pf.file
        for item in paced(pf.items, self.budget):
            kind = item.data
            if kind == "broken_decl":
                if main and str(item.children[0]) in ("state", "success", "failure"):
                    self.state_trees.append((f, item))
                continue
            head = item.children[0] if item.children else None
            loc = loc_of(head, f, loc_of(item, f))
            if kind == "include":
                self._include(str(head)[1:-1], loc, f)
            elif kind == "params":
                self._register_params(item, f)
            elif kind in ("pose_literal", "pose_from_cell"):
                self._register_pose(item, head, loc, f, kind == "pose_from_cell")
            elif kind == "skill_def":
                self._register_skill(item, head, loc, f)
            elif not main:
                continue  # an include contributes definitions only
            elif kind == "program_decl":
                if self.program_name:
                    self.report.error(loc, "duplicate 'program' declaration "
                                      f"(first at {at(self.program_name[1])})")
                elif self.plain_name(head, f, "program"):
                    self.program_name = (str(head), loc)
            elif kind == "task_decl":
                if self.task:
                    self.report.error(loc, f"duplicate 'task' declaration (first at {at(self.task[1])})")
                elif self.plain_name(head, f, "task"):
                    self.task = (str(head), loc)
            elif kind in ("state", "success_state", "failure_state"):
                self.state_trees.append((f, item))

    def _include(self, path: str, loc: Loc, from_file: str) -> None:
        try:
            got = self.includes.read(path, from_file)
        except IncludeRefused as exc:
            if str(exc):
                self.report.add(Diagnostic(loc[0], loc[1], loc[2], str(exc)))
            self.broken.update(_ANY_DEFINITION)
            return
        if got is None:
            return
        full, text = got
        self.includes.enter(full)
        try:
            self.register(parse_text(text, full, self.budget, self.report.max_errors), main=False)
        finally:
            self.includes.leave()

    def _register_pose(self, item: Tree, head: Any, loc: Loc, f: str, from_cell: bool) -> None:
        name = str(head)
        if not self.plain_name(head, f, "pose"):
            return
        if name in self.poses:
            self.report.error(loc, f"duplicate pose name '{name}' (first at {at(self.poses[name].loc)})")
        else:
            self.poses[name] = PoseDef(name, loc, item, f, from_cell)

    def _register_skill(self, item: Tree, head: Any, loc: Loc, f: str) -> None:
        name = str(head)
        if not self.plain_name(head, f, "skill"):
            return
        if name in LANGUAGE_SKILLS:
            self.report.error(loc, f"'{name}' is a built-in skill: choose another name")
        elif name in self.skills:
            self.report.error(loc, f"duplicate skill name '{name}' (first at {at(self.skills[name].loc)})")
        else:
            self.skills[name] = SkillDef(name, loc, item.children[1], f)

    def _register_params(self, item: Tree, f: str) -> None:
        head = item.children[0]
        block = str(head)
        loc = loc_of(head, f)
        if not self.plain_name(head, f, "parameter block"):
            return
        if block in self.param_blocks:
            self.report.error(loc, f"duplicate parameter block '{block}' "
                              f"(first at {at(self.param_blocks[block])})")
            return
        self.param_blocks[block] = loc
        for p in item.children[1:]:
            key_tok, val = p.children[0], p.children[1]
            kl = loc_of(key_tok, f)
            if "." in str(key_tok):
                self.report.error(kl, f"parameter names cannot contain '.', got '{key_tok}'")
                continue
            reserved(self.report, kl, str(key_tok), "parameter")  # reported; kept, so its uses are not errors too
            full = f"{block}.{key_tok}"
            if full in self.params:
                self.report.error(kl, f"duplicate parameter '{full}' (first at {at(self.params[full].loc)})")
                continue
            self.params[full] = ParamDef(kl, f, val)


__all__ = ["Declarations", "ParamDef", "PoseDef", "Resolution", "SkillDef"]
