"""Units of the task-level language, converted to SI at the edge (DESIGN.md, "Conventions").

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

from forceskills.errors import ConfigError


@dataclass(frozen=True)
class Unit:
    """One spelling of a unit: ``value_SI = value * factor``."""

    symbol: str
    factor: float
    dimension: str


#: dimension name -> (SI symbol used in messages, human description)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "length": ("m", "a length"),
    "angle": ("rad", "an angle"),
    "speed": ("m/s", "a speed"),
    "angular speed": ("rad/s", "an angular speed"),
    "acceleration": ("m/s2", "an acceleration"),
    "angular acceleration": ("rad/s2", "an angular acceleration"),
    "jerk": ("m/s3", "a jerk"),
    "angular jerk": ("rad/s3", "an angular jerk"),
    "force": ("N", "a force"),
    "torque": ("Nm", "a torque"),
    "mass": ("kg", "a mass"),
    "inertia": ("kgm2/rad", "a rotational inertia"),
    "damping": ("Ns/m", "a damping"),
    "rotational damping": ("Nms/rad", "a rotational damping"),
    "stiffness": ("N/m", "a stiffness"),
    "rotational stiffness": ("Nm/rad", "a rotational stiffness"),
    "time": ("s", "a time"),
    "number": ("", "a plain number"),
}

_DEG = math.pi / 180.0

#: canonical spellings, in the order of the units table of docs/language.md
_CANONICAL: tuple[Unit, ...] = (
    Unit("mm", 1e-3, "length"),
    Unit("cm", 1e-2, "length"),
    Unit("m", 1.0, "length"),
    Unit("deg", _DEG, "angle"),
    Unit("rad", 1.0, "angle"),
    Unit("mm/s", 1e-3, "speed"),
    Unit("m/s", 1.0, "speed"),
    Unit("deg/s", _DEG, "angular speed"),
    Unit("rad/s", 1.0, "angular speed"),
    Unit("mm/s2", 1e-3, "acceleration"),
    Unit("m/s2", 1.0, "acceleration"),
    Unit("deg/s2", _DEG, "angular acceleration"),
    Unit("rad/s2", 1.0, "angular acceleration"),
    Unit("mm/s3", 1e-3, "jerk"),
    Unit("m/s3", 1.0, "jerk"),
    Unit("deg/s3", _DEG, "angular jerk"),
    Unit("rad/s3", 1.0, "angular jerk"),
    Unit("N", 1.0, "force"),
    Unit("Nm", 1.0, "torque"),
    Unit("kg", 1.0, "mass"),
    Unit("g", 1e-3, "mass"),
    Unit("kgm2/rad", 1.0, "inertia"),
    Unit("Ns/m", 1.0, "damping"),
    Unit("Nms/rad", 1.0, "rotational damping"),
    Unit("N/m", 1.0, "stiffness"),
    Unit("N/mm", 1e3, "stiffness"),
    Unit("Nm/rad", 1.0, "rotational stiffness"),
    Unit("s", 1.0, "time"),
    Unit("ms", 1e-3, "time"),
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


def units_of(dimension: str) -> tuple[str, ...]:
    """Canonical spellings of the units of one dimension (for messages)."""
    return tuple(u.symbol for u in _CANONICAL if u.dimension == dimension)


def describe_dimension(dimension: str) -> str:
    """'a speed (mm/s, m/s)': the dimension with its units, for error messages."""
    desc = DIMENSIONS[dimension][1]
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


def si_symbol(dimension: str) -> str:
    """The SI unit symbol of a dimension ('' for plain numbers)."""
    return DIMENSIONS[dimension][0]


def format_si(value: float, dimension: str) -> str:
    """``1 N``, ``0.075 m/s``: a value with its SI unit, for traces and messages."""
    sym = si_symbol(dimension)
    return f"{value:g} {sym}" if sym else f"{value:g}"


def linear_or_angular(linear: str, angular: str, is_angular: bool) -> str:
    """Pick the dimension that fits an axis kind."""
    return angular if is_angular else linear


__all__ = [
    "DIMENSIONS", "UNITS", "Unit", "describe_dimension", "format_si", "linear_or_angular", "lookup", "si",
    "si_symbol", "units_of",
]
