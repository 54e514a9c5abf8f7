"""The checker: a ``.task`` program (with its includes) to a validated :class:`Program`, every error located.

Checked before anything moves:

* syntax (:mod:`forceskills.skills.syntax`), the files and includes
  (:mod:`.sources`: regular files of bounded size, no cycles, bounded depth
  and count) and the time budget (:mod:`.limits`);
* declarations: duplicates, dotted names (:mod:`.declarations`);
* values: units, dimensions, parameter references, plausible magnitudes
  (:mod:`.quantities`, :mod:`.poses`);
* skill calls against the skills' own parameter declarations (:mod:`.calls`);
* guards and transitions (:mod:`.transitions`), the state machine's
  structure (:mod:`.machine`).

Parameter references are resolved and skill definitions expanded here, so the
resulting Program holds only SI floats and skills: a ``.task`` file and the
equivalent Python-API program compare equal.
"""

from __future__ import annotations

import os
import re

from forceskills.errors import ConfigError
from forceskills.skills.checker.calls import SkillCalls
from forceskills.skills.checker.declarations import Declarations
from forceskills.skills.checker.limits import TIME_BUDGET_S, Budget, CheckStopped
from forceskills.skills.checker.machine import StateMachine
from forceskills.skills.checker.poses import Poses
from forceskills.skills.checker.quantities import Quantities
from forceskills.skills.checker.reporting import Reporter
from forceskills.skills.checker.transitions import Transitions
from forceskills.skills.diagnostics import Diagnostic
from forceskills.skills.program import Program
from forceskills.skills.syntax import parse_text


class Checker:
    """Checks one program file (with its includes) and builds its Program.

    ``overrides``: parameter values set from outside (full name -> SI value,
    e.g. a scenario's ``speed_mm_s``); ``time_budget_s``: the wall time the
    check may take (None: unbounded, for tests of the budget itself)."""

    def __init__(self, file: str, overrides: dict[str, float] | None = None,
                 time_budget_s: float | None = TIME_BUDGET_S) -> None:
        self.file = file
        self.overrides = dict(overrides or {})
        self.time_budget_s = time_budget_s
        self.report = Reporter()
        #: why checking stopped early (a limit), or None
        self.stopped: Diagnostic | None = None

    @property
    def errors(self) -> list[Diagnostic]:
        """Every diagnostic, in the order found (the reason of an early stop last)."""
        return self.report.errors + ([self.stopped] if self.stopped else [])

    def diagnostics(self) -> list[Diagnostic]:
        """Every diagnostic once: the main file's first, by place; the reason of an early stop last."""
        seen: set[Diagnostic] = set()
        out = []
        for d in sorted(self.report.errors, key=lambda d: (d.file != self.file, d.file or "", d.line, d.col)):
            if d not in seen:
                seen.add(d)
                out.append(d)
        return out + ([self.stopped] if self.stopped else [])

    def check_text(self, text: str) -> Program | None:
        """Check the program in ``text``; errors land in ``self.errors``."""
        budget = Budget(self.file, self.time_budget_s) if self.time_budget_s is not None else None
        try:
            return self._check(text, budget)
        except CheckStopped as stop:
            if stop.alone:
                self.report.errors.clear()
            self.stopped = stop.diagnostic
        except RecursionError:
            self.report.errors.clear()
            self.stopped = Diagnostic(self.file, 1, 1, "program too deeply nested to check")
        return None

    def _check(self, text: str, budget: Budget | None) -> Program | None:
        decls = Declarations(self.file, self.report, budget)
        decls.register(parse_text(text, self.file, budget, self.report.max_errors), main=True)
        quantities = Quantities(decls, self.report, self.overrides)
        poses = Poses(decls, quantities, self.report)
        calls = SkillCalls(decls, quantities, poses, self.report)
        machine = StateMachine(decls, calls, Transitions(quantities, self.report), self.report)
        # definitions: evaluate all (also unused ones: their errors are errors)
        quantities.evaluate_parameters()
        poses.evaluate_all()
        calls.evaluate_definitions()
        prog_loc = decls.program_name[1] if decls.program_name else (self.file, 1, 1)
        states = machine.states(prog_loc)
        if self.report.errors:
            return None
        name = decls.program_name[0] if decls.program_name else _stem(self.file)
        task = decls.primary_task
        used = [decls.poses[n].pose for n in sorted(set(calls.used_poses))]
        try:
            return Program(name, tuple(states), tuple(p for p in used if p is not None), task)
        except ConfigError as exc:  # pragma: no cover - the checks above come first
            self.report.error(prog_loc, str(exc))
            return None


def _stem(path: str) -> str:
    base = os.path.splitext(os.path.basename(path))[0]
    s = re.sub(r"\W", "_", base) or "program"
    return s if s.isidentifier() else f"p_{s}"


__all__ = ["Checker"]
