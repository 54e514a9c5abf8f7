"""Compiled element-wise kernels of the controller cycle (speed only, ``docs/controller.md``,
"Performance").

Each kernel does, in one call, what the NumPy code it replaces did in ten to twenty calls of
0.3-1 µs each, with the same floating-point operations in the same order, so the results are
bit-identical (``tests/control/test_kernels.py`` holds every kernel to its NumPy reference).
Matrix products stay NumPy's (BLAS sums in its own order). The kernels write into the
caller's buffers and allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def joint_bounds(q: np.ndarray, v: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, a2: np.ndarray,
                 v2: np.ndarray, ts: float, lo: np.ndarray, hi: np.ndarray) -> None:  # pragma: no cover
    """(5)-(7): lo ≤ u ≤ hi from the position, velocity and acceleration limits (``a2``, ``v2``:
    a_max and v_max twice, the upper side first) - :meth:`JointAccelerationBounds.compute_reference`."""
    n = q.shape[0]
    c = 0.25 * ts * ts
    for j in range(n):
        hv = 0.5 * ts * v[j]
        r_up = 0.0
        r_dn = 0.0
        for side in range(2):
            a = a2[j + side * n]
            if side == 0:
                dist = (q_max[j] - q[j]) - hv
            else:
                dist = (q[j] - q_min[j]) + hv
            w = max(dist, 0.0)
            w = 2.0 * w
            w /= a
            w += c
            w = math.sqrt(w)
            w -= 0.5 * ts
            w *= a
            r = 2.0 * dist
            r /= ts
            if dist >= 0.0:
                r = w
            r = min(r, v2[j + side * n])
            if side == 0:
                r_up = r
            else:
                r_dn = r
        r_dn *= -1.0
        r_up -= v[j]
        r_dn -= v[j]
        r_up /= ts
        r_dn /= ts
        a_up, a_dn = a2[j], a2[j + n]
        r_up = min(max(r_up, -a_up), a_up)
        r_dn = min(max(r_dn, -a_dn), a_dn)
        lo[j] = min(r_dn, r_up)
        hi[j] = max(r_dn, r_up)


@njit(cache=True, nogil=True)
def tracking_terms(x: np.ndarray, xdot: np.ndarray, dJdq: np.ndarray, ts: float, x_ref: np.ndarray,
                   v_ref: np.ndarray, angular: np.ndarray, qp: np.ndarray, qv: np.ndarray, qpv: np.ndarray,
                   gp: np.ndarray, gv: np.ndarray, a_p: np.ndarray, a_v: np.ndarray, c_p: np.ndarray,
                   c_v: np.ndarray, w: np.ndarray, r: np.ndarray) -> None:  # pragma: no cover - compiled
    """The per-axis terms of the tracking cost (8) after the prediction (4): a_p, a_v (the next
    task state at u = 0), the errors c_p (angles wrapped), c_v, and the cost's weights w and linear
    terms r (``H = Jᵀ diag(w) J``, ``f = Jᵀ r``: :class:`~forceskills.control.cost.TrackingCost`)."""
    m = x.shape[0]
    h = 0.5 * ts * ts
    q4 = 0.25 * ts * ts
    for i in range(m):
        ap = x[i] + ts * xdot[i]
        ap += h * dJdq[i]
        av = xdot[i] + ts * dJdq[i]
        a_p[i] = ap
        a_v[i] = av
        cp = ap - x_ref[i]
        if angular[i]:
            cp = math.atan2(math.sin(cp), math.cos(cp))
        cv = av - v_ref[i]
        c_p[i] = cp
        c_v[i] = cv
        wi = q4 * qp[i]
        wi += qv[i]
        wi += ts * qpv[i]
        w[i] = wi
        ri = qp[i] * cp
        ri += qpv[i] * cv
        ri += gp[i]
        ri *= 0.5
        ti = qv[i] * cv
        ti += qpv[i] * cp
        ti += gv[i]
        ti /= ts
        r[i] = ri + ti


@njit(cache=True, nogil=True)
def integrate(q: np.ndarray, v: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray, ts: float,
              u_out: np.ndarray, q_next: np.ndarray, v_next: np.ndarray) -> None:  # pragma: no cover
    """(34) with u projected onto the joint bounds: u ← clip(u, lo, hi), q + Ts q̇ + ½Ts² u,
    q̇ + Ts u."""
    h = 0.5 * ts * ts
    for j in range(q.shape[0]):
        uj = min(max(u[j], lo[j]), hi[j])
        u_out[j] = uj
        qn = q[j] + ts * v[j]
        qn += h * uj
        q_next[j] = qn
        v_next[j] = v[j] + ts * uj


@njit(cache=True, nogil=True)
def all_finite(a: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Every element of ``a`` finite (no temporary array)."""
    for x in a.flat:
        if not math.isfinite(x):
            return False
    return True


