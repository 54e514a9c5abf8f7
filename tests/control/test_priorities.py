"""Strict priorities in stage 1 (docs/controller.md, "Priorities"; issue 14).

The hierarchy is checked against a brute-force solve of its first level alone
(DAQP called directly, not through the controller's QP code), and the two
scenarios of the issue are run with and without priorities: without them the
held axes drift, which is what shows the tests can fail.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import daqp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forceskills.control import AxisCommand, Limits, Mode, Priority, ReactiveForceController
from forceskills.control.commands import Admittance
from forceskills.errors import ConfigError
from forceskills.robots.loader import load_robot
from forceskills.scenarios.registry import run_scenario
from forceskills.tasks.pose import COMPONENTS, PoseTask

TS = 0.004


# ------------------------------------------------------------------ levels from modes
def test_the_level_follows_from_the_mode() -> None:
    assert AxisCommand(Mode.P).level is Priority.HOLD  # P holding where it is
    assert AxisCommand(Mode.V, 0.0).level is Priority.HOLD  # a Stop
    assert AxisCommand(Mode.P, 0.3).level is Priority.MOTION
    assert AxisCommand(Mode.V, 0.05).level is Priority.MOTION
    assert AxisCommand(Mode.V, 0.0, admittance=Admittance(0.2, 15.0)).level is Priority.COMPLIANCE
    assert AxisCommand(Mode.V, 0.05, priority=1).level is Priority.HOLD  # set explicitly


@pytest.mark.parametrize("bad", [0, 4, 1.5, "high", None.__class__])
def test_a_bad_priority_is_refused(bad: object) -> None:
    with pytest.raises(ConfigError, match="priority must be 1"):
        AxisCommand(Mode.V, 0.05, priority=bad)  # type: ignore[arg-type]


def test_the_language_sets_the_level() -> None:
    from forceskills.skills.vocabulary import MoveAlong, Stop

    assert MoveAlong("z", 0.01, priority=1).level is Priority.HOLD
    assert Stop(("z",)).level is None  # from the mode
    with pytest.raises(ConfigError, match="whole number from 1 to 3, got 2.5"):
        MoveAlong("z", 0.01, priority=2.5)


def test_the_checker_reports_a_bad_priority_at_its_value(tmp_path) -> None:
    from forceskills.skills.language import check_file

    src = ("program p\ntask tcp\nstate s:\n    MoveAlong z [10 mm/s, priority = 4]\n    timeout 1 s goto done\n"
           "success done\n")
    f = tmp_path / "p.task"
    f.write_text(src)
    diags = [str(d) for d in check_file(str(f))]
    assert any(":4:" in d and "priority must be a whole number from 1 to 3, got 4" in d for d in diags), diags


# ------------------------------------------------------------------ the hierarchy against brute force
def _yumi_right() -> tuple[object, PoseTask]:
    robot = load_robot("yumi", joints="right")
    return robot, PoseTask(robot, "tcp_right", None, COMPONENTS, name="tcp")


_ROBOT, _TASK = _yumi_right()


def _level_cost(ctrl: ReactiveForceController, mask: np.ndarray, u: np.ndarray) -> float:
    """½Σ wᵢ(Jᵢu)² + rᵢJᵢu over the axes in ``mask`` (the level's own cost, (8))."""
    a = ctrl.J @ u
    w, r = ctrl._cost.w, ctrl._cost.r
    return float(np.sum(mask * (0.5 * w * a * a + r * a)))


def _first_level_alone(ctrl: ReactiveForceController, mask: np.ndarray) -> np.ndarray:
    """Brute force: the first level's QP under the joint bounds (with the controller's regularisation:
    the same problem), solved by DAQP directly."""
    J, w, r = ctrl.J, ctrl._cost.w * mask, ctrl._cost.r * mask
    H = J.T @ (w[:, None] * J)
    H += ctrl.regularization * max(1.0, float(np.diag(H).max())) * np.eye(ctrl.n)  # the controller's own
    f = J.T @ r
    x, _fval, flag, _info = daqp.solve(H, f, np.zeros((0, ctrl.n)), np.asarray(ctrl._hi, float),
                                       np.asarray(ctrl._lo, float), np.zeros(ctrl.n, dtype=np.int32))
    assert flag in (1, 2)
    return np.asarray(x)


def _spin_step(q: np.ndarray, v: np.ndarray, speed: float, priorities: bool) -> ReactiveForceController:
    ctrl = ReactiveForceController(_ROBOT, [_TASK], ts=TS, priorities=priorities)
    ctrl.set_command("tcp.psi", AxisCommand(Mode.V, speed, limits=Limits(4.0, 400.0, 1e5)))
    res = ctrl.step(q, v)
    assert res.ok
    return ctrl


_Q = st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)
_V = st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_Q, _V, st.floats(1.0, 4.0))
def test_held_axes_get_their_own_optimum(qs: list[float], vs: list[float], speed: float) -> None:
    """Held axes (P holding) reach the optimum they would have alone, whatever the spin asks."""
    q = _ROBOT.q_min + np.array(qs) * (_ROBOT.q_max - _ROBOT.q_min)
    v = 0.5 * np.array(vs) * _ROBOT.v_max
    ctrl = _spin_step(q, v, speed, priorities=True)
    hold = ctrl._level_mask[Priority.HOLD].astype(float)
    assert hold.sum() == 5
    best = _level_cost(ctrl, hold, _first_level_alone(ctrl, hold))
    got = _level_cost(ctrl, hold, ctrl.result.u)
    assert got <= best + 1e-6 * max(1.0, abs(best))


