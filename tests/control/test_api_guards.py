"""The controller's Python API refuses nonsense at the call, in one ConfigError naming the argument.

Each case here was accepted before: most failed later deep inside (an AttributeError in ``step``, a
numpy broadcast error), and some ran with ``ok=True`` and did something else. A NaN half-width made
a force bound's rows NaN, DAQP dropped them, and a TCP meant to hold 0.5 N pressed 10 N; negative
weights froze an axis; ``set_command(-1, ...)`` commanded psi; a task built on the left arm's model
tracked the right TCP.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from forceskills.control import AxisCommand, ForceBound, Limits, Mode, ReactiveForceController
from forceskills.control.commands import Admittance, Weights
from forceskills.errors import ConfigError
from forceskills.estimation.momentum_observer import MomentumObserver
from forceskills.robots.loader import load_robot
from forceskills.runtime.safety import MeasurementCheck, SafetyLimits
from forceskills.scenarios.controller_scenarios import _right_arm_start
from forceskills.skills import Fz, time_in_state
from forceskills.tasks.pose import PoseTask

ROBOT, TASK, Q0 = _right_arm_start()
NAN, INF = math.nan, math.inf
BOUND = dict(f_min=0.2, f_max=0.5, k_min=1300.0, k_max=1600.0)


@pytest.mark.parametrize("kwargs", [
    dict(noise=NAN), dict(model_error=(NAN, 0.0)), dict(model_error=(0.0, NAN)), dict(f_max=INF), dict(f_max=NAN),
    dict(gamma=INF), dict(k_max=INF), dict(direction=True), dict(soft=True), dict(soft=NAN),
    dict(model_error=(0.01,)), dict(model_error=0.01), dict(f_min="0.2"),
])
def test_a_force_bound_takes_only_finite_numbers(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="force bound|slack weight"):
        ForceBound(**{**BOUND, **kwargs})


@pytest.mark.parametrize("kwargs", [dict(qp=-1.0), dict(qv=-1.0), dict(qp=NAN), dict(qp=INF), dict(gv=NAN),
                                    dict(qpv=True)])
def test_weights_are_finite_and_the_diagonal_not_negative(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="weight"):
        Weights(**kwargs)


@pytest.mark.parametrize("kwargs", [
    dict(admittance=(0.2, 15.0)), dict(force_bound={"f_min": 0.2}), dict(limits=(0.1, 1.0, 10.0)), dict(mode="X"),
    dict(weights=None), dict(target=True), dict(target="0.1"),
])
def test_an_axis_command_takes_its_own_types(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="axis"):
        AxisCommand(**kwargs)


def test_the_objects_still_take_what_they_took() -> None:
    fb = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=-1, noise=np.float64(0.01), model_error=[1e-4, 0.0])
    assert fb.model_error == (1e-4, 0.0)
    cmd = AxisCommand(Mode.V, np.float64(-0.005), admittance=Admittance(0.2, 15.0), force_bound=fb,
                      limits=Limits(0.1, 1.0, 10.0), weights=Weights(qp=2.0, gp=-0.5))
    assert cmd.target == -0.005 and type(cmd.target) is float
    assert AxisCommand("P").mode is Mode.P


def test_set_command_takes_an_axis_name_or_index_and_an_axis_command() -> None:
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=0.004)
    for bad in (-1, 2.7, 99, True, None):
        with pytest.raises(ConfigError, match="axis must be a name"):
            ctrl.set_command(bad, AxisCommand())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="must be an AxisCommand"):
        ctrl.set_command("tcp.z", 0.1)  # type: ignore[arg-type]
    ctrl.set_command(np.int64(2), AxisCommand(Mode.V, -0.001))
    ctrl.set_command("tcp.x", AxisCommand(Mode.V, 0.001))
    assert ctrl.commands[2].target == -0.001 and ctrl.commands[0].target == 0.001


def test_the_controller_refuses_tasks_of_another_model_and_absurd_settings() -> None:
    left = load_robot("yumi", joints="left")
    with pytest.raises(ConfigError, match="task 'tl' is built on robot .* not on the controller's robot"):
        ReactiveForceController(ROBOT, [PoseTask(left, "tcp_left", None, name="tl")])
    with pytest.raises(ConfigError, match="write \\[task\\]"):
        ReactiveForceController(ROBOT, TASK)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="PoseTask objects"):
        ReactiveForceController(ROBOT, ["tcp"])  # type: ignore[list-item]
    for ts in (INF, NAN, 0.0, "0.004"):
        with pytest.raises(ConfigError, match="sampling time"):
            ReactiveForceController(ROBOT, [TASK], ts=ts)  # type: ignore[arg-type]
    for reg in (NAN, -1.0, INF):
        with pytest.raises(ConfigError, match="regularization"):
            ReactiveForceController(ROBOT, [TASK], regularization=reg)


def test_step_refuses_arrays_of_the_wrong_shape() -> None:
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=0.004)
    v = np.zeros(ROBOT.nq)
    for args in ((Q0[:3], v), (Q0, v, np.float64(5.0)), (Q0, v, np.ones(1)), (list(Q0), v),
                 (Q0, v, np.zeros(6), np.zeros(2))):
        with pytest.raises(ConfigError, match="step takes q, v"):
            ctrl.step(*args)
    assert ctrl.step(Q0, v, np.zeros(6)).ok


class _NanRow:
    """A constraint whose row divides by zero: G finite, h NaN."""

    max_rows = 1

    def bind(self, controller: ReactiveForceController) -> None:
        self.i = controller.axis("tcp.z")

    def write(self, state: Any, lo: np.ndarray, hi: np.ndarray, block: Any) -> None:
        r = block.add("zero_division[tcp.z]", False, 0.0)
        block.G[r] = state.J[self.i]
        block.h[r] = NAN


def test_a_constraint_row_with_a_nan_brakes_and_names_the_row() -> None:
    """Before, DAQP ignored the row: every cycle read ok, and the constraint was gone."""
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=0.004, constraints=[_NanRow()])
    ctrl.set_command("tcp.z", AxisCommand(Mode.V, -0.01))
    res = ctrl.step(Q0, np.zeros(ROBOT.nq), np.zeros(6))
    assert not res.ok and res.reason_text == "constraint_not_finite(row zero_division[tcp.z])"
    assert np.all(res.v_next == 0.0)  # the fallback brakes from rest: nothing moves


def test_the_observer_and_the_measurement_check_refuse_a_sample_of_the_wrong_shape() -> None:
    """Before, a 3-element tau was read past its end by the compiled kernel (r = -1.2e252, changing from run to
    run), and a driver's 5-element tau gave a phantom 0.4 N wrench."""
    n = ROBOT.nq
    obs = MomentumObserver(ROBOT)
    q, v = Q0.copy(), np.zeros(n)
    obs.update(q, v, np.zeros(n), 0.004)
    with pytest.raises(ConfigError, match=f"observer of {n} joints: .* shape \\({n},\\), got \\({n},\\), "
                                          f"\\({n},\\), \\(3,\\)"):
        obs.update(q, v, np.zeros(3), 0.004)
    check = MeasurementCheck(ROBOT.joint_names, ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, 0.004, SafetyLimits())
    assert check.check(q, v, np.zeros(n))
    assert not check.check(q, v, np.zeros(5))
    assert check.problem.startswith("a sample of the wrong shape (q (7,), q̇ (7,), τ (5,)")
    assert not check.check(q[:6], v, None) and "q (6,)" in check.problem


