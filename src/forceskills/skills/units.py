"""Units of the task-level language, converted to SI at the edge (docs/conventions.md, "Units").

Every physical quantity in a ``.task`` file carries a unit; the parser turns
``75 mm/s`` into ``0.075`` (m/s) with :func:`si` and never lets a unit
through to the skills, the executor or the controller. The Python API uses the
same function, so a program written both ways holds bit-identical floats
(``si(75, "mm/s") == 75 * 1e-3``).

Each unit belongs to one *dimension*; a value is accepted only where its
dimension is expected (a force where a speed belongs is an error). The
dimensions follow the controller's axis kinds: linear axes (x, y, z) take
lengths, speeds, forces, N·s/m ...; angular axes (phi, theta, psi) take
angles, angular speeds, torques, N·m·s/rad ... (paper sections 4.1, 6.3, 7.3
state M_rot in kg·m²/rad and D_rot in N·m·s/rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

from forceskills.errors import ConfigError


class Dimension(StrEnum):
    """The physical dimensions of the language's quantities (a closed set)."""

    LENGTH = "length"
    ANGLE = "angle"
    SPEED = "speed"
    ANGULAR_SPEED = "angular speed"
    ACCELERATION = "acceleration"
    ANGULAR_ACCELERATION = "angular acceleration"
    JERK = "jerk"
    ANGULAR_JERK = "angular jerk"
    FORCE = "force"
    TORQUE = "torque"
    MASS = "mass"
    INERTIA = "inertia"
    DAMPING = "damping"
    ROTATIONAL_DAMPING = "rotational damping"
    STIFFNESS = "stiffness"
    ROTATIONAL_STIFFNESS = "rotational stiffness"
    TIME = "time"
    NUMBER = "number"


@dataclass(frozen=True)
class Unit:
    """One spelling of a unit: ``value_SI = value * factor``."""

    symbol: str
    factor: float
    dimension: Dimension


class DimensionInfo(NamedTuple):
    """How a dimension is written and which magnitudes are plausible for it (SI).

    ``hi`` bounds the magnitude of every quantity of the dimension; ``lo`` bounds
    from below the magnitude of the quantities that must not be zero (a mass, a
    damping, a limit, a duration, a nonzero speed): a value beyond either is a
    unit slip or a typo, not a program for a robot arm."""

    symbol: str
    description: str
    lo: float
    hi: float


#: dimension -> SI symbol (for messages), description, plausible magnitudes
DIMENSIONS: dict[Dimension, DimensionInfo] = {
    Dimension.LENGTH: DimensionInfo("m", "a length", 1e-6, 10.0),
    Dimension.ANGLE: DimensionInfo("rad", "an angle", 1e-6, 100.0),
    Dimension.SPEED: DimensionInfo("m/s", "a speed", 1e-6, 10.0),
    Dimension.ANGULAR_SPEED: DimensionInfo("rad/s", "an angular speed", 1e-6, 100.0),
    Dimension.ACCELERATION: DimensionInfo("m/s2", "an acceleration", 1e-6, 1e3),
    Dimension.ANGULAR_ACCELERATION: DimensionInfo("rad/s2", "an angular acceleration", 1e-6, 1e4),
    Dimension.JERK: DimensionInfo("m/s3", "a jerk", 1e-6, 1e6),
    Dimension.ANGULAR_JERK: DimensionInfo("rad/s3", "an angular jerk", 1e-6, 1e7),
    Dimension.FORCE: DimensionInfo("N", "a force", 1e-6, 1e4),
    Dimension.TORQUE: DimensionInfo("Nm", "a torque", 1e-6, 1e3),
    Dimension.MASS: DimensionInfo("kg", "a mass", 1e-3, 1e4),
    Dimension.INERTIA: DimensionInfo("kgm2/rad", "a rotational inertia", 1e-5, 1e3),
    Dimension.DAMPING: DimensionInfo("Ns/m", "a damping", 1e-3, 1e6),
    Dimension.ROTATIONAL_DAMPING: DimensionInfo("Nms/rad", "a rotational damping", 1e-4, 1e5),
    Dimension.STIFFNESS: DimensionInfo("N/m", "a stiffness", 1e-2, 1e9),
    Dimension.ROTATIONAL_STIFFNESS: DimensionInfo("Nm/rad", "a rotational stiffness", 1e-4, 1e7),
    Dimension.TIME: DimensionInfo("s", "a time", 1e-4, 1e6),
    Dimension.NUMBER: DimensionInfo("", "a plain number", 1e-6, 1e12),
}

_DEG = math.pi / 180.0