def test_one_weighted_cost_trades_the_held_axes() -> None:
    """The same check fails for the paper's single cost when the spin saturates a joint: the held
    axes lose to the moving one (what the hierarchy is for)."""
    rng = np.random.default_rng(3)
    worse = 0
    for _ in range(20):
        q = _ROBOT.q_min + rng.uniform(0.05, 0.95, 7) * (_ROBOT.q_max - _ROBOT.q_min)
        v = 0.5 * rng.uniform(-1, 1, 7) * _ROBOT.v_max
        ctrl = _spin_step(q, v, 4.0, priorities=False)
        hold = np.ones(6)
        hold[5] = 0.0
        best = _level_cost(ctrl, hold, _first_level_alone(ctrl, hold))
        worse += _level_cost(ctrl, hold, ctrl.result.u) > best + 1e-3 * max(1.0, abs(best))
    assert worse >= 5


def _straight_move(priorities: bool) -> tuple[ReactiveForceController, np.ndarray, np.ndarray]:
    """A P move of 0.3 m along x that asks far more than the joints can give (the generator's
    limits are far beyond the arm's): (controller, achieved task acceleration, requested one)."""
    robot, task = _yumi_right()
    ctrl = ReactiveForceController(robot, [task], ts=TS, priorities=priorities)
    q = 0.5 * (robot.q_min + robot.q_max)
    ctrl.evaluate_tasks(q, np.zeros(robot.nq))
    x0 = ctrl.x.copy()
    lim = Limits(5.0, 1e3, 1e6)
    for i, dx in enumerate((0.3, 0.0, 0.0)):  # y and z move too: P toward where they are
        ctrl.set_command(i, AxisCommand(Mode.P, float(x0[i] + dx), limits=lim))
    for _ in range(3):
        res = ctrl.step(q, np.zeros(robot.nq))
        assert res.ok
    return ctrl, ctrl.J @ res.u, -ctrl._cost.r / ctrl._cost.w


def test_a_level_that_cannot_be_realised_is_scaled_along_its_direction() -> None:
    """The motion is slowed, not bent: the achieved acceleration is parallel to the requested one,
    the held orientation is kept exactly, and the cycle reports the scale."""
    ctrl, a, want = _straight_move(True)
    res = ctrl.result
    assert res.scaled and 0.0 < res.scale < 0.01
    cos = float(a[:3] @ want[:3] / (np.linalg.norm(a[:3]) * np.linalg.norm(want[:3])))
    assert cos > 1.0 - 1e-9
    assert res.scale == pytest.approx(float(a[0] / want[0]), rel=1e-6)
    assert np.abs(a[3:] - want[3:]).max() < 1e-6


