"""Instructions and skill calls, checked against the skills' own declarations.

An instruction is skill parts joined by ``-``; a part is a built-in skill
(:data:`~forceskills.skills.vocabulary.LANGUAGE_SKILLS`) with its operands and
``[key = value, ...]`` arguments, or the name of a defined skill. For a
built-in skill the checker reads everything from the skill class:

* ``OPERANDS``: what comes before the arguments (a pose, one axis, a signed
  axis, axes, a gripper, a duration), checked here;
* :meth:`~forceskills.skills.vocabulary.Skill.parameters`: the keys it takes
  (for a single-axis skill, those of its axis kind), their dimensions, which
  one may be positional;
* :meth:`~forceskills.skills.vocabulary.Skill.check_parameters`: every
  problem of the values, each reported at the key, the value or the skill
  name it concerns.

The skill is then built with the values; its constructor validates with the
same declarations (and a ForceBounded's bound with the controller's rules,
reported at the skill's name).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lark import Token, Tree

from forceskills.errors import ConfigError
from forceskills.skills.axes import alias_note, axis_problem, qualify
from forceskills.skills.checker.declarations import Declarations, Resolution
from forceskills.skills.checker.limits import paced
from forceskills.skills.checker.poses import Poses
from forceskills.skills.checker.quantities import Quantities
from forceskills.skills.checker.reporting import Loc, Reporter, loc_of
from forceskills.skills.parameters import Anchor, AxisKind, ParamSpec
from forceskills.skills.units import DIMENSIONS
from forceskills.skills.vocabulary import (
    LANGUAGE_SKILLS,
    Motion,
    MoveTo,
    OperandForm,
    Skill,
    kind_of,
    kinds_of,
)


@dataclass
class _Arg:
    key: str
    key_loc: Loc
    tree: Tree


@dataclass
class _Operands:
    """What the operands of a call gave: the constructor's leading arguments and
    keywords, the axis kind that selects the keys (single-axis skills) and the
    kinds the skill names (None: unknown before binding)."""

    lead: tuple[Any, ...] = ()
    keywords: dict[str, Any] | None = None
    key_kind: AxisKind | None = None
    kinds: frozenset[AxisKind] | None = None
    ok: bool = True


class SkillCalls:
    """Checks instructions and expands skill definitions into skills."""

    def __init__(self, decls: Declarations, quantities: Quantities, poses: Poses, reporter: Reporter) -> None:
        self.decls = decls
        self.q = quantities
        self.poses = poses
        self.report = reporter
        #: poses named by a MoveTo that checked (the Program keeps those)
        self.used_poses: list[str] = []

    # ---------------------------------------------------------- definitions
    def evaluate_definitions(self) -> None:
        """Expand every skill definition (also unused ones: their errors are errors)."""
        for name in paced(list(self.decls.skills), self.decls.budget):
            self.skill_def(name, None)

    def skill_def(self, name: str, use_loc: Loc | None) -> Skill | None:
        sd = self.decls.skills[name]
        if sd.state is Resolution.BUSY:
            self.report.error(use_loc or sd.loc, f"skill '{name}' is defined in terms of itself")
            return None
        if sd.state is Resolution.NEW:
            sd.state = Resolution.BUSY
            sd.skill = self.instruction(sd.tree, sd.file)
            sd.state = Resolution.DONE
        return sd.skill

    # --------------------------------------------------------- instructions
    def instruction(self, tree: Tree, f: str) -> Skill | None:
        parts: list[Skill] = []
        ok = True
        owners: dict[str, tuple[str, str]] = {}
        for ptree in tree.children:
            sk = self.part(ptree, f)
            if sk is None:
                ok = False
                continue
            ploc = loc_of(ptree, f)
            for p in sk.parts():
                axes = list(p.axes_named)
                if isinstance(p, MoveTo) and p.pose in self.decls.poses:
                    pose = self.decls.poses[p.pose].pose
                    if pose is not None:
                        axes += [a for a, _ in (pose.values or ())]
                for a in axes:
                    key = qualify(a, self.decls.primary_task)
                    if key in owners:
                        first, named = owners[key]
                        self.report.error(ploc, f"axis '{a}' is commanded twice in one instruction "
                                          f"({first} and {type(p).__name__}){alias_note(named, a, key)}")
                        ok = False
                    owners[key] = (type(p).__name__, a)
            parts.extend(sk.parts())
        if not ok:
            return None
        if len(parts) == 1:
            return parts[0]
        try:
            return Motion(tuple(parts))
        except ConfigError as exc:
            self.report.error(loc_of(tree, f), str(exc))
            return None

    def part(self, ptree: Tree, f: str) -> Skill | None:
        name_tok = ptree.children[0]
        args_tree = ptree.children[-1]
        operands = list(ptree.children[1:-1])
        name = str(name_tok)
        loc = loc_of(name_tok, f)
        cls = LANGUAGE_SKILLS.get(name)
        if cls is None:
            if name in self.decls.skills:
                if operands or args_tree is not None:
                    self.report.error(loc, f"skill '{name}' is a defined skill: it takes no axes or "
                                      "arguments")
                    return None
                return self.skill_def(name, loc)
            if not self.decls.is_broken("skill", name):
                defined = f"; defined: {', '.join(sorted(self.decls.skills))}" if self.decls.skills else ""
                self.report.error(loc, f"unknown skill '{name}'; built-in skills: "
                                  f"{', '.join(LANGUAGE_SKILLS)}{defined}")
            return None
        args: list[_Arg] = []
        positional: list[Tree] = []
        for a in args_tree.children if args_tree is not None else ():
            if a is None:
                continue
            if a.data == "keyword_arg":
                args.append(_Arg(str(a.children[0]), loc_of(a.children[0], f), a.children[1]))
            else:
                positional.append(a.children[0])
        try:
            return self._call(cls, name, loc, operands, args, positional, f)
        except ConfigError as exc:
            self.report.error(loc, f"{name}: {exc}")
            return None

    # ---------------------------------------------------------------- calls
    def _call(self, cls: type[Skill], name: str, loc: Loc, operands: list[Any], args: list[_Arg],
              positional: list[Any], f: str) -> Skill | None:
        form = cls.OPERANDS
        got: _Operands | None
        if form is OperandForm.GRIPPER:
            return self._gripper(cls, name, loc, operands, args, positional, f)
        if form is OperandForm.DURATION:  # ``Wait 0.5 s``, ``Wait [0.5 s]`` or ``Wait [duration = 0.5 s]``
            keys = {k for k, sp in cls.parameters(None).items() if sp.positional}
            other = [a for a in args if a.key not in keys]
            if other:
                self.report.error(other[0].key_loc, f"{name} takes only a duration, e.g. {cls.EXAMPLE}")
                return None
            positional = operands + positional
            if len(positional) + len(args) != 1:
                self.report.error(loc, f"{name} takes one duration, e.g. {cls.EXAMPLE}")
                return None
            got = _Operands()
        else:
            got = self._operands(cls, name, loc, operands, f)
            if got is None:
                return None
        specs = cls.parameters(got.key_kind)
        vals = self._args(name, loc, args, positional, f, specs, got.key_kind, cls.EXAMPLE)
        if vals is None or not got.ok:
            return None
        values, value_locs, key_locs = vals
        problems = cls.check_parameters(name, values, got.kinds)
        for p in problems:
            if p.anchor is Anchor.KEY and p.key is not None:
                ploc = key_locs.get(p.key, value_locs.get(p.key, loc))
            elif p.anchor is Anchor.VALUE and p.key is not None:
                ploc = value_locs.get(p.key, loc)
            else:
                ploc = loc
            self.report.error(ploc, p.message)
        if problems:
            return None
        kw = {specs[k].field: v for k, v in values.items()}
        if cls.OPERANDS is OperandForm.POSE:
            self.used_poses.append(got.lead[0])
        build: Any = cls  # a concrete skill class: its dataclass fields are its arguments
        return build(*got.lead, **(got.keywords or {}), **kw)

    def _operands(self, cls: type[Skill], name: str, loc: Loc, operands: list[Any], f: str
                  ) -> _Operands | None:
        """Check the operands of ``cls``'s form; None when the call cannot be checked further."""
        form = cls.OPERANDS
        if form is OperandForm.POSE:
            if len(operands) != 1 or not isinstance(operands[0], Token) or operands[0].type != "NAME":
                self.report.error(loc, f"{name} takes one pose name, got {len(operands)} operand(s)")
                return None
            pose = str(operands[0])
            ok = pose in self.decls.poses
            if not ok and not self.decls.is_broken("pose", pose):
                known = f"; poses: {', '.join(sorted(self.decls.poses))}" if self.decls.poses else ""
                self.report.error(loc_of(operands[0], f), f"unknown pose '{pose}'{known}")
            return _Operands(lead=(pose,), ok=ok)
        if form in (OperandForm.AXIS, OperandForm.SIGNED_AXIS):
            signed = form is OperandForm.SIGNED_AXIS
            if len(operands) != 1:
                what = "exactly one axis (+z: pressing along +z)" if signed else "exactly one axis"
                self.report.error(loc, f"{name} takes {what}, got {len(operands)}")
                return None
            got = self._axis(operands[0], f, name, signed=signed)
            if got is None:
                return None
            axis, sign = got
            kind = kind_of(axis)
            if cls.AXIS_KIND is not None and kind is not cls.AXIS_KIND:
                other = next(c for c in set(LANGUAGE_SKILLS.values())
                             if c.OPERANDS is form and c.AXIS_KIND is kind).NAMES[0]
                need = "an angular" if cls.AXIS_KIND is AxisKind.ANGULAR else "a linear"
                self.report.error(loc_of(operands[0], f),
                                  f"{name} needs {need} axis, '{axis}' is not; use {other}")
                return None
            return _Operands(lead=(axis,), keywords={"direction": sign} if signed else None, key_kind=kind,
                             kinds=frozenset({kind}))
        if form is OperandForm.AXES and not operands:
            self.report.error(loc, f"{name} needs at least one axis, e.g. {cls.EXAMPLE}")
            return None
        axes = self._axes(operands, f, name)  # AXES, OPTIONAL_AXES
        if axes is None:
            return _Operands(ok=False)
        return _Operands(lead=(tuple(axes),), kinds=kinds_of(axes) if axes else None)

    def _gripper(self, cls: type[Skill], name: str, loc: Loc, operands: list[Any], args: list[_Arg],
                 positional: list[Any], f: str) -> Skill | None:
        if args or positional:
            self.report.error(loc, f"{name} takes no arguments")
            return None
        if len(operands) != 1 or not isinstance(operands[0], Token) or operands[0].type != "NAME" \
                or "." in operands[0]:
            self.report.error(loc, f"{name} takes one gripper name (e.g. follower, leader, left, right)")
            return None
        build: Any = cls
        return build(str(operands[0]))

    def _args(self, skill: str, loc: Loc, args: list[_Arg], positional: list[Any], f: str,
              specs: dict[str, ParamSpec], kind: AxisKind | None, example: str
              ) -> tuple[dict[str, float], dict[str, Loc], dict[str, Loc]] | None:
        """Evaluate keyword (and at most one positional) arguments against ``specs``:
        (values, value locations, key locations), or None (errors reported)."""
        pos = next((s for s in specs.values() if s.positional), None)
        values: dict[str, float] = {}
        value_locs: dict[str, Loc] = {}
        key_locs: dict[str, Loc] = {}
        ok = True
        items: list[tuple[str, Loc, Any, bool]] = []
        for k, pt in enumerate(positional):
            ploc = loc_of(pt, f)
            if pos is None or k > 0:
                which = "no positional argument" if pos is None else f"one positional argument ({pos.key})"
                self.report.error(ploc, f"{skill} takes {which}; name the others (key = value)")
                ok = False
                continue
            items.append((pos.key, ploc, pt, True))
        for a in args:
            items.append((a.key, a.key_loc, a.tree, False))
        for key, kl, vt, is_pos in items:
            spec = specs.get(key)
            if spec is None:
                self.report.error(kl, f"unknown argument '{key}' for {skill}; expected: {', '.join(specs)}")
                ok = False
                continue
            if key in values or key in key_locs:
                self.report.error(kl, f"argument '{key}' given twice")
                ok = False
                continue
            if not is_pos:
                key_locs[key] = kl
            v = self.q.value(vt, f, spec.dimension_on(kind), f"{skill} {key}")
            if v is None:
                ok = False
                continue
            values[key] = v
            value_locs[key] = loc_of(vt, f)
        if not ok:
            return None
        for spec in specs.values():
            if spec.required and spec.key not in values:
                if spec.positional:
                    desc = DIMENSIONS[spec.dimension_on(kind)].description
                    self.report.error(loc, f"{skill} needs {desc}, e.g. {example}")
                else:
                    self.report.error(loc, f"{skill} needs {spec.key}")
                ok = False
        return (values, value_locs, key_locs) if ok else None

    # ------------------------------------------------------------------ axes
    def _axis(self, tok: Any, f: str, skill: str, signed: bool = False) -> tuple[str, int] | None:
        """An axis operand (``z``, ``rel.z``; ``+z``/``-z`` when ``signed``): (axis, sign)."""
        loc = loc_of(tok, f)
        if not isinstance(tok, Token) or tok.type == "QUANTITY":
            self.report.error(loc, f"{skill} expects an axis (x y z phi theta psi), got '{tok}'")
            return None
        s = str(tok)
        sign = 1
        if tok.type == "SIGNED_NAME":
            if not signed:
                hint = (f"; write ' - {s[1:]}' with spaces to add a skill" if s[1:] in LANGUAGE_SKILLS
                        or s[1:] in self.decls.skills else "")
                self.report.error(loc, f"{skill} takes no signed axis '{s}' (only ForceBounded: the pressing "
                                  f"direction){hint}")
                return None
            sign = -1 if s[0] == "-" else 1
            s = s[1:]
        prob = axis_problem(s)
        if prob:
            self.report.error(loc, f"{skill}: {prob}")
            return None
        return s, sign

    def _axes(self, operands: list[Any], f: str, skill: str) -> list[str] | None:
        out: list[str] = []
        seen: set[str] = set()
        ok = True
        for op in operands:
            got = self._axis(op, f, skill)
            if got is None:
                ok = False
                continue
            if got[0] in seen:
                self.report.error(loc_of(op, f), f"{skill}: axis '{got[0]}' named twice")
                ok = False
                continue
            seen.add(got[0])
            out.append(got[0])
        return out if ok else None


__all__ = ["SkillCalls"]
