"""Constraints as objects: the protocol, the shipped workspace box, and adding one to the controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from forceskills.control import AxisCommand, Limits, Mode, ReactiveForceController
from forceskills.control.constraints import Constraint, CycleState, RowBlock, WorkspaceBox
from forceskills.errors import ConfigError
from forceskills.scenarios import run_scenario
from forceskills.scenarios.cells import make_kinematic_cell
from forceskills.scenarios.controller_scenarios import START_POSE, _right_arm_start
from forceskills.tasks.pose import COMPONENTS

ROBOT, TASK, Q0 = _right_arm_start()


def _run_box(box: WorkspaceBox, targets: dict[str, float], v0: np.ndarray | None, steps: int,
             speed: float = 0.3, priorities: bool = True) -> tuple[np.ndarray, list[str], int]:
    """Positions of the box's axes at every state (the final one included), the flagged cycles'
    reasons with their infeasible groups, and the number of flagged cycles."""
    ctrl = ReactiveForceController(ROBOT, [TASK], constraints=[box], priorities=priorities)
    for k, val in targets.items():
        ctrl.set_command(k, AxisCommand(Mode.P, val, limits=Limits(speed, 2.0, 100.0)))
    sim = make_kinematic_cell(ctrl, Q0, v0)
    idx = [ctrl.axis(a) for a in box.axes]
    xs, why = [], []
    for _ in range(steps):
        q, v, mu = sim.cell.read()
        res = ctrl.step(q, v, mu)
        xs.append(ctrl.x[idx].copy())
        if not res.ok:
            why.append(f"{res.reason.value}:{res.infeasible_group}")
        sim.cell.write(res.q_next, res.v_next)
    ctrl.evaluate_tasks(sim.plant.q, sim.plant.v)
    xs.append(ctrl.x[idx].copy())
    return np.array(xs), why, len(why)


def test_workspace_box_scenario_stops_at_the_wall() -> None:
    rep = run_scenario("workspace-box", {})
    m = rep["metrics"]
    assert rep["success"], m
    assert m["max_violation_mm"] <= 1e-6 and m["stopped_at_wall"]
    assert m["peak_speed_m_s"] == pytest.approx(0.2, rel=1e-3)  # it got up to speed before braking
    assert rep["controller"]["qp_failures"] == 0


def _box_case(axis: int, side: float, wall: float, past: float, others: list[float], v0: list[float],
              ) -> tuple[WorkspaceBox, dict[str, float], np.ndarray, np.ndarray, np.ndarray, bool]:
    """A wall on x, y or z on a random side at a random distance, P targets on all three position
    axes (the walled one possibly far past the wall), a start velocity. Returns the box, the
    targets, the start velocity, lo, hi and whether the start is viable for the box's braking."""
    x0 = START_POSE[:3]
    lo, hi = x0 - 1.0, x0 + 1.0
    if side > 0:
        hi[axis] = x0[axis] + wall
    else:
        lo[axis] = x0[axis] - wall
    tgt = {}
    rest = iter(others)
    for i in range(3):
        tgt[f"tcp.{COMPONENTS[i]}"] = float(x0[i] + (side * (wall + past) if i == axis else next(rest)))
    box = WorkspaceBox([f"tcp.{c}" for c in ("x", "y", "z")], lo, hi, brake=0.3)
    v = np.array(v0) * ROBOT.v_max * 0.3
    ctrl = ReactiveForceController(ROBOT, [TASK])
    ctrl.evaluate_tasks(Q0, v)
    xd = float(ctrl.xdot[axis])
    stop = x0[axis] + np.sign(xd) * (xd * xd / (2 * 0.25) + 0.004 * abs(xd))
    return box, tgt, v, lo, hi, bool(lo[axis] < stop < hi[axis])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(axis=st.integers(0, 2), side=st.sampled_from([-1.0, 1.0]), wall=st.floats(0.005, 0.06),
       past=st.floats(-0.05, 0.15), others=st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=2),
       v0=st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7), speed=st.floats(0.05, 0.4),
       priorities=st.booleans())
