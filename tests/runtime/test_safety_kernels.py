"""The checks' compiled fast paths (runtime/safety_kernels.py) give the NumPy checks' verdicts:
on plausible and implausible samples, NaN and inf included, with and without a previous sample."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.robots.loader import load_robot
from forceskills.runtime.safety import CommandCheck, MeasurementCheck, SafetyLimits, WrenchCheck

ROBOT = load_robot("yumi")
N = ROBOT.nq
TS = 0.004
SPECIAL = (math.nan, math.inf, -math.inf)


def _spoil(rng: np.random.Generator, x: np.ndarray, scale: float) -> np.ndarray:
    """x with, sometimes, one element far off or not finite."""
    x = x.copy()
    r = rng.integers(4)
    if r == 1:
        x[rng.integers(x.size)] += rng.choice([-1.0, 1.0]) * scale
    elif r == 2:
        x[rng.integers(x.size)] = SPECIAL[rng.integers(3)]
    return x


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_measurement_verdicts_agree(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = MeasurementCheck(tuple(ROBOT.joint_names), ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, TS, SafetyLimits())
    b = MeasurementCheck(tuple(ROBOT.joint_names), ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, TS, SafetyLimits())
    q = rng.uniform(ROBOT.q_min, ROBOT.q_max)
    v = rng.normal(scale=0.3, size=N)
    for _ in range(6):
        qs, vs = _spoil(rng, q, 1.0), _spoil(rng, v, 10.0)
        tau = None if rng.integers(2) else _spoil(rng, rng.normal(size=N), 1.0)
        ok = a.check(qs, vs, tau)
        # the reference path over the same periods since the last good sample (check() keeps the count)
        ok_b = b._check_reference(qs, vs, tau, TS * (b._gap + 1))
        b._gap = 0 if ok_b else b._gap + 1
        assert ok == ok_b
        assert (a._have_prev, a._gap, a.problem) == (b._have_prev, b._gap, b.problem)
        assert np.array_equal(a._q_prev, b._q_prev, equal_nan=True)
        q = q + TS * v  # the next sample: consistent, unless spoiled
        v = v + rng.normal(scale=0.05, size=N)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_wrench_verdicts_agree(seed: int) -> None:
    rng = np.random.default_rng(seed)
    names = [f"a{i}" for i in range(12)]
    ang = np.array([i % 6 >= 3 for i in range(12)])
    a, b = WrenchCheck(names, ang, SafetyLimits()), WrenchCheck(names, ang, SafetyLimits())
    mu = rng.normal(scale=5.0, size=12)
    for _ in range(6):
        ms = _spoil(rng, mu, 150.0)
        assert a.check(ms) == b._check_reference(ms)
        assert (a._have_prev, a.problem) == (b._have_prev, b.problem)
        assert np.array_equal(a._prev, b._prev, equal_nan=True)
        mu = mu + rng.normal(scale=rng.choice([0.1, 20.0]), size=12)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_command_verdicts_agree(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = CommandCheck(ROBOT.q_min, ROBOT.q_max, ROBOT.v_max, ROBOT.a_max, TS, SafetyLimits())
    q_from = rng.uniform(ROBOT.q_min - 0.1, ROBOT.q_max + 0.1)  # a start outside the limits included
    v_from = rng.uniform(-ROBOT.v_max, ROBOT.v_max)
    dv = rng.uniform(-1.0, 1.0, N) * ROBOT.a_max * TS * rng.choice([0.5, 1.5])
    v_next = _spoil(rng, v_from + dv, 5.0)
    q_next = _spoil(rng, q_from + TS * v_next, 0.2)
    assert c.check(q_next, v_next, q_from, v_from) == c._check_reference(q_next, v_next, q_from, v_from)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_feedback_deviation_agrees(seed: int) -> None:
    from forceskills.runtime.safety_kernels import deviates

    rng = np.random.default_rng(seed)
    a = rng.normal(size=N)
    b = _spoil(rng, a + rng.normal(scale=rng.choice([0.001, 0.05]), size=N), 1.0)
    limit = 0.02
    assert deviates(a, b, limit) == bool(np.abs(a - b).max() > limit)