def test_one_weighted_cost_bends_the_motion() -> None:
    """Without priorities the same request comes out bent and the held orientation turns."""
    _, a, want = _straight_move(False)
    cos = float(a[:3] @ want[:3] / (np.linalg.norm(a[:3]) * np.linalg.norm(want[:3])))
    assert cos < 0.9
    assert np.abs(a[3:] - want[3:]).max() > 0.1


# ------------------------------------------------------------------ the scenarios of the issue
@pytest.mark.parametrize("robot", ["yumi", "panda"])
def test_spin_limit_holds_the_held_axes(robot: str) -> None:
    r = run_scenario("spin-limit", {"robot": robot})
    m = r["metrics"]
    assert r["success"], m
    assert m["held_position_drift_mm"] < 1.0 and m["held_orientation_drift_deg"] < 0.5
    assert m["joints_at_limit"] >= 1 and m["max_position_violation_rad"] == 0.0
    assert abs(m["spin_turned_deg"]) > 30.0  # it did spin until the limit


def test_spin_limit_without_priorities_drifts() -> None:
    r = run_scenario("spin-limit", {"robot": "yumi", "priorities": False})
    assert not r["success"]
    assert r["metrics"]["held_position_drift_mm"] > 100.0


@pytest.mark.parametrize("robot", ["yumi", "panda"])
def test_unreachable_is_slowed_along_its_line_and_ends_at_rest(robot: str) -> None:
    r = run_scenario("unreachable", {"robot": robot})
    m = r["metrics"]
    assert r["success"], m
    assert m["path_deviation_mm"] < 1.0 and m["final_speed"] < 1e-3 and m["qp_failures"] == 0
    assert m["progress_m"] > 0.2 and m["scaled_cycles"] > 0  # it went as far as it could


@pytest.mark.parametrize("direction", [(1.0, 1.0, 0.0), (1.0, -1.0, 0.0), (1.0, 0.0, -1.0)])
def test_the_panda_diagonals_come_to_rest_on_their_line(direction: tuple[float, float, float]) -> None:
    """A stall lasts until the motion gets closer to its target again or gets a new command, joint
    bound active or not. When it ended with the first cycle no joint bound was active, the diagonals
    stalled at rest on their line, then set off along the edge of the reach: 147 mm off it and at
    0.10 m/s at 6 s (+x -z: 2.8 mm, 0.06 mm/s; found at issue 15's stop 29, fixed at stop 30)."""
    dx, dy, dz = direction
    r = run_scenario("unreachable", {"robot": "panda", "dir_x": dx, "dir_y": dy, "dir_z": dz})
    m = r["metrics"]
    assert r["success"], m
    assert m["path_deviation_mm"] < 1.0 and m["final_speed"] < 1e-3, m
    assert m["progress_m"] > 0.2, m


