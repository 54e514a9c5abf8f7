"""What a skill asks of the controller, per task variable (Remark 5).

Each component of a task vector (``x``, ``y``, ``z``, ``phi``, ``theta``,
``psi``) gets an :class:`AxisCommand`: a base mode, P (track a position
target) or V (track a velocity target), optionally with admittance A
(13-15, 33d-e) and/or a robust force bound F (16-32, 37). Modes mix freely
in one QP (hybrid force/position control) and may change between cycles.

Sign conventions (``docs/conventions.md``):

* the wrench µ is the force/torque the environment applies *to the robot*,
  expressed in the task frame, ordered like the task vector and conjugate to
  it (τ_ext = Jᵀ µ);
* along a force-bounded component the contact force is positive when
  pressing: ``F = −direction · µ_c``, where ``direction`` (±1) is the sign of
  the motion that presses, so that F grows with the approach velocity as in
  (37).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum, IntEnum

from forceskills.errors import ConfigError
from forceskills.validation import check_number


class Mode(str, Enum):
    """Base control mode of a task component."""

    P = "P"  # track a position target (Ruckig, position interface)
    V = "V"  # track a velocity target (Ruckig, velocity interface)


@dataclass(frozen=True)
class Admittance:
    """Mass-damper filter µ = M Δẍ + D Δẋ (13) on one component (SI units;
    kg and N·s/m for linear components, kg·m²/rad and N·m·s/rad for angles)."""

    mass: float
    damping: float

    def __post_init__(self) -> None:
        check_number("admittance mass", self.mass, lo=0.0, lo_open=True)
        check_number("admittance damping", self.damping, lo=0.0, lo_open=True)


@dataclass(frozen=True)
class ForceBound:
    """Robust bound F_min ≤ F ≤ F_max on the contact force along one component (29).

    ``k_min``/``k_max``: environment stiffness interval (17); ``noise``:
    half-width of the measurement-noise box Δ^F on F (18); ``model_error``:
    half-widths of the model-error box v^F on (F, Ḟ) (19); ``gamma``: the
    braking acceleration γx > 0 of (32) along the component; ``soft``: the
    slack weight ρ of (38-39), ``None`` for a hard constraint.
    ``f_min`` is enforced only once the measured force minus the noise and
    model-error half-widths has reached it (before contact the lower bound
    would demand an impact, and a noisy first touch would make it conflict
    with the upper one).
    """

    f_min: float
    f_max: float
    k_min: float
    k_max: float
    direction: int = 1
    gamma: float = 0.05
    noise: float = 0.0
    model_error: tuple[float, float] = (0.0, 0.0)
    soft: float | None = None

    def __post_init__(self) -> None:
        # every value finite: a NaN half-width made every row's bound NaN, and the QP dropped the rows
        for k in ("f_min", "f_max", "k_min", "k_max"):
            check_number(f"force bound {k}", getattr(self, k))
        check_number("force bound gamma", self.gamma, lo=0.0, lo_open=True)
        check_number("force bound noise", self.noise, lo=0.0)
        me = self.model_error
        if not isinstance(me, (tuple, list)) or len(me) != 2:
            raise ConfigError(f"force bound model_error is two half-widths (on F, on dF/dt), got {me!r}")
        object.__setattr__(self, "model_error", (check_number("force bound model_error[0]", me[0], lo=0.0),
                                                 check_number("force bound model_error[1]", me[1], lo=0.0)))
        if not (0.0 <= self.f_min < self.f_max):
            raise ConfigError(f"force bound needs 0 <= f_min < f_max, got [{self.f_min}, {self.f_max}]")
        if not (0.0 < self.k_min <= self.k_max):
            raise ConfigError(f"force bound needs 0 < k_min <= k_max, got [{self.k_min}, {self.k_max}]")
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise ConfigError(f"force bound direction must be +1 or -1, got {self.direction!r}")
        if 2 * (self.noise + self.model_error[0]) >= self.f_max - self.f_min:
            raise ConfigError(
                f"force band [{self.f_min}, {self.f_max}] N is narrower than the uncertainty "
                f"2*(noise + model error) = {2 * (self.noise + self.model_error[0]):.3g} N"
            )
        if self.soft is not None and not 0 < check_number("slack weight rho", self.soft) <= MAX_SLACK_WEIGHT:
            raise ConfigError(f"slack weight rho must be in (0, {MAX_SLACK_WEIGHT:g}], got {self.soft}: above, the "
                              "stage-1 QP is too ill-conditioned to solve in a cycle (a hard bound: no soft)")


#: the largest slack weight rho of (38): the stage-1 Hessian's condition grows with rho. On the
#: peg-in-hole cell (docs/controller.md, "Soft bounds") DAQP solved every cycle up to 1e7, with the
#: cycle's p99 at 2.9 ms for 1e6 and 4.6 ms for 1e7 (over the 4 ms period); at 1e8 it failed 11
#: cycles of 75 (iteration limit), at 1e9 69
MAX_SLACK_WEIGHT = 1.0e6


@dataclass(frozen=True)
class Weights:
    """Per-component weights of the tracking cost L (8): diagonal entries of
    Q_p, Q_v, Q_p,v and entries of g_p, g_v."""

    qp: float = 1.0
    qv: float = 0.1
    qpv: float = 0.0
    gp: float = 0.0
    gv: float = 0.0

    def __post_init__(self) -> None:
        # a negative or non-finite diagonal weight made the cost meaningless (the axis froze, ok=True)
        for k in ("qp", "qv", "qpv"):
            check_number(f"weight {k}", getattr(self, k), lo=0.0)
        for k in ("gp", "gv"):
            check_number(f"weight {k}", getattr(self, k))


@dataclass(frozen=True)
class Limits:
    """Trajectory-generation bounds of one component (Ruckig): velocity,
    acceleration, jerk (m/s, m/s², m/s³ or rad/s, rad/s², rad/s³)."""

    v_max: float = 0.25
    a_max: float = 1.0
    j_max: float = 20.0

    def __post_init__(self) -> None:
        for k in ("v_max", "a_max", "j_max"):
            check_number(f"trajectory limit {k}", getattr(self, k), lo=0.0, lo_open=True)


DEFAULT_LINEAR_LIMITS = Limits(0.25, 1.0, 20.0)
DEFAULT_ANGULAR_LIMITS = Limits(1.0, 4.0, 80.0)


class Priority(IntEnum):
    """Priority levels of the task-level QP (``docs/controller.md``, "Priorities"): lower is higher.

    By default an axis's level follows from its command: held axes (P holding a
    position, V stopping at zero) above moving ones (P toward a target, V at a
    speed), above compliant ones (admittance). Force bounds are constraints on
    every level."""

    HOLD = 1
    MOTION = 2
    COMPLIANCE = 3


@dataclass(frozen=True)
class AxisCommand:
    """The request for one task component during one skill.

    ``target``: position (P) or velocity (V); ``None`` in P mode holds the
    position the component had when the command was first applied.
    """

    mode: Mode = Mode.P
    target: float | None = None
    admittance: Admittance | None = None
    force_bound: ForceBound | None = None
    limits: Limits | None = None
    weights: Weights = field(default_factory=Weights)
    #: the axis's priority level (None: from the mode, :attr:`level`)
    priority: Priority | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.mode, Mode):
            try:
                object.__setattr__(self, "mode", Mode(self.mode))
            except ValueError:
                raise ConfigError(f"axis mode must be P or V, got {self.mode!r}") from None
        for name, cls in (("admittance", Admittance), ("force_bound", ForceBound), ("limits", Limits),
                          ("weights", Weights)):
            value = getattr(self, name)
            if (value is not None or name == "weights") and not isinstance(value, cls):
                raise ConfigError(f"axis {name} must be a {cls.__name__}, got {value!r}")
        if self.priority is not None:
            try:
                if isinstance(self.priority, bool) or float(self.priority) != int(self.priority):  # type: ignore[arg-type]
                    raise ValueError
                object.__setattr__(self, "priority", Priority(int(self.priority)))  # type: ignore[arg-type]
            except (ValueError, TypeError, OverflowError):
                raise ConfigError(f"priority must be 1 (hold), 2 (motion) or 3 (compliance), "
                                  f"got {self.priority!r}") from None
        if self.mode is Mode.V and self.target is None:
            object.__setattr__(self, "target", 0.0)
        if self.target is not None:
            object.__setattr__(self, "target", check_number("axis target", self.target))

    def with_target(self, target: float | None) -> "AxisCommand":
        return replace(self, target=target)

    @property
    def level(self) -> Priority:
        """The priority level: the one set, else from the mode (A: compliance; P holding or V at
        zero: hold; a P target or a V speed: motion)."""
        if self.priority is not None:
            return self.priority
        if self.admittance is not None:
            return Priority.COMPLIANCE
        if (self.mode is Mode.P and self.target is None) or (self.mode is Mode.V and self.target == 0.0):
            return Priority.HOLD
        return Priority.MOTION

    @property
    def label(self) -> str:
        """Mode letters as in the paper's tables: P, V, A, F combined (e.g. 'VF', 'PA')."""
        s = self.mode.value
        if self.admittance is not None:
            s += "A"
        if self.force_bound is not None:
            s += "F"
        return s


def hold() -> AxisCommand:
    """P mode holding the current position."""
    return AxisCommand(Mode.P, None)


def velocity(v: float, **kw: object) -> AxisCommand:
    return AxisCommand(Mode.V, v, **kw)  # type: ignore[arg-type]


def position(x: float, **kw: object) -> AxisCommand:
    return AxisCommand(Mode.P, x, **kw)  # type: ignore[arg-type]


def compliant(mass: float, damping: float, **kw: object) -> AxisCommand:
    """A: pure admittance on a zero velocity target (as in Appendix A)."""
    return AxisCommand(Mode.V, 0.0, admittance=Admittance(mass, damping), **kw)  # type: ignore[arg-type]
