"""Executor on the kinematic plant with virtual springs (issue 4, "Must show"; sections 6.2-6.3, 7.2).

The YuMi (relative task of the right TCP w.r.t. the left, as in (45)-(46))
when ``robots/data/yumi.xml`` loads, else the Panda with an absolute task of
its ``tcp`` frame; the task is named ``rel`` either way, the programs' primary
task. Shown: the hysteresis of 6.3 (stop, resume, stop), a timeout into the
failure state, a torque guard ending a rotation, no jump of the commanded
joint velocity at mode changes, well-formed traces, poses from the cell,
grippers, and the shipped programs running unchanged.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from forceskills import load_robot
from forceskills.control import ReactiveForceController
from forceskills.hal import LinkFailure
from forceskills.scenarios.cells import make_kinematic_cell
from forceskills.sim.kinematic import SpringContact
from forceskills.skills import (
    BindError,
    CloseGripper,
    Compliant,
    CycleInfo,
    Failure,
    ForceBounded,
    Fz,
    If,
    MoveAlong,
    MoveTo,
    OpenGripper,
    Pose,
    Program,
    RotateAbout,
    State,
    Stop,
    Success,
    Timeout,
    Tz,
    Until,
    Wait,
    bind,
    load_program,
    pos,
    run,
    time_in_state,
)
from forceskills.tasks import PoseTask

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
TS = 0.004
COMPS5 = "x y z phi theta"
COMPS6 = "x y z phi theta psi"


@dataclass
class Rig:
    robot: object
    name: str
    q0: np.ndarray


@pytest.fixture(scope="module")
def rig() -> Rig:
    try:
        robot = load_robot("yumi")
        q0 = np.zeros(robot.nq)
        q0[:7] = np.deg2rad([0, -130, -30, 30, -40, 90, 0])
        q0[7:] = np.deg2rad([0, -130, 30, 30, 40, 90, 0])
        return Rig(robot, "yumi", q0)
    except Exception:  # pragma: no cover - the YuMi model is another issue's
        robot = load_robot("panda")
        q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8])
        return Rig(robot, "panda", q0)


def make(rig: Rig, comps: str = COMPS5) -> tuple[ReactiveForceController, np.ndarray]:
    if rig.name == "yumi":
        task = PoseTask(rig.robot, follower="tcp_right", leader="tcp_left", components=comps, name="rel")
    else:
        task = PoseTask(rig.robot, follower="tcp", components=comps, name="rel")
    c = ReactiveForceController(rig.robot, [task], ts=TS)
    c.evaluate_tasks(rig.q0, np.zeros(rig.robot.nq))
    return c, c.x.copy()


COMPLIANCE = Compliant("x y phi theta", mass=0.2, damping=15.0, mass_rot=0.1, damping_rot=15.0)


class Recorder:
    """on_cycle hook: state, commanded joint velocity, task velocity, µ per cycle."""

    def __init__(self, hook=None) -> None:
        self.states: list[str] = []
        self.v_next: list[np.ndarray] = []
        self.xdot: list[np.ndarray] = []
        self.mu: list[np.ndarray] = []
        self.switch: list[bool] = []
        self.hook = hook

    def __call__(self, info: CycleInfo) -> None:
        assert info.result is not None
        self.states.append(info.state)
        self.v_next.append(info.result.v_next.copy())
        self.xdot.append(info.result.xdot.copy())
        self.mu.append(np.array(info.mu, dtype=float))
        self.switch.append(info.transitioned)
        if self.hook:
            self.hook(info)


def check_trace(trace: list[dict], program: Program) -> None:
    names = {s.name for s in program.states}
    assert trace and trace[0]["reason"] == "start" and trace[0]["state"] == program.states[0].name
    ts = [e["t"] for e in trace]
    assert ts == sorted(ts)
    for e in trace:
        assert set(e) == {"t", "state", "reason"}
        assert isinstance(e["t"], float) and math.isfinite(e["t"])
        assert e["state"] in names and isinstance(e["reason"], str) and e["reason"]
    json.dumps(trace)


def max_joint_jump(rec: Recorder, v_start: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """max |Δq̇| per joint over the cycles whose commands are a new state's (the switches)."""
    v = [v_start] + rec.v_next
    idx = [k for k, s in enumerate(rec.switch) if s]
    jumps = np.array([np.abs(v[k + 1] - v[k]) for k in idx])
    return jumps.max(axis=0), idx