@pytest.mark.parametrize("phi0, dphi", [(-0.15, 0.3), (0.15, -0.3)])
def test_an_angular_line_across_pi_keeps_its_direction(phi0: float, dphi: float) -> None:
    """φ and θ moved together past their joints' speed (the split runs), φ crossing ±π (the YuMi's
    START_POSE has φ = π). The line's start was not unwrapped with the position and the target: after
    the crossing its direction turned by 2π and the motion went 9.7° (4.3°) off its line and ended 3.1°
    (3.3°) short in θ (found by an audit at issue 15's stop 30)."""
    from forceskills.robots.ik import solve_task_ik
    from forceskills.scenarios.cells import make_kinematic_cell
    from forceskills.scenarios.controller_scenarios import _Q_GUESS, START_POSE

    def wrap(a: float) -> float:
        return math.atan2(math.sin(a), math.cos(a))

    robot, task = _yumi_right()
    pose = START_POSE + np.array([0.0, 0.0, 0.0, phi0, 0.4, 0.0])
    pose[3] = wrap(pose[3])
    ctrl = ReactiveForceController(robot, [task])
    sim = make_kinematic_cell(ctrl, solve_task_ik(task, pose, _Q_GUESS))
    q, v, _ = sim.cell.read()
    ctrl.evaluate_tasks(q, v)
    x0 = ctrl.x.copy()
    dth = 0.15
    lim = Limits(8.0, 80.0, 2000.0)
    ctrl.set_command("tcp.phi", AxisCommand(Mode.P, wrap(x0[3] + dphi), limits=lim))
    ctrl.set_command("tcp.theta", AxisCommand(Mode.P, x0[4] + dth, limits=lim))
    d = np.array([dphi, dth]) / math.hypot(dphi, dth)
    phi, prev, dev, crossed, scaled = x0[3], x0[3], 0.0, False, 0
    for _ in range(500):
        q, v, mu = sim.cell.read()
        res = ctrl.step(q, v, mu)
        assert res.ok, res.reason
        sim.cell.write(res.q_next, res.v_next)
        crossed = crossed or abs(ctrl.x[3] - prev) > math.pi
        phi += wrap(ctrl.x[3] - prev)
        prev = ctrl.x[3]
        dev = max(dev, abs((phi - x0[3]) * d[1] - (ctrl.x[4] - x0[4]) * d[0]))
        scaled += res.scaled
    assert crossed and scaled > 100  # it crossed ±π, slowed along its line
    assert math.degrees(dev) < 1.0, math.degrees(dev)
    assert abs(math.degrees(ctrl.x[4] - x0[4] - dth)) < 1.0


def test_a_level_that_daqp_calls_infeasible_is_solved_with_its_kept_rows_relaxed() -> None:
    """Three levels (x, y, z held; φ, θ sent far; ψ compliant) at a random state with a workspace row:
    the third level's kept rows are met by the second level's u, but nearly dependent with bounds active
    there, and DAQP called the problem infeasible (exitflag −1): the level got nothing for the cycle. The
    failure path solves once more with the kept rows relaxed by 1e-6 (``qp.RELAX_KEPT``; found by an
    audit at issue 15's stop 30: 5 of the solves over 200 such states)."""
    from forceskills.control.constraints import WorkspaceBox

    robot, task = _yumi_right()
    n = robot.nq
    rng = np.random.default_rng(0)
    lim = Limits(8.0, 80.0, 2000.0)
    for t in range(32):  # the audit's draws; state 31 is the one
        q = robot.q_min + rng.uniform(0.05, 0.95, n) * (robot.q_max - robot.q_min)
        v = 0.5 * rng.uniform(-1, 1, n) * robot.v_max
        dirs = rng.uniform(-1, 1, 2)
        rise = rng.uniform(0.0005, 0.01) if t % 2 else None
    ctrl = ReactiveForceController(robot, [task], ts=TS, stage2="none")
    ctrl.evaluate_tasks(q, v)
    x0 = ctrl.x.copy()
    assert rise is not None
    box = float(x0[2] + rise)
    ctrl.add_constraint(WorkspaceBox(["tcp.z"], [-1.0], [box], brake=0.5))
    ctrl.set_command("tcp.phi", AxisCommand(Mode.P, float(x0[3] + dirs[0]), limits=lim))
    ctrl.set_command("tcp.theta", AxisCommand(Mode.P, float(x0[4] + dirs[1]), limits=lim))
    ctrl.set_command("tcp.psi", AxisCommand(Mode.V, 0.0, admittance=Admittance(0.1, 15.0)))
    res = ctrl.step(q, v)
    assert res.ok and res.levels == 3 and res.scaled
    assert res.levels_failed == 0
    assert ctrl.qp.relaxed_retries >= 1 and ctrl.qp.relaxed_rescued == ctrl.qp.relaxed_retries


def test_unreachable_rejects_a_zero_direction() -> None:
    with pytest.raises(ConfigError, match="must not all be zero"):
        run_scenario("unreachable", {"dir_x": 0.0})


def test_spin_limit_needs_an_ee_for_a_robot_file() -> None:
    with pytest.raises(ConfigError, match="needs --set ee=FRAME"):
        run_scenario("spin-limit", {"robot": "/nonexistent/arm.xml"})


