"""Guards: the conditions that end a skill or switch state (sections 4.4, 6.2, 7.2).

A guard compares one *signal* of the current control cycle with a threshold:

* the estimated wrench µ per task axis: ``Fx Fy Fz`` on ``x y z`` and
  ``Tx Ty Tz`` on ``phi theta psi`` (µ is the force/torque the environment
  applies to the robot, in the task frame: pressing along +z gives µ_z < 0,
  so a pressing force is best tested as ``|Fz| >= 1 N``);
* norms ``|F|`` (linear components of the primary task) and ``|T|``
  (angular components), and absolute values ``|Fz|``, ``|z|`` ...;
* task positions ``z`` and velocities ``dot(z)`` (task state x, ẋ of the
  controller, SI units);
* ``time``: seconds elapsed in the current state.

Conditions combine with ``and``/``or`` (Python: ``&``/``|``). Hysteresis, as
in the insertion of 6.3 (1 N up, 0.5 N down), is written with two guards in
two states: ``until |Fz| >= 1 N`` into *Stopping motion* and
``if |Fz| < 0.5 N goto insert`` out of it (see ``docs/skills.md``).

The data classes below are what a :class:`~forceskills.skills.program.Program`
holds (compared by value, SI floats). :func:`compile_condition` turns one into
a closure over controller axis indices when the program is bound: evaluating
it per cycle is a few float comparisons, no allocation of arrays, no raising.
A NaN signal (unknown wrench) makes every comparison false.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, replace
from typing import Callable, Iterator, Sequence

from forceskills.errors import ConfigError
from forceskills.skills.axes import WRENCH_OF, axis_problem, component, is_angular
from forceskills.skills.units import format_si

SIGNAL_KINDS = ("wrench", "force_norm", "torque_norm", "position", "velocity", "time")
OPERATORS: dict[str, Callable[[float, float], bool]] = {
    ">=": operator.ge, "<=": operator.le, ">": operator.gt, "<": operator.lt,
}


class Condition:
    """Base of guard conditions: combine with ``&`` (and) and ``|`` (or)."""

    def __and__(self, other: "Condition") -> "AllOf":
        return AllOf(_flatten(AllOf, self) + _flatten(AllOf, other))

    def __or__(self, other: "Condition") -> "AnyOf":
        return AnyOf(_flatten(AnyOf, self) + _flatten(AnyOf, other))

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def comparisons(self) -> Iterator["Compare"]:  # pragma: no cover - abstract
        raise NotImplementedError


def _flatten(kind: type, c: Condition) -> tuple[Condition, ...]:
    if not isinstance(c, Condition):
        raise ConfigError(f"guards combine conditions, got {c!r}")
    return c.terms if isinstance(c, kind) else (c,)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Signal:
    """One quantity of the control cycle that a guard can test (SI units).

    ``kind``: ``wrench`` (µ on ``axis``), ``force_norm``, ``torque_norm``,
    ``position`` (x on ``axis``), ``velocity`` (ẋ on ``axis``) or ``time``
    (elapsed in the state). ``absolute`` tests the magnitude.
    """

    kind: str
    axis: str | None = None
    absolute: bool = False

    def __post_init__(self) -> None:
        if self.kind not in SIGNAL_KINDS:
            raise ConfigError(f"unknown signal kind '{self.kind}'; kinds: {', '.join(SIGNAL_KINDS)}")
        needs_axis = self.kind in ("wrench", "position", "velocity")
        if needs_axis:
            p = axis_problem(self.axis) if self.axis is not None else f"signal '{self.kind}' needs an axis"
            if p:
                raise ConfigError(p)
        elif self.axis is not None:
            raise ConfigError(f"signal '{self.kind}' takes no axis")
        if self.kind in ("force_norm", "torque_norm") and self.absolute:
            object.__setattr__(self, "absolute", False)  # a norm is its own magnitude

    @property
    def dimension(self) -> str:
        """The unit dimension of the signal (for threshold checks and messages)."""
        ang = self.axis is not None and is_angular(self.axis)
        return {
            "wrench": "torque" if ang else "force",
            "force_norm": "force",
            "torque_norm": "torque",
            "position": "angle" if ang else "length",
            "velocity": "angular speed" if ang else "speed",
            "time": "time",
        }[self.kind]

    @property
    def nonnegative(self) -> bool:
        """True when the signal can never be negative (norms, magnitudes, time)."""
        return self.absolute or self.kind in ("force_norm", "torque_norm", "time")

    def describe(self) -> str:
        """The signal as the task language writes it: ``|Fz|``, ``F(arm.z)``, ``dot(z)``."""
        a = self.axis or ""
        if self.kind == "wrench":
            s = WRENCH_OF[a] if "." not in a else f"{'T' if is_angular(a) else 'F'}({a})"
        elif self.kind == "force_norm":
            return "|F|"
        elif self.kind == "torque_norm":
            return "|T|"
        elif self.kind == "position":
            s = a
        elif self.kind == "velocity":
            s = f"dot({a})"
        else:
            s = "time"
        return f"|{s}|" if self.absolute else s

    def __abs__(self) -> "Signal":
        return replace(self, absolute=True)

    def _cmp(self, op: str, other: float) -> "Compare":
        return Compare(self, op, float(other))

    def __ge__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(">=", other)

    def __gt__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(">", other)

    def __le__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp("<=", other)

    def __lt__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp("<", other)


@dataclass(frozen=True)
class Compare(Condition):
    """``signal op threshold`` with op in ``>= <= > <`` (threshold in SI units)."""

    signal: Signal
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in OPERATORS:
            raise ConfigError(f"unknown comparison '{self.op}'; use one of {' '.join(OPERATORS)}")
        if not math.isfinite(self.threshold):
            raise ConfigError(f"guard threshold must be finite, got {self.threshold}")

    def describe(self) -> str:
        return f"{self.signal.describe()} {self.op} {format_si(self.threshold, self.signal.dimension)}"

    def comparisons(self) -> Iterator["Compare"]:
        yield self


@dataclass(frozen=True)
class AllOf(Condition):
    """Every term holds (``and``)."""

    terms: tuple[Condition, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", tuple(self.terms))
        if not self.terms:
            raise ConfigError("'and' needs at least one condition")

    def describe(self) -> str:
        return " and ".join(_paren(t) for t in self.terms)

    def comparisons(self) -> Iterator[Compare]:
        for t in self.terms:
            yield from t.comparisons()


@dataclass(frozen=True)
class AnyOf(Condition):
    """At least one term holds (``or``)."""

    terms: tuple[Condition, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", tuple(self.terms))
        if not self.terms:
            raise ConfigError("'or' needs at least one condition")

    def describe(self) -> str:
        return " or ".join(_paren(t) for t in self.terms)

    def comparisons(self) -> Iterator[Compare]:
        for t in self.terms:
            yield from t.comparisons()


def _paren(c: Condition) -> str:
    return f"({c.describe()})" if isinstance(c, (AllOf, AnyOf)) else c.describe()


# --------------------------------------------------------------- vocabulary
Fx = Signal("wrench", "x")
Fy = Signal("wrench", "y")
Fz = Signal("wrench", "z")
Tx = Signal("wrench", "phi")
Ty = Signal("wrench", "theta")
Tz = Signal("wrench", "psi")
F_norm = Signal("force_norm")
T_norm = Signal("torque_norm")
time_in_state = Signal("time")


def F(axis: str) -> Signal:
    """Wrench component on a linear axis (``F("rel.z")``)."""
    if is_angular(axis):
        raise ConfigError(f"F({axis}): '{component(axis)}' is angular, use T({axis})")
    return Signal("wrench", axis)


def T(axis: str) -> Signal:
    """Wrench (torque) component on an angular axis (``T("psi")``)."""
    if not is_angular(axis):
        raise ConfigError(f"T({axis}): '{component(axis)}' is linear, use F({axis})")
    return Signal("wrench", axis)


def pos(axis: str) -> Signal:
    """Task position of an axis (m or rad)."""
    return Signal("position", axis)


def vel(axis: str) -> Signal:
    """Task velocity of an axis (m/s or rad/s; Euler rates for angles)."""
    return Signal("velocity", axis)


# -------------------------------------------------------------- compilation
class GuardInputs:
    """What compiled guards read each cycle: µ, the controller's x and ẋ, time in state."""

    __slots__ = ("mu", "x", "xdot", "t")

    def __init__(self, mu: Sequence[float], x: Sequence[float], xdot: Sequence[float]) -> None:
        self.mu = mu
        self.x = x
        self.xdot = xdot
        self.t = 0.0