# ------------------------------------------------------------------ hysteresis
def test_hysteresis_stop_resume_stop(rig: Rig) -> None:
    """6.3: |Fz| >= 1 N enters Stopping motion; when the spring yields (force < 0.5 N)
    the insertion resumes, hits again and stops for good, then the gripper opens."""
    c, x0 = make(rig)
    spring = SpringContact(axis=c.axis("rel.z"), x0=x0[2] + 0.004, stiffness=2000.0, direction=1)
    cell = make_kinematic_cell(c, rig.q0, contacts=[spring])
    prog = Program("hysteresis", (
        State("insert", MoveAlong("z", 0.075) + COMPLIANCE, (Until(abs(Fz) >= 1.0), Timeout(2.0, "failed"))),
        State("stopping", Stop(("z",)) + COMPLIANCE,
              (If(abs(Fz) < 0.5, "insert"), Until(time_in_state >= 0.2))),
        State("release", OpenGripper("follower"), (Timeout(1.0, "failed"),)),
        Success("done"), Failure("failed"),
    ))
    yielded = []

    def hook(info: CycleInfo) -> None:
        if info.state == "stopping" and not yielded:  # the part gives way once: a false positive
            yielded.append(info.t)
            spring.x0 += 0.006

    bound = bind(prog, c)
    ix, iz = c.axis("rel.x"), c.axis("rel.z")
    s_ins, s_stop = bound.states[0], bound.states[1]
    # the compliant axes keep their very command object across the switch (nothing to re-apply)
    assert s_ins.commands[ix] is s_stop.commands[ix] and s_ins.commands[ix].label == "VA"
    assert s_ins.commands[iz].label == "V" and s_stop.commands[iz].target == 0.0
    rec = Recorder(hook)
    res = run(bound, cell.cell, 3.0, rec)
    assert res.success and res.final_state == "done", res.trace
    assert [e["state"] for e in res.trace] == ["insert", "stopping", "insert", "stopping", "release", "done"]
    reasons = [e["reason"] for e in res.trace]
    assert reasons[1] == reasons[3] == "until |Fz| >= 1 N"
    assert reasons[2] == "if |Fz| < 0.5 N"
    assert reasons[4] == "until time >= 0.2 s" and reasons[5] == "done"
    assert cell.grippers.closed == {"follower": False}
    assert res.failures == 0
    check_trace(res.trace, prog)
    # the force is above the up-threshold when stopping starts, the stop holds above the down-threshold
    mu = np.array(rec.mu)[:, c.axis("rel.z")]
    st = np.array(rec.states)
    last_stop = np.flatnonzero(st == "stopping")
    assert np.all(np.abs(mu[last_stop[-50:]]) >= 0.5)
    assert res.trace[4]["t"] - res.trace[3]["t"] == pytest.approx(0.2, abs=1e-9)


def test_mode_changes_do_not_jump_the_joint_velocity(rig: Rig) -> None:
    """P -> V+A -> V->0 (+A) -> V+A -> V->0 -> hold: at every switch, max |Δq̇| <= a_max·Ts."""
    c, x0 = make(rig)
    spring = SpringContact(axis=c.axis("rel.z"), x0=x0[2] + 0.006, stiffness=2000.0, direction=1)
    cell = make_kinematic_cell(c, rig.q0, contacts=[spring])
    target = {"x": x0[0] + 0.002, "y": x0[1] - 0.002, "z": x0[2], "phi": x0[3], "theta": x0[4]}
    prog = Program("modes", (
        State("approach", MoveTo("p", v_max=0.05), (Timeout(2.0, "failed"),)),
        State("insert", MoveAlong("z", 0.075) + COMPLIANCE, (Until(abs(Fz) >= 1.0), Timeout(2.0, "failed"))),
        State("stopping", Stop(("z",)) + COMPLIANCE, (If(abs(Fz) < 0.5, "insert"), Until(time_in_state >= 0.1))),
        State("back", MoveAlong("z", -0.05), (Until(time_in_state >= 0.1),)),
        State("halt", Stop(), (Timeout(1.0, "failed"),)),
        State("hold", Wait(0.05)),
        Success("done"), Failure("failed"),
    ), (Pose("p", target),))
    rec = Recorder()
    v_start = cell.plant.v.copy()
    res = run(prog, cell.cell, 5.0, rec)
    assert res.success, res.trace
    assert [e["state"] for e in res.trace] == ["approach", "insert", "stopping", "back", "halt", "hold", "done"]
    jump, idx = max_joint_jump(rec, v_start)
    assert len(idx) >= 5
    bound = rig.robot.a_max * TS
    assert np.all(jump <= bound * (1 + 1e-9) + 1e-12), (jump, bound)
    # and over the whole run: the controller never exceeds the joint acceleration limits
    v = np.array([v_start] + rec.v_next)
    assert np.all(np.abs(np.diff(v, axis=0)).max(axis=0) <= bound * (1 + 1e-9) + 1e-12)
    # the task velocity along z changes by at most its generator's a_max·Ts (1 m/s², default) at the
    # switch into the stop (V 75 mm/s -> V 0): a deceleration, not a jump
    zd = np.array([x[c.axis("rel.z")] for x in rec.xdot])
    k_stop = rec.states.index("stopping")
    assert abs(zd[k_stop + 1] - zd[k_stop]) <= 1.0 * TS * 1.1 + 1e-6
    assert res.failures == 0
    check_trace(res.trace, prog)


