"""Parameter schemas of the skills: every key is declared once, on the skill's field.

A skill field that the task language sets by key (``M``, ``F_min``, ``v_max``,
...) is declared with :func:`param`: its key, dimension (per axis kind where it
depends on it), value rule, default or "required", plausible magnitudes and
meaning. Relations between keys (M goes with D, F_min < F_max, |speed| <=
v_max) are :class:`Rule` objects in the skill class's ``RULES``.

Both sides read these declarations:

* the skill's constructor validates its values with :func:`check` and raises
  :class:`~forceskills.errors.ConfigError` on the first problem (Python API);
* the checker of the task language accepts keys, converts units and reports
  every :class:`Problem` at the key or value it names (``FILE:LINE:COL``).

The message of a problem is the same on both sides; the docs' parameter table
is generated from the same declarations
(:mod:`forceskills.skills.language_reference`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Iterable, Mapping

from forceskills.skills.units import DIMENSIONS, Dimension, implausible


class AxisKind(StrEnum):
    """Linear task components (x y z) or angular ones (phi theta psi)."""

    LINEAR = "linear"
    ANGULAR = "angular"

    @property
    def components(self) -> str:
        return "x y z" if self is AxisKind.LINEAR else "phi theta psi"


class ValueRule(StrEnum):
    """The sign a parameter's value must have (all values are finite)."""

    POSITIVE = "> 0"
    NONNEGATIVE = ">= 0"
    NONZERO = "nonzero"
    ANY = "any sign"

    @property
    def excludes_zero(self) -> bool:
        return self in (ValueRule.POSITIVE, ValueRule.NONZERO)


class Anchor(StrEnum):
    """Where the checker reports a problem: at the key, at its value, or at the skill's name."""

    KEY = "key"
    VALUE = "value"
    SKILL = "skill"


@dataclass(frozen=True)
class Problem:
    """One violated declaration: the message, and the key it is about (None: the skill)."""

    message: str
    key: str | None = None
    anchor: Anchor = Anchor.SKILL


_SPEC = "forceskills.parameter"


@dataclass(frozen=True)
class ParamSpec:
    """The declaration of one skill parameter (see :func:`param`)."""

    key: str
    dimension: Dimension | tuple[Dimension, Dimension]
    rule: ValueRule
    doc: str
    required: bool = False
    default: float | None = None
    #: the axis kind the parameter applies to (None: any)
    applies: AxisKind | None = None
    #: (lo, hi) narrowing the dimension's plausible magnitudes
    bounds: tuple[float, float] | None = None
    #: the one argument that may be written without its key (``MoveAlong z [75 mm/s]``)
    positional: bool = False
    #: what an unset (None) value means, for the docs
    default_doc: str = ""
    #: appended to the message of a zero value of a nonzero parameter
    zero_hint: str = ""
    #: the value must be a whole number (a priority level)
    integer: bool = False
    #: why the bounds are what they are, for a value outside them (instead of "a unit slip?")
    range_hint: str = ""
    #: the Python field (filled in from the dataclass)
    field: str = ""

    def dimension_on(self, kind: AxisKind | None) -> Dimension:
        """The dimension on axes of ``kind`` (a per-kind dimension reads linear when the kind is unknown)."""
        if isinstance(self.dimension, tuple):
            return self.dimension[1] if kind is AxisKind.ANGULAR else self.dimension[0]
        return self.dimension

    def plausible(self, kind: AxisKind | None) -> tuple[float, float]:
        """(lo, hi) magnitudes of this parameter in SI."""
        if self.bounds is not None:
            return self.bounds
        info = DIMENSIONS[self.dimension_on(kind)]
        return info.lo, info.hi

    def value_problem(self, skill: str, value: Any, kind: AxisKind | None) -> str | None:
        """Why ``value`` (SI) is not a valid value of this parameter, or None."""
        what = f"{skill} {self.key}"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{what} must be a finite number, got {value!r}"
        v = float(value)
        if self.integer:
            lo, hi = self.plausible(kind)
            if v != round(v) or not lo <= v <= hi:
                return f"out of range: {what} must be a whole number from {lo:g} to {hi:g}, got {v:g}"
            return None
        if self.rule is ValueRule.POSITIVE and not v > 0:
            return f"out of range: {what} must be positive, got {v:g}"
        if self.rule is ValueRule.NONNEGATIVE and not v >= 0:
            return f"out of range: {what} must be >= 0, got {v:g}"
        if self.rule is ValueRule.NONZERO and v == 0:
            hint = f" ({self.zero_hint})" if self.zero_hint else ""
            return f"out of range: {what} must not be zero{hint}"
        why = implausible(v, self.dimension_on(kind), self.rule.excludes_zero, self.plausible(kind))
        if why is not None and self.range_hint:
            lo, hi = self.plausible(kind)
            return f"out of range: {what} must be in [{lo:g}, {hi:g}] ({self.range_hint}), got {v:g}"
        return None if why is None else f"out of range: {what} {why}"