def test_priorities_cost_nothing_when_one_level_is_present() -> None:
    """Every axis at one level: stage 1 is the paper's single QP (bit-identical with priorities off)."""
    robot, task = _yumi_right()
    out = []
    for prio in (True, False):
        ctrl = ReactiveForceController(robot, [task], ts=TS, priorities=prio)
        q = 0.5 * (robot.q_min + robot.q_max)
        v = np.zeros(robot.nq)
        for _ in range(50):
            res = ctrl.step(q, v)
            q, v = res.q_next.copy(), res.v_next.copy()
        assert res.levels == 1
        out.append(q)
    assert np.array_equal(out[0], out[1])
    assert math.isfinite(float(out[0].sum()))



class WallSlide(NamedTuple):
    """What one slide along a wall did (mm, rad; ``tools/wall_slide.py`` prints the same)."""

    moved: float  # how far the motion got along its axis in 1 s
    above: float  # how far z stayed above the wall at least (the whole run)
    rise: float  # how far z rose off the wall while the motion ran (a bend, or a held z's drift)
    back: float  # how far the motion ran back from where it started
    drift: float  # how far the held horizontal axis drifted
    q6: float  # the least |q6| on the way (the YuMi's wrist singularity is q6 = 0)
    stalled: bool  # the last cycle reported a stall


def wall_slide(pose: np.ndarray, axis: int, sign: float, priorities: bool = True,
               hold_z: bool = False) -> WallSlide:
    """The YuMi right arm at ``pose``, a z wall 10 mm below, z sent to the wall and held there (1 s);
    then axis ``axis`` (0: x, 1: y) sent 10 cm along the wall (direction ``sign``) at 0.1 m/s for 1 s.
    With ``hold_z`` z is held where it is (P without a target: the held level) before the slide
    instead of staying commanded at the wall (the motion level)."""
    from forceskills.control.constraints import WorkspaceBox
    from forceskills.robots.ik import solve_task_ik
    from forceskills.scenarios.cells import make_kinematic_cell
    from forceskills.scenarios.controller_scenarios import _Q_GUESS

    robot = load_robot("yumi", joints="right")
    task = PoseTask(robot, "tcp_right", None, COMPONENTS, name="tcp")
    q0 = solve_task_ik(task, np.asarray(pose, dtype=float), _Q_GUESS)
    ctrl = ReactiveForceController(robot, [task], priorities=priorities)
    x0 = np.array(pose[:3], dtype=float)
    lo, hi = x0 - 1.0, x0 + 1.0
    lo[2] = x0[2] - 0.01
    ctrl.add_constraint(WorkspaceBox([f"tcp.{c}" for c in ("x", "y", "z")], lo, hi, brake=0.3))
    lim = Limits(0.1, 2.0, 100.0)
    ctrl.set_command("tcp.z", AxisCommand(Mode.P, float(lo[2]), limits=lim))
    sim = make_kinematic_cell(ctrl, q0)
    above, rise, back, drift, q6 = math.inf, 0.0, 0.0, 0.0, math.inf
    start = held = z_at = 0.0
    stalled = False
    for k in range(500):
        if k == 250:
            start, held, z_at = float(ctrl.x[axis]), float(ctrl.x[1 - axis]), float(ctrl.x[2])
            if hold_z:
                ctrl.set_command("tcp.z", AxisCommand(Mode.P, None))
            ctrl.set_command(("tcp.x", "tcp.y")[axis], AxisCommand(Mode.P, start + sign * 0.1, limits=lim))
        q, v, mu = sim.cell.read()
        res = ctrl.step(q, v, mu)
        sim.cell.write(res.q_next, res.v_next)
        above = min(above, float(ctrl.x[2] - lo[2]))
        if k >= 250:
            back = max(back, -sign * (float(ctrl.x[axis]) - start))
            drift = max(drift, abs(float(ctrl.x[1 - axis]) - held))
            rise = max(rise, float(ctrl.x[2]) - z_at)
            q6 = min(q6, abs(float(res.q_next[5])))
        stalled = res.stalled
    moved = sign * (float(ctrl.x[axis]) - start)
    return WallSlide(1e3 * moved, 1e3 * above, 1e3 * rise, 1e3 * back, 1e3 * drift, q6, stalled)