Compiled = Callable[[GuardInputs], bool]


def _norm_getter(idx: tuple[int, ...]) -> Callable[[GuardInputs], float]:
    def get(s: GuardInputs) -> float:
        mu = s.mu
        acc = 0.0
        for j in idx:
            acc += mu[j] * mu[j]
        return math.sqrt(acc)

    return get


def compile_signal(sig: Signal, resolve: Callable[[str], int], linear: tuple[int, ...],
                   angular: tuple[int, ...]) -> Callable[[GuardInputs], float]:
    """A getter for one signal: controller indices are resolved once, here."""
    if sig.kind == "time":
        return lambda s: s.t
    if sig.kind == "force_norm":
        if not linear:
            raise ConfigError("|F| needs linear axes (x y z) in the primary task")
        return _norm_getter(linear)
    if sig.kind == "torque_norm":
        if not angular:
            raise ConfigError("|T| needs angular axes (phi theta psi) in the primary task")
        return _norm_getter(angular)
    i = resolve(sig.axis)  # type: ignore[arg-type]
    field_name = {"wrench": "mu", "position": "x", "velocity": "xdot"}[sig.kind]
    if field_name == "mu":
        return (lambda s: abs(s.mu[i])) if sig.absolute else (lambda s: s.mu[i])
    if field_name == "x":
        return (lambda s: abs(s.x[i])) if sig.absolute else (lambda s: s.x[i])
    return (lambda s: abs(s.xdot[i])) if sig.absolute else (lambda s: s.xdot[i])