# -------------------------------------------------------------------- timeout
def test_timeout_leads_to_the_failure_state(rig: Rig) -> None:
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)  # no contact: the force never comes
    prog = Program("timeout", (
        State("search", MoveAlong("z", 0.01) + COMPLIANCE, (Until(abs(Fz) >= 1.0), Timeout(0.1, "no_contact"))),
        Success("done"), Failure("no_contact"),
    ))
    res = run(prog, cell.cell, 2.0)
    assert not res.success
    assert res.final_state == "no_contact"
    assert res.trace[-1]["reason"] == "timeout 0.1 s"
    assert res.trace[-1]["t"] == pytest.approx(0.1, abs=1e-9)
    check_trace(res.trace, prog)
    # a terminal state leaves every axis stopping (V, target 0)
    assert all(cmd.mode.value == "V" and cmd.target == 0.0 for cmd in c.commands)


@pytest.mark.parametrize("entry, T", [(1.8, 0.2), (0.9, 0.1), (3.008, 1.0), (0.3, 0.2)])
def test_time_guards_fire_on_time_whenever_the_state_was_entered(rig: Rig, entry: float, T: float) -> None:
    """`timeout T`, `until time >= T` and `Wait T` last T/Ts cycles; a `for T` dwell true from the entry
    one more (its clock starts at the first cycle that sees it true). The cell's clock adds Ts every
    cycle: entered at 1.8 s, 50 cycles read 0.19999999999999996 s, and the guards fired a cycle late
    (51, 26, 251 cycles; found by an audit at issue 15's stop 30)."""
    from forceskills.skills import Fz, Success, Timeout, Until, Wait, time_in_state

    c, _ = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    states: list[str] = []
    prog = Program("t", (State("pre", Wait(10.0), (Timeout(entry, "a"),)),
                         State("a", Wait(10.0), (Timeout(T, "b"),)),
                         State("b", Wait(10.0), (Until(time_in_state >= T),)),
                         State("c", Wait(T)),
                         State("d", Wait(10.0), (Until(abs(Fz) >= 0.0, dwell=T),)),
                         Success("done")))
    res = run(prog, cell.cell, 20.0, on_cycle=lambda i: states.append(i.state))
    assert res.success, res.trace
    n = round(T / TS)
    assert [states.count(s) for s in ("pre", "a", "b", "c", "d")] == [round(entry / TS), n, n, n, n + 1]


def test_max_time_ends_the_run_unsuccessfully(rig: Rig) -> None:
    c, _ = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    prog = Program("forever", (State("w", Wait(10.0)), Success("done")))
    res = run(prog, cell.cell, 0.05)
    assert not res.success and res.final_state == "w"
    assert res.trace[-1]["reason"] == "max_time 0.05 s"
    assert res.cycles == pytest.approx(0.05 / TS, abs=1)


def test_a_bound_program_run_again_holds_where_the_robot_is(rig: Rig) -> None:
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    bound = bind(Program("hold", (State("w", Wait(10.0)), Success("done"))), c)
    assert not run(bound, cell.cell, 0.02).success  # ends in the hold state
    cell.plant.q[1] += 0.05  # the cell moves the robot between the runs
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    x_new = c.x.copy()
    assert np.abs(x_new - x0).max() > 1e-3
    run(bound, cell.cell, 0.1)
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert np.abs(c.x - x_new).max() < 1e-6


