"""Unit tests per equation group of the reactive force controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forceskills.control.admittance import AdmittanceFilter
from forceskills.control.commands import ForceBound
from forceskills.control.cost import tracking_cost, tracking_cost_value
from forceskills.control.force_bounds import (
    ROW_MARGIN,
    phi_max,
    phi_min,
    reachable_vertices,
    robust_acceleration_bounds,
    vertices,
)
from forceskills.control.joint_limits import joint_acceleration_bounds
from forceskills.control.prediction import integrate, predict_task
from forceskills.errors import ConfigError
from forceskills.robots.loader import load_robot
from forceskills.tasks.pose import COMPONENTS, PoseTask

TS = 0.004


# ------------------------------------------------------------ prediction (2), (4)
def test_double_integrator() -> None:
    q, v, u = np.array([0.1, -0.2]), np.array([1.0, 0.5]), np.array([2.0, -4.0])
    qn, vn = integrate(q, v, u, TS)
    assert np.allclose(qn, q + TS * v + 0.5 * TS**2 * u)
    assert np.allclose(vn, v + TS * u)


def test_task_prediction_is_second_order_accurate() -> None:
    robot = load_robot("panda")
    task = PoseTask(robot, "tcp", None, COMPONENTS)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.random_configuration(rng, 0.3)
        v = rng.normal(size=7)
        u = rng.normal(size=7) * 5
        st = task.evaluate(q, v)
        x, xd, J, a = st.x.copy(), st.xdot.copy(), st.J.copy(), st.dJdq.copy()
        errs = []
        for ts in (4e-3, 2e-3):
            xp, vp = predict_task(x, xd, J, a, u, ts)
            qn, vn = integrate(q, v, u, ts)
            st2 = task.evaluate(qn, vn)
            errs.append((np.abs(st2.x - xp).max(), np.abs(st2.xdot - vp).max()))
        # position error O(Ts^3), velocity error O(Ts^2)
        assert errs[1][0] < errs[0][0] / 6 and errs[1][1] < errs[0][1] / 3


# ------------------------------------------------------------------- cost (8)
def test_cost_assembly_matches_brute_force() -> None:
    rng = np.random.default_rng(1)
    m, n = 5, 7
    J = rng.normal(size=(m, n))
    c_p, c_v = rng.normal(size=m) * 1e-3, rng.normal(size=m) * 1e-2
    qp, qv, qpv = rng.uniform(1, 1e4, m), rng.uniform(0.1, 10, m), rng.uniform(0, 1, m)
    gp, gv = rng.normal(size=m), rng.normal(size=m)
    H, f = np.zeros((n, n)), np.zeros(n)
    tracking_cost(J, c_p, c_v, qp, qv, qpv, gp, gv, TS, H, f)

    def L(u: np.ndarray) -> float:
        e = c_p + 0.5 * TS**2 * J @ u
        ed = c_v + TS * J @ u
        return tracking_cost_value(e, ed, qp, qv, qpv, gp, gv)

    L0 = L(np.zeros(n))
    for _ in range(10):
        u = rng.normal(size=n) * 10
        quad = 0.5 * u @ H @ u + f @ u
        assert L(u) - L0 == pytest.approx(TS**2 * quad, rel=1e-9, abs=1e-15)


def test_the_slack_weight_is_weighed_against_the_cost_over_ts_squared() -> None:
    """The decision of docs/controller.md ("Soft bounds"): stage 1 minimises L/Ts² + ρε², i.e. the
    paper's (39) L + ρ_p ε² with ρ_p = Ts²·ρ. A soft row g·u ≤ h that the cost's optimum violates: the
    QP's slack is the KKT solution of L + Ts²ρε² (the paper's with ρ itself is 1/Ts² times stiffer)."""
    from forceskills.control.qp import TwoStageQP

    rng = np.random.default_rng(5)
    n = m = 2
    J = rng.normal(size=(m, n))
    qp, qv, qpv = np.full(m, 1.0), np.full(m, 0.1), np.zeros(m)
    c_p, c_v = np.zeros(m), np.array([-0.05, 0.02])  # the reference runs ahead: u* ≠ 0
    H, f = np.zeros((n, n)), np.zeros(n)
    tracking_cost(J, c_p, c_v, qp, qv, qpv, np.zeros(m), np.zeros(m), TS, H, f)
    u_free = np.linalg.solve(H, -f)
    g = rng.normal(size=n)
    h = float(g @ u_free) - 1.0  # the free optimum violates the row by 1
    rho = 3.0
    tq = TwoStageQP(n)
    big = np.full(n, 1e6)
    u, eps, r = tq.stage1(H, f, -big, big, g[None, :], np.array([h]), np.array([True]), np.array([rho]))
    assert r.ok and eps.shape == (1,)

    def kkt(Hl: np.ndarray, fl: np.ndarray, w: float) -> float:  # min ½uᵀHu + fᵀu + wε², g·u − ε = h
        A = np.zeros((n + 2, n + 2))
        A[:n, :n] = Hl
        A[n, n] = 2.0 * w
        A[:n, n + 1] = g
        A[n, n + 1] = -1.0
        A[n + 1, :n] = g
        A[n + 1, n] = -1.0
        return float(np.linalg.solve(A, np.r_[-fl, 0.0, h])[n])

    paper_scaled = kkt(TS**2 * H, TS**2 * f, TS**2 * rho)  # L + (Ts²ρ) ε²
    assert eps[0] == pytest.approx(paper_scaled, rel=1e-6)
    assert eps[0] > 0.0
    assert kkt(TS**2 * H, TS**2 * f, rho) < 1e-3 * eps[0]  # ρ as the paper's would be far stiffer


# --------------------------------------------------------- admittance (13)-(15)
def test_admittance_step_by_hand() -> None:
    adm = AdmittanceFilter(2)
    adm.configure(0, 0.2, 15.0)
    adm.dxdot[0] = 0.01
    mu = np.array([1.0, 5.0])
    x_gen, v_gen = np.array([0.3, 0.4]), np.array([0.0, 0.1])
    xr, vr = np.zeros(2), np.zeros(2)
    adm.modified_references(x_gen, v_gen, mu, TS, xr, vr)
    a = (1.0 - 15.0 * 0.01) / 0.2  # (13)
    assert xr[0] == pytest.approx(0.3 + TS * 0.01 + 0.5 * TS**2 * a)  # (33d)
    assert vr[0] == pytest.approx(0.0 + 0.01 + TS * a)  # (33e)
    assert xr[1] == 0.4 and vr[1] == 0.1  # not compliant: reference untouched
    adm.update(np.array([vr[0], 0.3]), v_gen)  # (35)
    assert adm.dxdot[0] == pytest.approx(0.01 + TS * a) and adm.dxdot[1] == 0.0


def test_admittance_steady_velocity_is_force_over_damping() -> None:
    adm = AdmittanceFilter(1)
    adm.configure(0, 0.5, 40.0)
    xr, vr = np.zeros(1), np.zeros(1)
    for _ in range(5000):
        adm.modified_references(np.zeros(1), np.zeros(1), np.array([2.0]), TS, xr, vr)
        adm.update(vr, np.zeros(1))  # references realised exactly
    assert adm.dxdot[0] == pytest.approx(2.0 / 40.0, rel=1e-9)


# ------------------------------------------------------- joint limits (5)-(7)
def _viable(q: float, v: float, qmin: float, qmax: float, vmax: float, amax: float) -> bool:
    """Inside the set: the joint can stop before each limit it moves toward, and it is within both limits
    (q̇·|q̇| alone admitted q > q_max moving away fast; issue 15's stop 30)."""
    up = q + max(v, 0.0) ** 2 / (2 * amax)
    down = q - min(v, 0.0) ** 2 / (2 * amax)
    return qmin - 1e-12 <= down and up <= qmax + 1e-12 and abs(v) <= vmax + 1e-12


@pytest.mark.parametrize("near", [False, True])
def test_joint_bounds_against_brute_force(near: bool) -> None:
    """Random states, and (``near``) states within 1e-4 rad of a limit moving away from it at up to
    0.1 rad/s, where a braking distance taken as q̇·|q̇| would let the next q cross the limit."""
    rng = np.random.default_rng(2)
    qmin, qmax, vmax, amax = -1.0, 1.2, 2.0, 10.0
    checked = 0
    for _ in range(300):
        q = rng.uniform(qmin, qmax)
        v = rng.uniform(-vmax, vmax)
        if near:
            side = rng.choice([-1.0, 1.0])
            q = (qmax if side > 0 else qmin) - side * rng.uniform(0.0, 1e-4)
            v = -side * rng.uniform(0.0, 0.1)
        if not _viable(q, v, qmin, qmax, vmax, amax):
            continue
        lo, hi = joint_acceleration_bounds(np.array([q]), np.array([v]), np.array([qmin]), np.array([qmax]),
                                           np.array([vmax]), np.array([amax]), TS)
        us = np.linspace(-amax, amax, 4001)
        ok = np.array([_viable(q + TS * v + 0.5 * TS**2 * u, v + TS * u, qmin, qmax, vmax, amax) for u in us])
        assert ok.any()
        # the viable inputs form the interval [lo, hi] (up to the grid step)
        step = us[1] - us[0]
        assert us[ok].min() == pytest.approx(lo[0], abs=step) and us[ok].max() == pytest.approx(hi[0], abs=step)
        checked += 1
    assert checked > 100


def test_joint_bound_on_the_boundary_is_minus_amax() -> None:
    # Φ = 0: braking at a_max is the only admissible input (the paper's -γ with γ = a_max)
    amax, v = 10.0, 1.5
    q = 1.0 - v * v / (2 * amax)
    lo, hi = joint_acceleration_bounds(np.array([q]), np.array([v]), np.array([-1.0]), np.array([1.0]),
                                       np.array([3.0]), np.array([amax]), TS)
    assert hi[0] == pytest.approx(-amax, abs=1e-9)


def test_joint_bounds_recover_from_outside() -> None:
    qmin, qmax, vmax, amax = np.array([-1.0]), np.array([1.0]), np.array([2.0]), np.array([10.0])
    for q0, v0 in ((1.3, 0.5), (-1.5, -2.5), (0.0, 3.0)):
        q, v = np.array([q0]), np.array([v0])
        for _ in range(2000):
            lo, hi = joint_acceleration_bounds(q, v, qmin, qmax, vmax, amax, TS)
            assert lo[0] <= hi[0] and -amax[0] - 1e-12 <= lo[0] and hi[0] <= amax[0] + 1e-12
            u = hi if q0 > 0 else lo  # push toward the violated side as hard as allowed
            q, v = integrate(q, v, u, TS)
        assert qmin[0] - 1e-9 <= q[0] <= qmax[0] + 1e-9 and abs(v[0]) <= vmax[0] + 1e-9


# ---------------------------------------------------- force bounds (28)-(32), (37)
def test_invariance_functions_by_hand() -> None:
    assert phi_max(0.4, -1.0, 0.5, 10.0) == pytest.approx(-0.1)
    assert phi_max(0.4, 1.0, 0.5, 10.0) == pytest.approx(0.4 + 1 / 20 - 0.5)
    assert phi_min(0.3, 1.0, 0.2, 10.0) == pytest.approx(-0.1)
    assert phi_min(0.3, -1.0, 0.2, 10.0) == pytest.approx(-0.3 + 1 / 20 + 0.2)


BOUND = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=1, gamma=0.05, noise=0.02, model_error=(0.01, 0.5))


