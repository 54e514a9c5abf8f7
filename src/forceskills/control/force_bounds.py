"""Robust bounds on a contact force by invariance control, eqs. (16)-(32), (37)-(39).

Sign convention (``docs/controller.md``): along a constrained component with
``direction`` s, the penetration is ξ = s·x_c and the contact force is
positive when pressing, F = K (ξ − ξ₀) ≥ 0, so Ḟ = K ξ̇ and F̈ = K ξ̈. The
paper's (16), (21) and (25) carry the opposite sign of K; with this
convention the state update (24)-(25) reads

    π_{k+1} = [F, Ḟ]_{k+1} = A π̂_k + B ξ̈_k,   π̂ = [F, ξ̇],
    A = [[1, K·Ts], [0, K]],   B = [½·K·Ts², K·Ts]

and (37) follows unchanged: a_Fmax = s·J_c, b_Fmax = ā − s·J̇_c q̇.

The invariance functions (30)-(31) use the braking capacity F̈_max = K·γx.
The reachable set (28) of π_{k+1} for a given ξ̈ is the image of the box
K × Δ^F × V^F; its convex hull has the images of the box's 2·2·4 = 16
corners as vertices, and both invariance functions are convex in π, so
their maximum over the reachable set is attained at those vertices.

Instead of switching on the constraint ξ̈ ≤ −γx when a vertex reaches the
boundary (32), :func:`robust_acceleration_bounds` returns the largest ξ̈
(and the smallest, for F_min) for which *every* vertex stays in the
invariant set. On the boundary it is exactly −γx (resp. +γx), the paper's
(37); inside, it is looser and the row is inactive: no switching, no
chattering, and the bound holds for every K in [K_min, K_max], every noise
and model error in their boxes.

A vertex can lie *outside* the invariant set while the true state is inside
(a noisy measurement near a bound), or the state can enter a skill from
outside (a force bound switched on at the switching force). A vertex that
is outside may not get worse, Φ_v(k+1) ≤ max(0, Φ_v(k)), and the paper's rule
applies (32), (37): retreat at γx (ξ̈ ≤ −γx; ξ̈ ≥ +γx for F_min), which
brings the state back in. With the truth's stiffness the change of Φ over a
cycle does not depend on the force offset, so the true state stays
invariant for every K in [K_min, K_max] (the change is linear in K). The
retreat is a recovery: it yields to the other side's "not worse" (a retreat
forced by a noisy F_max vertex while the force fell fast drove the true
state out of the F_min set). When the two sides' "not worse" conflict, or
both retreat (a band narrow for the uncertainty), the upper bound wins: a
lost contact is recoverable, a broken part is not.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from forceskills.control.commands import ForceBound
from forceskills.control.joint_limits import max_next_rate

#: tightening of the force rows (m/s²), ten times DAQP's primal tolerance, so
#: that the solved acceleration meets the exact bound rather than the bound
#: plus the solver's tolerance
ROW_MARGIN = 1e-5


def phi_max(F: float, Fdot: float, f_max: float, fdd_max: float) -> float:
    """Φ(π, F_max), eq. (30): ≤ 0 iff braking at F̈_max keeps F ≤ F_max."""
    if Fdot <= 0.0:
        return F - f_max
    return F + Fdot * Fdot / (2.0 * fdd_max) - f_max


def phi_min(F: float, Fdot: float, f_min: float, fdd_max: float) -> float:
    """Φ(π, F_min), eq. (31): ≤ 0 iff braking at F̈_max keeps F ≥ F_min."""
    if Fdot >= 0.0:
        return f_min - F
    return -F + Fdot * Fdot / (2.0 * fdd_max) + f_min


@functools.lru_cache(maxsize=64)
def vertices(bound: ForceBound) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corners of the uncertainty box: (K, ΔF, v_F on F, v_F on Ḟ), 16 each
    (cached per bound: computed once per skill, not per cycle; read-only)."""
    ks, dfs, v1s, v2s = [], [], [], []
    e1, e2 = bound.model_error
    for K in (bound.k_min, bound.k_max):
        for dF in (-bound.noise, bound.noise):
            for v1 in (-e1, e1):
                for v2 in (-e2, e2):
                    ks.append(K)
                    dfs.append(dF)
                    v1s.append(v1)
                    v2s.append(v2)
    out = (np.array(ks), np.array(dfs), np.array(v1s), np.array(v2s))
    for a in out:
        a.setflags(write=False)
    return out


