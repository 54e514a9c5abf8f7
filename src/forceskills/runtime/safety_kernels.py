"""Compiled fast paths of the loop's plausibility checks (speed only, ``runtime/safety.py``) and of the
command feedback's re-synchronisation test (``runtime/feedback.py``).

Each kernel answers "is this sample (wrench, command) plausible?" in one call, with the same
comparisons on the same floating-point values as the NumPy checks of :mod:`forceskills.runtime.safety`
(``tests/runtime/test_safety_kernels.py`` holds them to each other). A check that passes returns at
once; one that fails runs the NumPy code, which names the joint or axis and the problem. The
kernels allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def measurement_ok(q: np.ndarray, v: np.ndarray, tau: np.ndarray, has_tau: bool, tau_hi: np.ndarray,
                   lo: np.ndarray, hi: np.ndarray, v_hi: np.ndarray, v_cons: np.ndarray, q_prev: np.ndarray,
                   v_prev: np.ndarray, have_prev: bool, ts: float) -> bool:  # pragma: no cover - compiled
    """:meth:`MeasurementCheck.check`'s verdict: q, q̇ (and τ) finite, |τ| ≤ tau_hi, q within [lo, hi],
    |q̇| ≤ v_hi, and (with a previous sample) |Δq/Ts − ½(q̇ + q̇_prev)| ≤ v_cons. A plausible sample
    becomes the previous one (q_prev, v_prev)."""
    n = q.shape[0]
    for i in range(n):
        if not (math.isfinite(q[i]) and math.isfinite(v[i])):
            return False
    if has_tau:
        for i in range(tau.shape[0]):
            if not math.isfinite(tau[i]) or abs(tau[i]) > tau_hi[i]:
                return False
    for i in range(n):
        if q[i] < lo[i] or q[i] > hi[i] or abs(v[i]) > v_hi[i]:
            return False
    if have_prev:
        for i in range(n):
            b = q[i] - q_prev[i]
            b /= ts
            c = v[i] + v_prev[i]
            c *= 0.5
            b -= c
            if abs(b) > v_cons[i]:
                return False
    for i in range(n):
        q_prev[i] = q[i]
        v_prev[i] = v[i]
    return True


@njit(cache=True, nogil=True)
def wrench_ok(mu: np.ndarray, mag: np.ndarray, jump: np.ndarray, prev: np.ndarray,
              have_prev: bool) -> bool:  # pragma: no cover - compiled
    """:meth:`WrenchCheck.check`'s verdict: µ finite, |µ| ≤ mag and (with a previous one) |Δµ| ≤ jump;
    a plausible µ becomes the previous one."""
    m = mu.shape[0]
    for i in range(m):
        if not math.isfinite(mu[i]):
            return False
    for i in range(m):
        if abs(mu[i]) > mag[i]:
            return False
    if have_prev:
        for i in range(m):
            if abs(mu[i] - prev[i]) > jump[i]:
                return False
    for i in range(m):
        prev[i] = mu[i]
    return True


@njit(cache=True, nogil=True)
def command_ok(q_next: np.ndarray, v_next: np.ndarray, q_from: np.ndarray, v_from: np.ndarray, q_min: np.ndarray,
               q_max: np.ndarray, q_tol: np.ndarray, v_hi: np.ndarray,
               dv_hi: np.ndarray) -> bool:  # pragma: no cover - compiled
    """:meth:`CommandCheck.check`'s verdict: finite; q_next ≤ max(q_max, q_from) + tol and ≥ min(q_min,
    q_from) − tol; |q̇_next| ≤ v_hi; |q̇_next − q̇_from| ≤ dv_hi (a NaN bound, as through np.maximum,
    fails no comparison)."""
    n = q_next.shape[0]
    for i in range(n):
        if not (math.isfinite(q_next[i]) and math.isfinite(v_next[i])):
            return False
    for i in range(n):
        a, b = q_max[i], q_from[i]
        c = a if (a >= b or a != a) else b  # np.maximum: NaN propagates
        if b != b:
            c = b
        c += q_tol[i]
        if q_next[i] > c:
            return False
    for i in range(n):
        a, b = q_min[i], q_from[i]
        c = a if (a <= b or a != a) else b  # np.minimum
        if b != b:
            c = b
        c -= q_tol[i]
        if q_next[i] < c:
            return False
    for i in range(n):
        if abs(v_next[i]) > v_hi[i]:
            return False
    for i in range(n):
        if abs(v_next[i] - v_from[i]) > dv_hi[i]:
            return False
    return True


@njit(cache=True, nogil=True)
def deviates(a: np.ndarray, b: np.ndarray, limit: float) -> bool:  # pragma: no cover - compiled
    """``np.abs(a − b).max() > limit`` (a NaN makes the maximum NaN: False), the command feedback's
    re-synchronisation test."""
    m = 0.0
    for i in range(a.shape[0]):
        x = abs(a[i] - b[i])
        if x != x:
            return False
        if x > m:
            m = x
    return a.shape[0] > 0 and m > limit