def compile_condition(cond: Condition, resolve: Callable[[str], int], linear: tuple[int, ...] = (),
                      angular: tuple[int, ...] = ()) -> Compiled:
    """Closure evaluating ``cond`` on :class:`GuardInputs` (bind time; raises ConfigError
    for axes the controller does not have)."""
    if isinstance(cond, Compare):
        get = compile_signal(cond.signal, resolve, linear, angular)
        op = OPERATORS[cond.op]
        thr = cond.threshold
        return lambda s: bool(op(get(s), thr))
    if isinstance(cond, (AllOf, AnyOf)):
        fs = tuple(compile_condition(t, resolve, linear, angular) for t in cond.terms)
        if isinstance(cond, AllOf):
            def all_of(s: GuardInputs) -> bool:
                for f in fs:
                    if not f(s):
                        return False
                return True

            return all_of

        def any_of(s: GuardInputs) -> bool:
            for f in fs:
                if f(s):
                    return True
            return False

        return any_of
    raise ConfigError(f"not a guard condition: {cond!r}")


def needs_kinematics(cond: Condition) -> bool:
    """True when the condition reads task positions or velocities."""
    return any(c.signal.kind in ("position", "velocity") for c in cond.comparisons())


__all__ = [
    "AllOf", "AnyOf", "Compare", "Condition", "F", "F_norm", "Fx", "Fy", "Fz", "GuardInputs", "OPERATORS",
    "SIGNAL_KINDS", "Signal", "T", "T_norm", "Tx", "Ty", "Tz", "compile_condition", "compile_signal",
    "needs_kinematics", "pos", "time_in_state", "vel",
]
