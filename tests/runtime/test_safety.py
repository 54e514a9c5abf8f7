"""The loop fails safe: checks where a measurement enters and where a command leaves (runtime/safety.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.control import AxisCommand, Limits, Mode, ReactiveForceController
from forceskills.control.controller import FallbackReason
from forceskills.errors import ConfigError
from forceskills.hal import Health, Measurement
from forceskills.runtime.safety import (
    CommandCheck,
    FaultKind,
    MeasurementCheck,
    SafetyLimits,
    WrenchCheck,
    braking_from,
)
from forceskills.scenarios.cells import make_kinematic_cell
from forceskills.scenarios.controller_scenarios import START_POSE, _right_arm_start
from forceskills.sim.kinematic import SpringContact
from forceskills.skills.executor import run
from forceskills.skills.guards import Fz, time_in_state
from forceskills.skills.program import Failure, Program, State, Success, Timeout, Until
from forceskills.skills.vocabulary import MoveAlong

ROBOT, TASK, Q0 = _right_arm_start()
TS = 0.004
FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


class Corrupting:
    """A robot between the cell and a plant: corrupts q of joint 3 in cycles ``bad``, records what it is sent."""

    def __init__(self, robot, bad: set[int], value: float = math.nan, what: str = "q") -> None:  # type: ignore[no-untyped-def]
        self.robot, self.bad, self.value, self.what = robot, bad, value, what
        self.period, self.joint_names = robot.period, robot.joint_names
        self.k = 0
        self.sent: list[tuple[np.ndarray, np.ndarray]] = []
        n = len(robot.joint_names)
        self.m = Measurement(q=np.zeros(n), v=np.zeros(n), health=Health())

    def read(self) -> Measurement:
        meas = self.robot.read()
        k = self.k
        self.k += 1
        if k not in self.bad:
            return meas
        self.m.q[:], self.m.v[:], self.m.time = meas.q, meas.v, meas.time
        getattr(self.m, self.what)[3] = self.value
        return self.m

    def write(self, q: np.ndarray, v: np.ndarray) -> None:
        self.sent.append((q.copy(), v.copy()))
        self.robot.write(q, v)

    def close(self) -> None:
        pass


def _controller() -> ReactiveForceController:
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=TS)
    ctrl.set_command("tcp.x", AxisCommand(Mode.V, 0.1, limits=Limits(0.2, 1.0, 20.0)))
    return ctrl


def _program() -> Program:
    return Program("go", (State("move", MoveAlong("x", 0.1), (Until(time_in_state >= 0.3), Timeout(5.0, "failed"))),
                          Success("done"), Failure("failed")), task="tcp")


# ------------------------------------------------------------------ the checks
def test_measurement_check_names_the_joint_and_the_value() -> None:
    c = MeasurementCheck(tuple(ROBOT.joint_names), ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, TS, SafetyLimits())
    assert c.check(Q0, np.zeros(7), None)
    q = Q0.copy()
    q[2] = math.nan
    assert not c.check(q, np.zeros(7), None) and "yumi_joint_7_r: q (nan)" in c.problem
    q = Q0.copy()
    q[5] = ROBOT.q_max[5] + 0.5
    assert not c.check(q, np.zeros(7), None) and "beyond its upper limit" in c.problem
    v = np.zeros(7)
    v[0] = 10 * ROBOT.v_max[0]
    assert not c.check(Q0, v, None) and "speed limit" in c.problem
    assert not c.check(Q0, np.zeros(7), np.full(7, np.inf)) and "τ" in c.problem
    # consistency: a 0.1 rad jump in one period with q̇ = 0 is not a motion
    assert c.check(Q0, np.zeros(7), None)
    q = Q0.copy()
    q[1] += 0.1
    assert not c.check(q, np.zeros(7), None) and "inconsistent" in c.problem


def test_an_absurd_finite_torque_is_a_bad_sample() -> None:
    """|τ| above twice the model's effort, or above tau_abs_max where the model has none (the YuMi):
    a finite 3e38 N·m (a garbled float32) fed the momentum observer, whose estimate stayed implausible
    for over a second (the EGM run failed in wrench_unknown; issue 15's stop 30)."""
    from forceskills.robots.loader import load_robot

    panda = load_robot("panda")
    c = MeasurementCheck(tuple(panda.joint_names), panda.q_min, panda.q_max, panda.v_max, TS, SafetyLimits(),
                         panda.tau_max)
    q0 = 0.5 * (panda.q_min + panda.q_max)
    tau = 1.99 * panda.tau_max
    assert c.check(q0, np.zeros(7), tau), c.problem
    tau[4] = 2.01 * panda.tau_max[4]
    assert not c.check(q0, np.zeros(7), tau)
    assert c.problem == "joint panda_joint5: |τ| implausibly large (24.12)"
    yumi = MeasurementCheck(tuple(ROBOT.joint_names), ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, TS, SafetyLimits(),
                            ROBOT.tau_max)
    assert not np.isfinite(ROBOT.tau_max).any()
    assert yumi.check(Q0, np.zeros(7), np.full(7, 9.9e3))
    assert not yumi.check(Q0, np.zeros(7), np.full(7, 3e38)) and "|τ| implausibly large (3e+38)" in yumi.problem
    with pytest.raises(ConfigError, match="tau_abs_max"):
        SafetyLimits(tau_abs_max=0.0)


def test_wrench_check_magnitude_jump_and_nan() -> None:
    ctrl = _controller()
    c = WrenchCheck(ctrl.axis_names, np.array([ctrl.axis_angular(i) for i in range(6)]), SafetyLimits())
    assert c.check(np.zeros(6))
    assert c.check(np.array([0.0, 0.0, 50.0, 0.0, 0.0, 0.0]))
    assert not c.check(np.array([0.0, 0.0, 200.0, 0.0, 0.0, 0.0])) and "jump" in c.problem
    assert not c.check(np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0])) and "implausibly large" in c.problem
    assert not c.check(np.array([0.0, 0.0, 0.0, 40.0, 0.0, 0.0])) and "tcp.phi" in c.problem  # 30 N·m on angles
    assert not c.check(np.full(6, np.nan)) and "not a number" in c.problem


