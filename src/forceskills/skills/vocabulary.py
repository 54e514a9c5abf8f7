"""The skill vocabulary: per-variable control modes P, V, A, F (section 4.3, Remark 5; section 4.4).

A skill sets, for every task variable (controller *axis*) it names, an
:class:`~forceskills.control.commands.AxisCommand`: a base mode (P: track a
position, V: track a velocity), optionally admittance A (13-15) and/or a
robust force bound F (16-32), with speed/acceleration/jerk limits for the
trajectory generator. Skills combine into one instruction with ``+`` (the
task language writes ``-``, as in the paper's
``MoveAlongZ [+10mm/s]-Admittance[XY]``): each part commands its own axes,
so modes mix per variable (hybrid force/position control, Remark 5).

Axes an instruction does not name **hold their position** (P mode, target
``None``: the position at the moment the state is entered).

===================  ==========================================  ======  ==============================
skill                what it commands                            label   completes when
===================  ==========================================  ======  ==============================
``MoveTo``           P on the axes of a named pose               P (PA)  every axis is at its target
``MoveAlong``        V at a speed on one linear axis             V (VA)  never (needs a guard)
``RotateAbout``      V at a speed on one angular axis            V (VA)  never (needs a guard)
``Compliant``        admittance on a zero velocity target        VA      never (needs a guard)
``ForceBounded``     V (default speed 0) with a force bound      VF/VAF  never (needs a guard)
``Stop``             V with target 0 (decelerate in the limits)  V       the named axes are at rest
``OpenGripper``      a gripper command, axes hold                --      the gripper is no longer busy
``CloseGripper``     a gripper command, axes hold                --      the gripper is no longer busy
``Wait``             nothing, axes hold                          --      the duration has elapsed
===================  ==========================================  ======  ==============================

All values are SI (m, rad, m/s, rad/s, N, N·m, kg, kg·m²/rad, N·s/m,
N·m·s/rad, N/m, s); the task language converts at the edge
(:mod:`forceskills.skills.units`). Axis names are components of the
program's primary task (``x y z phi theta psi``) or ``task.comp``; the mapping
to controller axes happens at bind time (:mod:`forceskills.skills.executor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Protocol, Sequence

from forceskills.control.commands import (
    DEFAULT_ANGULAR_LIMITS,
    DEFAULT_LINEAR_LIMITS,
    MAX_SLACK_WEIGHT,
    Admittance,
    AxisCommand,
    ForceBound,
    Limits,
    Mode,
    Priority,
)
from forceskills.errors import ConfigError
from forceskills.hal import POSE_PENDING, PosePending
from forceskills.skills.axes import check_axis, is_angular, normalize_axes, qualify
from forceskills.skills.parameters import (
    AxisKind,
    Ordered,
    ParamSpec,
    Problem,
    RequiredOn,
    Rule,
    Together,
    ValueRule,
    WithinLimit,
    check,
    param,
    parameters_of,
)
from forceskills.skills.port import CellPort
from forceskills.skills.units import Dimension as D

if TYPE_CHECKING:  # pragma: no cover
    from forceskills.skills.guards import GuardInputs
    from forceskills.skills.program import Pose

#: MoveTo completion defaults: position and velocity tolerances
DEFAULT_TOL = 1e-4  # m
DEFAULT_TOL_ROT = math.pi / 1800.0  # 0.1 deg
REST_SPEED = 1e-3  # m/s: "at rest" for Stop and MoveTo
REST_SPEED_ROT = math.pi / 180.0  # 1 deg/s


class BindContext(Protocol):
    """What a skill needs to know of the controller and program when it is bound."""

    task: str

    @property
    def axis_names(self) -> Sequence[str]: ...

    def index(self, axis: str, where: str) -> int: ...

    def pose(self, name: str) -> "Pose": ...


class SkillPlan:
    """One skill part bound to a controller: its static axis commands, what it
    does when its state is entered, and its completion test.

    ``enter(cell)`` returns extra (dynamic) commands, an error message (a
    pose the cell cannot provide), or ``POSE_PENDING`` (the cell has asked for
    the pose and has no answer yet: the executor holds the part's axes and calls
    ``enter`` again next cycle); ``done(cell, inputs)`` is None when the
    part never completes on its own.
    """

    __slots__ = ("commands", "enter", "done", "needs_kinematics")

    def __init__(self, commands: dict[int, AxisCommand] | None = None,
                 enter: Callable[[CellPort], "dict[int, AxisCommand] | str | PosePending"] | None = None,
                 done: "Callable[[CellPort, GuardInputs], bool] | None" = None,
                 needs_kinematics: bool = False) -> None:
        self.commands = commands or {}
        self.enter = enter
        self.done = done
        self.needs_kinematics = needs_kinematics


class OperandForm(StrEnum):
    """What a skill takes before its ``[...]`` arguments in the task language."""

    POSE = "POSE"
    AXIS = "AXIS"
    SIGNED_AXIS = "±AXIS"
    AXES = "AXES"
    OPTIONAL_AXES = "[AXES]"
    GRIPPER = "GRIPPER"
    DURATION = "DURATION"


def kind_of(axis: str) -> AxisKind:
    return AxisKind.ANGULAR if is_angular(axis) else AxisKind.LINEAR


def kinds_of(axes: Sequence[str]) -> frozenset[AxisKind]:
    return frozenset(kind_of(a) for a in axes)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class Skill:
    """Base of the skill vocabulary. ``a + b`` composes skills into one
    :class:`Motion` (per-variable modes in one instruction).

    A built-in skill of the task language declares how the language writes it
    (``NAMES``, ``OPERANDS``, ``EXAMPLE``) and its parameters on its fields
    (:func:`~forceskills.skills.parameters.param`, relations in ``RULES``); its
    constructor validates from those declarations, and so does the checker.
    """

    #: the task language's names of the skill (the first is the canonical one); () for Motion
    NAMES: ClassVar[tuple[str, ...]] = ()
    OPERANDS: ClassVar[OperandForm | None] = None
    EXAMPLE: ClassVar[str] = ""
    #: the axis kind a single-axis skill is made for (None: any, or several axes)
    AXIS_KIND: ClassVar[AxisKind | None] = None
    RULES: ClassVar[tuple[Rule, ...]] = ()

    def __add__(self, other: "Skill") -> "Motion":
        if not isinstance(other, Skill):
            return NotImplemented
        return Motion(self.parts() + other.parts())

    def parts(self) -> tuple["Skill", ...]:
        return (self,)

    @classmethod
    def parameters(cls, kind: AxisKind | None = None) -> dict[str, ParamSpec]:
        """The parameters the skill takes, by key; with ``kind``, those that apply to that axis kind."""
        return {s.key: s for s in parameters_of(cls) if kind is None or s.applies in (None, kind)}

    @classmethod
    def check_parameters(cls, skill: str, values: dict[str, Any], kinds: frozenset[AxisKind] | None
                         ) -> list[Problem]:
        """Every :class:`~forceskills.skills.parameters.Problem` of ``values`` (key -> SI value)."""
        return check(skill, parameters_of(cls), cls.RULES, values, kinds)

    def axis_kinds(self) -> frozenset[AxisKind] | None:
        """The kinds of the axes the skill names (None: not known before binding)."""
        return kinds_of(self.axes_named)

    def _validate(self) -> None:
        """Raise ConfigError on the first problem of the parameters (the schema's rules)."""
        values = {s.key: getattr(self, s.field) for s in parameters_of(type(self))}
        problems = self.check_parameters(type(self).__name__, values, self.axis_kinds())
        if problems:
            raise ConfigError(problems[0].message)

    @property
    def axes_named(self) -> tuple[str, ...]:
        """Program-level axis names this skill commands."""
        return ()

    @property
    def completes(self) -> bool:
        """True when the skill ends on its own (MoveTo, Stop, grippers, Wait)."""
        return False

    @property
    def label(self) -> str:
        """Short mode summary, e.g. ``z:V x:VA``."""
        return type(self).__name__

    def plan(self, ctx: BindContext) -> SkillPlan:  # pragma: no cover - abstract
        raise NotImplementedError


_CTRL = "the controller's"


@dataclass(frozen=True, kw_only=True)
class _Limited(Skill):
    """Trajectory limits per axis kind (``None``: the controller's defaults, 0.25 m/s,
    1 m/s², 20 m/s³ linear; 1 rad/s, 4 rad/s², 80 rad/s³ angular)."""

    v_max: float | None = param(
        "v_max", D.SPEED, ValueRule.POSITIVE, "speed limit on linear axes", default=None,
        applies=AxisKind.LINEAR, default_doc=f"{_CTRL} {DEFAULT_LINEAR_LIMITS.v_max:g} m/s")
    a_max: float | None = param(
        "a_max", D.ACCELERATION, ValueRule.POSITIVE, "acceleration limit on linear axes", default=None,
        applies=AxisKind.LINEAR, default_doc=f"{_CTRL} {DEFAULT_LINEAR_LIMITS.a_max:g} m/s2")
    j_max: float | None = param(
        "j_max", D.JERK, ValueRule.POSITIVE, "jerk limit on linear axes", default=None,
        applies=AxisKind.LINEAR, default_doc=f"{_CTRL} {DEFAULT_LINEAR_LIMITS.j_max:g} m/s3")
    v_max_rot: float | None = param(
        "v_max_rot", D.ANGULAR_SPEED, ValueRule.POSITIVE, "speed limit on angular axes", default=None,
        applies=AxisKind.ANGULAR, default_doc=f"{_CTRL} {DEFAULT_ANGULAR_LIMITS.v_max:g} rad/s")
    a_max_rot: float | None = param(
        "a_max_rot", D.ANGULAR_ACCELERATION, ValueRule.POSITIVE, "acceleration limit on angular axes",
        default=None, applies=AxisKind.ANGULAR, default_doc=f"{_CTRL} {DEFAULT_ANGULAR_LIMITS.a_max:g} rad/s2")
    j_max_rot: float | None = param(
        "j_max_rot", D.ANGULAR_JERK, ValueRule.POSITIVE, "jerk limit on angular axes", default=None,
        applies=AxisKind.ANGULAR, default_doc=f"{_CTRL} {DEFAULT_ANGULAR_LIMITS.j_max:g} rad/s3")

    priority: float | None = param(
        "priority", D.NUMBER, ValueRule.POSITIVE,
        "the priority level of the skill's axes in the task-level QP (1 highest; docs/controller.md, "
        "\"Priorities\")", default=None, bounds=(1.0, 3.0), integer=True,
        default_doc="from the mode: 1 held (Stop, a held P), 2 moving (P to a target, V), 3 compliant (A)")

    @property
    def level(self) -> Priority | None:
        """The priority level set in the program (None: the one the mode implies)."""
        return None if self.priority is None else Priority(int(self.priority))

    def limits_for(self, angular: bool, v_floor: float = 0.0) -> Limits | None:
        """The Limits of one axis kind; ``v_floor`` raises the default v_max to a commanded speed."""
        if angular:
            v, a, j, d = self.v_max_rot, self.a_max_rot, self.j_max_rot, DEFAULT_ANGULAR_LIMITS
        else:
            v, a, j, d = self.v_max, self.a_max, self.j_max, DEFAULT_LINEAR_LIMITS
        if v is None and a is None and j is None and v_floor <= d.v_max:
            return None
        return Limits(v if v is not None else max(d.v_max, v_floor),
                      a if a is not None else d.a_max, j if j is not None else d.j_max)


@dataclass(frozen=True, kw_only=True)
class _Compliance(Skill):
    """Admittance parameters (13): M, D for linear axes, M_rot, D_rot for angular ones."""

    RULES: ClassVar[tuple[Rule, ...]] = (Together("M", "D"), Together("M_rot", "D_rot"))

    mass: float | None = param(
        "M", D.MASS, ValueRule.POSITIVE, "admittance mass (13) on linear axes", default=None,
        applies=AxisKind.LINEAR, default_doc="no admittance")
    damping: float | None = param(
        "D", D.DAMPING, ValueRule.POSITIVE, "admittance damping (13) on linear axes", default=None,
        applies=AxisKind.LINEAR, default_doc="no admittance")
    mass_rot: float | None = param(
        "M_rot", D.INERTIA, ValueRule.POSITIVE, "admittance rotational inertia (13) on angular axes",
        default=None, applies=AxisKind.ANGULAR, default_doc="no admittance")
    damping_rot: float | None = param(
        "D_rot", D.ROTATIONAL_DAMPING, ValueRule.POSITIVE,
        "admittance rotational damping (13) on angular axes", default=None, applies=AxisKind.ANGULAR,
        default_doc="no admittance")

    def admittance_for(self, angular: bool) -> Admittance | None:
        if angular:
            return None if self.mass_rot is None else Admittance(self.mass_rot, self.damping_rot)  # type: ignore[arg-type]
        return None if self.mass is None else Admittance(self.mass, self.damping)  # type: ignore[arg-type]


# ------------------------------------------------------------------ motion
@dataclass(frozen=True)
class MoveTo(_Limited, _Compliance):
    """P mode to a named pose (section 6.2 "Approach with alignment").

    The pose is declared in the program (literal, or provided by the cell
    at the moment the state is entered). Completes when every axis of the
    pose is within ``tol``/``tol_rot`` of its target and at rest. With M, D
    (and/or M_rot, D_rot) the motion is compliant too (PA).
    """

    NAMES: ClassVar[tuple[str, ...]] = ("MoveTo",)
    OPERANDS: ClassVar[OperandForm] = OperandForm.POSE
    EXAMPLE: ClassVar[str] = "MoveTo appr_ins [v_max = 50 mm/s]"

    pose: str
    tol: float = param("tol", D.LENGTH, ValueRule.POSITIVE, "position tolerance of completion",
                       default=DEFAULT_TOL, bounds=(1e-6, 0.1))
    tol_rot: float = param("tol_rot", D.ANGLE, ValueRule.POSITIVE, "angle tolerance of completion",
                           default=DEFAULT_TOL_ROT, bounds=(1e-6, 0.5))

    def __post_init__(self) -> None:
        if not isinstance(self.pose, str) or not self.pose:
            raise ConfigError(f"MoveTo needs a pose name, got {self.pose!r}")
        self._validate()

    def axis_kinds(self) -> frozenset[AxisKind] | None:
        return None  # the pose's axes (maybe from the cell) are known when the program is bound

    @property
    def completes(self) -> bool:
        return True

    def pose_axes(self, ctx: BindContext) -> tuple[str, ...]:
        p = ctx.pose(self.pose)
        return tuple(a for a, _ in p.values) if p.values else ()

    def _commands(self, ctx: BindContext, values: Sequence[tuple[str, float]]
                  ) -> tuple[dict[int, AxisCommand], list[tuple[int, float, bool]]]:
        cmds: dict[int, AxisCommand] = {}
        targets: list[tuple[int, float, bool]] = []
        for axis, val in values:
            i = ctx.index(axis, f"pose '{self.pose}'")
            ang = is_angular(axis)
            cmds[i] = AxisCommand(Mode.P, float(val), admittance=self.admittance_for(ang),
                                  limits=self.limits_for(ang), priority=self.level)
            targets.append((i, float(val), ang))
        return cmds, targets

    def plan(self, ctx: BindContext) -> SkillPlan:
        pose = ctx.pose(self.pose)
        targets: list[tuple[int, float, bool]] = []
        static: dict[int, AxisCommand] = {}
        if not pose.from_cell:
            static, targets = self._commands(ctx, pose.values or ())
        elif pose.values:  # the fallback must fit the controller: check its axes now
            for a, _ in pose.values:
                ctx.index(a, f"pose '{self.pose}'")
        tol, tol_rot = self.tol, self.tol_rot

        def enter(cell: CellPort) -> dict[int, AxisCommand] | str | PosePending:
            if not pose.from_cell:
                return {}
            got = cell.named_pose(self.pose)
            if got is POSE_PENDING:
                return POSE_PENDING
            if not isinstance(got, dict):
                if not pose.values:
                    return f"pose '{self.pose}' is not provided by the cell"
                values: Sequence[tuple[str, float]] = pose.values
            else:
                # the cell describes the scene, not the controller: axes the controller
                # does not have (psi for a 5-dimensional insertion task) are left out
                names = set(ctx.axis_names)
                try:
                    for a, _ in got.items():
                        check_axis(a)
                except ConfigError as exc:
                    return f"pose '{self.pose}' from the cell: {exc}"
                values = tuple((a, v) for a, v in got.items() if qualify(a, ctx.task) in names)
                if not values:
                    return (f"pose '{self.pose}' from the cell names no axis of the controller "
                            f"({', '.join(got) or 'none'})")
            try:
                cmds, tg = self._commands(ctx, values)
            except ConfigError as exc:
                return f"pose '{self.pose}' from the cell: {exc}"
            targets[:] = tg
            return cmds

        def done(cell: CellPort, s: "GuardInputs") -> bool:
            x, xd = s.x, s.xdot
            for i, tgt, ang in targets:
                if ang:
                    if abs(_wrap(x[i] - tgt)) > tol_rot or abs(xd[i]) > REST_SPEED_ROT:
                        return False
                elif abs(x[i] - tgt) > tol or abs(xd[i]) > REST_SPEED:
                    return False
            return True

        return SkillPlan(static, enter, done, needs_kinematics=True)

    @property
    def label(self) -> str:
        return f"MoveTo {self.pose}: P{'A' if self.mass is not None or self.mass_rot is not None else ''}"


@dataclass(frozen=True)
class _Along(_Limited, _Compliance):
    OPERANDS: ClassVar[OperandForm] = OperandForm.AXIS
    RULES: ClassVar[tuple[Rule, ...]] = _Compliance.RULES + (WithinLimit("speed", ("v_max", "v_max_rot")),)

    axis: str
    speed: float = param("speed", (D.SPEED, D.ANGULAR_SPEED), ValueRule.NONZERO,
                         "the velocity target (signed); a speed above the default v_max raises it",
                         positional=True, zero_hint="to stop, use Stop")

    @property
    def _angular(self) -> bool:
        return self.AXIS_KIND is AxisKind.ANGULAR

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_axis(self.axis)
        kind = kind_of(self.axis)
        if kind is not self.AXIS_KIND:
            other = next(c for c in (MoveAlong, RotateAbout) if c.AXIS_KIND is kind).__name__
            raise ConfigError(f"{name} on '{self.axis}': it is {'an' if kind is AxisKind.ANGULAR else 'a'} "
                              f"{kind} axis, use {other}")
        self._validate()

    @property
    def axes_named(self) -> tuple[str, ...]:
        return (self.axis,)

    def plan(self, ctx: BindContext) -> SkillPlan:
        i = ctx.index(self.axis, type(self).__name__)
        ang = self._angular
        cmd = AxisCommand(Mode.V, float(self.speed), admittance=self.admittance_for(ang),
                          limits=self.limits_for(ang, abs(self.speed)), priority=self.level)
        return SkillPlan({i: cmd})

    @property
    def label(self) -> str:
        return f"{self.axis}:V{'A' if (self.mass_rot if self._angular else self.mass) is not None else ''}"


@dataclass(frozen=True)
class MoveAlong(_Along):
    """V mode at ``speed`` (m/s, signed) along one linear axis (section 4.4's
    ``MoveAlongZ [+10mm/s]``; 6.2 "Compliant insertion", 7.2 "Compliant motion")."""

    NAMES: ClassVar[tuple[str, ...]] = ("MoveAlong",)
    EXAMPLE: ClassVar[str] = "MoveAlong z [75 mm/s]"
    AXIS_KIND: ClassVar[AxisKind] = AxisKind.LINEAR


@dataclass(frozen=True)
class RotateAbout(_Along):
    """V mode at ``speed`` (rad/s, signed) about one angular axis (7.2 "Force
    constrained rotation": ψ̇ = 0.1 rad/s)."""

    NAMES: ClassVar[tuple[str, ...]] = ("RotateAbout",)
    EXAMPLE: ClassVar[str] = "RotateAbout psi [0.1 rad/s]"
    AXIS_KIND: ClassVar[AxisKind] = AxisKind.ANGULAR


@dataclass(frozen=True)
class Compliant(_Compliance, _Limited):
    """Compliant motion skill (Remark 5): admittance (13) on a zero velocity
    target on each named axis, M/D on linear, M_rot/D_rot on angular axes
    (6.3: M = 0.2 kg, M_rot = 0.1 kg·m²/rad, D = 15 N·s/m, D_rot = 15 N·m·s/rad)."""

    NAMES: ClassVar[tuple[str, ...]] = ("Compliant", "Admittance")
    OPERANDS: ClassVar[OperandForm] = OperandForm.AXES
    EXAMPLE: ClassVar[str] = "Compliant x y [M = 0.2 kg, D = 15 Ns/m]"
    RULES: ClassVar[tuple[Rule, ...]] = (RequiredOn(AxisKind.LINEAR, ("M", "D")),
                                         RequiredOn(AxisKind.ANGULAR, ("M_rot", "D_rot")))

    axes: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", normalize_axes(self.axes))
        if not self.axes:
            raise ConfigError("Compliant needs at least one axis")
        self._validate()

    @property
    def axes_named(self) -> tuple[str, ...]:
        return self.axes

    def plan(self, ctx: BindContext) -> SkillPlan:
        cmds: dict[int, AxisCommand] = {}
        lin_cmd: AxisCommand | None = None
        ang_cmd: AxisCommand | None = None
        for a in self.axes:
            i = ctx.index(a, "Compliant")
            if is_angular(a):
                if ang_cmd is None:
                    ang_cmd = AxisCommand(Mode.V, 0.0, admittance=self.admittance_for(True),
                                          limits=self.limits_for(True), priority=self.level)
                cmds[i] = ang_cmd
            else:
                if lin_cmd is None:
                    lin_cmd = AxisCommand(Mode.V, 0.0, admittance=self.admittance_for(False),
                                          limits=self.limits_for(False), priority=self.level)
                cmds[i] = lin_cmd
        return SkillPlan(cmds)

    @property
    def label(self) -> str:
        return " ".join(f"{a}:VA" for a in self.axes)


@dataclass(frozen=True)
class ForceBounded(_Limited, _Compliance):
    """Force bounding skill (Remark 5): F_min ≤ F ≤ F_max on one axis (29),
    robust to the stiffness interval [K_min, K_max] (17); 7.2-7.3 use
    [0.2, 0.5] N and [1300, 1600] N/m along z.

    ``direction`` (±1) is the sign of the motion that presses (contact force
    F = −direction·µ); the base mode is V at ``speed`` (default 0: the bound
    alone keeps the contact); M, D add admittance on the axis (VAF).
    ``gamma``: braking acceleration of (32) (None: the controller's default);
    ``noise``: half-width of the measurement noise box (18); ``soft``: slack
    weight ρ of (38-39), None for a hard bound.
    """

    NAMES: ClassVar[tuple[str, ...]] = ("ForceBounded",)
    OPERANDS: ClassVar[OperandForm] = OperandForm.SIGNED_AXIS
    EXAMPLE: ClassVar[str] = ("ForceBounded +z [F_min = 0.2 N, F_max = 0.5 N, K_min = 1300 N/m, "
                              "K_max = 1600 N/m]")
    RULES: ClassVar[tuple[Rule, ...]] = _Compliance.RULES + (Ordered("F_min", "F_max"),
                                                             Ordered("K_min", "K_max", strict=False),
                                                             WithinLimit("speed", ("v_max", "v_max_rot")))

    axis: str
    f_min: float = param("F_min", (D.FORCE, D.TORQUE), ValueRule.NONNEGATIVE,
                         "lower bound of the contact force (29), enforced once reached")
    f_max: float = param("F_max", (D.FORCE, D.TORQUE), ValueRule.POSITIVE,
                         "upper bound of the contact force (29)")
    k_min: float = param("K_min", (D.STIFFNESS, D.ROTATIONAL_STIFFNESS), ValueRule.POSITIVE,
                         "lower bound of the environment stiffness (17)")
    k_max: float = param("K_max", (D.STIFFNESS, D.ROTATIONAL_STIFFNESS), ValueRule.POSITIVE,
                         "upper bound of the environment stiffness (17)")
    direction: int = 1
    speed: float = param("speed", (D.SPEED, D.ANGULAR_SPEED), ValueRule.ANY,
                         "the velocity target under the bound", default=0.0)
    gamma: float | None = param("gamma", (D.ACCELERATION, D.ANGULAR_ACCELERATION), ValueRule.POSITIVE,
                                "braking acceleration of (32)", default=None,
                                default_doc=f"{_CTRL} {ForceBound.__dataclass_fields__['gamma'].default:g} "
                                "m/s2 (rad/s2)")
    noise: float = param("noise", (D.FORCE, D.TORQUE), ValueRule.NONNEGATIVE,
                         "half-width of the measurement noise box (18)", default=0.0)
    soft: float | None = param("soft", D.NUMBER, ValueRule.POSITIVE, "slack weight rho of (38-39)",
                               default=None, default_doc="a hard bound", bounds=(1e-6, MAX_SLACK_WEIGHT),
                               range_hint="above, the stage-1 QP is too ill-conditioned to solve in a cycle")

    def __post_init__(self) -> None:
        check_axis(self.axis)
        self._validate()
        self.force_bound()  # the controller's own checks: the band against the noise, the direction

    def force_bound(self) -> ForceBound:
        kw: dict[str, object] = {}
        if self.gamma is not None:
            kw["gamma"] = self.gamma
        return ForceBound(self.f_min, self.f_max, self.k_min, self.k_max, direction=self.direction,
                          noise=self.noise, soft=self.soft, **kw)  # type: ignore[arg-type]

    @property
    def axes_named(self) -> tuple[str, ...]:
        return (self.axis,)

    def plan(self, ctx: BindContext) -> SkillPlan:
        i = ctx.index(self.axis, "ForceBounded")
        ang = is_angular(self.axis)
        cmd = AxisCommand(Mode.V, float(self.speed), admittance=self.admittance_for(ang),
                          force_bound=self.force_bound(), limits=self.limits_for(ang, abs(self.speed)),
                          priority=self.level)
        return SkillPlan({i: cmd})

    @property
    def label(self) -> str:
        return f"{self.axis}:V{'A' if self.admittance_for(is_angular(self.axis)) else ''}F"


@dataclass(frozen=True)
class Stop(_Limited):
    """Stopping motion (6.2 step 3, 7.2 step 4): V mode with target 0 on the
    named axes, decelerating within the limits; with no axes, on every axis
    the instruction does not command otherwise (every controller axis when
    alone). Completes when those axes are at rest (|ẋ| ≤ 1 mm/s, 1 deg/s)."""

    NAMES: ClassVar[tuple[str, ...]] = ("Stop",)
    OPERANDS: ClassVar[OperandForm] = OperandForm.OPTIONAL_AXES
    EXAMPLE: ClassVar[str] = "Stop z"

    axes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", normalize_axes(self.axes) if self.axes else ())
        self._validate()

    def axis_kinds(self) -> frozenset[AxisKind] | None:
        return kinds_of(self.axes) if self.axes else None  # no axes: every axis left free

    @property
    def axes_named(self) -> tuple[str, ...]:
        return self.axes

    @property
    def completes(self) -> bool:
        return True

    def plan_indices(self, ctx: BindContext, indices: Sequence[int]) -> SkillPlan:
        lin = AxisCommand(Mode.V, 0.0, limits=self.limits_for(False), priority=self.level)
        ang = AxisCommand(Mode.V, 0.0, limits=self.limits_for(True), priority=self.level)
        names = ctx.axis_names
        cmds = {i: (ang if is_angular(names[i]) else lin) for i in indices}
        rest = tuple((i, is_angular(names[i])) for i in indices)

        def done(cell: CellPort, s: "GuardInputs") -> bool:
            xd = s.xdot
            for i, a in rest:
                if abs(xd[i]) > (REST_SPEED_ROT if a else REST_SPEED):
                    return False
            return True

        return SkillPlan(cmds, None, done, needs_kinematics=True)

    def plan(self, ctx: BindContext) -> SkillPlan:
        if self.axes:
            idx = [ctx.index(a, "Stop") for a in self.axes]
        else:
            idx = list(range(len(ctx.axis_names)))
        return self.plan_indices(ctx, idx)

    @property
    def label(self) -> str:
        return " ".join(f"{a}:V0" for a in self.axes) if self.axes else "all:V0"


# --------------------------------------------------------------- actions
@dataclass(frozen=True)
class _GripperAction(Skill):
    OPERANDS: ClassVar[OperandForm] = OperandForm.GRIPPER

    gripper: str
    _closed: bool = field(default=False, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.gripper, str) or not self.gripper.isidentifier():
            raise ConfigError(f"gripper names are identifiers like 'follower' or 'left', got {self.gripper!r}")

    @property
    def completes(self) -> bool:
        return True

    def plan(self, ctx: BindContext) -> SkillPlan:
        name, closed = self.gripper, self._closed

        def enter(cell: CellPort) -> dict[int, AxisCommand] | str:
            cell.set_gripper(name, closed)
            return {}

        def done(cell: CellPort, s: "GuardInputs") -> bool:
            return not cell.gripper_busy(name)

        return SkillPlan({}, enter, done)

    @property
    def label(self) -> str:
        return f"{type(self).__name__} {self.gripper}"


def grippers_used(skill: Skill) -> tuple[str, ...]:
    """The gripper names a skill's parts command, in order (checked against a cell's before motion)."""
    return tuple(p.gripper for p in skill.parts() if isinstance(p, _GripperAction))


@dataclass(frozen=True)
class OpenGripper(_GripperAction):
    """Open a gripper (6.2 step 5 "Opening follower gripper", 7.2 step 5); the axes hold."""

    NAMES: ClassVar[tuple[str, ...]] = ("OpenGripper",)
    EXAMPLE: ClassVar[str] = "OpenGripper follower"


@dataclass(frozen=True)
class CloseGripper(_GripperAction):
    """Close a gripper (grasp the cap, section 8); the axes hold."""

    NAMES: ClassVar[tuple[str, ...]] = ("CloseGripper",)
    EXAMPLE: ClassVar[str] = "CloseGripper follower"

    _closed: bool = field(default=True, init=False, repr=False, compare=False)


@dataclass(frozen=True)
class Wait(Skill):
    """Hold every axis for ``duration`` seconds."""

    NAMES: ClassVar[tuple[str, ...]] = ("Wait",)
    OPERANDS: ClassVar[OperandForm] = OperandForm.DURATION
    EXAMPLE: ClassVar[str] = "Wait 0.5 s"

    duration: float = param("duration", D.TIME, ValueRule.POSITIVE, "how long every axis holds",
                            positional=True)

    def __post_init__(self) -> None:
        self._validate()

    @property
    def completes(self) -> bool:
        return True

    def plan(self, ctx: BindContext) -> SkillPlan:
        d = float(self.duration)
        return SkillPlan({}, None, lambda cell, s: s.t >= d)

    @property
    def label(self) -> str:
        return f"Wait {self.duration:g} s"


# ---------------------------------------------------------------- compose
@dataclass(frozen=True)
class Motion(Skill):
    """Several skills in one instruction, each on its own axes (Remark 5, 4.4:
    ``MoveAlongZ [+10mm/s]-Admittance[XY]``). A ``Stop`` without axes covers
    every axis the other parts leave free. Completes when every part that
    completes has completed (never, if no part completes on its own)."""

    items: tuple[Skill, ...]

    def __post_init__(self) -> None:
        flat: list[Skill] = []
        for p in self.items:
            if not isinstance(p, Skill):
                raise ConfigError(f"Motion parts are skills, got {p!r}")
            flat.extend(p.parts())
        object.__setattr__(self, "items", tuple(flat))
        seen: dict[str, str] = {}
        rest_stops = 0
        grippers: set[str] = set()
        for p in flat:
            for a in p.axes_named:
                if a in seen:
                    raise ConfigError(f"axis '{a}' is commanded by both {seen[a]} and {type(p).__name__}")
                seen[a] = type(p).__name__
            if isinstance(p, Stop) and not p.axes:
                rest_stops += 1
            if isinstance(p, _GripperAction):
                if p.gripper in grippers:
                    raise ConfigError(f"gripper '{p.gripper}' is commanded twice in one instruction")
                grippers.add(p.gripper)
            if isinstance(p, Motion):  # pragma: no cover - flattened above
                raise ConfigError("nested Motion")
        if rest_stops > 1:
            raise ConfigError("only one Stop without axes per instruction")

    def parts(self) -> tuple[Skill, ...]:
        return self.items

    @property
    def axes_named(self) -> tuple[str, ...]:
        return tuple(a for p in self.items for a in p.axes_named)

    @property
    def completes(self) -> bool:
        return any(p.completes for p in self.items)

    @property
    def label(self) -> str:
        return " - ".join(p.label for p in self.items)


def plan_parts(skill: Skill, ctx: BindContext) -> list[SkillPlan]:
    """Bind every part of a skill; a Stop without axes takes the axes the others leave."""
    parts = skill.parts()
    plans: list[SkillPlan | None] = []
    taken: set[int] = set()
    rest: Stop | None = None
    for p in parts:
        if isinstance(p, Stop) and not p.axes and len(parts) > 1:
            rest = p
            plans.append(None)
            continue
        pl = p.plan(ctx)
        if isinstance(p, MoveTo):
            for a in p.pose_axes(ctx):
                taken.add(ctx.index(a, f"pose '{p.pose}'"))
        taken.update(pl.commands)
        plans.append(pl)
    if rest is not None:
        idx = [i for i in range(len(ctx.axis_names)) if i not in taken]
        plans[plans.index(None)] = rest.plan_indices(ctx, idx)
    return [p for p in plans if p is not None]


#: the built-in skills of the task language by name (``Admittance`` is the paper's name for Compliant)
LANGUAGE_SKILLS: dict[str, type[Skill]] = {
    name: cls
    for cls in (MoveTo, MoveAlong, RotateAbout, Compliant, ForceBounded, Stop, OpenGripper, CloseGripper,
                Wait)
    for name in cls.NAMES
}

__all__ = [
    "LANGUAGE_SKILLS", "BindContext", "CloseGripper", "Compliant", "ForceBounded", "Motion", "MoveAlong",
    "MoveTo", "OpenGripper", "OperandForm", "RotateAbout", "Skill", "SkillPlan", "Stop", "Wait", "kind_of", "kinds_of",
    "plan_parts",
]
