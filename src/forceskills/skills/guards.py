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
from enum import StrEnum
from typing import Callable, Iterator, Sequence

import numpy as np

from forceskills.errors import ConfigError
from forceskills.skills.axes import WRENCH_OF, axis_problem, component, is_angular
from forceskills.skills.units import Dimension, format_si, implausible


class SignalKind(StrEnum):
    """What a guard reads of the control cycle."""

    WRENCH = "wrench"
    FORCE_NORM = "force_norm"
    TORQUE_NORM = "torque_norm"
    POSITION = "position"
    VELOCITY = "velocity"
    TIME = "time"

    @property
    def needs_axis(self) -> bool:
        return self in (SignalKind.WRENCH, SignalKind.POSITION, SignalKind.VELOCITY)


class Comparator(StrEnum):
    """The comparisons of a guard."""

    GE = ">="
    LE = "<="
    GT = ">"
    LT = "<"


OPERATORS: dict[Comparator, Callable[[float, float], bool]] = {
    Comparator.GE: operator.ge, Comparator.LE: operator.le,
    Comparator.GT: operator.gt, Comparator.LT: operator.lt,
}


class Condition:
    """Base of guard conditions: combine with ``&`` (and) and ``|`` (or)."""

    def __and__(self, other: "Condition") -> "AllOf":
        return AllOf(_flatten(AllOf, self) + _flatten(AllOf, other))

    def __bool__(self) -> bool:
        # Python's `and`/`or` would keep one side without a word: `(|Fz| >= 1) and (time >= 0.1)` was
        # the time alone
        raise TypeError(f"a guard condition ({self.describe()}) is not true or false by itself: combine "
                        "conditions with & and |, not 'and' and 'or'")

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

    kind: SignalKind
    axis: str | None = None
    absolute: bool = False

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", SignalKind(self.kind))
        except ValueError:
            raise ConfigError(f"unknown signal kind '{self.kind}'; kinds: {', '.join(SignalKind)}") from None
        if self.kind.needs_axis:
            p = axis_problem(self.axis) if self.axis is not None else f"signal '{self.kind}' needs an axis"
            if p:
                raise ConfigError(p)
        elif self.axis is not None:
            raise ConfigError(f"signal '{self.kind}' takes no axis")
        if self.kind in (SignalKind.FORCE_NORM, SignalKind.TORQUE_NORM) and self.absolute:
            object.__setattr__(self, "absolute", False)  # a norm is its own magnitude

    @property
    def dimension(self) -> Dimension:
        """The unit dimension of the signal (for threshold checks and messages)."""
        ang = self.axis is not None and is_angular(self.axis)
        return {
            SignalKind.WRENCH: Dimension.TORQUE if ang else Dimension.FORCE,
            SignalKind.FORCE_NORM: Dimension.FORCE,
            SignalKind.TORQUE_NORM: Dimension.TORQUE,
            SignalKind.POSITION: Dimension.ANGLE if ang else Dimension.LENGTH,
            SignalKind.VELOCITY: Dimension.ANGULAR_SPEED if ang else Dimension.SPEED,
            SignalKind.TIME: Dimension.TIME,
        }[self.kind]

    @property
    def nonnegative(self) -> bool:
        """True when the signal can never be negative (norms, magnitudes, time)."""
        return self.absolute or self.kind in (SignalKind.FORCE_NORM, SignalKind.TORQUE_NORM, SignalKind.TIME)

    def describe(self) -> str:
        """The signal as the task language writes it: ``|Fz|``, ``F(arm.z)``, ``dot(z)``."""
        a = self.axis or ""
        if self.kind is SignalKind.WRENCH:
            s = WRENCH_OF[a] if "." not in a else f"{'T' if is_angular(a) else 'F'}({a})"
        elif self.kind is SignalKind.FORCE_NORM:
            return "|F|"
        elif self.kind is SignalKind.TORQUE_NORM:
            return "|T|"
        elif self.kind is SignalKind.POSITION:
            s = a
        elif self.kind is SignalKind.VELOCITY:
            s = f"dot({a})"
        else:
            s = "time"
        return f"|{s}|" if self.absolute else s

    def __abs__(self) -> "Signal":
        return replace(self, absolute=True)

    def _cmp(self, op: Comparator, other: float) -> "Compare":
        return Compare(self, op, float(other))

    def __ge__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(Comparator.GE, other)

    def __gt__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(Comparator.GT, other)

    def __le__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(Comparator.LE, other)

    def __lt__(self, other: float) -> "Compare":  # type: ignore[override]
        return self._cmp(Comparator.LT, other)