def param(key: str, dimension: Dimension | tuple[Dimension, Dimension], rule: ValueRule, doc: str, *,
          default: Any = dataclasses.MISSING, applies: AxisKind | None = None,
          bounds: tuple[float, float] | None = None, positional: bool = False, default_doc: str = "",
          zero_hint: str = "", integer: bool = False, range_hint: str = "") -> Any:
    """A dataclass field that is a skill parameter; without ``default`` it is required."""
    required = default is dataclasses.MISSING
    spec = ParamSpec(key, dimension, rule, doc, required, None if required else default, applies, bounds,
                     positional, default_doc, zero_hint, integer, range_hint)
    if required:
        return dataclasses.field(metadata={_SPEC: spec})
    return dataclasses.field(default=default, metadata={_SPEC: spec})


_CACHE: dict[type, tuple[ParamSpec, ...]] = {}


def parameters_of(cls: type) -> tuple[ParamSpec, ...]:
    """The parameters of a skill class, the most derived class's fields first."""
    got = _CACHE.get(cls)
    if got is None:
        def depth(name: str) -> int:  # 0: declared by cls itself, 1: by its first base, ...
            return next(k for k, c in enumerate(cls.__mro__) if name in c.__dict__.get("__annotations__", {}))

        specs = [dataclasses.replace(f.metadata[_SPEC], field=f.name)
                 for f in dataclasses.fields(cls) if _SPEC in f.metadata]
        got = tuple(sorted(specs, key=lambda s: depth(s.field)))
        _CACHE[cls] = got
    return got


# ------------------------------------------------------------------ rules
class Rule:
    """A relation between parameters of one skill. ``presence`` rules are checked
    with the values' own rules; the others only once those all hold."""

    presence = False

    def problems(self, skill: str, values: Mapping[str, float], kinds: frozenset[AxisKind] | None,
                 specs: Mapping[str, ParamSpec]) -> list[Problem]:  # pragma: no cover - abstract
        raise NotImplementedError

    def keys(self, kind: AxisKind | None = None) -> tuple[str, ...]:  # pragma: no cover - abstract
        """The keys the rule relates (on axes of ``kind``; None: any)."""
        raise NotImplementedError

    def describe(self, kind: AxisKind | None = None) -> str:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Together(Rule):
    """Both keys or neither (admittance M and D)."""

    a: str
    b: str
    presence = True

    def problems(self, skill: str, values: Mapping[str, float], kinds: frozenset[AxisKind] | None,
                 specs: Mapping[str, ParamSpec]) -> list[Problem]:
        if (self.a in values) == (self.b in values):
            return []
        have, miss = (self.a, self.b) if self.a in values else (self.b, self.a)
        return [Problem(f"{skill}: {have} needs {miss} too (admittance {self.a} and {self.b} go together)",
                        have, Anchor.KEY)]

    def keys(self, kind: AxisKind | None = None) -> tuple[str, ...]:
        return (self.a, self.b)

    def describe(self, kind: AxisKind | None = None) -> str:
        return f"`{self.a}` and `{self.b}` together"


@dataclass(frozen=True)
class RequiredOn(Rule):
    """The keys are required when the skill names axes of ``kind``."""

    kind: AxisKind
    required: tuple[str, ...]
    presence = True

    def problems(self, skill: str, values: Mapping[str, float], kinds: frozenset[AxisKind] | None,
                 specs: Mapping[str, ParamSpec]) -> list[Problem]:
        if kinds is None or self.kind not in kinds or all(k in values for k in self.required):
            return []
        need = " and ".join(f"{k} ({DIMENSIONS[specs[k].dimension_on(self.kind)].symbol})"
                            for k in self.required)
        return [Problem(f"{skill} on {self.kind} axes needs {need}")]

    def keys(self, kind: AxisKind | None = None) -> tuple[str, ...]:  # type: ignore[override]
        return self.required

    def describe(self, kind: AxisKind | None = None) -> str:
        return " and ".join(f"`{k}`" for k in self.required) + f" required on {self.kind} axes"


