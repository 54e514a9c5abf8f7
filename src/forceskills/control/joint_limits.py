"""Joint limits by invariance control, eqs. (5)-(7), exact for the discrete double integrator (2).

For each joint the state (q, q̇) must stay in the set where the joint can
still stop before its position limit braking at a_max,

    Φ(q, q̇) = q + max(q̇, 0)² / (2·a_max) − q_max ≤ 0   (and the mirror for q_min),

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

import math

import numpy as np

from forceskills.control.kernels import joint_bounds


def max_next_rate(dist: np.ndarray, brake: np.ndarray, ts: float) -> np.ndarray:
    """Largest next rate w with ½·Ts·w + max(w, 0)²/(2·brake) ≤ dist: the
    positive root where dist ≥ 0, else 2·dist/Ts. The one-step viability
    condition of a double integrator that must stop within ``dist`` braking at
    ``brake`` (joint limits here, force bounds in ``force_bounds.py``)."""
    root = brake * (np.sqrt(0.25 * ts * ts + 2.0 * np.maximum(dist, 0.0) / brake) - 0.5 * ts)
    return np.where(dist >= 0.0, root, 2.0 * dist / ts)


def max_next_rate_scalar(dist: float, brake: float, ts: float) -> float:
    """:func:`max_next_rate` for one value (no arrays: the per-axis constraints' form)."""
    if dist >= 0.0:
        return brake * (math.sqrt(0.25 * ts * ts + 2.0 * dist / brake) - 0.5 * ts)
    return 2.0 * dist / ts


class JointAccelerationBounds:
    """The bounds of :func:`joint_acceleration_bounds` for fixed limits, with
    a preallocated workspace: the upper and the lower side are computed in
    one pass over a 2n-vector (the hot loop allocates nothing)."""

    def __init__(self, q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                 ts: float) -> None:
        n = int(np.asarray(q_min).shape[0])
        self.n = n
        self.ts = float(ts)
        self.q_min = np.array(q_min, dtype=float)
        self.q_max = np.array(q_max, dtype=float)
        self._a2 = np.concatenate([a_max, a_max]).astype(float)  # braking capacity, both sides
        self._na2 = -self._a2
        self._v2 = np.concatenate([v_max, v_max]).astype(float)
        self._c = 0.25 * self.ts * self.ts
        self._dist = np.zeros(2 * n)
        self._w = np.zeros(2 * n)
        self._r = np.zeros(2 * n)
        self._pos = np.zeros(2 * n, dtype=bool)
        self._hv = np.zeros(n)

    def compute(self, q: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fill lo, hi (the compiled :func:`~forceskills.control.kernels.joint_bounds`)."""
        joint_bounds(q, v, self.q_min, self.q_max, self._a2, self._v2, self.ts, lo, hi)
        return lo, hi

    def compute_reference(self, q: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`compute` in NumPy (the kernel's reference in the tests)."""
        n, ts = self.n, self.ts
        dist, w, r, hv = self._dist, self._w, self._r, self._hv
        up, dn = dist[:n], dist[n:]
        # distances to the limits after half a step at the current rate
        np.multiply(0.5 * ts, v, out=hv)
        np.subtract(self.q_max, q, out=up)
        up -= hv
        np.subtract(q, self.q_min, out=dn)
        dn += hv
        # position (relative degree 2): the largest next rate toward each limit (max_next_rate)
        np.maximum(dist, 0.0, out=w)
        np.multiply(2.0, w, out=w)
        w /= self._a2
        w += self._c
        np.sqrt(w, out=w)
        w -= 0.5 * ts
        w *= self._a2
        np.greater_equal(dist, 0.0, out=self._pos)
        np.multiply(2.0, dist, out=r)
        r /= ts
        np.copyto(r, w, where=self._pos)
        # velocity (relative degree 1), then the acceleration this takes from v
        np.minimum(r, self._v2, out=r)
        r[n:] *= -1.0  # the next rate toward q_min, signed
        r[:n] -= v
        r[n:] -= v
        r /= ts
        # acceleration (relative degree 0), and recovery from outside the set
        np.maximum(r, self._na2, out=r)
        np.minimum(r, self._a2, out=r)
        np.minimum(r[n:], r[:n], out=lo)
        np.maximum(r[n:], r[:n], out=hi)
        return lo, hi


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
    still stop before the position limits. Always lo ≤ hi.

    (The controller keeps a :class:`JointAccelerationBounds` workspace.)"""
    if lo is None:
        lo = np.empty_like(q, dtype=float)
    if hi is None:
        hi = np.empty_like(q, dtype=float)
    return JointAccelerationBounds(q_min, q_max, v_max, a_max, ts).compute(q, v, lo, hi)


def braking_command(v: np.ndarray, lo: np.ndarray, hi: np.ndarray, ts: float) -> np.ndarray:
    """The safe fallback: decelerate every joint toward zero velocity as fast
    as the bounds allow (u = clip(−q̇/Ts, lo, hi))."""
    return np.clip(-v / ts, lo, hi)
