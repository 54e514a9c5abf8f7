"""The reactive force controller: Algorithm 2 (and Algorithm 1 when no axis is compliant or bounded).

One call of :meth:`ReactiveForceController.step` per control cycle turns the
measured joint state (q_k, q̇_k), the estimated wrench µ_k and the current
per-component commands into the next joint position and velocity
references (q_{k+1}, q̇_{k+1}):

1. task state x, J, J̇q̇ of every task (3), one forward-kinematics pass;
2. trajectory generation per component, re-seeded from the state of motion (3.1);
3. admittance-modified references on compliant components (13), (33d-e);
4. joint bounds by invariance control (5)-(7);
5. robust force-bound rows (28)-(32), (37), hard or soft (38)-(39);
6. stage-1 QP on the tracking cost (8), (33a); stage-2 QP in its null space (11)-(12), (40)-(41);
7. the double integrator (34) and the admittance update (35).

The step never raises on expected conditions. A failed solve, a Ruckig
error or an Euler singularity flags the cycle and commands the documented
safe fallback: every joint decelerates toward zero velocity as fast as its
bounds allow (joint limits still hold). On a stage-1 failure the
constraint group that made the problem infeasible is named.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Mapping, Sequence

import numpy as np

from forceskills.control.admittance import AdmittanceFilter
from forceskills.control.commands import (
    DEFAULT_ANGULAR_LIMITS,
    DEFAULT_LINEAR_LIMITS,
    AxisCommand,
    Mode,
    Priority,
    check_number,
)
from forceskills.control.constraints import (
    Constraint,
    CycleState,
    ForceBoundConstraint,
    JointLimitConstraint,
    RowBlock,
)
from forceskills.control.cost import TrackingCost
from forceskills.control.joint_limits import braking_command
from forceskills.control.kernels import (
    all_finite,
    any_nan,
    at_bound,
    cost_products,
    integrate,
    keep_rows,
    level_cost,
    tracking_terms,
    wrap_to_nearest,
)
from forceskills.control.kernels import warm_up as kernels_warm_up
from forceskills.control.qp import QPResult, TwoStageQP
from forceskills.control.trajectory import TrajectoryGenerator
from forceskills.errors import ConfigError
from forceskills.robots.model import RobotModel
from forceskills.tasks.pose import ANGULAR, PoseTask
from forceskills.tasks.stack import TaskStack

#: damped least squares of a saturated motion level along its direction (on the row norm, m/rad or
#: rad/rad; :meth:`ReactiveForceController._keep_direction`): conditioning only. 0.05 fades a motion
#: through a near-singular stretch (examples/03 crawls at 4 mm/s near the YuMi's wrist singularity)
ALONG_DAMPING = 0.01
#: a saturated P motion that has come no closer than STALL_PROGRESS (m or rad) to its target for
#: STALL_TIME (s) is at the edge of its reach along its line: it is damped toward rest (STALL_DAMPING
#: on the row norm, toward the joint acceleration that stops the joints in ALONG_REST_TIME). Without
#: it the arm swings across the farthest point it reaches (``unreachable``: 3.6 mm off the line,
#: still at 2 mm/s after 6 s); damping toward rest on every saturated cycle instead stops motions
#: that get through (examples/03); one cycle as the rest time creeps at ~1 mm/s for seconds and
#: 0.05 s or more lets the arm swing (measured on ``unreachable``, docs/controller.md). A stall lasts
#: until the motion gets STALL_PROGRESS closer or a new command, joint bound active or not: at rest at
#: the edge no bound is active, and ending the stall there let the level's least squares bend the
#: motion along the edge of the reach (the Panda's diagonals: 147 mm off the line)
STALL_PROGRESS = 1e-4
STALL_TIME = 0.1
STALL_DAMPING = 0.05
ALONG_REST_TIME = 0.02
#: a saturated motion's part along its direction is also pulled toward the joint acceleration that
#: stops the joints in one cycle, −q̇/Ts, with this weight times the motion's own (on
#: ‖u + q̇/Ts‖²). Without it the damping above, toward u = 0, lets the joints coast, and near a
#: singular stretch the motion builds up joint speeds (2-7 rad/s for 0.1 m/s of the TCP) from which
#: the levels above cannot be held: a held axis drifted 27 mm and a motion ran back 78 mm in
#: ``tools/wall_slide.py 200 1``; with it 0.011 mm and 14.5 mm. 5·10⁻⁶ to 2·10⁻⁵ keep ``unreachable``
#: within its targets; at 3·10⁻⁵ the YuMi's arm no longer comes to rest there (docs/controller.md)
ALONG_REST_DAMPING = 1e-5


#: stage 1's result when no level ran yet, and its slacks when there are none (shared, read-only)
_FIRST_OK = QPResult(True, 1, 0)
_NO_SLACK = np.zeros(0)
_NO_SLACK.setflags(write=False)


class Stage2(str, Enum):
    """Stage-2 objectives of Remark 4."""

    MIN_VELOCITY = "min_velocity"
    EVASIVE = "evasive"
    NONE = "none"


STAGE2_OBJECTIVES = tuple(o.value for o in Stage2)


class FallbackReason(str, Enum):
    """Why a cycle is flagged (``StepResult.ok`` is False for each of them)."""

    NONE = ""
    EULER_SINGULARITY = "euler_singularity"
    STAGE1_INFEASIBLE = "stage1_infeasible"
    STAGE1_FAILED = "stage1_failed"
    #: Ruckig rejected the input: the generator decelerates at its limits, the QP tracks that
    TRAJECTORY_GENERATION = "trajectory_generation"
    #: a constraint wrote a NaN into its row (DAQP would ignore the row): the cycle brakes
    CONSTRAINT_NOT_FINITE = "constraint_not_finite"
    #: q or q̇ handed to the controller is not finite: it brakes from the last finite state
    NONFINITE_INPUT = "nonfinite_input"


@dataclass
class StepResult:
    """Output of one cycle (arrays reused from cycle to cycle: copy to keep)."""

    q_next: np.ndarray
    v_next: np.ndarray
    u: np.ndarray
    ok: bool = True
    #: why the cycle is flagged (``FallbackReason.NONE`` when ok)
    reason: FallbackReason = FallbackReason.NONE
    #: more on the reason (the solver's exit flag), '' when there is none
    detail: str = ""
    #: the constraint group that made stage 1 infeasible ('' when feasible)
    infeasible_group: str = ""
    stage2_ok: bool = True
    qp_iterations: int = 0
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    xdot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_ref: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v_ref: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: slack values of soft force rows (0 for hard rows)
    slack_max: float = 0.0
    #: priority levels solved this cycle (1: stage 1 as one QP), levels whose QP failed (they got
    #: nothing beyond the levels above)
    levels: int = 1
    levels_failed: int = 0
    #: the motion level could not be realised and was slowed along its direction, to ``scale`` of it
    scaled: bool = False
    scale: float = 1.0
    #: a P motion came no closer to its target while saturated (``STALL_TIME``): it comes to rest
    stalled: bool = False

    @property
    def reason_text(self) -> str:
        """The reason with its detail, e.g. ``stage1_failed(exitflag 1)`` ('' when ok)."""
        r = self.reason.value
        return f"{r}({self.detail})" if self.detail else r


class ReactiveForceController:
    """Algorithm 2 over a stack of task variables on one robot.

    ``tasks`` are evaluated in one forward-kinematics pass and stacked in one
    stage-1 cost; each task component is an *axis* named ``"<task>.<comp>"``
    and gets an :class:`AxisCommand` (default: hold position).
    """

    def __init__(
        self,
        robot: RobotModel,
        tasks: Sequence[PoseTask],
        ts: float = 0.004,
        stage2: Stage2 | str = Stage2.MIN_VELOCITY,
        regularization: float = 1e-6,
        constraints: Sequence[Constraint] = (),
        priorities: bool = True,
    ) -> None:
        check_number("sampling time", ts, lo=0.0, lo_open=True)
        try:
            stage2 = Stage2(stage2)
        except ValueError:
            raise ConfigError(f"stage2 must be one of {STAGE2_OBJECTIVES}, got '{stage2}'") from None
        if isinstance(tasks, PoseTask):
            raise ConfigError("tasks is a list of PoseTask: write [task]")
        if not tasks:
            raise ConfigError("the controller needs at least one task")
        for t in tasks:
            if not isinstance(t, PoseTask):
                raise ConfigError(f"tasks are PoseTask objects, got {t!r}")
            if t.robot is not robot:  # its frame ids and Jacobian columns are another model's
                raise ConfigError(f"task '{t.name}' is built on robot '{t.robot.name}' ({t.robot.nq} joints), not on "
                                  f"the controller's robot '{robot.name}' ({robot.nq} joints): build it on the "
                                  "same RobotModel object")
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ConfigError(f"task names must be unique, got {names}")
        check_number("regularization", regularization, lo=0.0)
        self.robot = robot
        self.tasks = list(tasks)
        self.ts = float(ts)
        self.stage2 = stage2
        self.regularization = regularization
        #: strict priority levels in stage 1 (False: the paper's one weighted stage-1 cost over every axis)
        self.priorities = bool(priorities)
        kernels_warm_up()  # compiled before any loop runs (docs/dependencies.md, numba)
        n = robot.nq
        self.n = n
        #: the stacked task variables and the controller's workspace on the model's data
        self.stack = TaskStack(robot, self.tasks)
        self.workspace = self.stack.workspace(robot.data)
        self.axis_names: list[str] = []
        self._axis_angular: list[bool] = []
        axis_task: list[int] = []
        for ti, t in enumerate(self.tasks):
            for c in t.components:
                self.axis_names.append(f"{t.name}.{c}")
                self._axis_angular.append(c in ANGULAR)
                axis_task.append(ti)
        m = self.stack.m
        self.m = m
        self._task_of_axis = np.array(axis_task, dtype=int)
        self._angular = np.array(self._axis_angular)
        self._axis_index = {a: i for i, a in enumerate(self.axis_names)}
        # per-axis command state
        self.commands: list[AxisCommand] = [AxisCommand(Mode.P, None) for _ in range(m)]
        self._shape_q, self._shape_mu = (n,), (m,)
        self._applied: list[AxisCommand | None] = [None] * m
        self._target = np.zeros(m)
        #: where each axis was when its group's motion last got a command (a P motion's straight line
        #: starts there: :meth:`_refresh_commands`)
        self._line_start = np.zeros(m)
        self._command_changed = np.zeros(m, dtype=bool)
        self._velocity_mode = np.zeros(m, dtype=bool)
        self._vlim = np.zeros(m)
        self._alim = np.zeros(m)
        self._jlim = np.zeros(m)
        self._qp_w = np.zeros(m)
        self._qv_w = np.zeros(m)
        self._qpv_w = np.zeros(m)
        self._gp_w = np.zeros(m)
        self._gv_w = np.zeros(m)
        # priority levels (docs/controller.md, "Priorities"): each axis's level, the levels present,
        # per level its rows and a 0/1 mask, the motion level's groups (a task's linear, angular axes)
        self._level = np.full(m, int(Priority.HOLD))
        self._levels_present: list[Priority] = [Priority.HOLD]
        self._level_mask = {L: np.zeros(m) for L in Priority}
        self._level_rows = {L: np.zeros(0, dtype=int) for L in Priority}
        self._motion_groups: list[np.ndarray] = []
        self._axis_task = np.zeros(m, dtype=int)
        self._E = np.zeros((m + 6 * m, n))  # equality rows of the levels above (and a split motion level)
        self._e = np.zeros(m + 6 * m)
        self._Hk = np.zeros((n, n))
        self._fk = np.zeros(n)
        self._Hk_diag = self._Hk.reshape(-1)[:: n + 1]
        self._u_zero = np.zeros(n)
        #: axes that must not move on an unknown wrench (compliant or force-bounded), per cycle's mode
        self._hold_axes = np.zeros(m, dtype=bool)
        self._any_hold = False
        self._vm_cycle = np.zeros(m, dtype=bool)
        # the last finite input state (a non-finite input brakes from it)
        self._q_last = np.zeros(robot.nq)
        self._v_last = np.zeros(robot.nq)
        self._have_last = False
        # components
        self.generator = TrajectoryGenerator(m, self.ts)
        self._limits_dirty = True  # the generator's limits changed since its last call
        self.admittance = AdmittanceFilter(m)
        self.qp = TwoStageQP(n)
        # workspace (the task state is the stack workspace's own arrays)
        ws = self.workspace
        self.J, self.x, self.xdot, self.dJdq = ws.J, ws.x, ws.xdot, ws.dJdq
        self._a_p = np.zeros(m)
        self._a_v = np.zeros(m)
        self._x_ref = np.zeros(m)
        self._v_ref = np.zeros(m)
        self._c_p = np.zeros(m)
        self._c_v = np.zeros(m)
        self._H = np.zeros((n, n))
        self._f = np.zeros(n)
        self._lo = np.zeros(n)
        self._hi = np.zeros(n)
        self._eye = np.eye(n)
        self.qp.fix_stage2_cost(self._eye)
        self._a_task = np.zeros(m)  # achieved task acceleration of the last cycle
        self._seed_v = np.zeros(m)
        self._seed_a = np.zeros(m)
        self._mu = np.zeros(m)
        self._tgt = np.zeros(m)
        self._gu = np.zeros(n)
        self._Ju0 = np.zeros(m)
        self._v_next_task = np.zeros(m)
        # constraints (5)-(7), (16)-(32) and any added: each writes its rows into one block
        self.joint_limits = JointLimitConstraint(robot.q_min, robot.q_max, robot.v_max, robot.a_max, self.ts)
        self.force_bounds = ForceBoundConstraint(m)
        self.force_bounds.bind(self)
        #: the measured contact force per force-bounded axis this cycle (NaN elsewhere)
        self.contact_force = self.force_bounds.contact_force
        self.constraints: list[Constraint] = [self.force_bounds]
        self._rows = RowBlock(n, self.force_bounds.max_rows)
        self._cost = TrackingCost(m, n)
        self._any_angular = bool(self._angular.any())
        self._finite = np.zeros(m, dtype=bool)
        self._wa = np.zeros(m)
        self._wb = np.zeros(m)
        self._qbuf = np.zeros(n)
        # evaluate_tasks: the state it last evaluated
        self._eval_q = np.zeros(n)
        self._eval_v = np.zeros(n)
        self._eval_diff = np.zeros(n, dtype=bool)
        self._eval_ok: bool | None = None
        self.cycles = 0
        self.failures = 0
        self.result = StepResult(q_next=np.zeros(n), v_next=np.zeros(n), u=np.zeros(n),
                                 x=self.x, xdot=self.xdot, x_ref=self._x_ref, v_ref=self._v_ref)
        # what a constraint sees (the previous cycle's u is the result's, until this cycle's solve)
        self._cycle = CycleState(self.x, self.xdot, self.J, self.dJdq, self._mu, self.ts, self._a_task,
                                 self.result.u)
        for i in range(m):
            self._apply_settings(i, self.commands[i])
        for con in constraints:
            self.add_constraint(con)

    def add_constraint(self, constraint: Constraint) -> None:
        """Add a constraint (e.g. a :class:`~forceskills.control.constraints.WorkspaceBox`) from the next cycle on."""
        constraint.bind(self)
        self.constraints.append(constraint)
        self._rows = RowBlock(self.n, sum(c.max_rows for c in self.constraints))

    def axis_angular(self, axis: int) -> bool:
        """True when axis ``axis`` is an Euler angle."""
        return self._axis_angular[axis]

    # ---------------------------------------------------------------- commands
    def axis(self, name: str) -> int:
        """Index of an axis by name (``"task.comp"``); a ConfigError lists the valid names."""
        try:
            return self._axis_index[name]
        except KeyError:
            raise ConfigError(f"unknown axis '{name}'; axes: {', '.join(self.axis_names)}") from None

    def set_command(self, axis: str | int, command: AxisCommand) -> None:
        """Command one axis (its name, or its index in ``axis_names``) from the next cycle on (mode
        changes are smooth)."""
        if isinstance(axis, str):
            i = self.axis(axis)
        elif isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < len(self.commands):
            i = int(axis)  # not negative: -1 would have commanded the last axis
        else:
            raise ConfigError(f"axis must be a name ({', '.join(self.axis_names)}) or an index in "
                              f"[0, {len(self.commands) - 1}], got {axis!r}")
        if not isinstance(command, AxisCommand):
            raise ConfigError(f"the command of axis '{self.axis_names[i]}' must be an AxisCommand, got {command!r}")
        self.commands[i] = command

    def set_commands(self, commands: Mapping[str, AxisCommand]) -> None:
        for k, c in commands.items():
            self.set_command(k, c)

    def _apply_settings(self, i: int, cmd: AxisCommand) -> None:
        lim = cmd.limits or (DEFAULT_ANGULAR_LIMITS if self._axis_angular[i] else DEFAULT_LINEAR_LIMITS)
        self._vlim[i], self._alim[i], self._jlim[i] = lim.v_max, lim.a_max, lim.j_max
        self._limits_dirty = True
        w = cmd.weights
        self._qp_w[i], self._qv_w[i], self._qpv_w[i], self._gp_w[i], self._gv_w[i] = (
            w.qp, w.qv, w.qpv, w.gp, w.gv)
        self._velocity_mode[i] = cmd.mode is Mode.V
        if cmd.admittance is not None:
            self.admittance.configure(i, cmd.admittance.mass, cmd.admittance.damping)
        else:
            self.admittance.configure(i, None, None)
        self.force_bounds.configure(i, cmd.force_bound)
        self._hold_axes[i] = cmd.admittance is not None or cmd.force_bound is not None
        self._any_hold = bool(self._hold_axes.any())
        self._level[i] = int(cmd.level)
        self._levels_dirty = True
        self._angular_p = self._angular & ~self._velocity_mode
        self._any_angular_p = bool(self._angular_p.any())

    def _refresh_commands(self) -> None:
        """Apply commands that changed since the last cycle; capture hold targets.

        A motion's straight line (:meth:`_keep_direction`) starts where the TCP is when any axis of its
        group gets a new command: the whole group's start moves, not only the changed axis's. A line
        kept from an older command of another axis starts where the TCP no longer is (z sent to a wall,
        then x along it: the line from z's start runs into the wall, and the motion along it stalls;
        docs/controller.md, "Priorities")."""
        changed = self._command_changed
        any_changed = False
        for i in range(self.m):
            cmd = self.commands[i]
            if cmd is not self._applied[i]:
                self._applied[i] = cmd
                self._apply_settings(i, cmd)
                self._line_start[i] = self.x[i]
                changed[i] = any_changed = True
                if cmd.mode is Mode.P and cmd.target is None:
                    self._target[i] = self.x[i]
                else:
                    self._target[i] = float(cmd.target)  # type: ignore[arg-type]
        if self._levels_dirty:
            self._update_levels()
        if not any_changed:
            return
        for g in self._motion_groups:
            if changed[g].any():
                self._line_start[g] = self.x[g]
        changed[:] = False

    def _update_levels(self) -> None:
        """The levels present, their rows and masks, and the motion level's groups (on a change only)."""
        lev = self._level
        self._levels_present = [L for L in Priority if np.any(lev == int(L))]
        for L in Priority:
            sel = lev == int(L)
            self._level_mask[L][:] = sel
            self._level_rows[L] = np.flatnonzero(sel)
        groups = []
        motion = lev == int(Priority.MOTION)
        for ti in range(len(self.tasks)):
            for ang in (False, True):
                g = np.flatnonzero(motion & (self._task_of_axis == ti) & (self._angular == ang))
                if g.size:
                    groups.append(g)
        self._motion_groups = groups
        # per group: the closest it came to its P targets while saturated, and the cycle it did
        self._stall_best = np.full(len(groups), np.inf)
        self._stall_since = np.zeros(len(groups), dtype=np.int64)
        self._stall_armed = False
        self._stall_held = False
        self._levels_dirty = False

    # -------------------------------------------------------------------- cycle
    def reset(self) -> None:
        """Forget the filter, the warm start and the last acceleration."""
        self.admittance = AdmittanceFilter(self.m)
        self._applied = [None] * self.m
        self._a_task[:] = 0.0
        self.qp.reset()
        for c in self.constraints:
            reset = getattr(c, "reset", None)
            if callable(reset):
                reset()

    def evaluate_tasks(self, q: np.ndarray, v: np.ndarray) -> bool:
        """Fill x, ẋ, J, J̇q̇ for the stacked tasks; False on an Euler singularity.

        The result is kept for the (q, q̇) it was computed at: a second call at
        the same state in the same cycle (a guard that reads task positions,
        then :meth:`step`) costs a comparison, not a kinematics pass."""
        diff = self._eval_diff
        if (self._eval_ok is not None and not np.count_nonzero(np.not_equal(q, self._eval_q, out=diff))
                and not np.count_nonzero(np.not_equal(v, self._eval_v, out=diff))):
            return self._eval_ok
        ok = self.stack.evaluate(q, v, self.workspace)
        self._eval_q[:] = q
        self._eval_v[:] = v
        self._eval_ok = ok
        return ok

    def step(self, q: np.ndarray, v: np.ndarray, wrench: np.ndarray | None = None,
             evasive_velocity: np.ndarray | None = None, wrench_known: bool = True,
             hold_all: bool = False) -> StepResult:
        """One cycle of Algorithm 2. ``wrench`` is µ_k per axis (NaN or None
        where unknown: treated as zero force); ``evasive_velocity`` is q̇⁰ of (41).

        ``wrench_known=False`` (the cell judged this cycle's wrench implausible): no axis
        moves on it. Compliant (A) and force-bounded (F) axes decelerate to rest at their
        limits instead of following their commands, admittance sees no force and the
        force rows are left out (their force is unknown). ``hold_all`` brings every axis to
        rest this way (the executor asks for it while a state that waits on the wrench cannot
        read it)."""
        ts = self.ts
        res = self.result
        res.ok, res.reason, res.detail, res.infeasible_group, res.stage2_ok, res.slack_max = (
            True, FallbackReason.NONE, "", "", True, 0.0)
        res.levels, res.levels_failed, res.scaled, res.scale, res.stalled = 1, 0, False, 1.0, False
        self.cycles += 1
        n, m = self._shape_q, self._shape_mu
        if (getattr(q, "shape", None) != n or getattr(v, "shape", None) != n
                or (wrench is not None and getattr(wrench, "shape", None) != m)
                or (evasive_velocity is not None and getattr(evasive_velocity, "shape", None) != n)):
            raise ConfigError(f"step takes q, v (and evasive_velocity) of shape {n} and a wrench of shape {m}, "
                              f"got q {np.shape(q)}, v {np.shape(v)}, wrench "
                              f"{None if wrench is None else np.shape(wrench)}, evasive_velocity "
                              f"{None if evasive_velocity is None else np.shape(evasive_velocity)} (a scalar or a "
                              "shorter wrench is not spread over the axes)")
        if not (all_finite(q) and all_finite(v)):
            return self._nonfinite_input()
        self._q_last[:] = q
        self._v_last[:] = v
        self._have_last = True
        mu = self._mu
        if wrench is None or not wrench_known:
            mu[:] = 0.0
        else:
            mu[:] = wrench
            if not all_finite(mu):  # unknown components carry no force
                np.isfinite(mu, out=self._finite)
                mu[~self._finite] = 0.0
        # joint bounds (5)-(7): always available, also for the fallback
        cs = self._cycle
        cs.q, cs.v = q, v
        cs.wrench_known = wrench_known
        rows = self._rows
        rows.clear()
        self.joint_limits.write(cs, self._lo, self._hi, rows)
        if not self.evaluate_tasks(q, v):
            return self._fallback(q, v, FallbackReason.EULER_SINGULARITY)
        self._refresh_commands()
        # 2. trajectory generation, re-seeded from the state of motion
        adm = self.admittance
        # (Δẋ is zero on components that are not compliant)
        np.subtract(self.xdot, adm.dxdot, out=self._seed_v)
        # acceleration: the generator's own (measured accelerations are not
        # available, and re-seeding it from the achieved one feeds the QP's
        # intra-cycle approximation back into the plan: a limit cycle)
        self._seed_a[:] = self.generator.a_next
        tgt = self._tgt
        tgt[:] = self._target
        ang = self._angular_p
        if self._any_angular_p:  # unwrap angular position targets to the nearest turn
            wrap_to_nearest(tgt, self.x, ang)
        gen = self.generator
        vmode = self._velocity_mode
        if hold_all:  # every axis comes to rest
            vmode = self._vm_cycle
            vmode[:] = True
            tgt[:] = 0.0
        elif not wrench_known and self._any_hold:  # A and F axes come to rest: no motion into the unknown
            vmode = self._vm_cycle
            np.logical_or(self._velocity_mode, self._hold_axes, out=vmode)
            np.copyto(tgt, 0.0, where=self._hold_axes)
        limits_changed = self._limits_dirty
        self._limits_dirty = False
        if not gen.step(self.x, self._seed_v, self._seed_a, vmode, tgt,
                        self._vlim, self._alim, self._jlim, limits_changed):
            # the generator decelerates at its limits instead; the cycle is flagged, not ok
            res.ok, res.reason = False, FallbackReason.TRAJECTORY_GENERATION
            self.failures += 1
        # 3. admittance (13), (33d-e)
        adm.modified_references(gen.x_next, gen.v_next, mu, ts, self._x_ref, self._v_ref)
        # 6a. tracking cost (8) on the prediction (4): the per-axis terms compiled, H and f by BLAS
        cost = self._cost
        tracking_terms(self.x, self.xdot, self.dJdq, ts, self._x_ref, self._v_ref, self._angular, self._qp_w,
                       self._qv_w, self._qpv_w, self._gp_w, self._gv_w, self._a_p, self._a_v, self._c_p,
                       self._c_v, cost.w, cost.r)
        # 5. constraint rows: force bounds (37)-(38) and any added constraint
        for con in self.constraints:
            con.write(cs, self._lo, self._hi, rows)
        G, h, soft, rho = rows.views()
        labels = rows.labels
        if any_nan(h) or any_nan(G):  # the solver would drop a NaN row, and the constraint with it
            bad = int(np.flatnonzero(np.isnan(h) | np.isnan(G).any(axis=1))[0])
            return self._fallback(q, v, FallbackReason.CONSTRAINT_NOT_FINITE, f"row {labels[bad]}")
        key = hash(tuple(labels)) & 0xFFFF
        if not self.priorities or len(self._levels_present) <= 1:  # one level: the paper's stage 1 as it stands
            H = self._H  # (8) over every axis; the levels build their own
            cost_products(self.J, cost.w, cost.r, self.regularization, H, self._f)
            u0, eps, r1 = self.qp.stage1(H, self._f, self._lo, self._hi, G, h, soft, rho, key)
            res.qp_iterations = r1.iterations
        else:  # strict priorities: a lexicographic sequence of small QPs
            u0, eps, r1 = self._stage1_levels(G, h, soft, rho, key)
        if not r1.ok:
            group = self._diagnose(G, h, soft, labels)
            res.infeasible_group = group
            return self._fallback(q, v, FallbackReason.STAGE1_INFEASIBLE if r1.exitflag == -1
                                  else FallbackReason.STAGE1_FAILED, f"exitflag {r1.exitflag}")
        if eps.size:
            res.slack_max = float(eps.max())
        u = u0
        # 6b. stage 2 in the null space of stage 1 (11)-(12), (40)-(41)
        if self.stage2 is not Stage2.NONE:
            gu = self._gu
            if self.stage2 is Stage2.EVASIVE and evasive_velocity is not None:
                np.subtract(v, evasive_velocity, out=gu)
                gu /= ts
            else:
                np.divide(v, ts, out=gu)
            h_eff = h
            if eps.size:  # soft rows keep their stage-1 slack
                h_eff = h.copy()
                h_eff[soft] += eps
            Ju0 = self._Ju0
            np.matmul(self.J, u0, out=Ju0)
            u2, r2 = self.qp.stage2(self._eye, gu, self.J, Ju0, self._lo, self._hi, G, h_eff, key)
            if r2.ok:
                u = u2
                res.qp_iterations += r2.iterations
            else:
                res.stage2_ok = False
        return self._finish(q, v, u, gen)

    # ----------------------------------------------------------------- priorities
    def _stage1_levels(self, G: np.ndarray, h: np.ndarray, soft: np.ndarray, rho: np.ndarray,
                       key: int) -> tuple[np.ndarray, np.ndarray, QPResult]:
        """Stage 1 as a strict hierarchy (``docs/controller.md``, "Priorities"): every level minimises
        its own axes' tracking cost (8) under the joint bounds and the constraint rows, with the task
        accelerations J_j u of every level above kept as equality rows (so a held axis is never traded
        for a moving one). The first level carries the soft rows' slacks; the levels below keep them.
        A motion level that cannot be realised keeps its direction (:meth:`_keep_direction`). Returns
        (u, ε, the first level's result: a failure there is stage 1's failure)."""
        res = self.result
        J, cost = self.J, self._cost
        E, e = self._E, self._e
        Hk, fk = self._Hk, self._fk
        lo, hi = self._lo, self._hi
        ne = 0
        h_eff = h
        eps = _NO_SLACK
        u = self._u_zero
        first = _FIRST_OK
        for li, L in enumerate(self._levels_present):
            mask = self._level_mask[L]
            rows = self._level_rows[L]
            level_cost(J, cost.w, cost.r, rows, self.regularization, Hk, fk)
            if li == 0:
                u, eps, first = self.qp.stage1(Hk, fk, lo, hi, G, h, soft, rho, key)
                res.qp_iterations = first.iterations
                if not first.ok:
                    return u, eps, first
                if eps.size:
                    h_eff = h.copy()
                    h_eff[soft] += eps
            else:
                uk, rk = self.qp.level(li, Hk, fk, E[:ne], e[:ne], lo, hi, G, h_eff, key)
                res.qp_iterations += rk.iterations
                if rk.ok:
                    u = uk
                else:  # this level gets nothing beyond the levels above (they are met)
                    res.levels_failed += 1
            if L is Priority.MOTION:
                u = self._keep_direction(u, mask, ne, G, h_eff, key)
            ne = keep_rows(J, rows, u, E, e, ne)
        res.levels = len(self._levels_present)
        return u, eps, first

    def _keep_direction(self, u: np.ndarray, mask: np.ndarray, ne: int, G: np.ndarray, h_eff: np.ndarray,
                        key: int) -> np.ndarray:
        """A motion the joints cannot realise is slowed along its own direction, not bent.

        When a joint bound is active at the motion level's solution, the level is solved again in two
        parts, per group of motion axes (the linear, then the angular components of one task): first
        the error across the group's direction d (a P motion: the straight line from where its command
        started to its target, and back onto it; a V motion: its target velocities), kept at its
        optimum, then the error along d (damped least squares, toward rest once the motion stalls at
        the edge of its reach). The achieved fraction dᵀJu / dᵀa* is ``StepResult.scale``."""
        res = self.result
        J, cost = self.J, self._cost
        w, r = cost.w, cost.r
        lo, hi = self._lo, self._hi
        # realised unless a joint bound is active: without one the level's least squares is free of
        # the joints' limits. A constraint row alone (a wall, a speed cap, a force bound) limits the
        # motion as it is meant to: the motion slides along it or is capped by it, as in the paper
        if not self._stall_held and not at_bound(u, lo, hi):
            if self._stall_armed:
                self._stall_best[:] = np.inf  # realised: no stall
                self._stall_armed = False
            return u
        self._stall_armed = True
        if self._any_angular_p:  # the line's start in the turn of the position, as its target (an
            # Euler angle crossing ±π moved the position and the target by 2π, not the start: the line
            # turned by 2π and the split steered the motion onto it, 9.7° off and short by 3°)
            wrap_to_nearest(self._line_start, self.x, self._angular_p)
        groups = self._motion_groups
        stalled = False
        perp_rows: list[np.ndarray] = []
        perp_tgt: list[np.ndarray] = []
        perp_w: list[float] = []
        along_rows: list[np.ndarray] = []
        along_tgt: list[float] = []
        along_w: list[float] = []
        for gi, g in enumerate(groups):
            Jg = J[g]
            ag = -r[g] / w[g]
            wg = float(np.mean(w[g]))
            if not self._velocity_mode[g].any():  # a P motion: does it still get closer to its targets?
                dist = float(np.linalg.norm(self._tgt[g] - self.x[g]))
                if dist < self._stall_best[gi] - STALL_PROGRESS:
                    self._stall_best[gi] = dist
                    self._stall_since[gi] = self.cycles
                elif (self.cycles - self._stall_since[gi]) * self.ts >= STALL_TIME:
                    stalled = True
            if g.size == 1:
                along_rows.append(Jg[0])
                along_tgt.append(float(ag[0]))
                along_w.append(wg)
                continue
            # the motion's own direction: the straight line from where the P command started to its
            # target, along the V target velocities
            vm = self._velocity_mode[g]
            line = not vm.any()
            if line:
                d = self._tgt[g] - self._line_start[g]
            elif vm.all():
                d = self._tgt[g].copy()
            else:
                d = self._v_ref[g].copy()
            if np.linalg.norm(d) < 1e-9:
                d = ag.copy()
                line = False
            nd = float(np.linalg.norm(d))
            if nd < 1e-12:  # no direction: the group holds as a whole
                perp_rows.append(Jg)
                perp_tgt.append(ag)
                perp_w.append(wg)
                continue
            d /= nd
            # an orthonormal basis of the directions across d
            Q, _ = np.linalg.qr(np.column_stack([d, np.eye(g.size)]))
            B = Q[:, 1:g.size]
            perp_rows.append(B.T @ Jg)
            if line:  # across the line: back onto it, at rest across it (the cost (8)'s own gains)
                perp_tgt.append(B.T @ self._line_target(g))
            else:
                perp_tgt.append(B.T @ ag)
            perp_w.append(wg)
            along_rows.append(d @ Jg)
            along_tgt.append(float(d @ ag))
            along_w.append(wg)
        E, e = self._E, self._e
        Hk, fk, diag = self._Hk, self._fk, self._Hk_diag
        k = ne
        if perp_rows:
            Hk[:] = 0.0
            fk[:] = 0.0
            for A, t, wg in zip(perp_rows, perp_tgt, perp_w):
                Hk += wg * (A.T @ A)
                fk -= wg * (A.T @ t)
            diag += self.regularization * max(1.0, float(diag.max()))
            up, rp = self.qp.level(100, Hk, fk, E[:k], e[:k], lo, hi, G, h_eff, key)
            res.qp_iterations += rp.iterations
            if not rp.ok:
                return u
            u = up
            for A in perp_rows:
                E[k:k + A.shape[0]] = A
                np.matmul(A, u, out=e[k:k + A.shape[0]])
                k += A.shape[0]
        if along_rows:
            Hk[:] = 0.0
            fk[:] = 0.0
            wmax = 0.0
            for a_row, ta, wg in zip(along_rows, along_tgt, along_w):
                Hk += wg * np.outer(a_row, a_row)
                fk -= wg * ta * a_row
                wmax = max(wmax, wg)
            # damped least squares along the motion (conditioning near a singular stretch, where the
            # row dᵀJ nearly vanishes)
            lam = max(wmax * ALONG_DAMPING ** 2, self.regularization * max(1.0, float(diag.max())))
            if stalled:
                # a P motion that has come no closer to its target for STALL_TIME while saturated is at
                # the edge of what the joints reach along d: it fades toward rest, not toward a coasting
                # velocity. The damping pulls u toward the acceleration −q̇/T_rest that stops the joints
                # in ALONG_REST_TIME, so the joint motion along the singular stretch (which the task
                # velocity hardly sees, and which would swing the arm across its farthest point) dies out
                lam = max(lam, wmax * STALL_DAMPING ** 2)
                fk += (lam / ALONG_REST_TIME) * self._v_last
                res.stalled = True
            else:  # the joints' speed built up along d fades instead of coasting (ALONG_REST_DAMPING)
                rest = wmax * ALONG_REST_DAMPING
                diag += rest
                fk += (rest / self.ts) * self._v_last
            diag += lam
            ua, ra = self.qp.level(101, Hk, fk, E[:k], e[:k], lo, hi, G, h_eff, key)
            res.qp_iterations += ra.iterations
            if ra.ok:
                u = ua
        self._stall_held = stalled
        res.scaled = True
        scale = 1.0
        for a_row, ta in zip(along_rows, along_tgt):
            if abs(ta) > 1e-9:
                scale = min(scale, float(a_row @ u) / ta)
        res.scale = scale
        return u

    def _line_target(self, g: np.ndarray) -> np.ndarray:
        """The accelerations a* = −r/w of the group ``g`` (8) with its reference on the straight line
        of its P command instead of the generator's: position on the line, no velocity across it.
        Only the components across the line are used (the generator's reference is on the line at
        rest, and its along part stays the generator's)."""
        qp, qv, qpv = self._qp_w[g], self._qv_w[g], self._qpv_w[g]
        gp, gv = self._gp_w[g], self._gv_w[g]
        ts = self.ts
        c_p = self._a_p[g] - self._line_start[g]  # across the line, the start is as good as any point on it
        c_v = self._a_v[g]
        r = 0.5 * (qp * c_p + qpv * c_v + gp) + (qv * c_v + qpv * c_p + gv) / ts
        return -r / self._cost.w[g]

    # ----------------------------------------------------------------- helpers
    def _wrap(self, a: np.ndarray, where: np.ndarray) -> None:
        """a ← atan2(sin a, cos a) where ``where`` (angles to (−π, π])."""
        s, c = self._wa, self._wb
        np.sin(a, out=s)
        np.cos(a, out=c)
        np.arctan2(s, c, out=s)
        np.copyto(a, s, where=where)

    def _wrap_to(self, tgt: np.ndarray, where: np.ndarray) -> None:
        """tgt ← x + wrap(tgt − x) where ``where`` (the target nearest the position)."""
        s, c = self._wa, self._wb
        np.subtract(tgt, self.x, out=c)
        np.sin(c, out=s)
        np.cos(c, out=c)
        np.arctan2(s, c, out=s)
        s += self.x
        np.copyto(tgt, s, where=where)

    def _diagnose(self, G: np.ndarray, h: np.ndarray, soft: np.ndarray, labels: list[str]) -> str:
        """Name the constraint group that makes stage 1 infeasible (failure path only)."""
        probe = TwoStageQP(self.n)
        eye = np.eye(self.n)
        zero = np.zeros(self.n)
        hard = ~soft
        # joint bounds alone are always feasible (lo <= hi by construction)
        for k in range(G.shape[0]):
            if not hard[k]:
                continue
            sel = np.zeros(G.shape[0], dtype=bool)
            sel[k] = True
            _, _, r = probe.stage1(eye, zero, self._lo, self._hi, G[sel], h[sel], soft[sel], np.zeros(1))
            if not r.ok:
                return f"{labels[k]}+joint_limits"
        for a in range(G.shape[0]):
            for b in range(a + 1, G.shape[0]):
                sel = np.zeros(G.shape[0], dtype=bool)
                sel[[a, b]] = True
                _, _, r = probe.stage1(eye, zero, self._lo, self._hi, G[sel], h[sel], soft[sel],
                                       np.zeros(2))
                if not r.ok:
                    return f"{labels[a]}+{labels[b]}"
        return "numerical"

    def _nonfinite_input(self) -> StepResult:
        """q or q̇ is not finite: brake from the last finite state within its joint bounds (finite by
        construction; before any finite state, hold still at zero: a cell never gets that far, it checks
        every sample before the controller sees it)."""
        q, v = self._q_last, self._v_last
        self.joint_limits.bounds.compute(q, v, self._lo, self._hi)
        self.admittance.dxdot[:] = 0.0
        return self._fallback(q, v, FallbackReason.NONFINITE_INPUT, "" if self._have_last else "no finite state yet")

    def _fallback(self, q: np.ndarray, v: np.ndarray, reason: FallbackReason, detail: str = "") -> StepResult:
        res = self.result
        if res.ok:  # one failure per cycle (a trajectory-generation flag may precede it)
            self.failures += 1
        res.ok = False
        res.reason = reason
        res.detail = detail
        u = braking_command(v, self._lo, self._hi, self.ts)
        return self._finish(q, v, u, None)

    def _finish(self, q: np.ndarray, v: np.ndarray, u: np.ndarray, gen: TrajectoryGenerator | None) -> StepResult:
        ts = self.ts
        res = self.result
        # the solver meets bounds to its primal tolerance (1e-6); the joint
        # bounds are hard, so project onto them exactly; then (34): q + Ts q̇ + ½Ts² u, q̇ + Ts u
        integrate(q, v, u, self._lo, self._hi, ts, res.u, res.q_next, res.v_next)
        u = res.u
        # achieved task acceleration and next velocity (33c)
        np.matmul(self.J, u, out=self._a_task)
        self._a_task += self.dJdq
        v_next_task = self._v_next_task
        np.multiply(self._a_task, ts, out=v_next_task)
        v_next_task += self.xdot
        if gen is not None:
            self.admittance.update(v_next_task, gen.v_next)  # (35)
        else:
            self.admittance.dxdot[:] = 0.0
        return res