# --------------------------------------------------------------- torque guard
def test_torque_guard_ends_a_rotation(rig: Rig) -> None:
    """7.2 step 4: psi V at 0.5 rad/s against a two-sided rotational spring until
    |Tz| >= 0.05 Nm, then Stop (completes at rest), then done."""
    c, x0 = make(rig, COMPS6)
    ipsi = c.axis("rel.psi")
    spring = SpringContact(axis=ipsi, x0=x0[5], stiffness=1.0, direction=1, two_sided=True)
    cell = make_kinematic_cell(c, rig.q0, contacts=[spring])
    rec = Recorder()
    prog = Program("rotate", (
        State("screw", RotateAbout("psi", 0.5) + COMPLIANCE, (Until(abs(Tz) >= 0.05), Timeout(1.0, "failed"))),
        State("stopping", Stop(("psi",)) + COMPLIANCE, (Timeout(1.0, "failed"),)),
        Success("done"), Failure("failed"),
    ))
    res = run(prog, cell.cell, 3.0, rec)
    assert res.success, res.trace
    assert [e["reason"] for e in res.trace] == ["start", "until |Tz| >= 0.05 Nm", "done"]
    mu = np.array(rec.mu)[:, ipsi]
    k = rec.states.index("stopping")
    assert abs(mu[k]) >= 0.05 and np.all(np.abs(mu[:k]) < 0.05)
    # the rotation went the commanded way, and is at rest at the end
    assert cell.springs.true_wrench(cell.plant.q, cell.plant.v)[ipsi] < 0  # the spring pushes back against +psi
    assert abs(c.xdot[ipsi]) < 2e-2
    check_trace(res.trace, prog)


@pytest.mark.parametrize("f_min", [0.0, 0.2])
def test_a_lower_force_bound_is_inactive_before_contact(rig: Rig, f_min: float) -> None:
    """No contact, a ForceBounded axis sent away from the press: the lower bound waits for a force
    certainly above it. With F_min = 0 N and no noise box, F = 0 ≥ F_min switched it on in free space
    and held the axis at 0.2 mm/s instead of 20 (found by an audit at issue 15's stop 30)."""
    from forceskills.skills import Success, Until, time_in_state

    c, _ = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    iz = c.axis("rel.z")
    v: list[float] = []
    prog = Program("fb", (State("s", ForceBounded("z", f_min, 5.0, 1e4, 2e4, direction=1, speed=-0.02),
                                (Until(time_in_state >= 0.4),)), Success("done")))
    res = run(prog, cell.cell, 1.0, on_cycle=lambda i: v.append(float(i.result.xdot[iz])))
    assert res.success, res.trace
    assert max(abs(x) for x in v) == pytest.approx(0.02, rel=1e-3)


def test_force_bounded_rotation_keeps_the_contact_force_in_its_band(rig: Rig) -> None:
    """7.2 step 3: z force-bounded in [0.2, 0.5] N (K in [1300, 1600] N/m) while psi turns."""
    c, x0 = make(rig, COMPS6)
    iz = c.axis("rel.z")
    springs = [SpringContact(axis=iz, x0=x0[2] + 0.0005, stiffness=1500.0, direction=1),
               SpringContact(axis=c.axis("rel.psi"), x0=x0[5], stiffness=0.4, direction=1, two_sided=True)]
    cell = make_kinematic_cell(c, rig.q0, contacts=springs)
    comp5 = Compliant("x y phi theta psi", mass=0.5, damping=40.0, mass_rot=0.2, damping_rot=50.0)
    comp4 = Compliant("x y phi theta", mass=0.5, damping=40.0, mass_rot=0.2, damping_rot=50.0)
    fb = ForceBounded("z", 0.2, 0.5, 1300.0, 1600.0)
    prog = Program("cap", (
        State("contact", MoveAlong("z", 0.001) + comp5, (Until(abs(Fz) >= 0.5), Timeout(2.0, "failed"))),
        State("screw", fb + RotateAbout("psi", 0.1) + comp4, (Until(abs(Tz) >= 0.05), Timeout(3.0, "failed"))),
        Success("done"), Failure("failed"),
    ))
    rec = Recorder()
    res = run(prog, cell.cell, 6.0, rec)
    assert res.success, res.trace
    F = -np.array(rec.mu)[:, iz]
    screw = np.array(rec.states) == "screw"
    assert F[screw].min() >= 0.2 - 0.02 and F[screw].max() <= 0.5 + 0.03
    assert res.failures == 0


