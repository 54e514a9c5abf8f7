"""Compiled element-wise kernels of the momentum observer (speed only, ``estimation/momentum_observer.py``).

Each kernel does in one call what :class:`~forceskills.estimation.momentum_observer.MomentumObserver`
did in four to nine NumPy calls, with the same floating-point operations in the same order, so the
residual is bit-identical (``tests/estimation/test_observer_kernels.py`` holds them to the NumPy code).
The model terms (Pinocchio), the matrix products (BLAS) and the friction's tanh (NumPy) stay outside.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def model_terms(p: np.ndarray, armature: np.ndarray, v: np.ndarray, beta: np.ndarray, g: np.ndarray,
                friction: bool, coulomb: np.ndarray, tanh_v: np.ndarray, viscous: np.ndarray,
                tf: np.ndarray) -> None:  # pragma: no cover - compiled
    """p += A q̇; β −= g (and −= τ_f = F_c tanh(q̇/v_eps) + D q̇ with ``friction``; ``tanh_v`` NumPy's
    tanh(q̇/v_eps)), p and β holding M q̇ and Cᵀq̇ on entry."""
    for i in range(p.shape[0]):
        p[i] += armature[i] * v[i]
        b = beta[i] - g[i]
        if friction:
            t = coulomb[i] * tanh_v[i]
            t += viscous[i] * v[i]
            tf[i] = t
            b -= t
        beta[i] = b


@njit(cache=True, nogil=True)
def residual_step(p: np.ndarray, p_prev: np.ndarray, dt: float, tau: np.ndarray, beta: np.ndarray,
                  beta_prev: np.ndarray, one_minus_lam: np.ndarray, r: np.ndarray,
                  tau_hat: np.ndarray) -> None:  # pragma: no cover - compiled
    """τ̂_ext = Δp/Δt − τ̄ − ½(β_k + β_{k+1}) into ``tau_hat``; r ← r + (1 − λ)(τ̂_ext − r)."""
    for i in range(p.shape[0]):
        th = p[i] - p_prev[i]
        th /= dt
        th -= tau[i]
        s = beta[i] + beta_prev[i]
        s *= 0.5
        th -= s
        th -= r[i]
        th *= one_minus_lam[i]
        tau_hat[i] = th
        r[i] += th
