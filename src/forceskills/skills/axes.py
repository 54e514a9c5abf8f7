"""Axis names of programs and their mapping to controller axes (Remark 5: one mode per task variable).

A skill names the task variables it commands either by *component*
(``x y z phi theta psi``) of the program's primary task, or fully qualified as
``task.comp`` for any task of the controller. A program is written without
knowing the controller; the names are resolved when the program is bound to a
cell's controller (:func:`resolve_axis`), with an error that lists the axes
the controller does have.
"""

from __future__ import annotations

from typing import Sequence

from forceskills.errors import ConfigError
from forceskills.tasks.pose import ANGULAR, COMPONENTS

LINEAR = frozenset({"x", "y", "z"})

#: wrench component names of the guards: Fx..Fz on x..z, Tx..Tz on phi..psi
WRENCH_NAMES: dict[str, str] = {
    "Fx": "x", "Fy": "y", "Fz": "z", "Tx": "phi", "Ty": "theta", "Tz": "psi",
}
#: inverse of WRENCH_NAMES (component -> guard name)
WRENCH_OF: dict[str, str] = {v: k for k, v in WRENCH_NAMES.items()}


def component(axis: str) -> str:
    """The component part of ``"z"`` or ``"rel.z"``."""
    return axis.rsplit(".", 1)[-1]


def is_angular(axis: str) -> bool:
    """True for phi, theta, psi (bare or qualified)."""
    return component(axis) in ANGULAR


def axis_problem(axis: str) -> str | None:
    """Why ``axis`` is not a valid axis name, or None when it is."""
    if not isinstance(axis, str) or not axis:
        return f"axis names are strings like 'z' or 'rel.z', got {axis!r}"
    parts = axis.split(".")
    if len(parts) > 2 or any(not p for p in parts):
        return f"bad axis name '{axis}': write a component (x y z phi theta psi) or task.component"
    if parts[-1] not in COMPONENTS:
        return (f"unknown axis '{axis}': components are {' '.join(COMPONENTS)}"
                + (" (qualified: task.component)" if len(parts) == 1 else ""))
    return None


def check_axis(axis: str) -> str:
    """Return ``axis`` if valid; ConfigError otherwise (Python API)."""
    p = axis_problem(axis)
    if p:
        raise ConfigError(p)
    return axis


def sort_key(axis: str) -> tuple[str, int]:
    """Task-vector order: primary-task components first, then qualified axes by task."""
    task = axis.rsplit(".", 1)[0] if "." in axis else ""
    return (task, COMPONENTS.index(component(axis)))


def normalize_axes(axes: Sequence[str] | str) -> tuple[str, ...]:
    """Axis list from ``"x y phi"`` or a sequence, validated, in task-vector order."""
    if isinstance(axes, str):
        axes = [a for a in axes.replace(",", " ").split() if a]
    out = tuple(check_axis(a) for a in axes)
    if len(set(out)) != len(out):
        raise ConfigError(f"an axis is named twice in {list(out)}")
    return tuple(sorted(out, key=sort_key))


def qualify(axis: str, task: str) -> str:
    """Controller axis name: ``"z"`` -> ``"rel.z"`` for the primary task ``rel``."""
    return axis if "." in axis else f"{task}.{axis}"


def alias_note(first: str, again: str, qualified: str) -> str:
    """Why two different names are one axis (empty when they are the same name)."""
    if first == again:
        return ""
    return f" ('{first}' and '{again}' are both '{qualified}': bare axis names are the primary task's)"


def resolve_axis(axis: str, task: str, controller_axes: Sequence[str], where: str = "") -> int:
    """Index of ``axis`` among the controller's axis names; ConfigError listing them otherwise."""
    name = qualify(axis, task)
    try:
        return list(controller_axes).index(name)
    except ValueError:
        ctx = f" ({where})" if where else ""
        raise ConfigError(
            f"the program names axis '{name}'{ctx}, which the controller does not have; "
            f"controller axes: {', '.join(controller_axes)}"
        ) from None


__all__ = [
    "ANGULAR", "COMPONENTS", "LINEAR", "WRENCH_NAMES", "WRENCH_OF", "alias_note", "axis_problem", "check_axis",
    "component", "is_angular", "normalize_axes", "qualify", "resolve_axis", "sort_key",
]