def reachable_vertices(F: float, xi_dot: float, xi_ddot: float, ts: float,
                       bound: ForceBound) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (F_{k+1}, Ḟ_{k+1}, K) of the reachable set (28) for one ξ̈."""
    K, dF, v1, v2 = vertices(bound)
    Fn = F + dF + K * ts * xi_dot + 0.5 * K * ts * ts * xi_ddot + v1
    Fdn = K * xi_dot + K * ts * xi_ddot + v2
    return Fn, Fdn, K


def robust_acceleration_bounds(F: float, xi_dot: float, ts: float, bound: ForceBound,
                               lower_active: bool = True) -> tuple[float, float]:
    """(a_lo, a_hi): the penetration accelerations ξ̈ for which every vertex v of
    the reachable set satisfies Φ(π_{k+1}, F_max) ≤ max(0, Φ_v(π_k, F_max))
    (a ≤ a_hi) and, when ``lower_active``, the same for F_min (a ≥ a_lo;
    −inf otherwise).

    Derivation: with w = Ḟ_{k+1} = K(ξ̇ + Ts·a) + v₂ the next force is
    F_{k+1} = F + ΔF + v₁ + ½·K·Ts·ξ̇ − ½·Ts·v₂ + ½·Ts·w, so each condition is
    ½·Ts·w + max(w, 0)²/(2Kγ) ≤ c, monotone in w, solved in closed form.
    """
    K, dF, v1, v2 = vertices(bound)
    cap = K * bound.gamma
    base = F + dF + v1 + 0.5 * K * ts * xi_dot - 0.5 * ts * v2
    # current invariance functions of the vertices (30), (31): a vertex that is
    # already outside may not get worse, but need not get back in one cycle
    Fv = F + dF
    toward = K * max(xi_dot, 0.0) ** 2 / (2.0 * bound.gamma)
    away = K * min(xi_dot, 0.0) ** 2 / (2.0 * bound.gamma)
    over_hi = np.maximum(0.0, Fv + toward - bound.f_max)
    w_hi = max_next_rate(bound.f_max - base + over_hi, cap, ts)
    keep_hi = max(float(((w_hi - v2 - K * xi_dot) / (K * ts)).min()), -bound.gamma)  # not worse
    a_hi = keep_hi
    if np.count_nonzero(over_hi > 0.0):
        # a vertex outside (on or beyond the boundary): the paper's rule (32),
        # (37), retreat at γx, so a state that entered from outside (a skill
        # switching at the bound) is brought back in
        a_hi = min(a_hi, -bound.gamma)
    if not lower_active:
        return -math.inf, a_hi - ROW_MARGIN
    over_lo = np.maximum(0.0, bound.f_min - Fv + away)
    w_lo = -max_next_rate(base - bound.f_min + over_lo, cap, ts)
    keep_lo = min(float(((w_lo - v2 - K * xi_dot) / (K * ts)).max()), bound.gamma)
    a_lo = keep_lo
    if np.count_nonzero(over_lo > 0.0):
        a_lo = max(a_lo, bound.gamma)
    if keep_lo <= keep_hi:
        # the two sides' "not worse" agree: a retreat forced on one side yields to the other's, so
        # neither side's vertices get worse (a retreat from a noisy F_max vertex while the force falls
        # fast drove the true state out of the F_min set)
        a_hi = max(a_hi, keep_lo)
        a_lo = min(a_lo, keep_hi)
    a_hi -= ROW_MARGIN
    a_lo += ROW_MARGIN
    if a_lo > a_hi:
        # both sides retreat (a state outside both), or their "not worse" conflict (a band narrow
        # for the uncertainty): the upper bound wins, a lost contact is recoverable, a broken part is not
        a_lo = a_hi
    return a_lo, a_hi