# ----------------------------------------------------------- poses, grippers
def test_pose_from_the_cell_fallback_and_missing(rig: Rig) -> None:
    c, x0 = make(rig)
    prog = Program("poses", (
        State("a", MoveTo("near"), (Timeout(2.0, "failed"),)),
        State("b", MoveTo("measured"), (Timeout(2.0, "failed"),)),
        State("grasp", CloseGripper("follower")),
        Success("done"), Failure("failed"),
    ), (Pose("near", {"z": x0[2] - 0.003}, from_cell=True), Pose("measured", from_cell=True)))
    # 1. the cell provides both poses
    cell = make_kinematic_cell(c, rig.q0)
    cell.world.poses["near"] = {"z": x0[2] - 0.002}
    # axes the controller lacks (psi of a 5-dimensional task, another task) are left out
    cell.world.poses["measured"] = {"rel.x": x0[0] + 0.002, "z": x0[2], "psi": 0.3, "leader.z": 1.0}
    res = run(prog, cell.cell, 4.0)
    assert res.success, res.trace
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert c.x[0] == pytest.approx(x0[0] + 0.002, abs=2e-4) and c.x[2] == pytest.approx(x0[2], abs=2e-4)
    assert cell.grippers.closed == {"follower": True}
    # 2. the cell knows neither: the fallback serves 'near', 'measured' fails the run
    c2, _ = make(rig)
    cell2 = make_kinematic_cell(c2, rig.q0)
    res2 = run(prog, cell2.cell, 4.0)
    assert not res2.success and res2.final_state == "failed"
    assert res2.trace[-1]["reason"] == "pose 'measured' is not provided by the cell"
    c2.evaluate_tasks(cell2.plant.q, cell2.plant.v)
    assert c2.x[2] == pytest.approx(x0[2] - 0.003, abs=2e-4)
    # a cell pose with a bad axis name, or none of the controller's axes, fails the run too
    for bad, msg in (({"w": 1.0}, "unknown axis 'w'"), ({"leader.z": 1.0}, "names no axis of the controller")):
        c3, _ = make(rig)
        cell3 = make_kinematic_cell(c3, rig.q0)
        cell3.world.poses["near"] = bad
        res3 = run(prog, cell3.cell, 1.0)
        assert res3.final_state == "failed" and msg in res3.trace[-1]["reason"]


class SlowLook:
    """A pose source still looking: ``POSE_PENDING`` for the first ``wait`` asks of a name, then the
    answer of ``inner`` (a camera over the network, the side channel's ``named_pose``)."""

    def __init__(self, inner: object, wait: int) -> None:
        self.inner, self.wait = inner, wait
        self.asks: dict[str, int] = {}

        self.cancels = 0
        #: per name, another number of pending asks than ``wait``
        self.wait_for: dict[str, int] = {}

    def named_pose(self, name: str) -> object:
        from forceskills.hal import POSE_PENDING

        n = self.asks[name] = self.asks.get(name, 0) + 1
        wait = self.wait_for.get(name, self.wait)
        return POSE_PENDING if n <= wait else self.inner.named_pose(name)  # type: ignore[attr-defined]

    def cancel_looks(self) -> None:
        """The looks asked so far are forgotten: the next ask is a new look, ``wait`` asks long again."""
        self.cancels += 1
        self.asks.clear()


def _slow_cell(rig: Rig, wait: int, poses: dict) -> tuple[ReactiveForceController, np.ndarray, object, SlowLook]:
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    cell.world.poses.update(poses(x0) if callable(poses) else poses)
    look = SlowLook(cell.world, wait)
    cell.cell.poses = look
    return c, x0, cell, look


def test_a_pose_the_cell_is_still_looking_for_holds_the_state_until_it_comes(rig: Rig) -> None:
    """The state holds its axes while the look is pending, cannot complete (its targets are not
    known), and moves to the pose once it comes; the look is asked once per cycle."""
    wait = 25
    c, x0, cell, look = _slow_cell(rig, wait, lambda x0: {"measured": {"z": x0[2] - 0.002}})
    prog = Program("look", (State("a", MoveTo("measured"), (Timeout(2.0, "failed"),)), Success("done"),
                            Failure("failed")), (Pose("measured", from_cell=True),))
    xs: list[np.ndarray] = []
    res = run(prog, cell.cell, 3.0, on_cycle=lambda info: xs.append(c.x.copy()))
    assert res.success, res.trace
    assert res.pose_wait_cycles == wait and look.asks == {"measured": wait + 1}
    assert [e["state"] for e in res.trace] == ["a", "done"]
    assert res.trace[1]["t"] > wait * TS  # not 'done' while its targets were unknown
    held = np.array(xs[:wait])
    assert np.abs(held - x0).max() < 1e-9  # the axes held while the robot was looking
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert c.x[2] == pytest.approx(x0[2] - 0.002, abs=2e-4)


