"""The Franka driver's 1 kHz stream: quintic segments, braking, the jerk-limited tracker, the limit check."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.drivers.franka.interpolation import QuinticStream, RateLimiter
from forceskills.drivers.franka.limits import FR3, PANDA, ReferenceCheck

DT = 1e-3
floats = st.floats(-1.0, 1.0, allow_nan=False)


def _controller_path(rng: np.random.Generator, periods: int, N: int, a_max: float = 2.0):
    """(q, v) knots of a double integrator with piecewise-constant accelerations (paper (34))."""
    T = N * DT
    q, v = np.zeros(7), np.zeros(7)
    out = []
    for _ in range(periods):
        a = rng.uniform(-a_max, a_max, 7)
        q = q + v * T + 0.5 * a * T * T
        v = v + a * T
        out.append((q.copy(), v.copy(), a.copy()))
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.sampled_from([1, 2, 4, 8]))
def test_segments_reach_every_knot_with_continuous_velocity_and_acceleration(seed: int, N: int) -> None:
    s = QuinticStream(7, DT)
    s.reset(np.zeros(7))
    rng = np.random.default_rng(seed)
    a_prev = np.zeros(7)
    max_da = 0.0
    for q1, v1, a1 in _controller_path(rng, 30, N):
        s.plan(q1, v1, a1, N)
        for _ in range(N):
            s.step()
            max_da = max(max_da, float(np.abs(s.a - a_prev).max()))
            a_prev = s.a.copy()
        np.testing.assert_allclose(s.p, q1, atol=1e-12)
        np.testing.assert_allclose(s.v, v1, atol=1e-9)
        np.testing.assert_allclose(s.a, a1, atol=1e-6)
    # the acceleration changes by a bounded amount per tick: no jumps (the controller's own steps of
    # up to 4 rad/s² are spread over the segment)
    assert max_da < 4.0 * 2.0 * (2.0 if N == 1 else 1.0)


@settings(max_examples=40, deadline=None)
@given(v0=st.lists(floats, min_size=7, max_size=7), a0=st.lists(floats, min_size=7, max_size=7))
def test_brake_ends_at_rest_within_half_the_acceleration_limit(v0: list[float], a0: list[float]) -> None:
    s = QuinticStream(7, DT)
    s.reset(np.zeros(7))
    s.v[:] = v0
    s.a[:] = np.asarray(a0) * 3.0
    a_lim = np.array(FR3.a_max) * 0.5
    ticks = s.plan_brake(a_lim)
    peak = 0.0
    for _ in range(ticks):
        s.step()
        peak = max(peak, float(np.max(np.abs(s.a) / a_lim)))
    assert np.abs(s.v).max() < 1e-9 and np.abs(s.a).max() < 1e-6
    assert peak <= 1.0 + 1e-9


def test_coast_keeps_the_velocity_and_blends_the_acceleration_out() -> None:
    s = QuinticStream(7, DT)
    s.reset(np.zeros(7))
    s.v[:] = 0.1
    s.a[:] = 1.0
    s.plan_coast(4)
    for _ in range(4):
        s.step()
    np.testing.assert_allclose(s.v, 0.1 + 1.0 * 0.004 / 2, atol=1e-12)
    np.testing.assert_allclose(s.a, 0.0, atol=1e-9)


def _limiter() -> RateLimiter:
    return RateLimiter(np.array(FR3.v_max), np.array(FR3.a_max), np.array(FR3.j_max), DT)


def test_limiter_sends_a_smooth_stream_exactly() -> None:
    r = _limiter()
    r.reset(np.zeros(7))
    for k in range(1, 500):
        t = k * DT
        r.step(np.full(7, 0.05 * (1.0 - math.cos(4.0 * t))))
        assert r.deviation < 1e-12


@settings(max_examples=40, deadline=None)
@given(targets=st.lists(st.lists(st.floats(-0.05, 0.05, allow_nan=False), min_size=7, max_size=7),
                        min_size=1, max_size=6), hold=st.integers(1, 80))
def test_limiter_output_never_exceeds_velocity_acceleration_jerk(targets: list[list[float]], hold: int) -> None:
    """Whatever the input (steps, jumps), the finite differences of what is sent stay within the limits."""
    r = _limiter()
    r.reset(np.zeros(7))
    v_lim, a_lim, j_lim = (np.array(x) * (1 + 1e-9) for x in (FR3.v_max, FR3.a_max, FR3.j_max))
    p_prev, v_prev, a_prev = r.p.copy(), np.zeros(7), np.zeros(7)
    for tgt in targets:
        for _ in range(hold):
            r.step(np.asarray(tgt))
            v = (r.p - p_prev) / DT
            a = (v - v_prev) / DT
            j = (a - a_prev) / DT
            assert (np.abs(v) <= v_lim).all() and (np.abs(a) <= a_lim + 1e-6).all()
            assert (np.abs(j) <= j_lim + 1e-3).all()
            p_prev, v_prev, a_prev = r.p.copy(), v, a


def test_limiter_spreads_an_acceleration_step_and_returns_to_the_stream() -> None:
    r = _limiter()
    r.reset(np.zeros(7))
    p, v = np.zeros(7), np.zeros(7)
    devs = []
    for k in range(300):
        a = 8.0 if k < 100 else 0.0  # a step of 8 rad/s² (jerk 8000 rad/s³ at the tick)
        v = v + a * DT
        p = p + v * DT
        r.step(p)
        devs.append(r.deviation)
    assert r.saturated > 0
    assert max(devs) < 5e-4 and devs[-1] < 1e-6


@given(q=st.lists(st.one_of(st.floats(-4, 4), st.sampled_from([math.nan, math.inf, -math.inf])),
                  min_size=7, max_size=7))
def test_reference_check_refuses_non_finite_and_out_of_limit(q: list[float]) -> None:
    chk = ReferenceCheck(PANDA)
    qa = np.asarray(q)
    why = chk.position_velocity(qa, np.zeros(7))
    lo, hi = np.array(PANDA.q_min), np.array(PANDA.q_max)
    if not np.isfinite(qa).all():
        assert why == "non-finite reference"
    elif ((qa < lo) | (qa > hi)).any():
        i = int(np.argmax((qa < lo) | (qa > hi)))
        assert why.startswith(f"joint {i + 1} position")
    else:
        assert why == ""


def test_reference_check_names_the_velocity() -> None:
    chk = ReferenceCheck(FR3)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.7])
    v = np.zeros(7)
    v[4] = 6.0
    assert chk.position_velocity(q, v).startswith("joint 5 velocity 6.000")


# ---------------------------------------------------------------- the tracker at its limits (defect A)
REL = 1e-9  # float tolerance, relative: what the robot computes from positions of a few rad


def _wire_limiter(limits=FR3, scale: float = 0.95) -> RateLimiter:
    """The tracker as the 1 kHz loop builds it (95 % of the joint limits)."""
    return RateLimiter(np.array(limits.v_max) * scale, np.array(limits.a_max) * scale,
                       np.array(limits.j_max) * scale, DT)


class _Robot:
    """The finite differences of the positions sent, as the robot computes them; the largest share
    of each limit seen (1.0 = at the limit)."""

    def __init__(self, r: RateLimiter) -> None:
        self.r = r
        self.p = r.p.copy()
        self.v = np.zeros(r.p.shape[0])
        self.a = np.zeros(r.p.shape[0])
        self.worst = {"v": 0.0, "a": 0.0, "j": 0.0}

    def see(self) -> None:
        v = (self.r.p - self.p) / DT
        a = (v - self.v) / DT
        j = (a - self.a) / DT
        for k, x, lim in (("v", v, self.r.v_max), ("a", a, self.r.a_max), ("j", j, self.r.j_max)):
            self.worst[k] = max(self.worst[k], float(np.max(np.abs(x) / lim)))
        self.p, self.v, self.a = self.r.p.copy(), v, a

    def within(self) -> bool:
        return all(w <= 1.0 + REL for w in self.worst.values())


@st.composite
def _streams(draw):
    """Random streams: quintic segments to random targets (often far beyond the limits), position
    steps, one-tick spikes, holds."""
    seed = draw(st.integers(0, 2**31 - 1))
    parts = draw(st.lists(st.tuples(st.sampled_from(["quintic", "quintic", "step", "spike", "hold"]),
                                    st.floats(0.0, 3.0), st.floats(0.0, 6.0), st.integers(1, 120)),
                          min_size=1, max_size=8))
    return seed, parts


def _run_stream(r: RateLimiter, seed: int, parts) -> _Robot:
    rng = np.random.default_rng(seed)
    s = QuinticStream(7, DT)
    s.reset(np.zeros(7))
    r.reset(np.zeros(7))
    robot = _Robot(r)
    offset = np.zeros(7)
    for kind, q_scale, v_scale, ticks in parts:
        spike = np.zeros(7)
        if kind == "quintic":
            s.plan(rng.uniform(-q_scale, q_scale, 7), rng.uniform(-v_scale, v_scale, 7),
                   rng.uniform(-10 * v_scale, 10 * v_scale, 7), ticks)
        elif kind == "step":
            offset += rng.uniform(-0.1 * q_scale, 0.1 * q_scale, 7)
        elif kind == "spike":
            spike = rng.uniform(-0.1 * q_scale, 0.1 * q_scale, 7)
        for k in range(ticks):
            s.step()
            r.step(s.p + offset + (spike if k == 0 else 0.0))
            robot.see()
    return robot


@settings(max_examples=60, deadline=None)
@given(stream=_streams(), limits=st.sampled_from([FR3, PANDA]))
def test_limiter_keeps_every_tick_within_velocity_acceleration_jerk(stream, limits) -> None:
    """Whatever the stream (targets far beyond the limits, steps, spikes), the finite differences of
    the positions sent stay within v_max, a_max, j_max on every tick (float tolerance only)."""
    r = _wire_limiter(limits)
    robot = _run_stream(r, *stream)
    assert robot.within(), robot.worst


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.sampled_from([8, 16]), v_peak=st.floats(0.0, 2.3))
def test_limiter_sends_a_stream_within_the_limits_exactly(seed: int, N: int, v_peak: float) -> None:
    """Unsaturated and on the stream (a controller's path up to v_peak, close to the velocity limit):
    the stream's positions exactly, no tick cut."""
    rng = np.random.default_rng(seed)
    s = QuinticStream(7, DT)
    s.reset(np.zeros(7))
    r = _wire_limiter()
    r.reset(np.zeros(7))
    T = N * DT
    periods = 2 * max(10, math.ceil(v_peak / (3.0 * T)))
    bias = v_peak / (periods // 2 * T)  # up to about v_peak and back, at most 3 rad/s²
    q, v = np.zeros(7), np.zeros(7)
    for k in range(periods):
        a = (bias if k < periods // 2 else -bias) + rng.uniform(-0.5, 0.5, 7)
        q = q + v * T + 0.5 * a * T * T
        v = v + a * T
        s.plan(q, v, a, N)
        for _ in range(N):
            s.step()
            r.step(s.p)
            assert r.deviation < 1e-12
    assert r.saturated == 0


def test_limiter_reaches_the_velocity_limit_without_a_jerk_spike() -> None:
    """A ramp at 8 rad/s² into the velocity limit (2.489 rad/s, 95 % of the FR3's): the acceleration
    is brought to zero with the jerk limit (4750 rad/s³), not dropped in one tick."""
    r = _wire_limiter()
    r.reset(np.zeros(7))
    robot = _Robot(r)
    p, v = np.zeros(7), np.zeros(7)
    for k in range(900):
        a = 8.0 if k < 400 else (0.0 if k < 500 else -8.0)  # to 3.2 rad/s, hold, back to rest
        v = np.maximum(v + a * DT, 0.0) if a < 0 else v + a * DT
        p = p + v * DT
        r.step(p)
        robot.see()
    assert robot.worst["v"] > 1.0 - 1e-6  # it did reach the velocity limit
    assert robot.within(), robot.worst


# ---------------------------------------------------------------- braking near a position limit (defect B)
Q_MIN, Q_MAX = np.array(FR3.q_min), np.array(FR3.q_max)
A_LIM = np.array(FR3.a_max) * 0.95  # what the tracker lets through
J_LIM = np.array(FR3.j_max) * 0.95
A_BRAKE = np.array(FR3.a_max) * 0.5  # the loop's nominal brake


def _at(q: np.ndarray, v: np.ndarray, a: np.ndarray | None = None) -> QuinticStream:
    s = QuinticStream(7, DT)
    s.reset(q)
    s.v[:] = v
    if a is not None:
        s.a[:] = a
    return s


def _brake_samples(s: QuinticStream, **kw) -> tuple[int, np.ndarray]:
    ticks = s.plan_brake(A_BRAKE, **kw)
    ps = [s.p.copy()]
    for _ in range(ticks + 20):  # and some ticks at rest after the segment
        s.step()
        ps.append(s.p.copy())
    return ticks, np.array(ps)


def _differences(ps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(ps, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    return v, a, np.diff(a, axis=0) / DT


MID = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 2.5, 0.0])  # inside every FR3 joint range


def test_brake_far_from_the_limits_is_todays_plan() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        v, a = rng.uniform(-1.0, 1.0, 7), rng.uniform(-3.0, 3.0, 7)
        old, new = _at(MID, v, a), _at(MID, v, a)
        t_old, p_old = _brake_samples(old)
        t_new, p_new = _brake_samples(new, q_min=Q_MIN, q_max=Q_MAX, a_limit=A_LIM, j_limit=J_LIM)
        assert t_new == t_old
        assert np.array_equal(p_new, p_old)  # bit for bit
        assert new.brake_overrun == 0.0 and new.brake_joint == -1


def _near_limit(joint: int, v0: float, gap: float) -> QuinticStream:
    q = MID.copy()
    q[joint] = (Q_MAX[joint] - gap) if v0 > 0 else (Q_MIN[joint] + gap)
    v = np.zeros(7)
    v[joint] = v0
    return _at(q, v)


def test_brake_from_2_rad_s_near_the_limit_comes_to_rest_inside_it() -> None:
    """2 rad/s, 0.25 rad before q_max: today's plan rests 0.6 rad past it; the new one rests inside, at
    most a_max (what the tracker passes) and its jerk, and the tracker sends it as planned."""
    old = _near_limit(1, 2.0, 0.25)
    _, p_old = _brake_samples(old)
    assert p_old[-1, 1] > Q_MAX[1] + 0.5  # the defect: today's brake runs past the limit
    s = _near_limit(1, 2.0, 0.25)
    ticks, ps = _brake_samples(s, q_min=Q_MIN, q_max=Q_MAX, a_limit=A_LIM, j_limit=J_LIM)
    v, a, j = _differences(ps)
    assert (ps[:, 1] <= Q_MAX[1]).all() and ps[-1, 1] > Q_MAX[1] - 0.01  # rests inside, close to it
    assert np.abs(v[-20:]).max() < 1e-9 and np.abs(a[-20:]).max() < 1e-6  # at rest
    assert (np.abs(a) <= A_LIM * (1 + REL)).all() and (np.abs(j) <= J_LIM * (1 + REL)).all()
    assert s.brake_overrun == 0.0 and s.brake_joint == -1
    t_old, _ = _brake_samples(_near_limit(1, 2.0, 0.25))
    assert ticks == t_old  # the segment: until every joint is at rest (the others keep today's plan)
    moving = np.flatnonzero(np.abs(v[:, 1]) > 1e-12)
    assert (moving[-1] + 1) * DT < 0.4  # the joint itself: shorter than today's 1.2 s
    # through the tracker, at speed when the brake comes (a ramp to 2 rad/s first): sent as planned
    q0 = MID.copy()
    q0[1] = Q_MAX[1] - 0.25 - 1.0
    s = _at(q0, np.zeros(7))
    r = _wire_limiter()
    r.reset(q0)
    robot = _Robot(r)
    q1, v1 = q0.copy(), np.zeros(7)
    q1[1] += 1.0
    v1[1] = 2.0
    s.plan(q1, v1, None, 1000)
    for _ in range(1000):
        s.step()
        r.step(s.p)
        robot.see()
    s.plan_brake(A_BRAKE, q_min=Q_MIN, q_max=Q_MAX, a_limit=A_LIM, j_limit=J_LIM)
    for _ in range(ticks):
        s.step()
        r.step(s.p)
        robot.see()
        assert r.deviation < 1e-9 and r.p[1] <= Q_MAX[1]
    assert robot.within(), robot.worst


def test_brake_near_a_limit_properties() -> None:
    """Either direction, a joint at speed near its limit, some acceleration: at rest within the limit
    when that is possible within a_max; |a| ≤ a_max, |jerk| ≤ j_max; never a velocity step."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        joint = int(rng.integers(0, 7))
        v0 = rng.uniform(0.05, 2.4) * rng.choice([-1.0, 1.0])
        gap = rng.uniform(0.0, 0.6)
        s = _near_limit(joint, v0, gap)
        w0 = rng.uniform(-8.0, 8.0)
        s.a[joint] = w0
        ticks, ps = _brake_samples(s, q_min=Q_MIN, q_max=Q_MAX, a_limit=A_LIM, j_limit=J_LIM)
        v, a, j = _differences(ps)
        assert (np.abs(a[:, joint]) <= A_LIM[joint] * (1 + REL)).all()
        assert (np.abs(j[:, joint]) <= J_LIM[joint] * (1 + REL)).all()
        assert np.abs(v[-20:]).max() < 1e-9
        past = max(float((ps[:, joint] - Q_MAX[joint]).max()), float((Q_MIN[joint] - ps[:, joint]).max()))
        if s.brake_joint == -1:
            assert past <= 0.0
        else:
            assert s.brake_joint == joint and abs(s.brake_overrun - past) < 1e-6
            # not possible within a_max: a stop at a_max (a ramp at the jerk limit from the present
            # acceleration, then a_max held, then the ramp out) would need more than the gap
            A, J = A_LIM[joint], J_LIM[joint]
            u, w = abs(v0), max(math.copysign(1.0, v0) * w0, 0.0)
            u_ramp = u + w * w / (2.0 * J)  # after the ramp of w to 0
            assert gap < u_ramp * u_ramp / (2.0 * A) + u_ramp * (w + A) / J
            assert np.abs(a[:, joint]).max() > 0.999 * A  # and it brakes at a_max


def test_brake_that_cannot_stop_in_time_brakes_at_a_max_and_says_so() -> None:
    """2 rad/s, 0.1 rad before q_max: at 9.5 rad/s² it needs 0.21 rad. It brakes at a_max (no velocity
    step) and reports the joint and how far past the limit it will rest."""
    s = _near_limit(0, 2.0, 0.1)
    ticks, ps = _brake_samples(s, q_min=Q_MIN, q_max=Q_MAX, a_limit=A_LIM, j_limit=J_LIM)
    v, a, j = _differences(ps)
    assert s.brake_joint == 0
    past = ps[-1, 0] - Q_MAX[0]
    assert abs(s.brake_overrun - past) < 1e-9
    least = 2.0**2 / (2 * A_LIM[0])  # constant a_max from the first instant
    assert 0.0 < past - (least - 0.1) < 2.0 * A_LIM[0] / J_LIM[0]  # only the jerk ramps more
    assert np.abs(a[:, 0]).max() > A_LIM[0] * 0.999 and (np.abs(a) <= A_LIM * (1 + REL)).all()
    assert (np.abs(j[:, 0]) <= J_LIM[0] * (1 + REL)).all()
    assert np.abs(v[-20:]).max() < 1e-9
