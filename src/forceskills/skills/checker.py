"""The checker of the task language: lark trees -> a validated :class:`Program`, every error located.

Checked before anything moves (issue contract):

* unknown skills, unknown axes, an angular axis where a linear one belongs;
* missing units, unknown units, wrong units (a force where a speed belongs);
* out-of-range values (non-positive mass, damping, limits, durations;
  ``F_min >= F_max``; ``K_min > K_max``; a speed above its ``v_max``; a
  negative threshold on a magnitude ...);
* unknown parameters and poses, duplicate names (states, parameters, poses,
  skills, keys, axes of one instruction, pose components);
* transitions to undefined states, unreachable states, states that never
  end, a sequential state with no next state, no success state;
* includes that are missing or circular.

Parameter references are resolved and skill definitions expanded here, so
the resulting Program holds only SI floats and skills: a ``.task`` file and
the equivalent Python-API program compare equal.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Any as AnyType, Callable, Iterable

from lark import Token, Tree

from forceskills.errors import ConfigError
from forceskills.skills.axes import WRENCH_NAMES, axis_problem, is_angular
from forceskills.skills.diagnostics import Diagnostic
from forceskills.skills.guards import Compare, Condition, Signal, time_in_state
from forceskills.skills.program import (
    Pose,
    Program,
    State,
    StateInfo,
    StateKind,
    Transition,
    structure_problems,
)
from forceskills.skills.grammar import BUILTIN_SKILLS
from forceskills.skills.syntax import ParsedFile, parse_text
from forceskills.skills.units import DIMENSIONS, describe_dimension, lookup
from forceskills.skills.vocabulary import (
    CloseGripper,
    Compliant,
    ForceBounded,
    Motion,
    MoveAlong,
    MoveTo,
    OpenGripper,
    RotateAbout,
    Skill,
    Stop,
    Wait,
)

Loc = tuple[str, int, int]
_NUM_RE = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)[ \t]*(.*)$")

#: built-in skills of the language (``Admittance`` is the paper's name for Compliant)
BUILTINS = BUILTIN_SKILLS

#: argument keys -> Python field and (linear dimension, angular dimension)
LIMIT_KEYS = {
    "v_max": ("v_max", "speed"), "a_max": ("a_max", "acceleration"), "j_max": ("j_max", "jerk"),
    "v_max_rot": ("v_max_rot", "angular speed"), "a_max_rot": ("a_max_rot", "angular acceleration"),
    "j_max_rot": ("j_max_rot", "angular jerk"),
}
ADM_KEYS = {
    "M": ("mass", "mass"), "D": ("damping", "damping"),
    "M_rot": ("mass_rot", "inertia"), "D_rot": ("damping_rot", "rotational damping"),
}
_LINEAR_KEYS = {"v_max", "a_max", "j_max", "M", "D"}
_ANGULAR_KEYS = {"v_max_rot", "a_max_rot", "j_max_rot", "M_rot", "D_rot"}


@dataclass
class _Param:
    value: float | None
    dimension: str | None
    loc: Loc
    tree: AnyType = None
    state: str = "new"  # new | busy | done


@dataclass
class _SkillDef:
    name: str
    loc: Loc
    tree: Tree
    file: str
    skill: Skill | None = None
    state: str = "new"


@dataclass
class _Arg:
    key: str
    key_loc: Loc
    tree: Tree


@dataclass
class _PoseDef:
    name: str
    loc: Loc
    tree: Tree
    file: str
    from_cell: bool
    pose: Pose | None = None
    done: bool = False


@dataclass
class _Unit:
    """What the checker found in one file (its own declarations, or an include's)."""

    file: str
    parsed: ParsedFile
    main: bool


class Checker:
    """Checks one program file (with its includes) and builds its Program."""

    def __init__(self, file: str, read: Callable[[str], str] | None = None,
                 overrides: dict[str, float] | None = None) -> None:
        self.file = file
        #: parameter values set from outside (SI), e.g. a scenario's ``speed_mm_s``
        self.overrides = dict(overrides or {})
        self.read = read or _read_file
        self.errors: list[Diagnostic] = []
        self.params: dict[str, _Param] = {}
        self.param_blocks: dict[str, Loc] = {}
        self.poses: dict[str, _PoseDef] = {}
        self.skills: dict[str, _SkillDef] = {}
        self.broken: set[tuple[str, str]] = set()
        self.program_name: tuple[str, Loc] | None = None
        self.task: tuple[str, Loc] | None = None
        self.state_trees: list[tuple[str, Tree]] = []
        self._included: set[str] = set()
        self._include_stack: list[str] = []
        self._used_poses: list[str] = []

    # ------------------------------------------------------------- helpers
    def error(self, loc: Loc, msg: str) -> None:
        self.errors.append(Diagnostic(loc[0], loc[1], loc[2], msg))

    @staticmethod
    def loc_of(node: Token | Tree | None, file: str, fallback: Loc | None = None) -> Loc:
        if isinstance(node, Token) and node.line is not None:
            return (file, int(node.line), int(node.column or 1))
        if isinstance(node, Tree):
            meta = node.meta
            if not getattr(meta, "empty", True):
                return (file, int(meta.line), int(meta.column))
            for c in node.children:
                if isinstance(c, (Token, Tree)):
                    loc = Checker.loc_of(c, file, None)
                    if loc[1] > 0:
                        return loc
        return fallback or (file, 1, 1)

    # ------------------------------------------------------------ top level
    def check_text(self, text: str) -> Program | None:
        """Check the program in ``text``; errors land in ``self.errors``."""
        pf = parse_text(text, self.file)
        self._included.add(os.path.abspath(self.file))
        self._include_stack.append(os.path.abspath(self.file))
        self._register(pf, main=True)
        self._include_stack.pop()
        # definitions: evaluate all (also unused ones: their errors are errors)
        for name in list(self.params):
            self._param_value(name, None)
        for name in sorted(set(self.overrides) - set(self.params)):
            self.error((self.file, 1, 1), f"no parameter '{name}' to override; parameters: "
                       f"{', '.join(sorted(self.params)) or 'none'}")
        for name in list(self.poses):
            self._pose(name)
        for name in list(self.skills):
            self._skill_def(name, None)
        states, infos = self._states()
        prog_loc = self.program_name[1] if self.program_name else (self.file, 1, 1)
        for loc, msg in structure_problems(infos, prog_loc):
            self.error(loc or prog_loc, msg)
        if self.errors:
            return None
        name = self.program_name[0] if self.program_name else _stem(self.file)
        task = self.task[0] if self.task else "rel"
        poses = []
        for n in sorted(set(self._used_poses)):
            p = self.poses[n].pose
            if p is not None:
                poses.append(p)
        try:
            return Program(name, tuple(states), tuple(poses), task)
        except ConfigError as exc:  # pragma: no cover - the checks above come first
            self.error(prog_loc, str(exc))
            return None

    def _register(self, pf: ParsedFile, main: bool) -> None:
        self.errors.extend(pf.errors)
        for kw, nm in pf.broken:
            self.broken.add((kw, nm))
        f = pf.file
        for item in pf.items:
            kind = item.data
            if kind == "broken_decl":
                if main and str(item.children[0]) in ("state", "success", "failure"):
                    self.state_trees.append((f, item))
                continue
            head = item.children[0] if item.children else None
            loc = self.loc_of(head, f, self.loc_of(item, f))
            if kind == "include":
                self._include(str(head)[1:-1], loc, f)
            elif kind == "params":
                self._register_params(item, f)
            elif kind in ("pose_literal", "pose_from_cell"):
                name = str(head)
                if self._plain_name(head, f, "pose"):
                    if name in self.poses:
                        self.error(loc, f"duplicate pose name '{name}' (first at {_at(self.poses[name].loc)})")
                    else:
                        self.poses[name] = _PoseDef(name, loc, item, f, kind == "pose_from_cell")
            elif kind == "skill_def":
                name = str(head)
                if not self._plain_name(head, f, "skill"):
                    continue
                if name in BUILTINS:
                    self.error(loc, f"'{name}' is a built-in skill: choose another name")
                elif name in self.skills:
                    self.error(loc, f"duplicate skill name '{name}' (first at {_at(self.skills[name].loc)})")
                else:
                    self.skills[name] = _SkillDef(name, loc, item.children[1], f)
            elif not main:
                continue  # an include contributes definitions only
            elif kind == "program_decl":
                if self.program_name:
                    self.error(loc, f"duplicate 'program' declaration (first at {_at(self.program_name[1])})")
                elif self._plain_name(head, f, "program"):
                    self.program_name = (str(head), loc)
            elif kind == "task_decl":
                if self.task:
                    self.error(loc, f"duplicate 'task' declaration (first at {_at(self.task[1])})")
                elif self._plain_name(head, f, "task"):
                    self.task = (str(head), loc)
            elif kind in ("state", "success_state", "failure_state"):
                self.state_trees.append((f, item))

    def _plain_name(self, tok: AnyType, file: str, what: str) -> bool:
        name = str(tok)
        if "." in name:
            self.error(self.loc_of(tok, file), f"{what} names cannot contain '.', got '{name}'")
            return False
        return True

    def _include(self, path: str, loc: Loc, from_file: str) -> None:
        base = os.path.dirname(from_file)
        full = os.path.normpath(os.path.join(base, path)) if not os.path.isabs(path) else path
        key = os.path.abspath(full)
        if key in self._include_stack:
            self.error(loc, f"include cycle: '{path}' includes itself (directly or not)")
            return
        if key in self._included:
            return
        if not path.endswith(".task"):
            self.error(loc, f"included files are task programs ending in .task, got '{path}'")
            return
        try:
            text = self.read(full)
        except (OSError, UnicodeDecodeError) as exc:
            self.error(loc, f"cannot include '{path}': {getattr(exc, 'strerror', None) or exc}")
            return
        self._included.add(key)
        self._include_stack.append(key)
        self._register(parse_text(text, full), main=False)
        self._include_stack.pop()

    # ---------------------------------------------------------- parameters
    def _register_params(self, item: Tree, f: str) -> None:
        head = item.children[0]
        block = str(head)
        loc = self.loc_of(head, f)
        if not self._plain_name(head, f, "parameter block"):
            return
        if block in self.param_blocks:
            self.error(loc, f"duplicate parameter block '{block}' (first at {_at(self.param_blocks[block])})")
            return
        self.param_blocks[block] = loc
        for p in item.children[1:]:
            key_tok, val = p.children[0], p.children[1]
            kl = self.loc_of(key_tok, f)
            if "." in str(key_tok):
                self.error(kl, f"parameter names cannot contain '.', got '{key_tok}'")
                continue
            full = f"{block}.{key_tok}"
            if full in self.params:
                self.error(kl, f"duplicate parameter '{full}' (first at {_at(self.params[full].loc)})")
                continue
            self.params[full] = _Param(None, None, kl, (f, val))

    def _param_value(self, name: str, use_loc: Loc | None) -> tuple[float, str] | None:
        p = self.params.get(name)
        if p is None:
            return None
        if p.state == "busy":
            self.error(use_loc or p.loc, f"parameter '{name}' is defined in terms of itself")
            return None
        if p.state == "new":
            p.state = "busy"
            f, tree = p.tree
            got = self._value_any(tree, f, f"parameter '{name}'")
            if got is not None:
                if got[1] == "number":
                    self.error(self.loc_of(tree, f), f"missing unit: parameter '{name}' is a physical "
                               "quantity and needs a unit (mm, mm/s, N, ...)")
                    got = None
            if got is not None:
                p.value, p.dimension = got
                if name in self.overrides:
                    p.value = float(self.overrides[name])
            p.state = "done"
        if p.value is None or p.dimension is None:
            return None
        return p.value, p.dimension

    # --------------------------------------------------------------- values
    def _value_any(self, tree: AnyType, f: str, what: str) -> tuple[float, str] | None:
        """A value of any dimension: (SI value, dimension) or None (error reported)."""
        tok = tree.children[0] if isinstance(tree, Tree) else tree
        loc = self.loc_of(tok, f)
        if tok.type == "QUANTITY":
            m = _NUM_RE.match(str(tok))
            if not m:  # pragma: no cover - the token regex guarantees the form
                self.error(loc, f"bad number '{tok}'")
                return None
            try:
                num = float(m.group(1))
            except ValueError:  # pragma: no cover
                self.error(loc, f"bad number '{m.group(1)}'")
                return None
            if not math.isfinite(num):
                self.error(loc, f"number out of range: '{m.group(1)}'")
                return None
            unit = m.group(2)
            if not unit:
                return num, "number"
            u = lookup(unit)
            if u is None:
                self.error(loc, f"unknown unit '{unit}' in {what}; see the units table (mm, m, deg, rad, "
                           "mm/s, m/s, deg/s, rad/s, N, Nm, kg, kgm2/rad, Ns/m, Nms/rad, N/m, Nm/rad, s, ...)")
                return None
            return num * u.factor, u.dimension
        name = str(tok)
        sign = 1.0
        if tok.type == "SIGNED_NAME":
            sign = -1.0 if name[0] == "-" else 1.0
            name = name[1:]
        if tok.type in ("NAME", "SIGNED_NAME"):
            if name not in self.params:
                block = name.split(".", 1)[0]
                if ("params", block) in self.broken or ("params", "*") in self.broken:
                    return None
                hint = ""
                if "." not in name:
                    cands = [k for k in self.params if k.split(".", 1)[1] == name]
                    if len(cands) == 1:
                        hint = f"; did you mean '{cands[0]}'?"
                self.error(loc, f"unknown parameter '{name}' in {what}{hint}")
                return None
            got = self._param_value(name, loc)
            if got is None:
                return None
            return sign * got[0], got[1]
        self.error(loc, f"expected a value in {what}, got '{tok}'")  # pragma: no cover
        return None

    def _value(self, tree: AnyType, f: str, dim: str, what: str) -> float | None:
        """A value of dimension ``dim`` (SI) or None (error reported)."""
        got = self._value_any(tree, f, what)
        if got is None:
            return None
        v, d = got
        tok = tree.children[0] if isinstance(tree, Tree) else tree
        loc = self.loc_of(tok, f)
        if d == dim:
            return v
        if d == "number":
            self.error(loc, f"missing unit: {what} expects {describe_dimension(dim)}")
        elif dim == "number":
            self.error(loc, f"{what} is a plain number: it takes no unit")
        else:
            if tok.type == "QUANTITY":
                m = _NUM_RE.match(str(tok))
                got_s = f"got '{m.group(2) if m else tok}' ({DIMENSIONS[d][1]})"
            else:
                got_s = f"parameter '{tok}' is {DIMENSIONS[d][1]}"
            self.error(loc, f"wrong unit: {what} expects {describe_dimension(dim)}, {got_s}")
        return None

    # ---------------------------------------------------------------- poses
    def _pose(self, name: str) -> Pose | None:
        pd = self.poses[name]
        if pd.done:
            return pd.pose
        pd.done = True
        f = pd.file
        values_tree = pd.tree.children[1] if len(pd.tree.children) > 1 else None
        values: list[tuple[str, float]] = []
        ok = True
        seen: dict[str, Loc] = {}
        if values_tree is not None:
            for entry in values_tree.children:
                if entry is None:
                    continue
                atok, vtree = entry.children
                aloc = self.loc_of(atok, f)
                axis = str(atok)
                prob = axis_problem(axis)
                if prob:
                    self.error(aloc, prob)
                    ok = False
                    continue
                if axis in seen:
                    self.error(aloc, f"pose '{name}' gives '{axis}' twice")
                    ok = False
                    continue
                seen[axis] = aloc
                dim = "angle" if is_angular(axis) else "length"
                v = self._value(vtree, f, dim, f"pose '{name}' component '{axis}'")
                if v is None:
                    ok = False
                else:
                    values.append((axis, v))
        if not pd.from_cell and ok and not values:
            self.error(pd.loc, f"pose '{name}' has no values")
            ok = False
        if not ok:
            return None
        try:
            pd.pose = Pose(name, tuple(values) if values else None, pd.from_cell)
        except ConfigError as exc:
            self.error(pd.loc, str(exc))
        return pd.pose

    # --------------------------------------------------------------- skills
    def _skill_def(self, name: str, use_loc: Loc | None) -> Skill | None:
        sd = self.skills[name]
        if sd.state == "busy":
            self.error(use_loc or sd.loc, f"skill '{name}' is defined in terms of itself")
            return None
        if sd.state == "new":
            sd.state = "busy"
            sd.skill = self._instruction(sd.tree, sd.file)
            sd.state = "done"
        return sd.skill

    def _instruction(self, tree: Tree, f: str) -> Skill | None:
        parts: list[Skill] = []
        ok = True
        owners: dict[str, str] = {}
        for ptree in tree.children:
            sk = self._part(ptree, f)
            if sk is None:
                ok = False
                continue
            ploc = self.loc_of(ptree, f)
            for p in sk.parts():
                axes = list(p.axes_named)
                if isinstance(p, MoveTo) and p.pose in self.poses and self.poses[p.pose].pose is not None:
                    axes += [a for a, _ in (self.poses[p.pose].pose.values or ())]  # type: ignore[union-attr]
                for a in axes:
                    if a in owners:
                        self.error(ploc, f"axis '{a}' is commanded twice in one instruction "
                                   f"({owners[a]} and {type(p).__name__})")
                        ok = False
                    owners[a] = type(p).__name__
            parts.extend(sk.parts())
        if not ok:
            return None
        if len(parts) == 1:
            return parts[0]
        try:
            return Motion(tuple(parts))
        except ConfigError as exc:
            self.error(self.loc_of(tree, f), str(exc))
            return None

    def _part(self, ptree: Tree, f: str) -> Skill | None:
        name_tok = ptree.children[0]
        args_tree = ptree.children[-1]
        operands = [c for c in ptree.children[1:-1]]
        name = str(name_tok)
        loc = self.loc_of(name_tok, f)
        if name not in BUILTINS:
            if name in self.skills:
                if operands or args_tree is not None:
                    self.error(loc, f"skill '{name}' is a defined skill: it takes no axes or arguments")
                    return None
                return self._skill_def(name, loc)
            if ("skill", name) in self.broken or ("skill", "*") in self.broken:
                return None
            self.error(loc, f"unknown skill '{name}'; built-in skills: {', '.join(BUILTINS)}"
                       + (f"; defined: {', '.join(sorted(self.skills))}" if self.skills else ""))
            return None
        args: list[_Arg] = []
        positional: list[Tree] = []
        if args_tree is not None:
            for a in args_tree.children:
                if a is None:
                    continue
                if a.data == "keyword_arg":
                    args.append(_Arg(str(a.children[0]), self.loc_of(a.children[0], f), a.children[1]))
                else:
                    positional.append(a.children[0])
        builder = getattr(self, f"_b_{'Compliant' if name == 'Admittance' else name}")
        try:
            return builder(name, loc, operands, args, positional, f)
        except ConfigError as exc:
            self.error(loc, f"{name}: {exc}")
            return None

    # argument handling -----------------------------------------------------
    def _args(self, skill: str, args: list[_Arg], positional: list[Tree], f: str,
              dims: dict[str, str], pos_key: str | None) -> dict[str, tuple[float, Loc]] | None:
        """Evaluate keyword (and at most one positional) arguments against ``dims``."""
        out: dict[str, tuple[float, Loc]] = {}
        self._key_locs: dict[str, Loc] = {}
        ok = True
        items: list[tuple[str, Loc, Tree]] = []
        for k, pt in enumerate(positional):
            ploc = self.loc_of(pt, f)
            if pos_key is None or k > 0:
                self.error(ploc, f"{skill} takes {'no' if pos_key is None else 'one'} positional argument"
                           + ("" if pos_key is None else f" ({pos_key})") + "; name the others (key = value)")
                ok = False
                continue
            items.append((pos_key, ploc, pt))
        for a in args:
            items.append((a.key, a.key_loc, a.tree))
        for key, kl, vt in items:
            if key not in dims:
                self.error(kl, f"unknown argument '{key}' for {skill}; expected: {', '.join(dims)}")
                ok = False
                continue
            if key in out:
                self.error(kl, f"argument '{key}' given twice")
                ok = False
                continue
            v = self._value(vt, f, dims[key], f"{skill} {key}")
            if v is None:
                ok = False
                continue
            out[key] = (v, self.loc_of(vt, f))
            self._key_locs[key] = kl
        return out if ok else None

    def _range(self, vals: dict[str, tuple[float, Loc]], skill: str, positive: Iterable[str] = (),
               nonnegative: Iterable[str] = (), nonzero: Iterable[str] = ()) -> bool:
        ok = True
        for k in positive:
            if k in vals and not vals[k][0] > 0:
                self.error(vals[k][1], f"out of range: {skill} {k} must be positive, got {_fmt(vals[k][0])}")
                ok = False
        for k in nonnegative:
            if k in vals and not vals[k][0] >= 0:
                self.error(vals[k][1], f"out of range: {skill} {k} must be >= 0, got {_fmt(vals[k][0])}")
                ok = False
        for k in nonzero:
            if k in vals and vals[k][0] == 0:
                self.error(vals[k][1], f"out of range: {skill} {k} must not be zero (to stop, use Stop)")
                ok = False
        return ok

    def _pairs(self, vals: dict[str, tuple[float, Loc]], skill: str, loc: Loc) -> bool:
        ok = True
        for a, b in (("M", "D"), ("M_rot", "D_rot")):
            if (a in vals) != (b in vals):
                have, miss = (a, b) if a in vals else (b, a)
                self.error(self._key_locs.get(have, vals[have][1]), f"{skill}: {have} needs {miss} too (admittance M and D go together)")
                ok = False
        return ok

    def _kw(self, vals: dict[str, tuple[float, Loc]], keys: dict[str, tuple[str, str]]) -> dict[str, float]:
        return {keys[k][0]: v for k, (v, _) in vals.items() if k in keys}

    def _axis(self, tok: AnyType, f: str, skill: str, signed: bool = False) -> tuple[str, int] | None:
        """An axis operand (``z``, ``rel.z``; ``+z``/``-z`` when ``signed``): (axis, sign)."""
        loc = self.loc_of(tok, f)
        if not isinstance(tok, Token) or tok.type == "QUANTITY":
            self.error(loc, f"{skill} expects an axis (x y z phi theta psi), got '{tok}'")
            return None
        s = str(tok)
        sign = 1
        if tok.type == "SIGNED_NAME":
            if not signed:
                hint = (f"; write ' - {s[1:]}' with spaces to add a skill" if s[1:] in BUILTINS
                        or s[1:] in self.skills else "")
                self.error(loc, f"{skill} takes no signed axis '{s}' (only ForceBounded: the pressing "
                           f"direction){hint}")
                return None
            sign = -1 if s[0] == "-" else 1
            s = s[1:]
        prob = axis_problem(s)
        if prob:
            self.error(loc, f"{skill}: {prob}")
            return None
        return s, sign

    def _axes(self, operands: list[AnyType], f: str, skill: str) -> list[tuple[str, Loc]] | None:
        out: list[tuple[str, Loc]] = []
        ok = True
        for op in operands:
            got = self._axis(op, f, skill)
            if got is None:
                ok = False
                continue
            if got[0] in [a for a, _ in out]:
                self.error(self.loc_of(op, f), f"{skill}: axis '{got[0]}' named twice")
                ok = False
                continue
            out.append((got[0], self.loc_of(op, f)))
        return out if ok else None

    def _kind_keys(self, vals: dict[str, tuple[float, Loc]], skill: str, linear: bool, angular: bool) -> bool:
        ok = True
        for k, (_, vl) in vals.items():
            kl = self._key_locs.get(k, vl)
            if k in _LINEAR_KEYS and not linear:
                self.error(kl, f"{skill}: {k} applies to linear axes (x y z), and none is named")
                ok = False
            if k in _ANGULAR_KEYS and not angular:
                self.error(kl, f"{skill}: {k} applies to angular axes (phi theta psi), and none is named")
                ok = False
        return ok

    # builtin skills --------------------------------------------------------
    def _b_MoveTo(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                  f: str) -> Skill | None:
        if len(operands) != 1 or not isinstance(operands[0], Token) or operands[0].type != "NAME":
            self.error(loc, f"MoveTo takes one pose name, got {len(operands)} operand(s)")
            return None
        pose = str(operands[0])
        ok = True
        if pose not in self.poses:
            if ("pose", pose) not in self.broken and ("pose", "*") not in self.broken:
                self.error(self.loc_of(operands[0], f), f"unknown pose '{pose}'"
                           + (f"; poses: {', '.join(sorted(self.poses))}" if self.poses else ""))
            ok = False
        dims = {k: d for k, (_, d) in LIMIT_KEYS.items()} | {k: d for k, (_, d) in ADM_KEYS.items()}
        dims |= {"tol": "length", "tol_rot": "angle"}
        vals = self._args(name, args, positional, f, dims, None)
        if vals is None or not ok:
            return None
        if not (self._range(vals, name, positive=list(dims)) and self._pairs(vals, name, loc)):
            return None
        self._used_poses.append(pose)
        kw = self._kw(vals, LIMIT_KEYS) | self._kw(vals, ADM_KEYS)
        for k in ("tol", "tol_rot"):
            if k in vals:
                kw[k] = vals[k][0]
        return MoveTo(pose, **kw)

    def _along(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree], f: str,
               angular: bool) -> Skill | None:
        if len(operands) != 1:
            self.error(loc, f"{name} takes exactly one axis, got {len(operands)}")
            return None
        got = self._axis(operands[0], f, name)
        if got is None:
            return None
        axis = got[0]
        if is_angular(axis) != angular:
            other = "RotateAbout" if is_angular(axis) else "MoveAlong"
            self.error(self.loc_of(operands[0], f), f"{name} needs {'an angular' if angular else 'a linear'} "
                       f"axis, '{axis}' is not; use {other}")
            return None
        lim = {k: v for k, v in LIMIT_KEYS.items() if (k in _ANGULAR_KEYS) == angular}
        adm = {k: v for k, v in ADM_KEYS.items() if (k in _ANGULAR_KEYS) == angular}
        dims = {"speed": "angular speed" if angular else "speed"}
        dims |= {k: d for k, (_, d) in lim.items()} | {k: d for k, (_, d) in adm.items()}
        vals = self._args(name, args, positional, f, dims, "speed")
        if vals is None:
            return None
        if "speed" not in vals:
            self.error(loc, f"{name} needs a speed, e.g. {name} {axis} "
                       f"[{'0.1 rad/s' if angular else '10 mm/s'}]")
            return None
        if not (self._range(vals, name, positive=[k for k in dims if k != "speed"], nonzero=["speed"])
                and self._pairs(vals, name, loc)):
            return None
        vk = "v_max_rot" if angular else "v_max"
        if vk in vals and abs(vals["speed"][0]) > vals[vk][0]:
            self.error(vals[vk][1], f"out of range: {name} speed {_fmt(abs(vals['speed'][0]))} exceeds "
                       f"{vk} {_fmt(vals[vk][0])}")
            return None
        kw = self._kw(vals, lim) | self._kw(vals, adm)
        cls = RotateAbout if angular else MoveAlong
        return cls(axis, vals["speed"][0], **kw)

    def _b_MoveAlong(self, *a: AnyType) -> Skill | None:
        return self._along(*a, angular=False)

    def _b_RotateAbout(self, *a: AnyType) -> Skill | None:
        return self._along(*a, angular=True)

    def _b_Compliant(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                     f: str) -> Skill | None:
        if not operands:
            self.error(loc, f"{name} needs at least one axis, e.g. {name} x y [M = 0.2 kg, D = 15 Ns/m]")
            return None
        axes = self._axes(operands, f, name)
        dims = {k: d for k, (_, d) in ADM_KEYS.items()} | {k: d for k, (_, d) in LIMIT_KEYS.items()}
        vals = self._args(name, args, positional, f, dims, None)
        if axes is None or vals is None:
            return None
        lin = any(not is_angular(a) for a, _ in axes)
        ang = any(is_angular(a) for a, _ in axes)
        ok = self._range(vals, name, positive=list(dims)) and self._kind_keys(vals, name, lin, ang)
        if lin and ("M" not in vals or "D" not in vals):
            self.error(loc, f"{name} on linear axes needs M (kg) and D (Ns/m)")
            ok = False
        if ang and ("M_rot" not in vals or "D_rot" not in vals):
            self.error(loc, f"{name} on angular axes needs M_rot (kgm2/rad) and D_rot (Nms/rad)")
            ok = False
        if not ok:
            return None
        return Compliant(tuple(a for a, _ in axes), **self._kw(vals, ADM_KEYS), **self._kw(vals, LIMIT_KEYS))

    def _b_ForceBounded(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                        f: str) -> Skill | None:
        if len(operands) != 1:
            self.error(loc, f"{name} takes exactly one axis (+z: pressing along +z), got {len(operands)}")
            return None
        got = self._axis(operands[0], f, name, signed=True)
        if got is None:
            return None
        axis, direction = got
        ang = is_angular(axis)
        lim = {k: v for k, v in LIMIT_KEYS.items() if (k in _ANGULAR_KEYS) == ang}
        adm = {k: v for k, v in ADM_KEYS.items() if (k in _ANGULAR_KEYS) == ang}
        fdim, kdim = ("torque", "rotational stiffness") if ang else ("force", "stiffness")
        dims = {"F_min": fdim, "F_max": fdim, "K_min": kdim, "K_max": kdim,
                "speed": "angular speed" if ang else "speed",
                "gamma": "angular acceleration" if ang else "acceleration", "noise": fdim, "soft": "number"}
        dims |= {k: d for k, (_, d) in adm.items()} | {k: d for k, (_, d) in lim.items()}
        vals = self._args(name, args, positional, f, dims, None)
        if vals is None:
            return None
        ok = True
        for k in ("F_min", "F_max", "K_min", "K_max"):
            if k not in vals:
                self.error(loc, f"{name} needs {k}")
                ok = False
        ok = self._range(vals, name, positive=["K_min", "K_max", "gamma", "soft"] + list(adm) + list(lim),
                         nonnegative=["F_min", "noise"]) and ok
        ok = self._pairs(vals, name, loc) and ok
        if not ok:
            return None
        if vals["F_min"][0] >= vals["F_max"][0]:
            self.error(vals["F_max"][1], f"out of range: {name} needs F_min < F_max, got "
                       f"[{_fmt(vals['F_min'][0])}, {_fmt(vals['F_max'][0])}]")
            return None
        if vals["K_min"][0] > vals["K_max"][0]:
            self.error(vals["K_max"][1], f"out of range: {name} needs K_min <= K_max, got "
                       f"[{_fmt(vals['K_min'][0])}, {_fmt(vals['K_max'][0])}]")
            return None
        kw: dict[str, AnyType] = self._kw(vals, adm) | self._kw(vals, lim)
        for k in ("speed", "gamma", "noise", "soft"):
            if k in vals:
                kw[k] = vals[k][0]
        return ForceBounded(axis, vals["F_min"][0], vals["F_max"][0], vals["K_min"][0], vals["K_max"][0],
                            direction=direction, **kw)

    def _b_Stop(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                f: str) -> Skill | None:
        axes = self._axes(operands, f, name)
        dims = {k: d for k, (_, d) in LIMIT_KEYS.items()}
        vals = self._args(name, args, positional, f, dims, None)
        if axes is None or vals is None:
            return None
        ok = self._range(vals, name, positive=list(dims))
        if axes:
            ok = self._kind_keys(vals, name, any(not is_angular(a) for a, _ in axes),
                                 any(is_angular(a) for a, _ in axes)) and ok
        if not ok:
            return None
        return Stop(tuple(a for a, _ in axes), **self._kw(vals, LIMIT_KEYS))

    def _gripper(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                 f: str) -> str | None:
        if args or positional:
            self.error(loc, f"{name} takes no arguments")
            return None
        if len(operands) != 1 or not isinstance(operands[0], Token) or operands[0].type != "NAME" \
                or "." in operands[0]:
            self.error(loc, f"{name} takes one gripper name (e.g. follower, leader, left, right)")
            return None
        return str(operands[0])

    def _b_OpenGripper(self, *a: AnyType) -> Skill | None:
        g = self._gripper(*a)
        return None if g is None else OpenGripper(g)

    def _b_CloseGripper(self, *a: AnyType) -> Skill | None:
        g = self._gripper(*a)
        return None if g is None else CloseGripper(g)

    def _b_Wait(self, name: str, loc: Loc, operands: list, args: list[_Arg], positional: list[Tree],
                f: str) -> Skill | None:
        if args:
            self.error(args[0].key_loc, "Wait takes only a duration, e.g. Wait 0.5 s")
            return None
        vals = list(operands) + list(positional)
        if len(vals) != 1:
            self.error(loc, "Wait takes one duration, e.g. Wait 0.5 s")
            return None
        v = self._value(vals[0], f, "time", "Wait duration")
        if v is None:
            return None
        if not v > 0:
            self.error(self.loc_of(vals[0], f), f"out of range: Wait duration must be positive, got {_fmt(v)}")
            return None
        return Wait(v)

    # ---------------------------------------------------------------- guards
    def _condition(self, tree: AnyType, f: str) -> Condition | None:
        if tree.data == "comparison":
            return self._comparison(tree, f)
        terms = [self._condition(c, f) for c in tree.children]
        if any(t is None for t in terms):
            return None
        out = terms[0]
        for t in terms[1:]:
            out = (out & t) if tree.data == "conjunction" else (out | t)  # type: ignore[operator]
        return out

    def _signal(self, tree: Tree, f: str) -> Signal | None:
        kind = tree.data
        absolute = kind in ("sig_abs", "sig_abs_call")
        toks = tree.children
        loc = self.loc_of(toks[0], f)
        name = str(toks[0])
        known = "Fx Fy Fz Tx Ty Tz, |F|, |T|, F(axis), T(axis), an axis (x ... psi, task.comp), dot(axis), time"
        if kind in ("sig_call", "sig_abs_call"):
            arg = str(toks[1])
            aloc = self.loc_of(toks[1], f)
            if name not in ("F", "T", "dot"):
                self.error(loc, f"unknown signal function '{name}'; use F(axis), T(axis) or dot(axis)")
                return None
            prob = axis_problem(arg)
            if prob:
                self.error(aloc, prob)
                return None
            if name == "F" and is_angular(arg):
                self.error(aloc, f"F({arg}): '{arg}' is angular, its wrench is a torque: write T({arg})")
                return None
            if name == "T" and not is_angular(arg):
                self.error(aloc, f"T({arg}): '{arg}' is linear, its wrench is a force: write F({arg})")
                return None
            return Signal("velocity" if name == "dot" else "wrench", arg, absolute)
        if name in WRENCH_NAMES:
            return Signal("wrench", WRENCH_NAMES[name], absolute)
        if name == "time":
            return Signal("time", None, absolute)
        if name in ("F", "T"):
            if absolute:
                return Signal("force_norm" if name == "F" else "torque_norm")
            self.error(loc, f"'{name}' alone is not a signal: write |{name}| for the norm, or a component "
                       f"({'Fx Fy Fz' if name == 'F' else 'Tx Ty Tz'})")
            return None
        if axis_problem(name) is None:
            return Signal("position", name, absolute)
        self.error(loc, f"unknown signal '{name}'; signals: {known}")
        return None

    def _comparison(self, tree: Tree, f: str) -> Condition | None:
        sig_tree, op_tok, val_tree = tree.children
        sig = self._signal(sig_tree, f)
        if sig is None:
            return None
        v = self._value(val_tree, f, sig.dimension, f"the threshold of {sig.describe()}")
        if v is None:
            return None
        if sig.nonnegative and v < 0:
            self.error(self.loc_of(val_tree, f), f"out of range: {sig.describe()} is never negative, "
                       f"the threshold {_fmt(v)} makes the guard {'always' if str(op_tok)[0] == '>' else 'never'}"
                       " true")
            return None
        return Compare(sig, str(op_tok), v)

    def _duration(self, tree: AnyType, f: str, what: str) -> float | None:
        v = self._value(tree, f, "time", what)
        if v is not None and not v > 0:
            self.error(self.loc_of(tree, f), f"out of range: {what} must be positive, got {_fmt(v)}")
            return None
        return v

    def _guard(self, g: Tree, f: str) -> tuple[Transition | None, tuple[str, Loc] | None, str]:
        """(transition or None, (target, loc) or None, kind)."""
        kind = {"until": "until", "when": "if", "timeout": "timeout"}[g.data]
        ch = g.children
        goto_tree = ch[-1]
        target: tuple[str, Loc] | None = None
        ok = True
        if goto_tree is not None:
            ttok = goto_tree.children[0]
            target = (str(ttok), self.loc_of(ttok, f))
            if "." in target[0]:
                self.error(target[1], f"state names cannot contain '.', got '{target[0]}'")
                ok = False
        if kind == "timeout":
            d = self._duration(ch[0], f, "timeout")
            if d is None or not ok or target is None:
                return None, target, kind
            return Transition("timeout", Compare(time_in_state, ">=", d), target[0]), target, kind
        cond = self._condition(ch[0], f)
        dwell = 0.0
        if ch[1] is not None:
            dv = self._duration(ch[1].children[0], f, "'for' duration")
            if dv is None:
                ok = False
            else:
                dwell = dv
        if cond is None or not ok:
            return None, target, kind
        return Transition(kind, cond, target[0] if target else None, dwell), target, kind

    # ---------------------------------------------------------------- states
    def _states(self) -> tuple[list[State], list[StateInfo]]:
        states: list[State] = []
        infos: list[StateInfo] = []
        for f, item in self.state_trees:
            if item.data == "broken_decl":  # did not parse: its place is known, nothing else
                infos.append(StateInfo(str(item.children[1]), StateKind.SKILL, None, None, None, None,
                                       unknown=True))
                continue
            head = item.children[0]
            name = str(head)
            loc = self.loc_of(head, f)
            if "." in name:
                self.error(loc, f"state names cannot contain '.', got '{name}'")
                name = name.replace(".", "_")
            if item.data in ("success_state", "failure_state"):
                kind = StateKind.SUCCESS if item.data == "success_state" else StateKind.FAILURE
                infos.append(StateInfo(name, kind, loc, [], False, True))
                states.append(State(name, kind=kind))
                continue
            skill = self._instruction(item.children[1], f)
            trans: list[Transition] = []
            targets: list[tuple[str, Loc]] = []
            all_ok = skill is not None
            kinds: list[tuple[str, bool]] = []  # (kind, has explicit target)
            for g in item.children[2:]:
                tr, tgt, gk = self._guard(g, f)
                kinds.append((gk, tgt is not None))
                if tgt is not None:
                    targets.append(tgt)
                if tr is None:
                    all_ok = False
                else:
                    trans.append(tr)
            has_until = any(k == "until" for k, _ in kinds)
            seq_until = any(k == "until" and not t for k, t in kinds)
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
                    self.error(loc, str(exc))
        return states, infos


def _fmt(v: float) -> str:
    return f"{v:g}"


def _at(loc: Loc) -> str:
    return f"{os.path.basename(loc[0])}:{loc[1]}:{loc[2]}"


def _stem(path: str) -> str:
    base = os.path.splitext(os.path.basename(path))[0]
    s = re.sub(r"\W", "_", base) or "program"
    return s if s.isidentifier() else f"p_{s}"


def _read_file(path: str) -> str:
    with open(path, encoding="utf-8") as fh:
        return fh.read()


__all__ = ["BUILTINS", "Checker"]