@settings(max_examples=200, deadline=None)
@given(q=st.lists(FINITE, min_size=7, max_size=7), v=st.lists(FINITE, min_size=7, max_size=7))
def test_the_braking_fallback_is_finite_and_within_the_acceleration_bounds(q: list[float], v: list[float]) -> None:
    """From any finite state the hold is finite, decelerates, and changes q̇ by at most q̈_max·Ts."""
    qa, va = np.array(q), np.array(v)
    qo, vo = np.zeros(7), np.zeros(7)
    dv = ROBOT.a_max * TS
    braking_from(qa, va, dv, TS, qo, vo)
    assert np.isfinite(qo).all() and np.isfinite(vo).all()
    assert np.all(np.abs(vo - va) <= dv * (1 + 1e-12) + 4 * np.spacing(np.abs(va)))  # to the rounding of q̇
    assert np.all(np.abs(vo) <= np.abs(va) + 1e-12) and np.all(np.sign(vo) * np.sign(va) >= 0)


@settings(max_examples=200, deadline=None)
@given(bad=st.sampled_from([math.nan, math.inf, -math.inf]), j=st.integers(0, 6), which=st.sampled_from(["q", "v"]))
def test_the_command_check_refuses_every_non_finite_command(bad: float, j: int, which: str) -> None:
    c = CommandCheck(ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, ROBOT.a_max, TS, SafetyLimits())
    q, v = Q0.copy(), np.zeros(7)
    assert c.check(q, v, Q0, np.zeros(7))
    (q if which == "q" else v)[j] = bad
    assert not c.check(q, v, Q0, np.zeros(7)) and c.problem == "non-finite"


def test_the_command_check_refuses_limits_but_lets_a_robot_outside_come_back() -> None:
    c = CommandCheck(ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, ROBOT.a_max, TS, SafetyLimits())
    v = np.zeros(7)
    v[0] = 2 * ROBOT.v_max[0]
    assert not c.check(Q0, v, Q0, v) and "speed" in c.problem
    v1 = np.zeros(7)
    v1[0] = ROBOT.a_max[0] * TS * 1.5
    assert not c.check(Q0, v1, Q0, np.zeros(7)) and "acceleration" in c.problem
    out = Q0.copy()
    out[3] = ROBOT.q_max[3] + 0.05
    back = out.copy()
    back[3] -= 0.001
    assert c.check(back, np.zeros(7), out, np.zeros(7))  # from outside, toward the range: allowed
    further = out.copy()
    further[3] += 0.001
    assert not c.check(further, np.zeros(7), out, np.zeros(7))


def test_safety_limits_refuse_nonsense() -> None:
    with pytest.raises(ConfigError):
        SafetyLimits(max_bad_samples=0)
    with pytest.raises(ConfigError):
        SafetyLimits(force_max_N=math.nan)


# ------------------------------------------------------------------ the cell and the executor
def test_one_bad_sample_is_held_over_and_never_integrated() -> None:
    ctrl = _controller()
    sim = make_kinematic_cell(ctrl, Q0)
    cor = Corrupting(sim.plant, bad={20})
    sim.cell.robot = cor
    res = run(_program(), sim.cell, 0.4)
    assert res.success and res.held_cycles == 1 and not res.fault
    assert all(np.isfinite(q).all() and np.isfinite(v).all() for q, v in cor.sent)
    assert sim.cell.bad_samples == 1 and "yumi_joint_3_r: q (nan)" in sim.cell.first_bad_sample
    # the held cycle braked from the command before it: no jump in q̇ beyond q̈_max·Ts
    dv = [np.abs(b[1] - a[1]).max() for a, b in zip(cor.sent, cor.sent[1:])]
    assert max(dv) <= (ROBOT.a_max * TS).max() * (1 + 1e-9)


