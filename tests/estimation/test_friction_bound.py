"""The friction model's bound on what it cannot predict: the observer's output is the smallest
external torque consistent with the residual and that bound (a dead zone per joint)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.errors import ConfigError
from forceskills.estimation import FrictionModel, MomentumObserver
from forceskills.sim import pipette_scene as ps


def test_dead_zone_is_the_smallest_consistent_torque() -> None:
    fm = FrictionModel(np.zeros(3), np.zeros(3), static=np.array([1.0, 0.5, 0.0]))
    out = np.zeros(3)
    r = np.array([0.8, -2.0, 0.3])
    fm.dead_zone(r, np.zeros(3), out)
    np.testing.assert_allclose(out, [0.0, -1.5, 0.3])


def test_the_bound_shrinks_where_the_coulomb_term_models_a_moving_joint() -> None:
    fm = FrictionModel(np.zeros(2), np.array([1.0, 0.0]), v_eps=0.01, static=np.array([1.0, 1.0]))
    b = np.zeros(2)
    fm.unexplained(np.zeros(2), b)
    np.testing.assert_allclose(b, [1.0, 1.0])  # at rest: the whole static friction is unknown
    fm.unexplained(np.array([0.5, 0.5]), b)
    # moving: the Coulomb term predicts joint 0's friction; joint 1 (no Coulomb term) keeps its bound
    assert b[0] < 1e-6 and b[1] == 1.0


def test_static_bound_is_checked() -> None:
    with pytest.raises(ConfigError):
        FrictionModel(np.zeros(2), np.zeros(2), static=np.array([1.0, -1.0]))
    with pytest.raises(ConfigError):
        FrictionModel(np.zeros(2), np.zeros(2), static=np.array([1.0]))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=4, max_size=4), st.lists(st.floats(0, 3), min_size=4, max_size=4),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4))
def test_dead_zone_properties(r: list[float], s: list[float], v: list[float]) -> None:
    """|out| <= |r|, same sign, |r - out| <= the bound, and out = 0 exactly inside it."""
    fm = FrictionModel(np.zeros(4), np.full(4, 0.5), static=np.array(s))
    ra, va = np.array(r), np.array(v)
    b = fm.unexplained(va, np.zeros(4)).copy()
    out = fm.dead_zone(ra, va, np.zeros(4))
    assert np.all(np.abs(out) <= np.abs(ra) + 1e-12)
    assert np.all(out * ra >= 0)
    assert np.all(np.abs(ra - out) <= b + 1e-12)
    assert np.all(out[np.abs(ra) <= b] == 0.0)


def test_observer_output_is_the_dead_zone_of_its_residual() -> None:
    """The observer's state r integrates (43) untouched; only its output r_ext has the dead zone."""
    robot = ps.pipette_robot_model()
    n = robot.nq
    static = np.full(n, 0.3)
    obs = MomentumObserver(robot, gain=50.0, friction=FrictionModel(np.zeros(n), np.zeros(n), static=static))
    plain = MomentumObserver(robot, gain=50.0)
    q, v = robot.neutral(), np.zeros(n)
    tau_ext = np.linspace(-1.0, 1.0, n)
    g = robot.gravity(q)
    for o in (obs, plain):
        o.reset(q, v)
        for _ in range(200):
            out = o.update(q, v, g - tau_ext, 0.004)
    np.testing.assert_allclose(obs.r, plain.r, atol=1e-12)
    np.testing.assert_allclose(out, plain.r, atol=1e-12)  # plain's output is r itself
    expected = np.sign(tau_ext) * np.maximum(np.abs(tau_ext) - 0.3, 0.0)
    np.testing.assert_allclose(obs.r_ext, expected, atol=1e-9)


@pytest.mark.parametrize("kw", [
    {"viscous": np.array([np.nan, 0.0])},
    {"coulomb": np.array([0.0, np.inf])},
    {"v_eps": math.inf},
    {"v_eps": math.nan},
])
def test_non_finite_coefficients_are_refused(kw: dict[str, object]) -> None:
    """A NaN coefficient made every friction torque, and so the observer's r, NaN (a cell's wrench
    unknown for ever); an infinite v_eps silently switched the Coulomb term off."""
    args: dict[str, object] = {"viscous": np.zeros(2), "coulomb": np.zeros(2), "v_eps": 0.01, **kw}
    with pytest.raises(ConfigError, match="finite"):
        FrictionModel(**args)  # type: ignore[arg-type]