def test_a_look_that_never_answers_ends_by_the_states_own_guard(rig: Rig) -> None:
    c, x0, cell, look = _slow_cell(rig, 1 << 30, {"measured": {"z": 0.0}})
    prog = Program("look", (State("a", MoveTo("measured"), (Timeout(0.2, "failed"),)), Success("done"),
                            Failure("failed")), (Pose("measured", from_cell=True),))
    res = run(prog, cell.cell, 3.0)
    assert res.final_state == "failed" and res.trace[-1]["reason"].startswith("timeout")
    assert 45 <= res.pose_wait_cycles <= 51  # 0.2 s of 4 ms cycles
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert np.abs(c.x - x0).max() < 1e-9


def test_a_state_left_while_looking_cancels_its_look_so_the_next_ask_is_a_new_look(rig: Rig) -> None:
    """State 'a' times out while the cell is still looking; 'b' asks for the same pose. The look of 'a'
    is cancelled when 'a' is left, so 'b' waits for a look of its own (its answer shows the part as it is
    now, not where it was when 'a' asked). Before, 'b' took the first look's late answer."""
    wait = 60  # cycles: longer than the 0.2 s of 'a'
    c, x0, cell, look = _slow_cell(rig, wait, lambda x0: {"measured": {"z": x0[2] - 0.002}})
    prog = Program("look", (State("a", MoveTo("measured"), (Timeout(0.2, "b"),)),
                            State("b", MoveTo("measured"), (Timeout(2.0, "failed"),)),
                            Success("done"), Failure("failed")), (Pose("measured", from_cell=True),))
    states: list[str] = []
    res = run(prog, cell.cell, 3.0, on_cycle=lambda info: states.append(info.state))
    assert res.success, res.trace
    assert [e["state"] for e in res.trace] == ["a", "b", "done"]
    assert look.cancels == 1 and look.asks == {"measured": wait + 1}  # 'b' asked a new look
    in_a = states.count("a")
    # 'a' held throughout (its cycles, and the one that timed out, on which the hook already sees 'b'),
    # then 'b' for the whole of its own look
    assert res.pose_wait_cycles == (in_a + 1) + wait
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert c.x[2] == pytest.approx(x0[2] - 0.002, abs=2e-4)


def test_a_look_answered_none_while_another_is_pending_cancels_the_other(rig: Rig) -> None:
    """Two parts look (x and z). 'near_x' comes back unknown (no fallback: the state fails), while
    'near_z' is still being looked for: its look is cancelled with the state, not left for a later ask."""
    c, x0, cell, look = _slow_cell(rig, 3, lambda x0: {"near_z": {"z": x0[2] - 0.001}})
    look.wait_for = {"near_z": 100}
    prog = Program("two", (State("a", MoveTo("near_x") + MoveTo("near_z"), (Timeout(2.0, "failed"),)),
                           Success("done"), Failure("failed")),
                   (Pose("near_x", from_cell=True), Pose("near_z", from_cell=True)))
    res = run(prog, cell.cell, 3.0)
    assert res.final_state == "failed" and res.trace[-1]["reason"] == "pose 'near_x' is not provided by the cell"
    assert look.cancels == 1


def test_a_state_whose_looks_were_answered_cancels_nothing(rig: Rig) -> None:
    c, x0, cell, look = _slow_cell(rig, 3, lambda x0: {"measured": {"z": x0[2] - 0.001}})
    prog = Program("look", (State("a", MoveTo("measured"), (Timeout(2.0, "failed"),)), Success("done"),
                            Failure("failed")), (Pose("measured", from_cell=True),))
    res = run(prog, cell.cell, 3.0)
    assert res.success and res.pose_wait_cycles == 3 and look.cancels == 0


def test_a_look_that_answers_none_later_takes_the_fallback_or_fails(rig: Rig) -> None:
    for fallback in (True, False):
        c, x0, cell, _ = _slow_cell(rig, 5, {})
        pose = Pose("measured", {"z": x0[2] - 0.001}, from_cell=True) if fallback else \
            Pose("measured", from_cell=True)
        prog = Program("look", (State("a", MoveTo("measured"), (Timeout(2.0, "failed"),)), Success("done"),
                                Failure("failed")), (pose,))
        res = run(prog, cell.cell, 3.0)
        assert res.pose_wait_cycles == 5
        if fallback:
            assert res.success, res.trace
        else:
            assert res.final_state == "failed"
            assert res.trace[-1]["reason"] == "pose 'measured' is not provided by the cell"