def test_vertices_of_the_uncertainty_box() -> None:
    K, dF, v1, v2 = vertices(BOUND)
    assert len(K) == 16
    corners = set(zip(K, dF, v1, v2))
    assert len(corners) == 16 and (1300.0, -0.02, -0.01, -0.5) in corners and (1600.0, 0.02, 0.01, 0.5) in corners


def _excess(F: float, xd: float, a: float, bound: ForceBound, upper: bool) -> float:
    """max over the vertices of Φ(π_{k+1}) − max(0, Φ(π_k)): ≤ 0 where admissible."""
    Fn, Fdn, K = reachable_vertices(F, xd, a, TS, bound)
    Kv, dF, _, _ = vertices(bound)
    f = phi_max if upper else phi_min
    lim = bound.f_max if upper else bound.f_min
    out = -np.inf
    for x, y, k, d in zip(Fn, Fdn, K, dF):
        now = f(F + float(d), float(k) * xd, lim, float(k) * bound.gamma)
        out = max(out, f(float(x), float(y), lim, float(k) * bound.gamma) - max(0.0, now))
    return out


def _true_phi_next(F: float, xd: float, a: float, K: float, bound: ForceBound, upper: bool) -> float:
    Fn = F + K * (TS * xd + 0.5 * TS**2 * a)
    f = phi_max if upper else phi_min
    return f(Fn, K * (xd + TS * a), bound.f_max if upper else bound.f_min, K * bound.gamma)