def test_python_and_or_between_guards_is_an_error() -> None:
    """Before, `(|Fz| >= 1) and (time >= 0.1)` was the time alone, without a word."""
    with pytest.raises(TypeError, match="combine conditions with & and \\|"):
        _ = (abs(Fz) >= 1.0) and (time_in_state >= 0.1)
    with pytest.raises(TypeError, match="not true or false by itself"):
        bool(Fz >= 1.0)
    assert ((abs(Fz) >= 1.0) & (time_in_state >= 0.1)).describe() == "|Fz| >= 1 N and time >= 0.1 s"


def test_states_and_poses_take_what_a_user_writes_or_say_why() -> None:
    from forceskills.skills import Pose, State, Until, Wait

    one = State("s", Wait(1.0), Until(time_in_state >= 0.5))  # one guard, not wrapped in a tuple
    assert len(one.transitions) == 1
    with pytest.raises(ConfigError, match="kind must be one of skill, success, failure"):
        State("s", Wait(1.0), kind="bogus")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="transitions are a sequence"):
        State("s", Wait(1.0), 5)  # type: ignore[arg-type]
    assert Pose("p", {"z": np.float32(0.25)}).values == (("z", 0.25),)
    with pytest.raises(ConfigError, match="value of 'z' must be a number, got True"):
        Pose("p", {"z": True})
