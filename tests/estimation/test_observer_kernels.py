"""The observer's compiled kernels (estimation/observer_kernels.py) against the NumPy code they
replace: the same element-wise operations in the same order, so they agree bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.estimation import observer_kernels as k


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans())
def test_model_terms_bit_identical(seed: int, friction: bool) -> None:
    rng = np.random.default_rng(seed)
    n = 7
    p, beta, v, g = (rng.normal(size=n) for _ in range(4))
    arm, coulomb, viscous = rng.uniform(0, 1, n), rng.uniform(0, 2, n), rng.uniform(0, 2, n)
    tanh_v = np.tanh(np.divide(v, 0.002))
    p_ref, beta_ref = p + np.multiply(arm, v), beta - g
    if friction:
        tf = np.multiply(coulomb, tanh_v)
        tf += np.multiply(viscous, v)
        beta_ref -= tf
    tf_out = np.zeros(n)
    k.model_terms(p, arm, v, beta, g, friction, coulomb, tanh_v, viscous, tf_out)
    assert _same(p, p_ref) and _same(beta, beta_ref)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_residual_step_bit_identical(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, dt = 7, 0.004
    p, p_prev, tau, beta, beta_prev, r = (rng.normal(size=n) for _ in range(6))
    oml = 1.0 - np.exp(-rng.uniform(1, 100, n) * dt)
    th = np.subtract(p, p_prev)
    th /= dt
    th -= tau
    th -= (beta + beta_prev) * 0.5
    th -= r
    th *= oml
    r_ref = r + th
    tau_hat = np.zeros(n)
    k.residual_step(p, p_prev, dt, tau, beta, beta_prev, oml, r, tau_hat)
    assert _same(r, r_ref) and _same(tau_hat, th)
