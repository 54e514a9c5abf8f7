"""Closed-loop behaviour of the reactive force controller on the kinematic plant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from forceskills.analysis.admittance_tuning import tune_report
from forceskills.control import AxisCommand, ForceBound, Limits, Mode, ReactiveForceController
from forceskills.control.commands import Admittance
from forceskills.scenarios import run_scenario
from forceskills.scenarios.cells import SimulatedCell, make_kinematic_cell
from forceskills.scenarios.controller_scenarios import START_POSE, _right_arm_start
from forceskills.sim.kinematic import SpringContact
from forceskills.tasks.pose import COMPONENTS

ROBOT, TASK, Q0 = _right_arm_start()
SLOW = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _controller(stage2: str = "min_velocity") -> ReactiveForceController:
    return ReactiveForceController(ROBOT, [TASK], ts=0.004, stage2=stage2)


def _run(sim: SimulatedCell, ctrl: ReactiveForceController, steps: int, check=None) -> None:
    for _ in range(steps):
        q, v, mu = sim.cell.read()
        res = ctrl.step(q, v, mu)
        if check is not None:
            check(q, v, res)
        sim.cell.write(res.q_next, res.v_next)


@SLOW
@given(
    dx=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    dang=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    seed=st.integers(0, 10_000),
)
def test_joint_limits_never_exceeded(dx: list[float], dang: list[float], seed: int) -> None:
    """Random far targets at high task speed, from a random start state: the
    double-integrator state never leaves its position, velocity and acceleration limits."""
    rng = np.random.default_rng(seed)
    ctrl = _controller()
    target = START_POSE + np.r_[dx, dang]
    for i, c in enumerate(COMPONENTS):
        lim = Limits(8.0, 80.0, 2000.0) if i >= 3 else Limits(2.0, 20.0, 500.0)
        ctrl.set_command(f"tcp.{c}", AxisCommand(Mode.P, float(target[i]), limits=lim))
    q0 = np.clip(Q0 + rng.normal(0, 0.3, 7), ROBOT.q_min, ROBOT.q_max)
    v0 = rng.uniform(-0.5, 0.5, 7) * ROBOT.v_max
    cell = make_kinematic_cell(ctrl, q0, v0)
    # a random start velocity may already be past the braking distance: only
    # states that start inside the invariant set are guaranteed to stay there
    brake = q0 + v0 * np.abs(v0) / (2 * ROBOT.a_max)
    inside = bool(np.all((brake <= ROBOT.q_max) & (brake >= ROBOT.q_min)))

    def check(q: np.ndarray, v: np.ndarray, res) -> None:
        assert np.all(np.abs(res.u) <= ROBOT.a_max * (1 + 1e-9))
        assert np.all(np.abs(res.v_next) <= ROBOT.v_max * (1 + 1e-9) + 1e-12)
        if inside:
            assert np.all(res.q_next <= ROBOT.q_max + 1e-9) and np.all(res.q_next >= ROBOT.q_min - 1e-9)

    _run(cell, ctrl, 300, check)


@SLOW
@example(stiffness=1600.0, speed=5e-3, noise=0.0, seed=0)  # the stiffest environment, no noise
@given(
    stiffness=st.floats(1300.0, 1600.0),
    speed=st.floats(0.5e-3, 5e-3),
    noise=st.floats(0.0, 0.03),
    seed=st.integers(0, 10_000),
)
def test_force_stays_in_bounds_for_any_stiffness_in_the_interval(stiffness: float, speed: float, noise: float,
                                                                 seed: int) -> None:
    ctrl = _controller()
    z = ctrl.axis("tcp.z")
    box = noise  # bounded (uniformly clipped) noise of half-width `noise`
    # model error: the Ts^3 term that the prediction (4) leaves out (docs/controller.md)
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, gamma=0.05, noise=box, model_error=(2e-4, 0.0))
    ctrl.set_command(z, AxisCommand(Mode.V, -speed, force_bound=fb, limits=Limits(0.05, 0.5, 10.0)))
    spring = SpringContact(z, START_POSE[2] - 1e-3, stiffness, direction=-1)
    cell = make_kinematic_cell(ctrl, Q0, contacts=[spring], force_noise=noise, noise_bound=box, seed=seed)
    reached = [False]
    forces: list[float] = []

    def check(q: np.ndarray, v: np.ndarray, res) -> None:
        assert res.ok, res.reason
        F = float(cell.springs.contact_forces[0])
        if F >= 0.2:
            reached[0] = True
        if reached[0]:
            forces.append(F)

    _run(cell, ctrl, 600, check)
    # after the last write, the force of the final state too
    cell.springs.true_wrench(cell.plant.q, cell.plant.v)
    forces.append(float(cell.springs.contact_forces[0]))
    assert reached[0]
    # the true force: the robust bound holds it for any noise in the box (a bound that ignored the noise
    # reached 0.5298 N here; the test allowed 0.5 + box, 0.53, and passed it: issue 15, stop 30)
    assert min(forces) >= 0.2 - 1e-9 and max(forces) <= 0.5 + 1e-9, (min(forces), max(forces))


@pytest.mark.parametrize("stiffness", [1450.0, 1600.0])
def test_a_fast_retreat_from_the_upper_bound_keeps_the_lower_one(stiffness: float) -> None:
    """Pressed to F_max under a noisy bound, then sent back at 50 mm/s with the same bound: F_min holds
    the true force (issue 15's stop 30, found by an audit: a noisy vertex above F_max forced the retreat
    at γx while the force fell fast, and the true force went down to 0.185 N at 1450 N/m and 0.154 N at
    1600 N/m for 11-17 cycles, every cycle ok)."""
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, gamma=0.05, noise=0.03, model_error=(2e-4, 0.0))
    lim = Limits(0.05, 5.0, 100.0)
    lowest = math.inf
    for seed in range(3):
        ctrl = _controller()
        z = ctrl.axis("tcp.z")
        ctrl.set_command(z, AxisCommand(Mode.V, -5e-3, force_bound=fb, limits=lim))
        spring = SpringContact(z, START_POSE[2] - 1e-3, stiffness, direction=-1)
        cell = make_kinematic_cell(ctrl, Q0, contacts=[spring], force_noise=0.03, noise_bound=0.03, seed=seed)
        seen = False
        for k in range(500):
            if k == 250:
                ctrl.set_command(z, AxisCommand(Mode.V, 0.05, force_bound=fb, limits=lim))
            q, v, mu = cell.cell.read()
            F = float(cell.springs.contact_forces[0])
            res = ctrl.step(q, v, mu)
            assert res.ok, res.reason
            seen = seen or (k > 250 and bool(ctrl.force_bounds._fmin_active[z]))
            if seen:
                lowest = min(lowest, F)
            cell.cell.write(res.q_next, res.v_next)
        assert seen
    assert lowest >= 0.2 - 1e-9, lowest


@SLOW
@given(seed=st.integers(0, 10_000))
def test_stage2_keeps_stage1_task_acceleration(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c1, c2 = _controller("none"), _controller("min_velocity")
    target = START_POSE + np.r_[rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3)]
    for c in (c1, c2):
        for i, comp in enumerate(COMPONENTS):
            c.set_command(f"tcp.{comp}", AxisCommand(Mode.P, float(target[i])))
    q = np.clip(Q0 + rng.normal(0, 0.2, 7), ROBOT.q_min + 0.1, ROBOT.q_max - 0.1)
    v = rng.normal(0, 0.3, 7)
    r1 = c1.step(q, v)
    u0 = r1.u.copy()
    r2 = c2.step(q, v)
    assert r1.ok and r2.ok and r2.stage2_ok
    J = c2.J
    assert np.allclose(J @ r2.u, J @ u0, atol=1e-6 * max(1.0, np.abs(J @ u0).max()))
    # ...and stage 2 did its job: the next joint velocity is no larger
    assert np.linalg.norm(v + 0.004 * r2.u) <= np.linalg.norm(v + 0.004 * u0) + 1e-9


def test_mode_change_gives_no_velocity_jump() -> None:
    from forceskills.robots.ik import solve_task_ik
    from forceskills.scenarios.controller_scenarios import _Q_GUESS

    ctrl = _controller()
    # away from the wrist singularity that Q0 sits next to (q6 = 0.03 rad: there the joints' own
    # acceleration limits, not the switch, swing the TCP; docs/controller.md, "run back")
    q_start = solve_task_ik(TASK, START_POSE + np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0]), _Q_GUESS)
    assert abs(q_start[5]) > 0.3
    cell = make_kinematic_cell(ctrl, q_start)
    z = ctrl.axis("tcp.z")
    x = ctrl.axis("tcp.x")
    ctrl.set_command(z, AxisCommand(Mode.V, -0.05))
    dv: list[float] = []
    prev = [np.zeros(7)]
    xdot: list[np.ndarray] = []

    def check(q: np.ndarray, v: np.ndarray, res) -> None:
        dv.append(float(np.max(np.abs(res.v_next - prev[0]) / (ROBOT.a_max * ctrl.ts))))
        prev[0] = res.v_next.copy()
        xdot.append(ctrl.xdot[[x, z]].copy())

    _run(cell, ctrl, 100, check)
    # V -> P on z, P -> V+A on x, in one cycle
    ctrl.set_command(z, AxisCommand(Mode.P, None))
    ctrl.set_command(x, AxisCommand(Mode.V, 0.02, admittance=Admittance(0.2, 15.0)))
    _run(cell, ctrl, 100, check)
    assert max(dv) <= 1.0 + 1e-9  # never more than a_max * Ts per cycle on any joint
    # and the TCP itself: across the switch its velocity changes at the axes' own acceleration limit
    # (Limits' 1 m/s²), not in a step (the joints' bound alone held for any u the QP gave: a stage 1
    # returning ±1e4 rad/s² passed the line above; issue 15's stop 30)
    acc = np.abs(np.diff(np.array(xdot), axis=0)).max(axis=0) / ctrl.ts
    assert acc.max() <= 1.0 * 1.05, acc


def test_start_outside_joint_limits_is_feasible_and_returns() -> None:
    ctrl = _controller()
    q0 = Q0.copy()
    q0[3] = ROBOT.q_max[3] + 0.05  # 3 degrees beyond axis 3's upper limit
    cell = make_kinematic_cell(ctrl, q0)
    oks: list[bool] = []
    _run(cell, ctrl, 250, lambda q, v, r: oks.append(r.ok))
    assert all(oks)
    assert cell.plant.q[3] <= ROBOT.q_max[3] + 1e-9


def test_infeasible_force_bound_falls_back_and_names_the_group() -> None:
    """A force beyond F_max with a braking acceleration γ that the joints cannot give."""
    ctrl = _controller()
    z = ctrl.axis("tcp.z")
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, gamma=1e4)
    ctrl.set_command(z, AxisCommand(Mode.V, -0.005, force_bound=fb))
    mu = np.zeros(6)
    mu[z] = 1e4  # F = -s*mu = 1e4 N pressing
    res = ctrl.step(Q0, np.zeros(7), mu)
    assert not res.ok
    assert res.reason.startswith("stage1_")
    assert res.infeasible_group == "force_max[tcp.z]+joint_limits"
    # the fallback brakes within the joint limits
    assert np.all(np.abs(res.u) <= ROBOT.a_max + 1e-12)


def test_soft_force_bound_stays_feasible() -> None:
    ctrl = _controller()
    z = ctrl.axis("tcp.z")
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, gamma=1e4, soft=1e6)
    ctrl.set_command(z, AxisCommand(Mode.V, -0.005, force_bound=fb))
    mu = np.zeros(6)
    mu[z] = 1e4
    res = ctrl.step(Q0, np.zeros(7), mu)
    assert res.ok and res.slack_max > 0


def test_euler_singularity_brakes_instead_of_tracking() -> None:
    from forceskills.tasks.pose import PoseTask

    task = PoseTask(ROBOT, "tcp_right", None, COMPONENTS, name="tcp")
    theta_only = PoseTask(ROBOT, "tcp_right", None, ("theta",))
    q = Q0.copy()
    for _ in range(60):  # Newton on θ toward 90°
        s = theta_only.evaluate(q, np.zeros(7))
        q = q + np.linalg.pinv(s.J) @ np.array([math.pi / 2 - s.x[0]])
    ctrl = ReactiveForceController(ROBOT, [task])
    res = ctrl.step(q, np.full(7, 0.1))
    assert not res.ok and res.reason == "euler_singularity"
    assert np.all(np.abs(res.v_next) <= 0.1 + 1e-12)


@pytest.mark.parametrize("mass,damping", [(0.1, 15.0), (0.05, 2.6), (0.05, 3.3), (0.01, 4.5), (0.01, 5.5)])
def test_tune_admittance_agrees_with_the_1dof_scenario(mass: float, damping: float) -> None:
    """Both sides of D_min = ½KTs (2.9) and of D_max = 2M/Ts (5.0 at M = 0.01)."""
    K = 1450.0
    verdict = tune_report(stiffness=K, ts=0.004, mass=mass, damping=damping)["stable"]
    rep = run_scenario("admittance-1dof", {"mass": mass, "damping": damping, "stiffness_N_m": K, "duration_s": 4.0})
    assert rep["metrics"]["stable"] == verdict


def test_scenario_reports_have_the_documented_shape() -> None:
    rep = run_scenario("force-bound", {"duration_s": 0.8})
    assert set(rep) >= {"scenario", "success", "params", "metrics", "trace", "controller", "sim_time_s",
                        "wall_time_s"}
    assert set(rep["controller"]) == {"cycles", "cycle_us", "qp_failures", "failure_reasons", "infeasible_groups",
                                      "scaled_cycles"}
    assert set(rep["controller"]["cycle_us"]) == {"median", "p99", "p999", "max"}
    assert set(rep["metrics"]) >= {"force_min_N", "force_max_N", "contact_lost"}
    rep = run_scenario("joint-limits", {"duration_s": 1.0})
    assert set(rep["metrics"]) >= {"max_position_violation_rad", "max_velocity_ratio", "max_acceleration_ratio"}