NOISY = ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=1, gamma=0.05, noise=0.02)


def test_robust_bounds_against_vertices() -> None:
    rng = np.random.default_rng(3)
    n = 0
    for _ in range(300):
        F = rng.uniform(0.15, 0.55)
        xd = rng.uniform(-3e-4, 3e-4)
        a_lo, a_hi = robust_acceleration_bounds(F, xd, TS, BOUND)
        certain = F - BOUND.noise - BOUND.model_error[0] > BOUND.f_max  # truth surely above F_max
        if not certain:  # braking at γ is admissible unless the truth is surely outside
            assert a_hi >= -BOUND.gamma - ROW_MARGIN and a_lo <= BOUND.gamma + ROW_MARGIN
        if a_lo > a_hi:
            continue
        n += 1
        if a_hi > -BOUND.gamma:
            # at a_hi every vertex satisfies its condition, just above it one does not
            assert _excess(F, xd, a_hi, BOUND, True) <= 1e-9
            assert _excess(F, xd, a_hi + ROW_MARGIN + 1e-3, BOUND, True) > 0
        if a_lo < BOUND.gamma:
            assert _excess(F, xd, a_lo, BOUND, False) <= 1e-9
            assert _excess(F, xd, a_lo - ROW_MARGIN - 1e-3, BOUND, False) > 0
    assert n > 100