#: canonical spellings, in the order of the units table of docs/language.md
_CANONICAL: tuple[Unit, ...] = (
    Unit("mm", 1e-3, Dimension.LENGTH),
    Unit("cm", 1e-2, Dimension.LENGTH),
    Unit("m", 1.0, Dimension.LENGTH),
    Unit("deg", _DEG, Dimension.ANGLE),
    Unit("rad", 1.0, Dimension.ANGLE),
    Unit("mm/s", 1e-3, Dimension.SPEED),
    Unit("m/s", 1.0, Dimension.SPEED),
    Unit("deg/s", _DEG, Dimension.ANGULAR_SPEED),
    Unit("rad/s", 1.0, Dimension.ANGULAR_SPEED),
    Unit("mm/s2", 1e-3, Dimension.ACCELERATION),
    Unit("m/s2", 1.0, Dimension.ACCELERATION),
    Unit("deg/s2", _DEG, Dimension.ANGULAR_ACCELERATION),
    Unit("rad/s2", 1.0, Dimension.ANGULAR_ACCELERATION),
    Unit("mm/s3", 1e-3, Dimension.JERK),
    Unit("m/s3", 1.0, Dimension.JERK),
    Unit("deg/s3", _DEG, Dimension.ANGULAR_JERK),
    Unit("rad/s3", 1.0, Dimension.ANGULAR_JERK),
    Unit("N", 1.0, Dimension.FORCE),
    Unit("Nm", 1.0, Dimension.TORQUE),
    Unit("kg", 1.0, Dimension.MASS),
    Unit("g", 1e-3, Dimension.MASS),
    Unit("kgm2/rad", 1.0, Dimension.INERTIA),
    Unit("Ns/m", 1.0, Dimension.DAMPING),
    Unit("Nms/rad", 1.0, Dimension.ROTATIONAL_DAMPING),
    Unit("N/m", 1.0, Dimension.STIFFNESS),
    Unit("N/mm", 1e3, Dimension.STIFFNESS),
    Unit("Nm/rad", 1.0, Dimension.ROTATIONAL_STIFFNESS),
    Unit("s", 1.0, Dimension.TIME),
    Unit("ms", 1e-3, Dimension.TIME),
)

#: accepted alternative spellings (typographic forms of the same unit)
_ALIASES: dict[str, str] = {
    "kg·m²/rad": "kgm2/rad",
    "kgm²/rad": "kgm2/rad",
    "N·s/m": "Ns/m",
    "N·m·s/rad": "Nms/rad",
    "N·m": "Nm",
    "N·m/rad": "Nm/rad",
    "m/s²": "m/s2",
    "mm/s²": "mm/s2",
    "rad/s²": "rad/s2",
    "deg/s²": "deg/s2",
    "m/s³": "m/s3",
    "mm/s³": "mm/s3",
    "rad/s³": "rad/s3",
    "deg/s³": "deg/s3",
}

UNITS: dict[str, Unit] = {u.symbol: u for u in _CANONICAL}
for _alias, _target in _ALIASES.items():
    UNITS[_alias] = Unit(_alias, UNITS[_target].factor, UNITS[_target].dimension)


def units_of(dimension: Dimension) -> tuple[str, ...]:
    """Canonical spellings of the units of one dimension (for messages)."""
    return tuple(u.symbol for u in _CANONICAL if u.dimension == dimension)


def describe_dimension(dimension: Dimension) -> str:
    """'a speed (mm/s, m/s)': the dimension with its units, for error messages."""
    desc = DIMENSIONS[dimension].description
    us = units_of(dimension)
    return f"{desc} ({', '.join(us)})" if us else desc


def lookup(symbol: str) -> Unit | None:
    """The unit spelled ``symbol``, or None."""
    return UNITS.get(symbol)


def si(value: float, unit: str) -> float:
    """``value`` in ``unit`` converted to SI (the single conversion of the project).

    >>> si(75, "mm/s")
    0.075
    """
    u = UNITS.get(unit)
    if u is None:
        raise ConfigError(f"unknown unit '{unit}'; known units: {', '.join(x.symbol for x in _CANONICAL)}")
    return float(value) * u.factor


def si_symbol(dimension: Dimension) -> str:
    """The SI unit symbol of a dimension ('' for plain numbers)."""
    return DIMENSIONS[dimension].symbol


def format_si(value: float, dimension: Dimension) -> str:
    """``1 N``, ``0.075 m/s``: a value with its SI unit, for traces and messages."""
    sym = si_symbol(dimension)
    return f"{value:g} {sym}" if sym else f"{value:g}"


def plausible_range(dimension: Dimension) -> tuple[float, float]:
    """(lo, hi): the plausible magnitudes of a dimension (SI); see :class:`DimensionInfo`."""
    info = DIMENSIONS[dimension]
    return info.lo, info.hi


def implausible(value: float, dimension: Dimension, nonzero: bool,
                bounds: tuple[float, float] | None = None) -> str | None:
    """Why ``value`` (SI) is not a plausible quantity of ``dimension``, or None.

    ``nonzero``: the quantity must not be zero (a mass, a limit, a duration), so
    its magnitude is bounded from below too. ``bounds`` narrows the dimension's
    (lo, hi) for one parameter. The message reads after the quantity's name:
    ``MoveAlong speed`` + ``" 1e+27 m/s is implausible (at most 10 m/s; a unit slip?)"``.
    """
    lo, hi = bounds if bounds is not None else plausible_range(dimension)
    mag = abs(value)
    if mag > hi:
        bound = f"at most {format_si(hi, dimension)}"
    elif nonzero and mag < lo:
        bound = f"at least {format_si(lo, dimension)}"
    else:
        return None
    return f"{format_si(value, dimension)} is implausible ({bound}; a unit slip?)"


__all__ = [
    "DIMENSIONS", "UNITS", "Dimension", "DimensionInfo", "Unit", "describe_dimension", "format_si",
    "implausible", "lookup", "plausible_range", "si", "si_symbol", "units_of",
]