@njit(cache=True, nogil=True)
def any_nan(a: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Some element of ``a`` NaN (no temporary array); infinities are not NaN."""
    for x in a.flat:
        if math.isnan(x):
            return True
    return False


@njit(cache=True, nogil=True)
def wrap_to_nearest(tgt: np.ndarray, x: np.ndarray, where: np.ndarray) -> None:  # pragma: no cover
    """tgt ← x + atan2(sin(tgt − x), cos(tgt − x)) where ``where``: the angular target nearest the
    position (``ReactiveForceController._wrap_to``'s operations)."""
    for i in range(tgt.shape[0]):
        if where[i]:
            c = tgt[i] - x[i]
            tgt[i] = math.atan2(math.sin(c), math.cos(c)) + x[i]


@njit(cache=True, nogil=True)
def ruckig_inputs(a: np.ndarray, target: np.ndarray, velocity_mode: np.ndarray, v_max: np.ndarray,
                  a_max: np.ndarray, ac: np.ndarray, tp: np.ndarray, tv: np.ndarray) -> None:  # pragma: no cover
    """The generator's inputs (``TrajectoryGenerator.step``): the seed acceleration within ±a_max,
    position targets (0 on V components), velocity targets within ±v_max (0 on P components)."""
    for i in range(a.shape[0]):
        ac[i] = min(max(a[i], -a_max[i]), a_max[i])
        if velocity_mode[i]:
            tp[i] = 0.0
            tv[i] = min(max(target[i], -v_max[i]), v_max[i])
        else:
            tp[i] = target[i]
            tv[i] = 0.0


@njit(cache=True, nogil=True)
def _next_rate(dist: float, brake: float, ts: float) -> float:  # pragma: no cover - compiled
    """``joint_limits.max_next_rate`` for one value, with its operations."""
    if dist >= 0.0:
        return brake * (math.sqrt(0.25 * ts * ts + 2.0 * max(dist, 0.0) / brake) - 0.5 * ts)
    return 2.0 * dist / ts


@njit(cache=True, nogil=True)
def robust_bounds(F: float, xi_dot: float, ts: float, K: np.ndarray, dF: np.ndarray, v1: np.ndarray,
                  v2: np.ndarray, f_min: float, f_max: float, gamma: float, lower_active: bool,
                  margin: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """(a_lo, a_hi) of :func:`~forceskills.control.force_bounds.robust_acceleration_bounds` (29)-(32),
    over the vertices (K, ΔF, v₁, v₂) of the uncertainty box, with its operations."""
    tp = max(xi_dot, 0.0)
    tn = min(xi_dot, 0.0)
    a_hi = math.inf
    any_hi = False
    a_lo = -math.inf
    any_lo = False
    for k in range(K.shape[0]):
        Kk = K[k]
        cap = Kk * gamma
        base = F + dF[k] + v1[k] + 0.5 * Kk * ts * xi_dot - 0.5 * ts * v2[k]
        Fv = F + dF[k]
        over_hi = max(0.0, Fv + Kk * (tp * tp) / (2.0 * gamma) - f_max)
        any_hi = any_hi or over_hi > 0.0
        w_hi = _next_rate(f_max - base + over_hi, cap, ts)
        a_hi = min(a_hi, (w_hi - v2[k] - Kk * xi_dot) / (Kk * ts))
        if lower_active:
            over_lo = max(0.0, f_min - Fv + Kk * (tn * tn) / (2.0 * gamma))
            any_lo = any_lo or over_lo > 0.0
            w_lo = -_next_rate(base - f_min + over_lo, cap, ts)
            a_lo = max(a_lo, (w_lo - v2[k] - Kk * xi_dot) / (Kk * ts))
    keep_hi = max(a_hi, -gamma)
    a_hi = keep_hi
    if any_hi:
        a_hi = min(a_hi, -gamma)
    if not lower_active:
        return -math.inf, a_hi - margin
    keep_lo = min(a_lo, gamma)
    a_lo = keep_lo
    if any_lo:
        a_lo = max(a_lo, gamma)
    if keep_lo <= keep_hi:
        a_hi = max(a_hi, keep_lo)
        a_lo = min(a_lo, keep_hi)
    a_hi -= margin
    a_lo += margin
    if a_lo > a_hi:
        a_lo = a_hi
    return a_lo, a_hi


@njit(cache=True, nogil=True)
def at_bound(u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Some u_j on its bound (to 1e-9 relative): a joint bound is active at u."""
    for j in range(u.shape[0]):
        tol = 1e-9 * (1.0 + abs(lo[j]) + abs(hi[j]))
        if u[j] <= lo[j] + tol or u[j] >= hi[j] - tol:
            return True
    return False


@njit(cache=True, nogil=True)
def _regularize(H: np.ndarray, reg: float) -> None:  # pragma: no cover - compiled
    """H += reg · max(1, max diag H) · I: the stage-1 regularisation of the cost (8)."""
    n = H.shape[0]
    dmax = 1.0
    for a in range(n):
        dmax = max(dmax, H[a, a])
    rho = reg * dmax
    for a in range(n):
        H[a, a] += rho


@njit(cache=True, nogil=True)
def level_cost(J: np.ndarray, w: np.ndarray, r: np.ndarray, rows: np.ndarray, reg: float,
               H: np.ndarray, f: np.ndarray) -> None:  # pragma: no cover - compiled
    """The cost (8) of one priority level, the axes ``rows`` alone: H = Σ wᵢ Jᵢᵀ Jᵢ + ρ I with
    ρ = ``reg`` · max(1, max diag), f = Σ rᵢ Jᵢᵀ."""
    n = J.shape[1]
    for a in range(n):
        f[a] = 0.0
        for b in range(n):
            H[a, b] = 0.0
    for i in rows:
        wi, ri = w[i], r[i]
        for a in range(n):
            ja = J[i, a]
            f[a] += ri * ja
            wa = wi * ja
            for b in range(n):
                H[a, b] += wa * J[i, b]
    _regularize(H, reg)


@njit(cache=True, nogil=True)
def keep_rows(J: np.ndarray, rows: np.ndarray, u: np.ndarray, E: np.ndarray, e: np.ndarray,
              start: int) -> int:  # pragma: no cover - compiled
    """Append the rows J_rows as equality rows E u = e at the level's solution u, from ``start``;
    returns the new row count."""
    n = J.shape[1]
    k = start
    for i in rows:
        acc = 0.0
        for a in range(n):
            E[k, a] = J[i, a]
            acc += J[i, a] * u[a]
        e[k] = acc
        k += 1
    return k


@njit(cache=True, nogil=True)
def cost_products(J: np.ndarray, w: np.ndarray, r: np.ndarray, reg: float, H: np.ndarray,
                  f: np.ndarray) -> None:  # pragma: no cover - compiled
    """H = Jᵀ diag(w) J + ρ I (ρ = ``reg`` · max(1, max diag of JᵀWJ)) and f = Jᵀ r: the cost (8)
    over every axis (sums in this loop's order, not BLAS's: equal to 1e-15 relative)."""
    m, n = J.shape
    for a in range(n):
        fa = 0.0
        for i in range(m):
            fa += r[i] * J[i, a]
        f[a] = fa
        for b in range(a, n):
            s = 0.0
            for i in range(m):
                s += w[i] * J[i, a] * J[i, b]
            H[a, b] = s
            H[b, a] = s
    _regularize(H, reg)


_WARM = [False]


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of this module for the argument types the
    controller passes, once per process: called when a controller is built, so no compilation ever
    happens inside a control loop (a first call compiles: up to a second per kernel)."""
    if _WARM[0]:
        return
    n, m = 3, 2
    z1, z2 = np.zeros(n), np.ones(n)
    zm, zm2 = np.zeros(m), np.ones(m)
    b = np.zeros(m, dtype=np.bool_)
    J = np.ones((m, n))
    H = np.zeros((n, n))
    rows = np.flatnonzero(np.ones(m, dtype=np.bool_))
    ro = np.ones(4)
    ro.setflags(write=False)
    joint_bounds(z1, z1, -z2, z2, np.ones(2 * n), np.ones(2 * n), 0.004, z1.copy(), z1.copy())
    tracking_terms(zm, zm, zm, 0.004, zm, zm, b, zm2, zm2, zm2, zm, zm, zm.copy(), zm.copy(), zm.copy(),
                   zm.copy(), zm2.copy(), zm.copy())
    integrate(z1, z1, z1, -z2, z2, 0.004, z1.copy(), z1.copy(), z1.copy())
    all_finite(z1)
    all_finite(J)
    any_nan(z1)
    any_nan(J)
    wrap_to_nearest(zm.copy(), zm, b)
    ruckig_inputs(zm, zm, b, zm2, zm2, zm.copy(), zm.copy(), zm.copy())
    robust_bounds(0.0, 0.0, 0.004, ro, ro, ro, ro, 0.1, 1.0, 0.1, True, 1e-9)
    robust_bounds(0.0, 0.0, 0.004, np.ones(4), np.ones(4), np.ones(4), np.ones(4), 0.1, 1.0, 0.1, True, 1e-9)
    at_bound(z1, -z2, z2)
    level_cost(J, zm2, zm, rows, 1e-6, H, z1.copy())
    keep_rows(J, rows, z1, np.zeros((m, n)), zm.copy(), 0)
    cost_products(J, zm2, zm, 1e-6, H, z1.copy())
    _WARM[0] = True