def test_random_targets_and_start_states_never_cross_the_box_while_stage_1_is_feasible(
        axis: int, side: float, wall: float, past: float, others: list[float], v0: list[float], speed: float,
        priorities: bool) -> None:
    """Random walls, targets and start velocities (:func:`_box_case`), with the priority levels and
    on the paper's single stage-1 QP: while every cycle is feasible the TCP never crosses the wall
    (the invariance guarantee). Starts that are not viable for the box's braking are skipped
    (nothing can stop those in time). The guarantee needs the braking to be within what the joints
    can deliver while the other axes move: 0.3 m/s² here, and even so a few starts lead the arm
    into states where the joints cannot brake at 0.3 m/s² (a few of 600 random starts each way,
    docs/controller.md "Workspace box"; 1 m/s² is beyond the arm at many states): those cycles are
    infeasible, and must name the box's row with the joint limits, nothing else; the fallback then
    brakes the joints, not the TCP, and the TCP may cross (the starts found, below)."""
    box, tgt, v, lo, hi, viable = _box_case(axis, side, wall, past, others, v0)
    assume(viable)
    xs, why, fails = _run_box(box, tgt, v, 300, speed, priorities=priorities)
    if fails:
        assert all(w.startswith("stage1_infeasible:workspace_") and w.endswith("+joint_limits") for w in why), why
        return
    assert np.all(xs <= hi), (xs.max(axis=0) - hi)
    assert np.all(xs >= lo), (lo - xs.min(axis=0))


#: starts from which the joints cannot brake at the box's 0.3 m/s² (found by hypothesis; the
#: crossings with the fallback brake: docs/controller.md "Workspace box")
#: a start hypothesis found in issue 14's second stop (a z wall 23.4 mm below, the wrist joints 5-7
#: at ±7.5 % of their speed, P targets at the wall): the priority levels crossed 0.29 mm, stage 1
#: infeasible from cycle 100. Since the along part's damping toward the joints' rest
#: (``ALONG_REST_DAMPING``, third stop) the wrist joints no longer coast into the near-singular z row
_LEVELS_Z_BELOW = (dict(axis=2, side=-1.0, wall=0.0234375, past=0.0, others=[0.0, 0.0],
                        v0=[0.0, 0.0, 0.0, 0.0, 0.25, -0.25, -0.25]), 0.25)

_STARTS_FOUND = {
    # the paper's single QP: a z wall 15.6 mm below, joint 6 at 5.6 % of its speed: 9.1 mm through
    "paper_z_below": (dict(axis=2, side=-1.0, wall=0.015625, past=0.09375, others=[-0.03125, 0.0],
                           v0=[0.0, 0.0, 0.0, 0.0, 0.0, 0.1875, 0.0]), 0.25, False),
    # the priority levels: a z wall 5 mm above, a start toward it, targets away: 3.4 mm through
    "levels_z_above": (dict(axis=2, side=1.0, wall=0.005, past=-0.03086690556142932,
                            others=[0.048079421604940706, -0.017673155240779413],
                            v0=[0.031, -0.007682301446596096, 0.0, 0.1949585470506522, -0.017673155240779413,
                                -0.2896195275049696, -0.16826484526220073]), 0.3953776458513346, True),
}


@pytest.mark.parametrize("name", sorted(_STARTS_FOUND))
def test_from_the_starts_found_stage_1_is_infeasible_and_names_the_box(name: str) -> None:
    """What the starts found show (docs/controller.md "Workspace box"): the arm reaches a state
    where the joints cannot brake the TCP at the box's 0.3 m/s² (a near-singular z row of J with
    fast joints: J̇q̇ takes what the joint bounds leave), so stage 1 is infeasible and the failing
    group is the box's row with the joint limits."""
    case, speed, priorities = _STARTS_FOUND[name]
    box, tgt, v, lo, hi, viable = _box_case(**case)  # type: ignore[arg-type]
    assert viable
    _, why, fails = _run_box(box, tgt, v, 300, speed, priorities=priorities)
    assert fails > 0
    assert all(w.startswith("stage1_infeasible:workspace_") and w.endswith("+joint_limits") for w in why), why


@pytest.mark.xfail(strict=True, reason="the box's braking premise (within the joints' capacity) fails from these"
                                       " starts; the fallback brakes the joints, not the TCP")