@dataclass(frozen=True)
class Ordered(Rule):
    """``low < high`` (``strict``) or ``low <= high``; reported at ``high``."""

    low: str
    high: str
    strict: bool = True

    def problems(self, skill: str, values: Mapping[str, float], kinds: frozenset[AxisKind] | None,
                 specs: Mapping[str, ParamSpec]) -> list[Problem]:
        if self.low not in values or self.high not in values:
            return []
        lo, hi = values[self.low], values[self.high]
        if lo < hi or (not self.strict and lo == hi):
            return []
        return [Problem(f"out of range: {skill} needs {self.low} {'<' if self.strict else '<='} {self.high}, "
                        f"got [{lo:g}, {hi:g}]", self.high, Anchor.VALUE)]

    def keys(self, kind: AxisKind | None = None) -> tuple[str, ...]:
        return (self.low, self.high)

    def describe(self, kind: AxisKind | None = None) -> str:
        return f"`{self.low}` {'<' if self.strict else '≤'} `{self.high}`"


@dataclass(frozen=True)
class WithinLimit(Rule):
    """``|key| <= limit``, the limit key per axis kind (linear, angular); reported at the limit."""

    key: str
    limit: tuple[str, str]

    def problems(self, skill: str, values: Mapping[str, float], kinds: frozenset[AxisKind] | None,
                 specs: Mapping[str, ParamSpec]) -> list[Problem]:
        out = []
        for kind, lim in zip(AxisKind, self.limit, strict=True):
            if (kinds is None or kind in kinds) and self.key in values and lim in values \
                    and abs(values[self.key]) > values[lim]:
                v = abs(values[self.key])
                msg = f"out of range: {skill} {self.key} {v:g} exceeds {lim} {values[lim]:g}"
                out.append(Problem(msg, lim, Anchor.VALUE))
        return out

    def keys(self, kind: AxisKind | None = None) -> tuple[str, ...]:
        if kind is None:
            return (self.key, *self.limit)
        return (self.key, self.limit[1] if kind is AxisKind.ANGULAR else self.limit[0])

    def describe(self, kind: AxisKind | None = None) -> str:
        if kind is None:
            return f"|`{self.key}`| ≤ `{self.limit[0]}` (`{self.limit[1]}` on angular axes)"
        return f"|`{self.key}`| ≤ `{self.keys(kind)[1]}`"


def check(skill: str, specs: Iterable[ParamSpec], rules: Iterable[Rule], values: Mapping[str, Any],
          kinds: frozenset[AxisKind] | None) -> list[Problem]:
    """Every problem of ``values`` (key -> SI value; absent or None: not given).

    ``kinds``: the axis kinds the skill names (None: not known before binding,
    e.g. a MoveTo pose from the cell). The values' own rules and the presence
    rules are checked first; the relations between values only when those hold.
    """
    by_key = {s.key: s for s in specs}
    given = {k: v for k, v in values.items() if v is not None}
    kind = next(iter(kinds)) if kinds is not None and len(kinds) == 1 else None
    out: list[Problem] = []
    for key, v in given.items():
        spec = by_key[key]
        if spec.applies is not None and kinds is not None and spec.applies not in kinds:
            out.append(Problem(f"{skill}: {key} applies to {spec.applies} axes ({spec.applies.components}), "
                               "and none is named", key, Anchor.KEY))
            continue
        msg = spec.value_problem(skill, v, spec.applies or kind)
        if msg is not None:
            out.append(Problem(msg, key, Anchor.VALUE))
    rules = tuple(rules)
    for r in rules:
        if r.presence:
            out += r.problems(skill, given, kinds, by_key)
    if out:
        return out
    for r in rules:
        if not r.presence:
            out += r.problems(skill, given, kinds, by_key)
    return out


__all__ = [
    "Anchor", "AxisKind", "Ordered", "ParamSpec", "Problem", "RequiredOn", "Rule", "Together", "ValueRule",
    "WithinLimit", "check", "param", "parameters_of",
]