@dataclass(frozen=True)
class Compare(Condition):
    """``signal op threshold`` with op in ``>= <= > <`` (threshold in SI units)."""

    signal: Signal
    op: Comparator
    threshold: float

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "op", Comparator(self.op))
        except ValueError:
            raise ConfigError(f"unknown comparison '{self.op}'; use one of {' '.join(Comparator)}") from None
        if not math.isfinite(self.threshold):
            raise ConfigError(f"guard threshold must be finite, got {self.threshold}")
        problem = threshold_problem(self.signal, self.op, self.threshold)
        if problem:
            raise ConfigError(problem)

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


def threshold_problem(signal: Signal, op: Comparator, threshold: float) -> str | None:
    """Why ``signal op threshold`` is not a sensible guard, or None: a threshold
    beyond the plausible magnitudes of the signal's dimension, or a negative one
    on a signal that is never negative."""
    why = implausible(threshold, signal.dimension, nonzero=False)
    if why:
        return f"out of range: the threshold of {signal.describe()} {why}"
    if signal.nonnegative and threshold < 0:
        verdict = "always" if str(op)[0] == ">" else "never"
        return (f"out of range: {signal.describe()} is never negative, the threshold {threshold:g} makes the "
                f"guard {verdict} true")
    return None


def _paren(c: Condition) -> str:
    return f"({c.describe()})" if isinstance(c, (AllOf, AnyOf)) else c.describe()


# --------------------------------------------------------------- vocabulary
Fx = Signal(SignalKind.WRENCH, "x")
Fy = Signal(SignalKind.WRENCH, "y")
Fz = Signal(SignalKind.WRENCH, "z")
Tx = Signal(SignalKind.WRENCH, "phi")
Ty = Signal(SignalKind.WRENCH, "theta")
Tz = Signal(SignalKind.WRENCH, "psi")
F_norm = Signal(SignalKind.FORCE_NORM)
T_norm = Signal(SignalKind.TORQUE_NORM)
time_in_state = Signal(SignalKind.TIME)


def F(axis: str) -> Signal:
    """Wrench component on a linear axis (``F("rel.z")``)."""
    if is_angular(axis):
        raise ConfigError(f"F({axis}): '{component(axis)}' is angular, use T({axis})")
    return Signal(SignalKind.WRENCH, axis)


def T(axis: str) -> Signal:
    """Wrench (torque) component on an angular axis (``T("psi")``)."""
    if not is_angular(axis):
        raise ConfigError(f"T({axis}): '{component(axis)}' is linear, use F({axis})")
    return Signal(SignalKind.WRENCH, axis)


def pos(axis: str) -> Signal:
    """Task position of an axis (m or rad)."""
    return Signal(SignalKind.POSITION, axis)


def vel(axis: str) -> Signal:
    """Task velocity of an axis (m/s or rad/s; Euler rates for angles)."""
    return Signal(SignalKind.VELOCITY, axis)


# -------------------------------------------------------------- compilation
class GuardInputs:
    """What compiled guards read each cycle: µ, the controller's x and ẋ, time in state."""

    __slots__ = ("mu", "x", "xdot", "t")

    def __init__(self, mu: Sequence[float] | np.ndarray, x: Sequence[float] | np.ndarray,
                 xdot: Sequence[float] | np.ndarray) -> None:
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
    if sig.kind is SignalKind.TIME:
        return lambda s: s.t
    if sig.kind is SignalKind.FORCE_NORM:
        if not linear:
            raise ConfigError("|F| needs linear axes (x y z) in the primary task")
        return _norm_getter(linear)
    if sig.kind is SignalKind.TORQUE_NORM:
        if not angular:
            raise ConfigError("|T| needs angular axes (phi theta psi) in the primary task")
        return _norm_getter(angular)
    i = resolve(sig.axis)  # type: ignore[arg-type]
    field_name = {SignalKind.WRENCH: "mu", SignalKind.POSITION: "x", SignalKind.VELOCITY: "xdot"}[sig.kind]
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
    return any(c.signal.kind in (SignalKind.POSITION, SignalKind.VELOCITY) for c in cond.comparisons())


__all__ = [
    "AllOf", "AnyOf", "Comparator", "Compare", "Condition", "F", "F_norm", "Fx", "Fy", "Fz", "GuardInputs",
    "OPERATORS", "Signal", "SignalKind", "T", "T_norm", "Tx", "Ty", "Tz", "compile_condition",
    "compile_signal", "needs_kinematics", "pos", "threshold_problem", "time_in_state", "vel",
]