def test_true_state_stays_invariant_under_bounded_noise() -> None:
    """Brute force: for a true state inside the set, any true K in the interval,
    any measurement within the noise box, every admissible ξ̈ keeps the true
    next state inside (the robust invariance the bound is for)."""
    rng = np.random.default_rng(4)
    b = NOISY
    checked = 0
    for _ in range(3000):
        K = rng.uniform(b.k_min, b.k_max)
        F = rng.uniform(b.f_min, b.f_max)
        xd = rng.uniform(-4e-4, 4e-4)
        if (phi_max(F, K * xd, b.f_max, K * b.gamma) > 0 or phi_min(F, K * xd, b.f_min, K * b.gamma) > 0):
            continue  # only true states inside the invariant set
        meas = F + rng.uniform(-b.noise, b.noise)
        a_lo, a_hi = robust_acceleration_bounds(meas, xd, TS, b)
        if a_lo > a_hi:
            continue
        for a in (a_lo, a_hi, 0.5 * (a_lo + a_hi)):
            assert _true_phi_next(F, xd, a, K, b, True) <= 1e-9
            assert _true_phi_next(F, xd, a, K, b, False) <= 1e-9
        checked += 1
    assert checked > 500


@pytest.mark.parametrize("bound", [NOISY, ForceBound(0.2, 0.5, 1300.0, 1600.0, direction=1, gamma=0.05, noise=0.03,
                                                  model_error=(2e-4, 0.0))])
