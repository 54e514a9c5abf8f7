"""Pose declarations to :class:`~forceskills.skills.program.Pose` values.

``pose NAME = { AXIS = VALUE, ... }`` and ``pose NAME from cell [default
{ ... }]``: every component a valid axis named once, a length on linear axes
and an angle on angular ones, of a plausible magnitude
(:func:`~forceskills.skills.program.pose_value_problem`, the rule the Python
API applies too).
"""

from __future__ import annotations

from forceskills.errors import ConfigError
from forceskills.skills.axes import alias_note, axis_problem, is_angular, qualify
from forceskills.skills.checker.declarations import Declarations
from forceskills.skills.checker.limits import paced
from forceskills.skills.checker.quantities import Quantities
from forceskills.skills.checker.reporting import Loc, Reporter, loc_of
from forceskills.skills.program import Pose, pose_value_problem
from forceskills.skills.units import Dimension


class Poses:
    """Evaluates the declared poses (each once)."""

    def __init__(self, decls: Declarations, quantities: Quantities, reporter: Reporter) -> None:
        self.decls = decls
        self.q = quantities
        self.report = reporter

    def evaluate_all(self) -> None:
        for name in paced(list(self.decls.poses), self.decls.budget):
            self.pose(name)

    def pose(self, name: str) -> Pose | None:
        pd = self.decls.poses[name]
        if pd.done:
            return pd.pose
        pd.done = True
        f = pd.file
        values_tree = pd.tree.children[1] if len(pd.tree.children) > 1 else None
        values: list[tuple[str, float]] = []
        ok = True
        seen: dict[str, tuple[Loc, str]] = {}
        for entry in values_tree.children if values_tree is not None else ():
            if entry is None:
                continue
            atok, vtree = entry.children
            aloc = loc_of(atok, f)
            axis = str(atok)
            prob = axis_problem(axis)
            if prob:
                self.report.error(aloc, prob)
                ok = False
                continue
            key = qualify(axis, self.decls.primary_task)
            if key in seen:
                self.report.error(aloc, f"pose '{name}' gives '{axis}' twice{alias_note(seen[key][1], axis, key)}")
                ok = False
                continue
            seen[key] = (aloc, axis)
            dim = Dimension.ANGLE if is_angular(axis) else Dimension.LENGTH
            v = self.q.value(vtree, f, dim, f"pose '{name}' component '{axis}'")
            if v is not None and (why := pose_value_problem(name, axis, v)):
                self.report.error(loc_of(vtree, f), why)
                v = None
            if v is None:
                ok = False
            else:
                values.append((axis, v))
        if not pd.from_cell and ok and not values:
            self.report.error(pd.loc, f"pose '{name}' has no values")
            ok = False
        if not ok:
            return None
        try:
            pd.pose = Pose(name, tuple(values) if values else None, pd.from_cell)
        except ConfigError as exc:
            self.report.error(pd.loc, str(exc))
        return pd.pose


__all__ = ["Poses"]