class NamedGrippers:
    """A gripper port that knows its names (as the Franka Hand's and the simulated cells' do)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.commands: list[tuple[str, bool]] = []

    def gripper_refusal(self, name: str) -> str | None:
        return None if name in self.names else f"no gripper '{name}' here ({', '.join(self.names)})"

    def set_gripper(self, name: str, closed: bool) -> None:
        self.commands.append((name, closed))

    def gripper_busy(self, name: str) -> bool:
        return False


@pytest.mark.parametrize("grippers", [None, ("leader",)])
def test_a_gripper_the_cell_does_not_have_is_refused_before_the_first_cycle(rig: Rig, grippers) -> None:
    """Before, the program ran to the state that commands the gripper and raised there, in the loop."""
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    port = None if grippers is None else NamedGrippers(grippers)
    cell.cell.grippers = port
    prog = Program("grip", (State("move", MoveAlong("z", 0.01), (Timeout(0.2, "grasp"),)),
                            State("grasp", CloseGripper("follower")), Success("done")))
    q_before = cell.plant.q.copy()
    want = "this cell has no gripper" if grippers is None else "no gripper 'follower' here (leader)"
    with pytest.raises(BindError, match=rf"program 'grip', state 'grasp': .*{re.escape(want)}"):
        run(prog, cell.cell, 1.0)
    assert np.array_equal(cell.plant.q, q_before)  # no cycle ran
    if port is not None:
        assert port.commands == []
        port.names = ("leader", "follower")  # a cell that has it runs the same program
        assert run(prog, cell.cell, 1.0).success and port.commands == [("follower", True)]


class FailingGrippers(NamedGrippers):
    """A hand whose motion fails after ``busy`` polls (``set``: when commanded): a grasp that closed on
    nothing, a gripper process that died."""

    def __init__(self, busy: int, at: str = "poll") -> None:
        super().__init__(("follower",))
        self.busy, self.at, self.polls = busy, at, 0

    def set_gripper(self, name: str, closed: bool) -> None:
        super().set_gripper(name, closed)
        if self.at == "set":
            raise LinkFailure("the gripper process ended")

    def gripper_busy(self, name: str) -> bool:
        self.polls += 1
        if self.polls > self.busy:
            raise LinkFailure("grasp: CommandException: command failed")
        return True


@pytest.mark.parametrize("at", ["poll", "set"])
def test_a_gripper_that_fails_ends_the_program_failed_not_done(rig: Rig, at: str) -> None:
    """Before, the Franka Hand's failed grasp read as a finished one: the program went on (here to
    'done') as if the part were held. Now the cell latches the fault ``gripper`` and the program ends in
    its failure state; the arm holds meanwhile, and the port is not asked again."""
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    port = FailingGrippers(busy=10, at=at)
    cell.cell.grippers = port
    prog = Program("grip", (State("grasp", CloseGripper("follower"), (Timeout(1.5, "failed"),)),
                            State("lift", MoveAlong("z", 0.01), (Timeout(0.2, "done"),)),
                            Success("done"), Failure("failed")))
    res = run(prog, cell.cell, 2.0)
    assert not res.success and res.final_state == "failed", res.trace
    assert [e["state"] for e in res.trace] == ["grasp", "failed"]
    assert res.fault == "gripper"
    want = "the gripper process ended" if at == "set" else "grasp: CommandException: command failed"
    assert res.trace[-1]["reason"] == f"gripper: gripper 'follower': {want}"
    assert port.commands == [("follower", True)] and port.polls == (0 if at == "set" else 11)
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert np.abs(c.x - x0).max() < 1e-9  # nothing moved: the lift never ran


def test_dwell_for_holds_the_guard(rig: Rig) -> None:
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0)
    prog = Program("dwell", (
        State("go", MoveAlong("z", 0.02), (Until(pos("z") >= x0[2] + 0.001, dwell=0.05), Timeout(1.0, "failed"))),
        Success("done"), Failure("failed"),
    ))
    res = run(prog, cell.cell, 2.0)
    assert res.success
    assert res.trace[-1]["reason"].endswith("for 0.05 s")
    c.evaluate_tasks(cell.plant.q, cell.plant.v)
    assert c.x[2] >= x0[2] + 0.001 + 0.015 * 0.05  # kept moving through the dwell


def test_bind_rejects_axes_the_controller_lacks(rig: Rig) -> None:
    c, _ = make(rig)  # no psi
    prog = Program("needs_psi", (State("r", RotateAbout("psi", 0.1), (Until(abs(Tz) > 1.0), Timeout(1.0, "f"))),
                                 Success("ok"), Failure("f")))
    with pytest.raises(BindError, match=r"rel\.psi.*controller axes: rel\.x"):
        bind(prog, c)
    prog2 = Program("other_task", (State("m", MoveAlong("arm.z", 0.1), (Until(abs(Fz) > 1.0), Timeout(1.0, "f"))),
                                   Success("ok"), Failure("f")))
    with pytest.raises(BindError, match="arm.z"):
        bind(prog2, c)


# ------------------------------------------------------------ shipped programs
def test_shipped_plunger_insertion_runs_on_the_kinematic_cell(rig: Rig) -> None:
    prog = load_program(EXAMPLES / "plunger_insertion.task")
    c, x0 = make(rig)
    cell = make_kinematic_cell(c, rig.q0, contacts=[SpringContact(axis=c.axis("rel.z"), x0=x0[2] + 0.006,
                                                            stiffness=2000.0)])
    cell.world.poses["appr_ins"] = {"x": x0[0] + 0.001, "y": x0[1], "z": x0[2] - 0.001, "phi": x0[3], "theta": x0[4]}
    res = run(prog, cell.cell, 5.0)
    assert res.success, res.trace
    # this rig's rel.z is beyond the program's z_seat (the pipette's depths) from the start: the insertion
    # is the slow last millimetres at once, and the spring is met there
    assert [e["state"] for e in res.trace] == ["approach", "insert", "seat", "stopping", "release", "done"]
    assert cell.grippers.closed == {"follower": False}
    check_trace(res.trace, prog)
    json.dumps(res.to_dict())


def test_shipped_cap_rotation_runs_on_the_kinematic_cell(rig: Rig) -> None:
    prog = load_program(EXAMPLES / "cap_rotation.task")
    c, x0 = make(rig, COMPS6)
    springs = [SpringContact(axis=c.axis("rel.z"), x0=x0[2] + 0.0004, stiffness=1500.0),
               SpringContact(axis=c.axis("rel.psi"), x0=x0[5], stiffness=0.5, two_sided=True)]
    cell = make_kinematic_cell(c, rig.q0, contacts=springs)
    cell.world.poses["cap_aligned"] = dict(zip(COMPS6.split(), x0))
    res = run(prog, cell.cell, 6.0)
    assert res.success, res.trace
    assert [e["state"] for e in res.trace] == ["approach", "contact", "screw", "stopping", "release", "done"]
    assert cell.grippers.closed == {"leader": False}
    check_trace(res.trace, prog)


def test_shipped_pipette_runs_on_the_kinematic_cell(rig: Rig) -> None:
    """Section 8: insertion, release, retreat, cap grasp, look-and-move alignment, cap rotation."""
    prog = load_program(EXAMPLES / "pipette.task")
    c, x0 = make(rig, COMPS6)
    iz, ipsi = c.axis("rel.z"), c.axis("rel.psi")
    springs = [SpringContact(axis=iz, x0=x0[2] + 0.004, stiffness=1500.0),
               SpringContact(axis=ipsi, x0=x0[5], stiffness=0.5, two_sided=True)]
    cell = make_kinematic_cell(c, rig.q0, contacts=springs)
    home = dict(zip(COMPS6.split(), x0))
    cell.world.poses["appr_ins"] = {k: v for k, v in home.items() if k != "psi"}
    cell.world.poses["cap_pregrasp"] = home | {"x": x0[0] + 0.003, "z": x0[2] - 0.004}
    cell.world.poses["cap_grasp"] = home | {"x": x0[0] + 0.003, "z": x0[2] - 0.002}
    cell.world.poses["cap_lift"] = home | {"x": x0[0] + 0.003, "z": x0[2] - 0.004}
    cell.world.poses["cap_approach"] = home | {"z": x0[2] + 0.002}
    cell.world.poses["cap_aligned"] = home | {"z": x0[2] + 0.0035}  # 0.5 mm before the contact
    res = run(prog, cell.cell, 8.0)
    assert res.success, res.trace
    assert [e["state"] for e in res.trace] == [
        "approach_insertion", "insert", "seat", "stop_insertion", "release_plunger", "retreat", "to_cap", "reach_cap",
        "grasp_cap", "lift_cap", "over_body", "align_cap", "cap_contact", "screw", "stop_rotation", "release_cap",
        "done"]
    assert cell.grippers.closed == {"follower": True, "leader": False}
    assert res.failures == 0
    check_trace(res.trace, prog)