@pytest.mark.parametrize("value, what", [(math.nan, "q"), (math.inf, "q"), (math.nan, "v"), (50.0, "v")])
def test_a_run_of_bad_samples_ends_the_program_in_its_failure_state(value: float, what: str) -> None:
    ctrl = _controller()
    sim = make_kinematic_cell(ctrl, Q0)
    cor = Corrupting(sim.plant, bad=set(range(30, 1000)), value=value, what=what)
    sim.cell.robot = cor
    res = run(_program(), sim.cell, 2.0)
    assert not res.success and res.final_state == "failed" and res.fault == "measurement"
    assert res.trace[-1]["reason"].startswith("measurement: 5 bad samples in a row")
    assert "yumi_joint_3_r" in res.fault_detail
    assert all(np.isfinite(q).all() and np.isfinite(v).all() for q, v in cor.sent)
    assert res.time == pytest.approx((30 + 4) * TS)  # 4 holds, the 5th bad sample ends it


def test_a_lost_link_ends_the_program_as_communication() -> None:
    ctrl = _controller()
    sim = make_kinematic_cell(ctrl, Q0)
    plant = sim.plant

    class Dropping(Corrupting):
        def read(self) -> Measurement:
            m = super().read()
            m.health = Health(connected=self.k < 40, fault="" if self.k < 40 else "communication",
                              detail="" if self.k < 40 else "no datagram for 50 ms")
            return m

    sim.cell.robot = Dropping(plant, bad=set())
    res = run(_program(), sim.cell, 2.0)
    assert res.final_state == "failed" and res.fault == "communication"
    assert res.trace[-1]["reason"] == "communication: no datagram for 50 ms"


def test_an_unknown_wrench_stops_a_state_that_waits_on_it_and_fires_no_guard() -> None:
    """A spike of 1000 N on z for 10 cycles while moving down until |Fz| >= 1 N: the guard does not
    fire on it and the robot comes to rest during it; then the motion resumes and the real contact
    ends the state."""
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=TS)
    z = ctrl.axis("tcp.z")
    sim = make_kinematic_cell(ctrl, Q0, contacts=[SpringContact(z, START_POSE[2] - 0.004, 2000.0, direction=-1)])
    springs = sim.springs
    assert springs is not None
    real = springs.read
    k = [0]

    def spiky(meas: Measurement) -> np.ndarray:
        mu = real(meas)
        k[0] += 1
        if 10 <= k[0] < 20:
            mu = mu.copy()
            mu[z] = 1000.0
        return mu

    springs.read = spiky  # type: ignore[method-assign]
    speeds: list[float] = []
    prog = Program("down", (State("down", MoveAlong("z", -0.02), (Until(abs(Fz) >= 1.0), Timeout(3.0, "failed"))),
                            Success("done"), Failure("failed")), task="tcp")
    res = run(prog, sim.cell, 3.0, on_cycle=lambda info: speeds.append(float(ctrl.xdot[z])))
    assert res.success and res.unknown_wrench_cycles == 10
    assert res.trace[1]["reason"] == "until |Fz| >= 1 N" and res.trace[1]["t"] > 0.1  # not at the spike
    # it stopped accelerating and began to brake during the unknown wrench (the axis's jerk limit
    # shapes the stop); the motion resumed only after it
    inside = [abs(s) for s in speeds[9:19]]
    assert max(inside) > inside[-1] and abs(speeds[21]) < max(inside)


def test_the_controller_brakes_from_its_last_finite_state_on_non_finite_input() -> None:
    ctrl = _controller()
    r = ctrl.step(Q0, np.zeros(7))
    q1, v1 = r.q_next.copy(), r.v_next.copy()
    bad = q1.copy()
    bad[0] = math.nan
    r = ctrl.step(bad, v1)
    assert not r.ok and r.reason is FallbackReason.NONFINITE_INPUT
    assert np.isfinite(r.q_next).all() and np.isfinite(r.v_next).all()


def test_a_rejected_trajectory_is_a_flagged_cycle() -> None:
    """Ruckig refuses absurd limits: the cycle is not ok, and says why (it used to pass silently)."""
    ctrl = ReactiveForceController(ROBOT, [TASK], ts=TS)
    ctrl.set_command("tcp.z", AxisCommand(Mode.V, 1e27, limits=Limits(1e27, 1.0, 20.0)))  # MoveAlong z [1e30 mm/s]
    r = ctrl.step(Q0, np.zeros(7))
    assert not r.ok and r.reason is FallbackReason.TRAJECTORY_GENERATION
    assert np.isfinite(r.q_next).all()


