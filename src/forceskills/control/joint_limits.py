"""Joint limits by invariance control, eqs. (5)-(7), exact for the discrete double integrator (2).

For each joint the state (q, q̇) must stay in the set where the joint can
still stop before its position limit braking at a_max,

    Φ(q, q̇) = q + q̇·|q̇| / (2·a_max) − q_max ≤ 0   (and the mirror for q_min),

the relative-degree-2 invariance function, plus |q̇| ≤ q̇_max (relative
degree 1) and |q̈| ≤ q̈_max (relative degree 0). For the double integrator
with piecewise-constant u the set of inputs that keeps the *next* state in
the set is an interval, computed here in closed form, so every limit
becomes a simple bound lo ≤ u ≤ hi (the form (6) of the paper, A_I = ±I).
On the boundary the bound is exactly u ≤ −a_max, the paper's I-O linearised
constraint with γ = a_max; inside, it is looser and inactive, so no switching
and no chattering. ``docs/controller.md`` derives it.

A state outside its limits (a robot that starts there) does not make the
problem infeasible: the bounds are clamped into [−a_max, a_max], which
brakes, and brings the joint back, at the acceleration limit.
"""

from __future__ import annotations

import numpy as np


def max_next_rate(dist: np.ndarray, brake: np.ndarray, ts: float) -> np.ndarray:
    """Largest next rate w with ½·Ts·w + max(w, 0)²/(2·brake) ≤ dist: the
    positive root where dist ≥ 0, else 2·dist/Ts. The one-step viability
    condition of a double integrator that must stop within ``dist`` braking at
    ``brake`` (joint limits here, force bounds in ``force_bounds.py``)."""
    root = brake * (np.sqrt(0.25 * ts * ts + 2.0 * np.maximum(dist, 0.0) / brake) - 0.5 * ts)
    return np.where(dist >= 0.0, root, 2.0 * dist / ts)


def joint_acceleration_bounds(
    q: np.ndarray,
    v: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    ts: float,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds lo ≤ u ≤ hi on the joint acceleration such that the next state
    of (2) satisfies the position, velocity and acceleration limits and can
    still stop before the position limits. Always lo ≤ hi."""
    # position (relative degree 2): next velocity w = v + Ts u
    w_hi = max_next_rate(q_max - q - 0.5 * ts * v, a_max, ts)
    w_lo = -max_next_rate(q - q_min + 0.5 * ts * v, a_max, ts)
    # velocity (relative degree 1)
    w_hi = np.minimum(w_hi, v_max)
    w_lo = np.maximum(w_lo, -v_max)
    up = (w_hi - v) / ts
    dn = (w_lo - v) / ts
    # acceleration (relative degree 0), and recovery from outside the set
    up = np.clip(up, -a_max, a_max)
    dn = np.clip(dn, -a_max, a_max)
    if lo is None:
        lo = np.empty_like(q)
    if hi is None:
        hi = np.empty_like(q)
    np.minimum(dn, up, out=lo)
    np.maximum(dn, up, out=hi)
    return lo, hi


def braking_command(v: np.ndarray, lo: np.ndarray, hi: np.ndarray, ts: float) -> np.ndarray:
    """The safe fallback: decelerate every joint toward zero velocity as fast
    as the bounds allow (u = clip(−q̇/Ts, lo, hi))."""
    return np.clip(-v / ts, lo, hi)
