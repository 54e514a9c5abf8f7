"""Programs: finite state machines of skills (Fig. 6; sections 6.2, 7.2, 8).

A :class:`Program` is an ordered tuple of :class:`State` objects. A skill
state runs one skill (possibly composed of parts, per-variable modes) and
leaves along its transitions:

* ``until`` guard [``goto`` S]: leaves when the guard holds, to S or, without
  ``goto``, to the **next state in program order** (sequential by default);
* ``if`` guard ``goto`` S: an explicit transition (e.g. from *Stopping
  motion* back to *Compliant insertion* when the force drops, 6.3);
* ``timeout`` T ``goto`` S: leaves after T seconds in the state (usually to a
  failure state).

Transitions are tested in the order they are written; the first that holds
wins. A state **without** any ``until`` also leaves to the next state when its
skill completes on its own (MoveTo reached, Stop at rest, gripper done, Wait
elapsed). Terminal states are ``success`` or ``failure``; the first skill state
is the initial one.

Programs compare by value (frozen dataclasses of SI floats): a program
parsed from a ``.task`` file equals the same program built with this API.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum, StrEnum
from typing import Any as AnyType
from typing import Iterable, Mapping, Sequence

import numpy as np

from forceskills.errors import ConfigError
from forceskills.skills.axes import alias_note, axis_problem, is_angular, qualify, sort_key
from forceskills.skills.diagnostics import Diagnostic, ProgramError
from forceskills.skills.guards import Comparator, Compare, Condition, time_in_state
from forceskills.skills.units import Dimension, format_si, implausible
from forceskills.skills.vocabulary import MoveTo, Skill


class StateKind(str, Enum):
    """A skill state, or a terminal success/failure state."""

    SKILL = "skill"
    SUCCESS = "success"
    FAILURE = "failure"


class TransitionKind(StrEnum):
    """The three guards of a state: ``until`` (to the next state by default), ``if``, ``timeout``."""

    UNTIL = "until"
    IF = "if"
    TIMEOUT = "timeout"


def duration_problem(what: str, seconds: float) -> str | None:
    """Why ``seconds`` is not a valid duration (a timeout, a ``for`` dwell), or None."""
    if not seconds > 0:
        return f"out of range: {what} must be positive, got {seconds:g}"
    why = implausible(seconds, Dimension.TIME, nonzero=True)
    return None if why is None else f"out of range: {what} {why}"


def pose_value_problem(pose: str, axis: str, value: float) -> str | None:
    """Why ``value`` (m or rad) is not a plausible pose component, or None."""
    why = implausible(value, Dimension.ANGLE if is_angular(axis) else Dimension.LENGTH, nonzero=False)
    return None if why is None else f"out of range: pose '{pose}' component '{axis}' {why}"


def _is_name(s: object) -> bool:
    return isinstance(s, str) and s.isidentifier()


@dataclass(frozen=True)
class Pose:
    """A named pose: axis -> value (m or rad). ``from_cell``: the cell provides it
    when the state that uses it is entered (``Cell.named_pose``), ``values``
    is then the optional fallback."""

    name: str
    values: tuple[tuple[str, float], ...] | None = None
    from_cell: bool = False

    def __post_init__(self) -> None:
        if not _is_name(self.name):
            raise ConfigError(f"pose names are identifiers, got {self.name!r}")
        vals = self.values
        if isinstance(vals, Mapping):
            vals = tuple(vals.items())
        if vals is not None:
            out = []
            for a, v in vals:
                p = axis_problem(a)
                if p:
                    raise ConfigError(f"pose '{self.name}': {p}")
                if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                    raise ConfigError(f"pose '{self.name}': value of '{a}' must be a number, got {v!r}")
                if not math.isfinite(v):
                    raise ConfigError(f"pose '{self.name}': value of '{a}' must be finite, got {v}")
                why = pose_value_problem(self.name, a, v)
                if why:
                    raise ConfigError(why)
                out.append((a, float(v)))
            if len({a for a, _ in out}) != len(out):
                raise ConfigError(f"pose '{self.name}' gives an axis twice")
            vals = tuple(sorted(out, key=lambda av: sort_key(av[0])))
            if not vals:
                vals = None
        object.__setattr__(self, "values", vals)
        if not self.from_cell and not vals:
            raise ConfigError(f"pose '{self.name}' needs values (or 'from cell')")

    def as_dict(self) -> dict[str, float]:
        return dict(self.values or ())


@dataclass(frozen=True)
class Transition:
    """A guarded edge of the state machine. ``target`` None: the next state
    (``until`` only). ``dwell``: the guard must hold this long (s) before
    the transition fires (the language's ``for``)."""

    kind: TransitionKind
    guard: Condition
    target: str | None = None
    dwell: float = 0.0

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", TransitionKind(self.kind))
        except ValueError:
            kinds = ", ".join(TransitionKind)
            raise ConfigError(f"transition kind must be one of {kinds}, got '{self.kind}'") from None
        if not isinstance(self.guard, Condition):
            raise ConfigError(f"a transition needs a guard condition, got {self.guard!r}")
        if self.target is None and self.kind is not TransitionKind.UNTIL:
            raise ConfigError(f"'{self.kind}' needs a target state (goto)")
        if self.target is not None and not _is_name(self.target):
            raise ConfigError(f"state names are identifiers, got {self.target!r}")
        if not (math.isfinite(self.dwell) and self.dwell >= 0):
            raise ConfigError(f"dwell time must be >= 0, got {self.dwell}")
        if self.dwell and (why := duration_problem("'for' duration", self.dwell)):
            raise ConfigError(why)
        if self.kind is TransitionKind.TIMEOUT:
            g = self.guard
            if not (isinstance(g, Compare) and g.signal == time_in_state and g.op is Comparator.GE):
                raise ConfigError("a timeout's guard is 'time >= T'")
            if why := duration_problem("timeout", g.threshold):
                raise ConfigError(why)

    def describe(self) -> str:
        """``until |Fz| >= 1 N``, ``timeout 5 s``: the reason recorded in the trace."""
        if self.kind is TransitionKind.TIMEOUT:
            s = f"timeout {format_si(self.guard.threshold, Dimension.TIME)}"  # type: ignore[attr-defined]
        else:
            s = f"{self.kind} {self.guard.describe()}"
        if self.dwell:
            s += f" for {format_si(self.dwell, Dimension.TIME)}"
        return s


def Until(guard: Condition, goto: str | None = None, dwell: float = 0.0) -> Transition:
    """``until guard [for dwell] [goto S]``: to S, or to the next state."""
    return Transition(TransitionKind.UNTIL, guard, goto, float(dwell))


def If(guard: Condition, goto: str, dwell: float = 0.0) -> Transition:
    """``if guard [for dwell] goto S``."""
    return Transition(TransitionKind.IF, guard, goto, float(dwell))


def Timeout(seconds: float, goto: str) -> Transition:
    """``timeout T goto S``: after T seconds in the state."""
    if why := duration_problem("timeout", float(seconds)):
        raise ConfigError(why)
    return Transition(TransitionKind.TIMEOUT, Compare(time_in_state, Comparator.GE, float(seconds)), goto)


@dataclass(frozen=True)
class State:
    """One state of the machine: a skill and its transitions, or a terminal."""

    name: str
    skill: Skill | None = None
    transitions: tuple[Transition, ...] = ()
    kind: StateKind = StateKind.SKILL

    def __post_init__(self) -> None:
        if not _is_name(self.name):
            raise ConfigError(f"state names are identifiers, got {self.name!r}")
        if isinstance(self.transitions, Transition):  # one guard, not wrapped in a tuple
            object.__setattr__(self, "transitions", (self.transitions,))
        try:
            object.__setattr__(self, "transitions", tuple(self.transitions))
        except TypeError:
            raise ConfigError(f"state '{self.name}': transitions are a sequence of Transition objects, got "
                              f"{self.transitions!r}") from None
        try:
            object.__setattr__(self, "kind", StateKind(self.kind))
        except ValueError:
            raise ConfigError(f"state '{self.name}': kind must be one of "
                              f"{', '.join(k.value for k in StateKind)}, got {self.kind!r}") from None
        for t in self.transitions:
            if not isinstance(t, Transition):
                raise ConfigError(f"state '{self.name}': transitions are Transition objects, got {t!r}")
        if self.kind is StateKind.SKILL:
            if not isinstance(self.skill, Skill):
                raise ConfigError(f"state '{self.name}' needs a skill")
        elif self.skill is not None or self.transitions:
            raise ConfigError(f"terminal state '{self.name}' takes no skill and no transitions")

    @property
    def terminal(self) -> bool:
        return self.kind is not StateKind.SKILL

    @property
    def has_until(self) -> bool:
        return any(t.kind is TransitionKind.UNTIL for t in self.transitions)

    @property
    def sequential(self) -> bool:
        """True when the state may continue to the next state in program order."""
        if self.terminal:
            return False
        if any(t.kind is TransitionKind.UNTIL and t.target is None for t in self.transitions):
            return True
        return (not self.has_until) and bool(self.skill and self.skill.completes)

    @property
    def label(self) -> str:
        """Per-variable modes as in Fig. 6's table (e.g. ``z:V x:VA ...``)."""
        return self.kind.value if self.terminal else self.skill.label  # type: ignore[union-attr]


def Success(name: str) -> State:
    """A terminal success state."""
    return State(name, kind=StateKind.SUCCESS)


def Failure(name: str) -> State:
    """A terminal failure state."""
    return State(name, kind=StateKind.FAILURE)


# ------------------------------------------------------------ structure check
@dataclass
class StateInfo:
    """What the structural check needs of one state; ``loc``/target locations
    are opaque (the parser passes (line, col), the API None)."""

    name: str
    kind: StateKind
    loc: AnyType = None
    #: (target name, location) of explicit transitions
    targets: list[tuple[str, AnyType]] | None = None
    #: may continue to the next state (None: unknown, e.g. the skill has errors)
    sequential: bool | None = False
    #: has any way out (transition or self-completing skill); None: unknown
    has_exit: bool | None = True
    #: the state did not parse: its transitions are unknown
    unknown: bool = False


def structure_problems(infos: Sequence[StateInfo], program_loc: AnyType = None
                       ) -> list[tuple[AnyType, str]]:
    """Duplicate names, undefined targets, dead ends, a missing next state,
    unreachable states, a missing success state: as (location, message)."""
    out: list[tuple[AnyType, str]] = []
    if not infos:
        return [(program_loc, "the program has no states")]
    names: dict[str, StateInfo] = {}
    for s in infos:
        if s.name in names:
            if not s.unknown:
                out.append((s.loc, f"duplicate state name '{s.name}'"))
        else:
            names[s.name] = s
    skill_states = [s for s in infos if s.kind is StateKind.SKILL]
    if infos[0].kind is not StateKind.SKILL and not infos[0].unknown:
        out.append((infos[0].loc, f"the first state '{infos[0].name}' is terminal: a program starts "
                    "with a skill state"))
    if not skill_states and not any(s.unknown for s in infos):
        out.append((program_loc, "the program has no skill state"))
    if not any(s.kind is StateKind.SUCCESS for s in infos) and not any(s.unknown for s in infos):
        out.append((program_loc, "the program has no success state"))
    any_unknown = any(s.unknown for s in infos)
    for k, s in enumerate(infos):
        if s.kind is not StateKind.SKILL or s.unknown:
            continue
        for tgt, loc in s.targets or ():
            if tgt not in names and "*" not in names:  # "*": a broken state of unknown name
                out.append((loc, f"transition to undefined state '{tgt}'"))
        if s.sequential and k == len(infos) - 1:
            out.append((s.loc, f"state '{s.name}' continues to the next state, but it is the last one"))
        if s.has_exit is False:
            out.append((s.loc, f"state '{s.name}' never ends: its skill does not complete on its own; "
                        "add an 'until', 'if' or 'timeout' guard"))
    if not any_unknown and infos and infos[0].kind is StateKind.SKILL:
        seen = {infos[0].name}
        todo = deque([0])
        index = {s.name: k for k, s in reversed(list(enumerate(infos)))}
        while todo:
            k = todo.popleft()
            s = infos[k]
            nxt: list[int] = []
            if s.kind is StateKind.SKILL:
                nxt += [index[t] for t, _ in (s.targets or ()) if t in index]
                if (s.sequential or s.sequential is None) and k + 1 < len(infos):
                    nxt.append(k + 1)
            for j in nxt:
                if infos[j].name not in seen:
                    seen.add(infos[j].name)
                    todo.append(j)
        for s in infos:
            if s.name not in seen:
                out.append((s.loc, f"state '{s.name}' is unreachable"))
    return out


def state_info(s: State) -> StateInfo:
    """StateInfo of an API-built state."""
    return StateInfo(
        name=s.name, kind=s.kind,
        targets=[(t.target, None) for t in s.transitions if t.target is not None],
        sequential=s.sequential,
        has_exit=True if s.terminal else bool(s.transitions) or bool(s.skill and s.skill.completes),
    )


@dataclass(frozen=True)
class Program:
    """A task program: a named state machine over the axes of a primary task.

    ``task``: the name of the controller task whose components the skills
    name without qualification (``"rel"``: the follower relative to the
    leader, (45)-(46)). ``poses``: the named poses MoveTo refers to.
    Building a Program validates it (ProgramError listing every problem).
    """

    name: str
    states: tuple[State, ...]
    poses: tuple[Pose, ...] = ()
    task: str = "rel"

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", tuple(self.states))
        object.__setattr__(self, "poses", tuple(sorted(self.poses, key=lambda p: getattr(p, "name", ""))))
        errs = self.problems()
        if errs:
            raise ProgramError(Diagnostic(None, 0, 0, f"program '{self.name}': {m}") for m in errs)

    def problems(self) -> list[str]:
        """Every structural problem (empty when valid)."""
        out: list[str] = []
        if not _is_name(self.name):
            out.append(f"program names are identifiers, got {self.name!r}")
        if not _is_name(self.task):
            out.append(f"task names are identifiers, got {self.task!r}")
        for s in self.states:
            if not isinstance(s, State):
                return out + [f"states are State objects, got {s!r}"]
        pose_names = [p.name for p in self.poses]
        for n in sorted({n for n in pose_names if pose_names.count(n) > 1}):
            out.append(f"duplicate pose name '{n}'")
        for s in self.states:
            if s.skill is None:
                continue
            for part in s.skill.parts():
                if isinstance(part, MoveTo) and part.pose not in pose_names:
                    out.append(f"state '{s.name}': MoveTo an undefined pose '{part.pose}'")
        for p in self.poses:
            out += [f"pose '{p.name}': {m}" for m in _named_twice([a for a, _ in (p.values or ())], self.task)]
        for s in self.states:
            if s.skill is None:
                continue
            named: list[str] = []
            for part in s.skill.parts():
                named += part.axes_named
                if isinstance(part, MoveTo) and part.pose in pose_names:
                    named += [a for a, _ in (self.pose(part.pose).values or ())]
            out += [f"state '{s.name}': {m} in one instruction" for m in _named_twice(named, self.task)]
        out += [m for _, m in structure_problems([state_info(s) for s in self.states])]
        return out

    # ------------------------------------------------------------ queries
    @property
    def initial(self) -> State:
        return self.states[0]

    def state(self, name: str) -> State:
        for s in self.states:
            if s.name == name:
                return s
        raise KeyError(name)

    def next_state(self, name: str) -> State | None:
        """The state after ``name`` in program order (None for the last)."""
        for k, s in enumerate(self.states):
            if s.name == name:
                return self.states[k + 1] if k + 1 < len(self.states) else None
        raise KeyError(name)

    def pose(self, name: str) -> Pose:
        for p in self.poses:
            if p.name == name:
                return p
        raise KeyError(name)

    def failure_states(self) -> list[State]:
        return [s for s in self.states if s.kind is StateKind.FAILURE]

    def mode_table(self) -> list[dict[str, str]]:
        """One row per skill state: axis -> mode letters (P/V/A/F), as Fig. 6's table.

        Axes not named by a state hold (``P``); MoveTo poses from the cell are
        listed under ``pose``.
        """
        rows = []
        for s in self.states:
            if s.terminal or s.skill is None:
                continue
            row: dict[str, str] = {"state": s.name}
            for part in s.skill.parts():
                row.update(_part_modes(part, self))
            rows.append(row)
        return rows


def _named_twice(names: Sequence[str], task: str) -> list[str]:
    """One message per axis named again, bare and qualified names resolved with ``task``."""
    seen: dict[str, str] = {}
    out = []
    for a in names:
        key = qualify(a, task)
        if key in seen:
            out.append(f"axis '{a}' is named twice{alias_note(seen[key], a, key)}")
        else:
            seen[key] = a
    return out


def _part_modes(part: Skill, program: Program) -> dict[str, str]:
    from forceskills.skills.vocabulary import Compliant, ForceBounded, Stop, _Along

    if isinstance(part, MoveTo):
        p = program.pose(part.pose)
        adm = {False: part.mass is not None, True: part.mass_rot is not None}
        if p.values:
            return {a: "P" + ("A" if adm[is_angular(a)] else "") for a, _ in p.values}
        return {"pose": f"P ({part.pose})"}
    if isinstance(part, _Along):
        a = part.axis
        return {a: "V" + ("A" if part.admittance_for(is_angular(a)) else "")}
    if isinstance(part, Compliant):
        return {a: "A" for a in part.axes}
    if isinstance(part, ForceBounded):
        a = part.axis
        return {a: "V" + ("A" if part.admittance_for(is_angular(a)) else "") + "F"}
    if isinstance(part, Stop):
        return {a: "V→0" for a in part.axes} if part.axes else {"others": "V→0"}
    return {"action": part.label}


def iter_guards(program: Program) -> Iterable[tuple[State, Transition]]:
    for s in program.states:
        for t in s.transitions:
            yield s, t


__all__ = [
    "Failure", "If", "Pose", "Program", "State", "StateInfo", "StateKind", "Success", "Timeout", "Transition",
    "TransitionKind", "Until", "duration_problem", "iter_guards", "pose_value_problem", "state_info",
    "structure_problems",
]