def _slide_along_a_wall(priorities: bool, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> WallSlide:
    """:func:`wall_slide` of x toward −x from the box scenarios' start shifted by ``offset`` (dx, dy in
    m, dθ in rad)."""
    from forceskills.scenarios.controller_scenarios import START_POSE

    pose = START_POSE.copy()
    pose[0] += offset[0]
    pose[1] += offset[1]
    pose[4] += offset[2]
    return wall_slide(pose, 0, -1.0, priorities)


#: two random starts of ``tools/wall_slide.py 200 1`` (pose, axis sent 10 cm, sign): from 19 y ran
#: back 78 mm at up to 0.53 m/s with z held; from 33 the held x drifted 27 mm with z at the wall
_RUN_AWAY_STARTS = {
    19: ([0.41978935706830817, -0.23713267876828306, 0.15, 3.0673357544466495, -0.04744716322952225,
          0.16498424636196074], 1, -1.0),
    33: ([0.362762068649607, -0.22774931340537277, 0.15, 3.1788236076496186, -0.06733853060642764,
          0.29165620559034056], 1, 1.0),
}


@pytest.mark.parametrize(("start", "hold_z"), [(19, True), (19, False), (33, False)])
def test_a_saturated_motion_does_not_run_away_near_a_singular_stretch(start: int, hold_z: bool) -> None:
    """Found this stop: the along part's damping toward u = 0 let the joints coast into a stretch
    where they reach 2-7 rad/s for 0.1 m/s of the TCP, and the levels above could no longer be held
    (start 19: y ran back 78 mm and z, held, rose 8 mm; start 33: the held x drifted 27 mm). With the
    damping toward the joints' rest (``ALONG_REST_DAMPING``) neither happens (measured: 0.0 mm back,
    drifts and rises of 1-7 µm)."""
    pose, axis, sign = _RUN_AWAY_STARTS[start]
    r = wall_slide(np.array(pose), axis, sign, hold_z=hold_z)
    assert r.back < 1.0
    assert r.drift < 0.1
    assert r.rise < 0.1


def test_the_paper_s_stage_1_slides_along_a_wall() -> None:
    """The single QP slides x along the wall (94.7 mm of 100 in 1 s, measured) and keeps the wall;
    from this start it bends off the wall by 2.6 mm on the way (the wrist singularity, below)."""
    r = _slide_along_a_wall(priorities=False)
    assert r.moved > 80.0 and r.above >= 0.0
    assert r.rise > 1.0


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.4), (0.05, -0.05, 0.3), (0.05, 0.0, 0.0)])
def test_the_priority_levels_slide_along_a_wall(offset: tuple[float, float, float]) -> None:
    """Found last stop: from these starts (away from the wrist singularity) the levels crawled x 2.0,
    2.0 and 66 mm in 1 s, the single QP 96 mm. The straight line of the split motion level started
    where z's approach had started, 10 mm above the wall, so it ran into the wall and the wall held
    the motion along it. The line now restarts for the whole group at x's command (96.1 mm)."""
    r = _slide_along_a_wall(priorities=True, offset=offset)
    assert r.moved > 80.0 and r.above >= 0.0
    assert r.rise < 0.01


def test_through_the_wrist_singularity_the_levels_slide_without_bending() -> None:
    """The box scenarios' start has q6 = 0.026 rad: x along the wall with the orientation held runs
    the wrist through q6 = 0, where x with z and the orientation held needs ever faster counter-
    rotating joints 5 and 7 (the row of x in the null space of the rows of y, the angles and z
    falls from 0.013 to 0.003 m/rad). The single QP gets through by bending z 2.6 mm off the wall
    (test above); the levels, their along part damped toward the joints' rest, get through with z
    within 4 µm (measured: 94.3 mm; without that damping they stalled after 2.3 mm,
    docs/controller.md)."""
    r = _slide_along_a_wall(priorities=True)
    assert r.moved > 80.0
    assert r.above >= 0.0 and r.rise < 0.01