def test_a_retreat_forced_by_a_noisy_vertex_keeps_the_lower_bound(bound: ForceBound) -> None:
    """Brute force at the speeds a force that falls fast has (up to 10 mm/s, the retreat after a press):
    a true state inside both sets stays inside both, for the compiled bound the controller uses and the
    reference alike. The retreat at γx that a vertex above F_max forces (32) yielded to nothing: with
    the force already falling it drove a vertex of the F_min side out, "the upper bound wins" set
    ξ̈ = −γx, and the true state left the F_min set (issue 15's stop 30: 34 of 20 000 draws, the true
    force 0.185 N against F_min = 0.2 N on the kinematic plant)."""
    from forceskills.control.force_bounds import vertices
    from forceskills.control.kernels import robust_bounds

    K_, dF_, v1_, v2_ = vertices(bound)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(20000):
        K = rng.uniform(bound.k_min, bound.k_max)
        F = rng.uniform(bound.f_min, bound.f_max)
        xd = rng.uniform(-1e-2, 1e-2)
        if (phi_max(F, K * xd, bound.f_max, K * bound.gamma) > 0
                or phi_min(F, K * xd, bound.f_min, K * bound.gamma) > 0):
            continue  # only true states inside both sets
        meas = F + rng.uniform(-bound.noise, bound.noise)
        ref = robust_acceleration_bounds(meas, xd, TS, bound)
        a_lo, a_hi = robust_bounds(meas, xd, TS, K_, dF_, v1_, v2_, bound.f_min, bound.f_max, bound.gamma, True,
                                   ROW_MARGIN)
        assert (a_lo, a_hi) == pytest.approx(ref, rel=1e-12, abs=1e-12)
        assert a_lo <= a_hi
        for a in (a_lo, a_hi, 0.5 * (a_lo + a_hi)):
            assert _true_phi_next(F, xd, a, K, bound, True) <= 1e-9, (F, xd, K, meas, a)
            assert _true_phi_next(F, xd, a, K, bound, False) <= 1e-9, (F, xd, K, meas, a)
        checked += 1
    assert checked > 5000


def test_robust_bound_on_the_boundary_is_minus_gamma() -> None:
    # noise-free, exact stiffness: the state with Φ(π, F_max) = 0 gets exactly ξ̈ <= -γ (37)
    b = ForceBound(0.2, 0.5, 1500.0, 1500.0, gamma=0.05)
    xd = 3e-3
    F = b.f_max - 1500.0 * xd**2 / (2 * b.gamma)
    assert phi_max(F, 1500.0 * xd, b.f_max, 1500.0 * b.gamma) == pytest.approx(0.0, abs=1e-12)
    _, a_hi = robust_acceleration_bounds(F, xd, TS, b, lower_active=False)
    assert a_hi + ROW_MARGIN == pytest.approx(-b.gamma, rel=1e-9)
    F2 = b.f_min + 1500.0 * xd**2 / (2 * b.gamma)
    a_lo, _ = robust_acceleration_bounds(F2, -xd, TS, b)
    assert a_lo - ROW_MARGIN == pytest.approx(b.gamma, rel=1e-9)


def test_a_vertex_outside_retreats_at_gamma() -> None:
    """The paper's rule (32), (37): a vertex on or beyond F_max gives ξ̈ ≤ −γx,
    for a certain over-force and for a noisy vertex alike; inside, the row is loose."""
    b = ForceBound(0.2, 0.5, 1300.0, 1600.0, gamma=0.05, noise=0.02)
    _, a_hi = robust_acceleration_bounds(0.6, 0.0, TS, b)
    assert a_hi == pytest.approx(-b.gamma - ROW_MARGIN)
    _, a_hi2 = robust_acceleration_bounds(0.49, 0.0, TS, b)  # the +0.02 N vertex is outside
    assert a_hi2 == pytest.approx(-b.gamma - ROW_MARGIN)
    _, a_hi3 = robust_acceleration_bounds(0.40, 0.0, TS, b)  # every vertex inside
    assert a_hi3 > 0.0


