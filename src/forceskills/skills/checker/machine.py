"""The states of the main file, and the state machine's structure.

Each ``state`` becomes a :class:`~forceskills.skills.program.State` (its
instruction from :mod:`.calls`, its guards from :mod:`.transitions`) and a
:class:`~forceskills.skills.program.StateInfo` for the structural check the
Python API runs too (:func:`~forceskills.skills.program.structure_problems`:
undefined targets, dead ends, unreachable states, a missing success state).
A state whose declaration did not parse, or whose skill has errors, is still
described as far as it is known, so one error does not cascade.
"""

from __future__ import annotations

from forceskills.errors import ConfigError
from forceskills.skills.checker.calls import SkillCalls
from forceskills.skills.checker.declarations import Declarations, reserved
from forceskills.skills.checker.limits import paced
from forceskills.skills.checker.reporting import Loc, Reporter, loc_of
from forceskills.skills.checker.transitions import Transitions
from forceskills.skills.program import (
    State,
    StateInfo,
    StateKind,
    Transition,
    TransitionKind,
    structure_problems,
)


class StateMachine:
    """Builds the program's states and reports the machine's structural problems."""

    def __init__(self, decls: Declarations, calls: SkillCalls, transitions: Transitions,
                 reporter: Reporter) -> None:
        self.decls = decls
        self.calls = calls
        self.transitions = transitions
        self.report = reporter

    def states(self, program_loc: Loc) -> list[State]:
        states: list[State] = []
        infos: list[StateInfo] = []
        for f, item in paced(self.decls.state_trees, self.decls.budget):
            if item.data == "broken_decl":  # did not parse: its place is known, nothing else
                infos.append(StateInfo(str(item.children[1]), StateKind.SKILL, None, None, None, None,
                                       unknown=True))
                continue
            head = item.children[0]
            name = str(head)
            loc = loc_of(head, f)
            if "." in name:
                self.report.error(loc, f"state names cannot contain '.', got '{name}'")
                name = name.replace(".", "_")
            reserved(self.report, loc, name, "state")
            if item.data in ("success_state", "failure_state"):
                kind = StateKind.SUCCESS if item.data == "success_state" else StateKind.FAILURE
                infos.append(StateInfo(name, kind, loc, [], False, True))
                states.append(State(name, kind=kind))
                continue
            skill = self.calls.instruction(item.children[1], f)
            trans: list[Transition] = []
            targets: list[tuple[str, Loc]] = []
            all_ok = skill is not None
            kinds: list[tuple[TransitionKind, bool]] = []  # (kind, has explicit target)
            for g in item.children[2:]:
                tr, tgt, gk = self.transitions.guard(g, f)
                kinds.append((gk, tgt is not None))
                if tgt is not None:
                    targets.append(tgt)
                if tr is None:
                    all_ok = False
                else:
                    trans.append(tr)
            has_until = any(k is TransitionKind.UNTIL for k, _ in kinds)
            seq_until = any(k is TransitionKind.UNTIL and not t for k, t in kinds)
            if skill is not None:
                completes = skill.completes
                sequential: bool | None = seq_until or (not has_until and completes)
                has_exit: bool | None = bool(kinds) or completes
            else:
                sequential = True if seq_until else (False if has_until else None)
                has_exit = True if kinds else None
            infos.append(StateInfo(name, StateKind.SKILL, loc, targets, sequential, has_exit))
            if all_ok:
                try:
                    states.append(State(name, skill, tuple(trans)))
                except ConfigError as exc:  # pragma: no cover - checked above
                    self.report.error(loc, str(exc))
        for where, msg in structure_problems(infos, program_loc):
            self.report.error(where or program_loc, msg)
        return states


__all__ = ["StateMachine"]
