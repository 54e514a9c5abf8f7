"""The state-machine executor: runs a program on a cell, one control cycle at a time (Fig. 6; 6.2, 7.2, 8).

Binding (:func:`bind`) maps the program's axis names to the controller's
(``"z"`` -> ``"rel.z"``), builds every state's AxisCommands and compiles its
guards into closures over controller indices, so the per-cycle path does no
name lookups and builds no commands. A program that does not fit the
controller (an axis it lacks) fails here, before anything moves.

Per cycle (:func:`run`):

1. ``q, q̇, µ = cell.read()``;
2. if the active state reads task positions/velocities (position guards,
   MoveTo/Stop completion), ``controller.evaluate_tasks(q, q̇)`` refreshes
   ``controller.x``/``xdot``; force and time guards need only µ;
3. the active state's transitions are tested in written order (a ``for``
   dwell must hold continuously); without an ``until``, the skill's own
   completion leads to the next state;
4. on a transition the new state's commands are set on **every** controller
   axis (unnamed axes hold, P with target None); the controller keeps the
   joint velocity continuous across mode changes (its trajectory generator is
   re-seeded from the state of motion, its QP bounds q̈ by the joint limits);
5. ``controller.step(q, q̇, µ)``, ``cell.write(q_next, q̇_next)``, the
   ``on_cycle`` hook.

The cell fails safe (``docs/safety.md``): when it reports a fault (a lost link,
a robot reflex, too many bad samples, a wrench unknown for too long) the
program ends in its first failure state with the fault as the reason; when
this cycle's sample is bad the cell holds (brakes from its last command) and
neither guards nor the controller run; when this cycle's wrench is unknown,
guards that read it neither fire nor count their dwell, and the controller
brings compliant and force-bounded axes to rest, and every axis in a state
that waits on a force (a guard on the wrench).

A terminal state ends the run (its commands: Stop on every axis, so a cell
that keeps stepping decelerates). The trace is a list of
``{"t", "state", "reason"}`` dicts: the start, every transition with the
guard that fired (``until |Fz| >= 1 N``, ``timeout 5 s``, ``done``), and the
end when ``max_time_s`` ran out.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any as AnyType
from typing import Callable, Sequence

import numpy as np

from forceskills.compiled import specializations
from forceskills.control.commands import AxisCommand, Mode
from forceskills.control.controller import ReactiveForceController, StepResult
from forceskills.errors import ConfigError
from forceskills.hal import POSE_PENDING, PosePending
from forceskills.runtime.realtime import RealtimeOptions, RealtimeSection
from forceskills.runtime.timing import CycleTimes
from forceskills.skills.axes import qualify, resolve_axis
from forceskills.skills.diagnostics import BindError
from forceskills.skills.guards import Compiled, Condition, GuardInputs, compile_condition, needs_kinematics
from forceskills.skills.port import CellPort
from forceskills.skills.program import Pose, Program, State, StateKind
from forceskills.skills.vocabulary import SkillPlan, Stop, grippers_used, plan_parts

#: the time in a state and a guard's dwell are compared with this much to spare (s): the cell's clock
#: adds Ts every cycle, and after entering at 1.8 s, 50 cycles of 4 ms read 0.19999999999999996 s, so
#: ``time >= 0.2 s``, ``timeout`` and ``Wait`` fired a cycle late for about 60 % of the entry times
TIME_EPS = 1e-9


class _Ctx:
    """BindContext over one controller and program."""

    def __init__(self, program: Program, controller: ReactiveForceController) -> None:
        self.task = program.task
        self.axis_names = list(controller.axis_names)
        self._program = program
        self._poses = {p.name: p for p in program.poses}

    def index(self, axis: str, where: str) -> int:
        return resolve_axis(axis, self.task, self.axis_names, where)

    def pose(self, name: str) -> Pose:
        try:
            return self._poses[name]
        except KeyError:
            raise ConfigError(f"undefined pose '{name}'") from None


@dataclass
class _Transition:
    kind: str
    test: Compiled
    target: int  # index into BoundProgram.states
    reason: str
    dwell: float
    since: float = math.nan
    #: the guard reads the wrench (it neither fires nor dwells while the wrench is unknown)
    reads_wrench: bool = False


@dataclass
class BoundState:
    """A state compiled against one controller."""

    name: str
    kind: StateKind
    index: int
    plans: list[SkillPlan] = field(default_factory=list)
    #: static command of every controller axis (holds where unnamed)
    commands: list[AxisCommand] = field(default_factory=list)
    transitions: list[_Transition] = field(default_factory=list)
    #: next state when the skill completes (None: completion is not a way out)
    on_done: int | None = None
    needs_kinematics: bool = False
    #: what in this state reads the wrench ('' when nothing does): a force guard or an F/A axis
    needs_wrench: str = ""
    #: a transition of this state reads the wrench (the state waits on a force)
    wrench_guarded: bool = False
    #: the axes the state's Stop parts stop: their command starts from the robot's velocity
    stop_axes: tuple[int, ...] = ()
    #: the gripper names the state commands (refused before motion on a cell that does not know one)
    grippers: tuple[str, ...] = ()

    @property
    def terminal(self) -> bool:
        return self.kind is not StateKind.SKILL


@dataclass
class BoundProgram:
    """A program bound to a controller: compiled states, ready to run."""

    program: Program
    controller: ReactiveForceController
    states: list[BoundState]
    #: P-hold commands, one per axis (shared between states)
    holds: list[AxisCommand]
    stops: list[AxisCommand]
    #: every distinct command, once (equal commands of different states are one object)
    pool: dict[AxisCommand, AxisCommand] = field(default_factory=dict)

    def first_needing_wrench(self) -> BoundState | None:
        """The first state (in program order) with a force guard or a compliant/force-bounded axis."""
        return next((s for s in self.states if s.needs_wrench), None)

    def refresh(self) -> None:
        """Give every command a fresh identity (equal values).

        The controller re-applies a command only when it is a different object
        (a P hold captures the position then). A run starts with fresh objects,
        so a bound program run again, after the cell moved, holds where the
        robot is and not where the last run left its targets.
        """
        new = {c: replace(c) for c in self.pool}

        def fresh(c: AxisCommand) -> AxisCommand:
            if c not in new:
                new[c] = replace(c)
            return new[c]

        for st in self.states:
            st.commands = [fresh(c) for c in st.commands]
        self.holds = [fresh(c) for c in self.holds]
        self.stops = [fresh(c) for c in self.stops]
        self.pool = {v: v for v in new.values()}

    def index(self, name: str) -> int:
        for s in self.states:
            if s.name == name:
                return s.index
        raise KeyError(name)


def bind(program: Program, controller: ReactiveForceController) -> BoundProgram:
    """Compile ``program`` for ``controller``; BindError on an axis (or pose) that does not fit."""
    ctx = _Ctx(program, controller)
    names = ctx.axis_names
    m = len(names)
    pool: dict[AxisCommand, AxisCommand] = {}
    hold = AxisCommand(Mode.P, None)
    holds = [hold] * m
    stop_plan = Stop().plan(ctx)
    stops = [pool.setdefault(stop_plan.commands[i], stop_plan.commands[i]) for i in range(m)]
    index = {s.name: k for k, s in enumerate(program.states)}
    lin = tuple(names.index(qualify(c, program.task)) for c in ("x", "y", "z")
                if qualify(c, program.task) in names)
    ang = tuple(names.index(qualify(c, program.task)) for c in ("phi", "theta", "psi")
                if qualify(c, program.task) in names)

    def resolve(axis: str) -> int:
        return ctx.index(axis, "guard")

    bound: list[BoundState] = []
    for k, s in enumerate(program.states):
        b = BoundState(s.name, s.kind, k)
        try:
            if s.terminal:
                b.commands = list(stops)
            else:
                _bind_state(b, s, program, ctx, holds, index, resolve, lin, ang)
                # equal commands become one object: an axis whose command does not change
                # between two states is not touched by the transition (its hold target, its
                # admittance state and its force-bound state carry over)
                b.commands = [pool.setdefault(c, c) for c in b.commands]
        except ConfigError as exc:
            raise BindError(f"program '{program.name}', state '{s.name}': {exc}") from None
        bound.append(b)
    return BoundProgram(program, controller, bound, holds, stops, pool)


def _bind_state(b: BoundState, s: State, program: Program, ctx: _Ctx, holds: list[AxisCommand],
                index: dict[str, int], resolve: Callable[[str], int], lin: tuple[int, ...],
                ang: tuple[int, ...]) -> None:
    assert s.skill is not None
    b.plans = plan_parts(s.skill, ctx)
    cmds = list(holds)
    for p in b.plans:
        for i, c in p.commands.items():
            cmds[i] = c
    b.commands = cmds
    nxt = b.index + 1 if b.index + 1 < len(program.states) else None
    for t in s.transitions:
        target = index[t.target] if t.target is not None else nxt
        if target is None:  # pragma: no cover - rejected by Program validation
            raise ConfigError("no next state")
        b.transitions.append(_Transition(t.kind, compile_condition(t.guard, resolve, lin, ang), target,
                                         t.describe(), t.dwell, reads_wrench=_reads_wrench(t.guard)))
    completes = s.skill.completes and not s.has_until
    b.on_done = nxt if completes else None
    b.needs_kinematics = any(needs_kinematics(t.guard) for t in s.transitions) or (
        completes and any(p.needs_kinematics and p.done is not None for p in b.plans))
    b.needs_wrench = _wrench_use(s, cmds, ctx.axis_names)
    b.wrench_guarded = any(_reads_wrench(t.guard) for t in s.transitions)
    b.stop_axes = tuple(sorted({i for part, p in zip(s.skill.parts(), b.plans) if isinstance(part, Stop)
                                for i, c in p.commands.items() if cmds[i] is c}))
    b.grippers = grippers_used(s.skill)


def _reads_wrench(cond: Condition) -> bool:
    return any(c.signal.kind in ("wrench", "force_norm", "torque_norm") for c in cond.comparisons())


def _wrench_use(s: State, cmds: Sequence[AxisCommand], axis_names: Sequence[str]) -> str:
    """What in state ``s`` reads the wrench ('' when nothing does)."""
    for t in s.transitions:
        if _reads_wrench(t.guard):
            return f"the guard '{t.describe()}'"
    for i, c in enumerate(cmds):
        if c.admittance is not None or c.force_bound is not None:
            return f"the {c.label} axis '{axis_names[i]}'"
    return ""


@dataclass
class ExecutionResult:
    """Outcome of :func:`run`. ``trace``: ``{"t", "state", "reason"}`` per entry;
    ``failures``: cycles on which the controller fell back to braking
    (``failure_reasons`` counts them by reason)."""

    success: bool
    final_state: str
    trace: list[dict[str, AnyType]]
    cycles: int
    failures: int
    time: float = 0.0
    failure_reasons: dict[str, int] = field(default_factory=dict)
    #: stage-1 infeasibilities by the constraint group that caused them
    infeasible_groups: dict[str, int] = field(default_factory=dict)
    #: the cell's fault that ended the program ('' when none) and what it said
    fault: str = ""
    fault_detail: str = ""
    #: cycles the cell held instead of stepping (bad samples), cycles with an unknown wrench
    held_cycles: int = 0
    unknown_wrench_cycles: int = 0
    #: cycles a state held waiting for a pose the cell had asked for (a look over the network)
    pose_wait_cycles: int = 0
    #: cycles whose motion level the joints could not realise (slowed along its direction), cycles
    #: with a priority level that got nothing beyond the levels above (its QP failed)
    scaled_cycles: int = 0
    level_failed_cycles: int = 0
    #: compiled kernels that compiled (or loaded from numba's cache) inside the loop: 0 when every
    #: object prepared its kernels when it was built (forceskills.compiled); each one cost a period
    kernels_compiled_in_loop: int = 0
    #: what the real-time section applied and what the OS refused (empty: the loop ran without one)
    realtime_applied: dict[str, AnyType] = field(default_factory=dict)
    #: wall time of the controller steps (bounded: exact count and max, percentiles over the latest)
    cycle_times: CycleTimes = field(default_factory=CycleTimes, repr=False)

    @property
    def cycle_times_s(self) -> np.ndarray:
        """The retained controller step times (s), oldest first."""
        return self.cycle_times.samples()

    def to_dict(self) -> dict[str, AnyType]:
        """JSON-ready summary for scenario reports (``trace`` embedded as is)."""
        return {"success": self.success, "final_state": self.final_state, "cycles": self.cycles,
                "failures": self.failures, "time": self.time, "failure_reasons": dict(self.failure_reasons),
                "infeasible_groups": dict(self.infeasible_groups), "fault": self.fault,
                "fault_detail": self.fault_detail, "held_cycles": self.held_cycles,
                "unknown_wrench_cycles": self.unknown_wrench_cycles, "pose_wait_cycles": self.pose_wait_cycles,
                "scaled_cycles": self.scaled_cycles,
                "level_failed_cycles": self.level_failed_cycles,
                "kernels_compiled_in_loop": self.kernels_compiled_in_loop, "trace": [dict(e) for e in self.trace]}


class CycleInfo:
    """What the ``on_cycle`` hook sees after every cycle (one object, updated in
    place; arrays are the cell's and the controller's own: copy to keep)."""

    __slots__ = ("t", "cycle", "state", "q", "v", "mu", "result", "transitioned", "held")

    def __init__(self) -> None:
        self.t = 0.0
        self.cycle = 0
        self.state = ""
        self.q: np.ndarray = np.zeros(0)
        self.v: np.ndarray = np.zeros(0)
        self.mu: np.ndarray = np.zeros(0)
        self.result: StepResult | None = None
        #: True on the cycle whose commands are the first of a new state
        self.transitioned = False
        #: True on a cycle the cell held (a bad sample: ``result`` is None, ``q``/``v``/``mu`` stale)
        self.held = False


class Executor:
    """Runs one bound program on one cell (``run`` below is the one-call form)."""

    def __init__(self, bound: BoundProgram, cell: CellPort,
                 on_cycle: Callable[[CycleInfo], None] | None = None,
                 realtime: RealtimeOptions | None = None) -> None:
        #: the loop's real-time discipline (docs/realtime.md; None: none, the simulations' default)
        self.realtime = realtime
        self.bound = bound
        self.cell = cell
        self.controller = cell.controller
        if self.controller is not bound.controller:
            raise BindError("the program was bound to another controller than the cell's")
        needs = bound.first_needing_wrench()
        if needs is not None and not getattr(cell, "has_wrench", True):
            raise BindError(f"program '{bound.program.name}', state '{needs.name}': {needs.needs_wrench} needs a "
                            "wrench, and this cell has none (no torque measurement, robot estimate or force "
                            "sensor)")
        refusal = getattr(cell, "gripper_refusal", None)
        if callable(refusal):  # a gripper the cell does not have: refused here, not raised in the loop
            asked: set[str] = set()  # each name once (a robot's answer may come over the network)
            for s in bound.states:
                for g in s.grippers:
                    if g in asked:
                        continue
                    asked.add(g)
                    why = refusal(g)
                    if why:
                        raise BindError(f"program '{bound.program.name}', state '{s.name}': {why}")
        self.on_cycle = on_cycle
        self.trace: list[dict[str, AnyType]] = []
        self.state: BoundState = bound.states[0]
        self.t_entry = 0.0
        self.cycles = 0
        self.failures = 0
        self.cycle_times = CycleTimes()
        self.failure_reasons: dict[str, int] = {}
        self.infeasible_groups: dict[str, int] = {}
        self.scaled_cycles = 0
        #: what the real-time section applied (empty without one)
        self.realtime_applied: dict[str, object] = {}
        #: this cycle's (q, q̇) from the cell (a Stop entered this cycle syncs from it)
        self._qv: tuple[np.ndarray, np.ndarray] | None = None
        self.level_failed_cycles = 0
        self.fault = ""
        self.fault_detail = ""
        self.held_cycles = 0
        self.unknown_wrench_cycles = 0
        self.kernels_compiled_in_loop = 0
        c = self.controller
        self.inputs = GuardInputs(np.zeros(c.m), c.x, c.xdot)
        self.info = CycleInfo()
        self.aborted = False
        #: the parts of the state whose pose the cell has not answered yet, and the cycles spent waiting
        self._pending: list[SkillPlan] = []
        self.pose_wait_cycles = 0
        #: the cell's "forget the looks asked so far" (None: its poses answer at once)
        cancel = getattr(cell, "cancel_looks", None)
        self._cancel_looks: Callable[[], None] | None = cancel if callable(cancel) else None

    def _failure_target(self) -> int | None:
        for s in self.bound.states:
            if s.kind is StateKind.FAILURE:
                return s.index
        return None

    def enter(self, k: int, reason: str, t: float) -> None:
        """Make state ``k`` active at time ``t``: set every axis's command, run entry actions. A
        part whose pose the cell has not answered yet (``POSE_PENDING``) holds its axes, and is
        asked again every cycle (:meth:`_resolve_pending`); the state cannot complete meanwhile.
        Leaving a state whose looks are unanswered cancels them (``cell.cancel_looks``), so that a
        later state asking for the same pose gets a new look, not the old one's late answer."""
        s = self.bound.states[k]
        self.state = s
        self.t_entry = t
        self.trace.append({"t": float(t), "state": s.name, "reason": reason})
        if self._pending:  # a state left before its looks were answered: their late answers are stale
            if self._cancel_looks is not None:
                self._cancel_looks()
            self._pending.clear()
        cmds = s.commands
        if not s.terminal:
            dyn: dict[int, AxisCommand] = {}
            for p in s.plans:
                if p.enter is None:
                    continue
                if not self._entered(k, p, p.enter(self.cell), dyn, t):
                    return
            if dyn:
                cmds = list(cmds)
                pool = self.bound.pool
                for i, c in dyn.items():
                    cmds[i] = pool.setdefault(c, c)
            for tr in s.transitions:
                tr.since = math.nan
            if s.stop_axes:  # come to rest from how the robot moves: no wind-up of the command into a contact
                sync = getattr(self.cell, "sync_velocity", None)
                if callable(sync) and self._qv is not None:
                    ctl = self.controller
                    ctl.evaluate_tasks(*self._qv)
                    sync(ctl.J[list(s.stop_axes)])
        self._set_all(cmds)

    def _entered(self, k: int, p: SkillPlan, got: "dict[int, AxisCommand] | str | PosePending",
                 dyn: dict[int, AxisCommand], t: float) -> bool:
        """Take one part's entry into ``dyn`` (or into the pending parts); False when the entry
        failed, and the program has gone to its failure state."""
        if got is POSE_PENDING:
            self._pending.append(p)
            return True
        if isinstance(got, str):
            self._entry_failed(k, got, t)
            return False
        assert isinstance(got, dict)
        s = self.bound.states[k]
        for i in got:
            if any(i in q.commands for q in s.plans if q is not p):
                self._entry_failed(k, f"the pose from the cell commands axis "
                                   f"'{self.controller.axis_names[i]}', which another part "
                                   "of the state commands", t)
                return False
        dyn.update(got)
        return True

    def _resolve_pending(self, t: float) -> None:
        """Ask the cell again for the poses of the parts still waiting; set the commands of those
        answered (the other axes keep theirs)."""
        k = self.state.index
        dyn: dict[int, AxisCommand] = {}
        for p in list(self._pending):
            assert p.enter is not None
            got = p.enter(self.cell)
            if got is POSE_PENDING:
                continue
            self._pending.remove(p)
            # a failed entry leaves the state with the others still pending: their looks are cancelled
            if not self._entered(k, p, got, dyn, t):
                return
        pool = self.bound.pool
        set_command = self.controller.set_command
        for i, c in dyn.items():
            set_command(i, pool.setdefault(c, c))

    def _entry_failed(self, k: int, msg: str, t: float) -> None:
        """Entering state ``k`` failed (a pose the cell cannot provide): go to the
        program's first failure state, or abort the run when there is none."""
        fk = self._failure_target()
        if fk is not None:
            self.enter(fk, msg, t)
            return
        self._set_all(self.bound.stops)
        self.trace.append({"t": float(t), "state": self.state.name, "reason": msg})
        self.aborted = True

    def _set_all(self, cmds: Sequence[AxisCommand]) -> None:
        set_command = self.controller.set_command
        for i, c in enumerate(cmds):
            set_command(i, c)

    def _cell_fault(self, fault: AnyType, detail: str, t: float) -> None:
        """The cell reports a fault: end the program in its first failure state (or abort)."""
        self.fault = getattr(fault, "value", str(fault))
        self.fault_detail = detail
        reason = f"{self.fault}: {detail}" if detail else self.fault
        fk = self._failure_target()
        if fk is not None:
            self.enter(fk, reason, t)
            return
        self._set_all(self.bound.stops)
        self.trace.append({"t": float(t), "state": self.state.name, "reason": reason})
        self.aborted = True

    def _check(self, t: float, wrench_known: bool = True) -> tuple[int, str] | None:
        """The transition that fires this cycle, as (target, reason), or None."""
        s = self.state
        inp = self.inputs
        inp.t = t - self.t_entry + TIME_EPS
        for tr in s.transitions:
            if tr.reads_wrench and not wrench_known:
                tr.since = math.nan  # an unknown wrench neither fires a guard nor keeps its dwell
                continue
            if tr.test(inp):
                if tr.dwell <= 0.0:
                    return tr.target, tr.reason
                if math.isnan(tr.since):
                    tr.since = t
                if t - tr.since >= tr.dwell - TIME_EPS:
                    return tr.target, tr.reason
            else:
                tr.since = math.nan
        if s.on_done is not None and not self._pending:
            for p in s.plans:
                if p.done is not None and not p.done(self.cell, inp):
                    return None
            return s.on_done, "done"
        return None

    def run(self, max_time_s: float) -> ExecutionResult:
        if not (max_time_s > 0 and math.isfinite(max_time_s)):
            raise ConfigError(f"max_time_s must be positive and finite, got {max_time_s}")
        cell = self.cell
        begin = getattr(cell, "begin_run", None)
        if callable(begin):
            begin()
        t0 = float(cell.time)
        self.bound.refresh()
        self.enter(0, "start", t0)
        compiled = specializations()  # before the real-time section: its collection and freeze come last
        rt = RealtimeSection(self.realtime) if self.realtime is not None else None
        if rt is not None:
            rt.__enter__()
        try:
            self._loop(max_time_s, t0, rt)
        finally:
            self.kernels_compiled_in_loop = specializations() - compiled
            if rt is not None:
                rt.__exit__(None, None, None)
                self.realtime_applied = dict(rt.applied)
        return self._result(t0)

    def _loop(self, max_time_s: float, t0: float, rt: RealtimeSection | None) -> None:
        cell, c = self.cell, self.controller
        info = self.info
        inputs = self.inputs
        while not (self.state.terminal or self.aborted):
            q, v, mu = cell.read()
            self._qv = (q, v)
            t = float(cell.time)
            fault = getattr(cell, "fault", None)
            if fault:
                self._cell_fault(fault, getattr(cell, "fault_detail", ""), t)
                break
            if t - t0 >= max_time_s - 1e-12:
                self.trace.append({"t": t, "state": self.state.name, "reason": f"max_time {max_time_s:g} s"})
                break
            if getattr(cell, "holding", False):  # a bad sample: the cell brakes, nothing else runs
                cell.hold()
                self.held_cycles += 1
                if self.on_cycle is not None:
                    info.t, info.cycle, info.state = t, self.cycles, self.state.name
                    info.q, info.v, info.mu, info.result = q, v, mu, None
                    info.transitioned, info.held = False, True
                    self.on_cycle(info)
                continue
            known = bool(getattr(cell, "wrench_known", True))
            if not known:
                self.unknown_wrench_cycles += 1
            inputs.mu = mu
            if self._pending:  # a look over the network: asked again, the state holding meanwhile
                self.pose_wait_cycles += 1
                self._resolve_pending(t)
                if self.state.terminal or self.aborted:
                    break
            s = self.state
            if s.needs_kinematics:
                c.evaluate_tasks(q, v)
            fired = self._check(t, known)
            info.transitioned = False
            if fired is not None:
                self.enter(fired[0], fired[1], t)
                info.transitioned = True
                if self.state.terminal or self.aborted:
                    break
            t_step = time.perf_counter()
            # a state that waits on a force it cannot read comes to rest entirely: no motion into the unknown
            res = c.step(q, v, mu, wrench_known=known, hold_all=not known and self.state.wrench_guarded)
            self.cycle_times.add(time.perf_counter() - t_step)
            self.cycles += 1
            if res.scaled:
                self.scaled_cycles += 1
            if res.levels_failed:
                self.level_failed_cycles += 1
            if not res.ok:
                self.failures += 1
                key = res.reason_text
                self.failure_reasons[key] = self.failure_reasons.get(key, 0) + 1
                if res.infeasible_group:
                    g = res.infeasible_group
                    self.infeasible_groups[g] = self.infeasible_groups.get(g, 0) + 1
            cell.write(res.q_next, res.v_next)
            if self.on_cycle is not None:
                info.t, info.cycle, info.state = t, self.cycles, self.state.name
                info.q, info.v, info.mu, info.result = q, v, mu, res
                info.held = False
                self.on_cycle(info)
            if rt is not None:
                rt.idle()

    def _result(self, t0: float) -> ExecutionResult:
        cell = self.cell
        final = self.state
        return ExecutionResult(
            success=final.kind is StateKind.SUCCESS and not self.aborted,
            final_state=final.name,
            trace=self.trace,
            cycles=self.cycles,
            failures=self.failures,
            time=float(cell.time) - t0,
            failure_reasons=dict(self.failure_reasons),
            cycle_times=self.cycle_times,
            infeasible_groups=dict(self.infeasible_groups),
            scaled_cycles=self.scaled_cycles,
            level_failed_cycles=self.level_failed_cycles,
            fault=self.fault,
            fault_detail=self.fault_detail,
            held_cycles=self.held_cycles,
            kernels_compiled_in_loop=self.kernels_compiled_in_loop,
            realtime_applied=dict(self.realtime_applied),
            unknown_wrench_cycles=self.unknown_wrench_cycles,
            pose_wait_cycles=self.pose_wait_cycles,
        )


def run(program: Program | BoundProgram, cell: CellPort, max_time_s: float,
        on_cycle: Callable[[CycleInfo], None] | None = None,
        realtime: RealtimeOptions | None = None) -> ExecutionResult:
    """Run ``program`` on ``cell`` until a terminal state or ``max_time_s`` (simulated
    seconds, cell time). ``on_cycle(info)`` is called after every cycle; ``realtime``: the
    loop's discipline on a real robot (the collector held off, a core, a priority:
    ``docs/realtime.md``)."""
    bound = program if isinstance(program, BoundProgram) else bind(program, cell.controller)
    return Executor(bound, cell, on_cycle, realtime).run(max_time_s)


__all__ = ["BoundProgram", "BoundState", "CycleInfo", "ExecutionResult", "Executor", "bind", "run"]