def test_fault_kinds_are_named() -> None:
    assert {f.value for f in FaultKind} == {"", "measurement", "wrench_unknown", "communication", "robot", "gripper"}


# ------------------------------------------------------------------ a driver that misbehaves (issue 15, stop 29)
class Misbehaving(Corrupting):
    """From cycle 30 on: ``how`` names what the driver does wrong."""

    def __init__(self, robot, how: str) -> None:  # type: ignore[no-untyped-def]
        super().__init__(robot, bad=set())
        self.how, self.frozen = how, None

    def read(self) -> Measurement:
        meas = self.robot.read()
        k = self.k
        self.k += 1
        if k < 30:
            return meas
        if self.how == "raise_read":
            raise OSError("socket read failed")
        m = self.m
        m.q[:], m.v[:], m.time, m.health = meas.q, meas.v, meas.time, meas.health
        if self.how == "stale":  # the same sample again and again
            if self.frozen is None:
                self.frozen = Measurement(q=meas.q.copy(), v=meas.v.copy(), time=meas.time, health=Health())
            return self.frozen
        if self.how == "time_back":
            m.time = meas.time - 1.0
        elif self.how == "time_nan":
            m.time = math.nan
        elif self.how == "offset":  # a lasting jump of the reported q (a slipped encoder)
            m.q[0] += 0.1
        elif self.how == "float32":
            return Measurement(q=meas.q.astype(np.float32), v=meas.v.astype(np.float32), time=meas.time,
                               health=Health())
        elif self.how == "motors_off":
            m.health = Health(motors_on=False)
        elif self.how == "reflex":
            m.health = Health(fault="joint_torque_limit", detail="joint 4: 87 Nm")
        return m

    def write(self, q: np.ndarray, v: np.ndarray) -> None:
        if self.how == "raise_write" and self.k >= 30:
            raise OSError("socket write failed")
        super().write(q, v)


@pytest.mark.parametrize("how, fault, needle", [
    # each ended in `done` (a stale sample, a clock run back or NaN: nothing looked at the time; a lasting
    # jump: one bad sample, then the jumped q was the new reference and the command stepped 0.5 rad)
    ("stale", "measurement", "a stale sample: its time"),
    ("time_back", "measurement", "a stale sample: its time"),
    ("time_nan", "measurement", "a stale sample: its time nan s"),
    ("offset", "measurement", "q̇ inconsistent with the change of q"),
    # float32 arrays compiled the check's kernel inside the loop (0.5 s on a cold cache)
    ("float32", "measurement", "a sample of the wrong type"),
    # an exception left run() with no failure state
    ("raise_read", "communication", "the driver's read() raised OSError: socket read failed"),
    ("raise_write", "communication", "the driver's write() raised OSError: socket write failed"),
    # motors off was "communication", a reflex lost its name when it had a detail
    ("motors_off", "robot", "robot: motors off"),
    ("reflex", "robot", "robot: joint_torque_limit: joint 4: 87 Nm"),
])
def test_a_misbehaving_driver_ends_the_program_in_a_named_failure(how: str, fault: str, needle: str) -> None:
    ctrl = _controller()
    sim = make_kinematic_cell(ctrl, Q0)
    bad = Misbehaving(sim.plant, how)
    sim.cell.robot = bad
    res = run(_program(), sim.cell, 2.0)
    assert not res.success and res.final_state == "failed" and res.fault == fault, res.trace[-1]
    assert needle in res.trace[-1]["reason"], res.trace[-1]["reason"]
    assert res.time < 0.2 and res.kernels_compiled_in_loop == 0
    assert all(np.isfinite(q).all() and np.isfinite(v).all() for q, v in bad.sent)
    # nothing stepped: the command never moved a joint faster than its speed limit between two writes
    steps = [np.abs(b[0] - a[0]).max() / TS for a, b in zip(bad.sent, bad.sent[1:])]
    assert max(steps) <= ROBOT.v_max.max() * (1 + 1e-9)


def test_a_short_dropout_while_moving_still_rides_through() -> None:
    """Judged against the last good sample over the periods between, a moving arm's next sample after
    three bad ones is consistent: the run goes on (it did before, with no test across the gap)."""
    ctrl = _controller()
    sim = make_kinematic_cell(ctrl, Q0)
    cor = Corrupting(sim.plant, bad={40, 41, 42})
    sim.cell.robot = cor
    res = run(_program(), sim.cell, 0.6)
    assert res.success and res.held_cycles == 3 and sim.cell.bad_samples == 3