@pytest.mark.parametrize("name", sorted(_STARTS_FOUND))
def test_the_box_holds_from_the_starts_found(name: str) -> None:
    """Known limit, not fixed: from these starts the TCP crosses the wall (9.1 and 3.4 mm)."""
    case, speed, priorities = _STARTS_FOUND[name]
    box, tgt, v, lo, hi, _ = _box_case(**case)  # type: ignore[arg-type]
    xs, _, _ = _run_box(box, tgt, v, 300, speed, priorities=priorities)
    assert np.all(xs >= lo) and np.all(xs <= hi)


def test_the_levels_keep_the_box_from_the_start_they_crossed_it_from() -> None:
    """The start of ``_LEVELS_Z_BELOW``: 0.29 mm through the wall and infeasible cycles until the
    along part's damping toward the joints' rest; now every cycle is feasible and the box holds."""
    case, speed = _LEVELS_Z_BELOW
    box, tgt, v, lo, hi, viable = _box_case(**case)  # type: ignore[arg-type]
    assert viable
    xs, why, fails = _run_box(box, tgt, v, 300, speed, priorities=True)
    assert fails == 0, why
    assert np.all(xs >= lo) and np.all(xs <= hi)


def test_a_box_that_needs_more_than_the_joints_give_is_named_when_infeasible() -> None:
    """Braking at 500 m/s² is beyond the arm: the rows conflict with the joint bounds at the wall,
    stage 1 is infeasible and the failing group is the box's row."""
    wall = START_POSE[0] + 0.004
    box = WorkspaceBox(["tcp.x"], [wall - 1.0], [wall], brake=500.0)
    ctrl = ReactiveForceController(ROBOT, [TASK], constraints=[box])
    ctrl.set_command("tcp.x", AxisCommand(Mode.P, wall + 0.1, limits=Limits(0.3, 50.0, 5000.0)))
    sim = make_kinematic_cell(ctrl, Q0)
    groups = set()
    for _ in range(100):
        q, v, mu = sim.cell.read()
        res = ctrl.step(q, v, mu)
        if not res.ok and res.infeasible_group:
            groups.add(res.infeasible_group)
        sim.cell.write(res.q_next, res.v_next)
    assert any(g.startswith("workspace_") for g in groups), groups


def test_workspace_box_validates_its_input() -> None:
    with pytest.raises(ConfigError):
        WorkspaceBox([], [], [])
    with pytest.raises(ConfigError):
        WorkspaceBox(["tcp.x"], [1.0], [0.0])
    with pytest.raises(ConfigError):
        WorkspaceBox(["tcp.x"], [0.0], [math.inf])
    with pytest.raises(ConfigError):
        WorkspaceBox(["tcp.x"], [0.0], [1.0], brake=0.0)
    with pytest.raises(ConfigError):
        ReactiveForceController(ROBOT, [TASK], constraints=[WorkspaceBox(["tcp.phi"], [0.0], [1.0])])
    with pytest.raises(ConfigError):
        ReactiveForceController(ROBOT, [TASK], constraints=[WorkspaceBox(["tcp.w"], [0.0], [1.0])])


class _ZPlane:
    """A user constraint written against the protocol: tcp.z accelerates upward at least ``a_min``."""

    max_rows = 1

    def __init__(self, a_min: float) -> None:
        self.a_min = a_min
        self.i = -1

    def bind(self, controller: ReactiveForceController) -> None:
        self.i = controller.axis("tcp.z")

    def write(self, s: CycleState, lo: np.ndarray, hi: np.ndarray, block: RowBlock) -> None:
        r = block.add("z_up")
        np.negative(s.J[self.i], out=block.G[r])  # -(J u + J̇q̇) <= -a_min
        block.h[r] = -self.a_min + s.dJdq[self.i]


def test_a_user_constraint_is_enforced_without_editing_the_controller() -> None:
    c = _ZPlane(0.5)
    assert isinstance(c, Constraint)
    ctrl = ReactiveForceController(ROBOT, [TASK])
    ctrl.add_constraint(c)
    res = ctrl.step(Q0, np.zeros(7))
    assert res.ok
    a_z = float(ctrl.J[c.i] @ res.u + ctrl.dJdq[c.i])
    assert a_z >= 0.5 - 1e-6  # without it the hold would ask for zero