def test_conflicting_bounds_let_the_upper_one_win() -> None:
    b = ForceBound(0.2, 0.5, 1300.0, 1600.0, gamma=0.05, noise=0.1)
    a_lo, a_hi = robust_acceleration_bounds(0.35, 0.0, TS, b)  # both ±0.1 N... 0.45 and 0.25: inside
    assert a_lo <= a_hi
    a_lo, a_hi = robust_acceleration_bounds(0.35, 2e-3, TS, b)  # approaching fast: upper outside
    assert a_lo <= a_hi and a_hi <= -b.gamma


@pytest.mark.parametrize(
    "kwargs",
    [dict(f_min=0.5, f_max=0.2), dict(k_min=0.0), dict(k_min=2000.0), dict(direction=2), dict(gamma=0.0),
     dict(noise=0.2), dict(soft=-1.0), dict(soft=1.0e7)],
)
def test_force_bound_validation(kwargs: dict) -> None:
    base = dict(f_min=0.2, f_max=0.5, k_min=1300.0, k_max=1600.0)
    base.update(kwargs)
    with pytest.raises(ConfigError):
        ForceBound(**base)  # type: ignore[arg-type]


def test_force_state_update_matches_spring() -> None:
    # (24)-(25) in the pressing-positive convention: F_{k+1} of the spring after one step of ξ̈
    K, F, xd, a = 1450.0, 0.3, 1e-3, -0.02
    b = ForceBound(0.0, 10.0, K, K)
    Fn, Fdn, _ = reachable_vertices(F, xd, a, TS, b)
    assert np.allclose(Fn, F + K * (TS * xd + 0.5 * TS**2 * a))
    assert np.allclose(Fdn, K * (xd + TS * a))
    assert math.isclose(float(Fn[0]), F + K * (TS * xd + 0.5 * TS**2 * a))


def test_vertices_bound_the_reachable_set() -> None:
    """(28): Φ is convex in π and the reachable set is the image of the box, so
    random points of the box never exceed the worst vertex."""
    rng = np.random.default_rng(6)
    b = BOUND
    for _ in range(100):
        F, xd, a = rng.uniform(0.2, 0.5), rng.uniform(-3e-4, 3e-4), rng.uniform(-0.1, 0.1)
        Fn, Fdn, K = reachable_vertices(F, xd, a, TS, b)
        worst_hi = max(phi_max(x, y, b.f_max, k * b.gamma) for x, y, k in zip(Fn, Fdn, K))
        worst_lo = max(phi_min(x, y, b.f_min, k * b.gamma) for x, y, k in zip(Fn, Fdn, K))
        Ks = rng.uniform(b.k_min, b.k_max, 300)
        dF = rng.uniform(-b.noise, b.noise, 300)
        v1 = rng.uniform(-b.model_error[0], b.model_error[0], 300)
        v2 = rng.uniform(-b.model_error[1], b.model_error[1], 300)
        Fs = F + dF + Ks * TS * xd + 0.5 * Ks * TS**2 * a + v1
        Fds = Ks * xd + Ks * TS * a + v2
        # each sample with its own braking capacity K·γ: Φ is jointly convex in (K, ΔF, v) (Ḟ²/K is
        # a perspective), so the vertices bound it (the comment here said K_min·γ, the code used
        # K_max·γ, the least conservative capacity)
        for x, y, k in zip(Fs, Fds, Ks):
            assert phi_max(x, y, b.f_max, k * b.gamma) <= worst_hi + 1e-12
            assert phi_min(x, y, b.f_min, k * b.gamma) <= worst_lo + 1e-12
