"""1 kHz joint references from the controller's period references, continuous in q, q̇ and q̈.

The robot's joint motion generator takes one position per millisecond and
rejects a stream whose velocity or acceleration jumps
(``joint_motion_generator_*_discontinuity``). The controller gives, once per
period T = N ms, the reference (q_{k+1}, q̇_{k+1}) for the end of its period;
its own motion model over the period is the double integrator with the
constant acceleration a_k = (q̇_{k+1} − q̇_k)/T (paper (34)).

Each period becomes one quintic segment per joint from the stream's present
state (p, v, a) to (q_{k+1}, q̇_{k+1}, a_k) over the segment's ticks: the
end values of one segment are the start values of the next, so position,
velocity and acceleration are continuous at every tick (the jerk is bounded
and checked, :mod:`~forceskills.drivers.franka.limits`). Positions and
velocities reach the controller's exactly at its knots.

Without a new reference the stream *coasts* (a segment to constant velocity,
the acceleration blended to zero) and, on request, *brakes*: a segment to
rest whose velocity falls as a smoothstep, peak deceleration 1.5 |v₀|/T_b.
Given the position limits, a joint whose smoothstep would pass one stops alone
with the jerk-limited stop at the lowest deceleration (up to the acceleration
limit) that rests inside it, or at the limit and reported when none can
(:meth:`QuinticStream.plan_brake`). All arrays are preallocated; one
:meth:`QuinticStream.step` costs a few microseconds.
"""

from __future__ import annotations

import math

import numpy as np


class QuinticStream:
    """A stream of 1 kHz samples (p, v, a) built of quintic segments (``n`` joints, tick ``dt`` s)."""

    def __init__(self, n: int, dt: float) -> None:
        self.n = n
        self.dt = float(dt)
        #: the last sample (position, velocity, acceleration)
        self.p = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        #: the sample before it (for the jerk)
        self.a_prev = np.zeros(n)
        self.jerk = np.zeros(n)
        self._c = np.zeros((6, n))  # c0..c5
        self._h = np.zeros(n)
        self._t1 = np.zeros(n)
        self._t2 = np.zeros(n)
        self._q1 = np.zeros(n)
        self._v1 = np.zeros(n)
        self.s = 0.0  # time into the segment (s)
        self.T = 0.0  # the segment's duration (s)
        self.ticks_left = 0
        self._Tq = 0.0  # the quintic's own duration (≤ T; the quintic holds its end after it)
        # per-joint stops of a brake near a position limit (plan_brake): three phases of constant
        # jerk each, from their start velocity/acceleration, for the joints in _stop
        self._stop = np.zeros(n, dtype=bool)
        self._stopping = False
        self._sp0 = np.zeros(n)
        self._st0 = np.zeros((3, n))  # phase start times
        self._sd = np.zeros((3, n))  # phase durations
        self._sv = np.zeros((3, n))  # velocity, acceleration at the phase start, jerk
        self._sa = np.zeros((3, n))
        self._sj = np.zeros((3, n))
        self._sx = np.zeros((3, n))  # scratch
        self._hi = np.zeros(n)
        self._lo = np.zeros(n)
        #: after plan_brake with position limits: the joint (0-based) planned to rest farthest past a
        #: limit because a_limit cannot stop it in time (-1: none) and how far past (rad, 0.0: none)
        self.brake_joint = -1
        self.brake_overrun = 0.0

    # ------------------------------------------------------------------ planning
    def reset(self, q: np.ndarray) -> None:
        """At rest at ``q`` (no segment)."""
        self.p[:] = q
        self.v[:] = 0.0
        self.a[:] = 0.0
        self.a_prev[:] = 0.0
        self.jerk[:] = 0.0
        self.ticks_left = 0
        self.s = self.T = self._Tq = 0.0
        self._stopping = False

    @property
    def done(self) -> bool:
        """True when the present segment has no samples left."""
        return self.ticks_left <= 0

    def plan(self, q1: np.ndarray, v1: np.ndarray, a1: np.ndarray | None, ticks: int) -> None:
        """A segment from the present sample to (q1, v1, a1) over ``ticks`` ticks (a1 None: 0)."""
        T = ticks * self.dt
        c, h, t1, t2 = self._c, self._h, self._t1, self._t2
        p0, v0, a0 = self.p, self.v, self.a
        np.subtract(q1, p0, out=h)
        c[0] = p0
        c[1] = v0
        np.multiply(a0, 0.5, out=c[2])
        T2, T3, T4, T5 = T * T, T**3, T**4, T**5
        # c3 = (20h − (8v1 + 12v0)T − (3a0 − a1)T²) / 2T³
        np.multiply(h, 20.0, out=c[3])
        np.multiply(v1, 8.0 * T, out=t1)
        np.multiply(v0, 12.0 * T, out=t2)
        t1 += t2
        c[3] -= t1
        np.multiply(a0, 3.0 * T2, out=t1)
        if a1 is not None:
            np.multiply(a1, T2, out=t2)
            t1 -= t2
        c[3] -= t1
        c[3] /= 2.0 * T3
        # c4 = (−30h + (14v1 + 16v0)T + (3a0 − 2a1)T²) / 2T⁴
        np.multiply(h, -30.0, out=c[4])
        np.multiply(v1, 14.0 * T, out=t1)
        np.multiply(v0, 16.0 * T, out=t2)
        t1 += t2
        c[4] += t1
        np.multiply(a0, 3.0 * T2, out=t1)
        if a1 is not None:
            np.multiply(a1, 2.0 * T2, out=t2)
            t1 -= t2
        c[4] += t1
        c[4] /= 2.0 * T4
        # c5 = (12h − 6(v1 + v0)T − (a0 − a1)T²) / 2T⁵
        np.multiply(h, 12.0, out=c[5])
        np.add(v1, v0, out=t1)
        t1 *= 6.0 * T
        c[5] -= t1
        np.multiply(a0, T2, out=t1)
        if a1 is not None:
            np.multiply(a1, T2, out=t2)
            t1 -= t2
        c[5] -= t1
        c[5] /= 2.0 * T5
        self.s = 0.0
        self.T = self._Tq = T
        self.ticks_left = int(ticks)
        self._stopping = False

    def plan_coast(self, ticks: int) -> None:
        """Constant velocity from here on: the acceleration vanishes (about linearly) over ``ticks``,
        to v1 = v + aT/2 at p1 = p + vT + aT²/3."""
        T = ticks * self.dt
        q1, v1 = self._q1, self._v1
        np.multiply(self.a, 0.5 * T, out=v1)
        v1 += self.v
        np.multiply(self.a, T * T / 3.0, out=q1)
        np.multiply(self.v, T, out=self._t2)
        q1 += self._t2
        q1 += self.p
        self.plan(q1, v1, None, ticks)

    def plan_brake(self, a_max: np.ndarray, min_time: float = 0.02, *, q_min: np.ndarray | None = None,
                   q_max: np.ndarray | None = None, a_limit: np.ndarray | None = None,
                   j_limit: np.ndarray | None = None) -> int:
        """To rest: velocity as a smoothstep from v to 0 (peak deceleration 1.5|v|/T ≤ a_max/2),
        the present acceleration absorbed. Returns the segment's ticks (until every joint is at rest).

        With position limits ``q_min``/``q_max`` (either may be None; then ``a_limit`` and ``j_limit``,
        the highest acceleration and jerk the wire allows, are required): a joint whose smoothstep would
        pass a limit (its rest position, or its turning point when its velocity reverses) is re-planned
        alone, the others keep the smoothstep above. Its stop is the jerk-limited one (jerk ±j_limit
        into and out of a constant deceleration, a triangle when that level is not reached) at the
        *lowest* deceleration level up to ``a_limit`` that rests within the limit (by bisection on the
        level; its stopping distance falls as the level rises): shorter than the smoothstep and at
        most a_limit, not a_max/2. When even a_limit cannot stop it in time, it stops at a_limit
        (never a velocity step: the arm's limits hold, the position limit is passed by the least
        distance they allow) and :attr:`brake_joint`, :attr:`brake_overrun` name the worst such
        joint and how far past its limit it will rest (rad), for the caller's fault. Far from the
        limits the plan is exactly the one without them."""
        vmax = float(np.max(np.abs(self.v) / a_max)) if self.n else 0.0
        amax = float(np.max(np.abs(self.a) / a_max)) if self.n else 0.0
        T = max(min_time, 3.0 * vmax, 0.2 * amax)
        ticks = max(1, int(math.ceil(T / self.dt)))
        T = ticks * self.dt
        q1, v1 = self._q1, self._v1
        p0, u0, w0 = self._sp0, self._sv[0], self._sa[0]  # the start state (plan overwrites nothing here)
        np.copyto(p0, self.p)
        np.copyto(u0, self.v)
        np.copyto(w0, self.a)
        np.multiply(self.a, T * T / 12.0, out=q1)
        np.multiply(self.v, 0.5 * T, out=self._t2)
        q1 += self._t2
        q1 += self.p
        v1[:] = 0.0
        self.plan(q1, v1, None, ticks)
        self.brake_joint, self.brake_overrun = -1, 0.0
        if q_min is None and q_max is None:
            return ticks
        if a_limit is None or j_limit is None:
            raise ValueError("plan_brake with position limits needs a_limit and j_limit")
        # the smoothstep's extreme positions: the rest q1 and, when the velocity reverses, the turning
        # point. v(u) = (1 − u)²[v0(1 + 2u) + a0 T u] (u = s/T) vanishes inside at u* = −v0/(2v0 + a0 T).
        hi, lo, x = self._hi, self._lo, self._sx[0]
        np.multiply(w0, T, out=x)
        x += u0
        x += u0
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(u0, x, out=x)
        np.negative(x, out=x)
        np.nan_to_num(x, copy=False, nan=1.0, posinf=1.0, neginf=1.0)
        np.clip(x, 0.0, 1.0, out=x)
        x *= T
        self._eval_quintic(x, hi)
        np.minimum(hi, q1, out=lo)
        np.maximum(hi, q1, out=hi)
        over = self._stop
        over[:] = False
        if q_max is not None:
            over |= hi > q_max
        if q_min is not None:
            over |= lo < q_min
        if not over.any():
            return ticks
        T_all = T
        for idx in np.flatnonzero(over):
            i = int(idx)
            # toward the limit that is passed (+1: q_max)
            if q_max is not None and hi[i] > q_max[i]:
                sgn, lim = 1.0, float(q_max[i])
            else:
                assert q_min is not None
                sgn, lim = -1.0, float(q_min[i])
            room = sgn * (lim - float(p0[i])) - 1e-9  # rest that far inside, against rounding
            u, w = sgn * float(u0[i]), sgn * float(w0[i])
            A_top, J = float(a_limit[i]), float(j_limit[i])
            prof = _stop_profile(u, w, A_top, J)
            if prof[-1] > room:  # not even at a_limit: stop at a_limit, say how far past
                past = prof[-1] - room - 1e-9
                if past > self.brake_overrun:
                    self.brake_joint, self.brake_overrun = i, past
            else:  # the lowest level that rests within the limit
                prof = _stop_profile(u, w, _lowest_level(u, w, A_top, J, room), J)
            t = 0.0
            for k in range(3):
                d, vk, ak, jk = prof[4 * k:4 * k + 4]
                self._st0[k, i] = t
                self._sd[k, i] = d
                self._sv[k, i] = sgn * vk
                self._sa[k, i] = sgn * ak
                self._sj[k, i] = sgn * jk
                t += d
            T_all = max(T_all, t)
        # the start state of the joints not re-planned is not used (they follow the quintic)
        ticks = max(ticks, int(math.ceil(T_all / self.dt - 1e-9)))
        self.T = ticks * self.dt
        self.ticks_left = ticks
        self._stopping = True
        return ticks

    def _eval_quintic(self, s: np.ndarray, out: np.ndarray) -> None:
        """The present quintic's position at per-joint times ``s`` into ``out`` (planning only)."""
        c = self._c
        np.multiply(c[5], s, out=out)
        for k in (4, 3, 2, 1):
            out += c[k]
            out *= s
        out += c[0]

    # ------------------------------------------------------------------ sampling
    def step(self) -> None:
        """Advance one tick: the next sample into p, v, a (coast at constant velocity after the segment)."""
        np.copyto(self.a_prev, self.a)
        if self.ticks_left > 0:
            self.ticks_left -= 1
            self.s = self.T if self.ticks_left == 0 else self.s + self.dt
            s = min(self.s, self._Tq)  # (= self.s but after a quintic shorter than a brake's stops)
            c = self._c
            # p = ((((c5 s + c4) s + c3) s + c2) s + c1) s + c0
            p = self.p
            np.multiply(c[5], s, out=p)
            p += c[4]
            p *= s
            p += c[3]
            p *= s
            p += c[2]
            p *= s
            p += c[1]
            p *= s
            p += c[0]
            # v = (((5c5 s + 4c4) s + 3c3) s + 2c2) s + c1
            v, t = self.v, self._t1
            np.multiply(c[5], 5.0 * s, out=v)
            np.multiply(c[4], 4.0, out=t)
            v += t
            v *= s
            np.multiply(c[3], 3.0, out=t)
            v += t
            v *= s
            np.multiply(c[2], 2.0, out=t)
            v += t
            v *= s
            v += c[1]
            # a = ((20c5 s + 12c4) s + 6c3) s + 2c2
            a = self.a
            np.multiply(c[5], 20.0 * s, out=a)
            np.multiply(c[4], 12.0, out=t)
            a += t
            a *= s
            np.multiply(c[3], 6.0, out=t)
            a += t
            a *= s
            np.multiply(c[2], 2.0, out=t)
            a += t
            if self._stopping:
                self._step_stops()
        else:  # no segment: hold the velocity (zero at rest)
            self.a[:] = 0.0
            np.multiply(self.v, self.dt, out=self._t1)
            self.p += self._t1
        np.subtract(self.a, self.a_prev, out=self.jerk)
        self.jerk /= self.dt

    def _step_stops(self) -> None:
        """The stopping joints' sample at self.s: each phase k contributes its increments over its
        elapsed time σ_k = clip(s − t0_k, 0, d_k) (the whole phase once past, nothing before)."""
        x, m = self._sx, self._stop
        p, v, a = self._hi, self._lo, self._t1
        np.subtract(self.s, self._st0, out=x)
        np.clip(x, 0.0, self._sd, out=x)
        np.copyto(p, self._sp0)
        np.copyto(v, self._sv[0])
        np.copyto(a, self._sa[0])
        t = self._t2
        for k in range(3):
            sk, vk, ak, jk = x[k], self._sv[k], self._sa[k], self._sj[k]
            # Δp = σ (v + σ (a/2 + σ j/6)), Δv = σ (a + σ j/2), Δa = σ j
            np.multiply(jk, sk, out=t)
            a += t
            t *= 0.5
            t += ak
            t *= sk
            v += t
            np.multiply(jk, sk, out=t)
            t *= 1.0 / 6.0
            np.multiply(ak, 0.5, out=self._q1)
            t += self._q1
            t *= sk
            t += vk
            t *= sk
            p += t
        np.copyto(self.p, p, where=m)
        np.copyto(self.v, v, where=m)
        np.copyto(self.a, a, where=m)


def _lowest_level(u: float, w: float, A_top: float, J: float, room: float) -> float:
    """The lowest deceleration level A ≤ A_top whose stop (:func:`_stop_profile`) goes no farther than
    ``room`` (which A_top's does): a bracket [A_lo, A_hi] with far(A_lo) > room ≥ far(A_hi), A_lo
    found by halving, then narrowed by regula falsi (Illinois) to 1e-9 A_top; A_hi, the safe end, is
    returned. Some 10 evaluations of a few dozen flops."""
    a_hi, f_hi = A_top, _stop_profile(u, w, A_top, J)[-1] - room
    a_lo = A_top
    for _ in range(60):
        a_lo *= 0.5
        f_lo = _stop_profile(u, w, a_lo, J)[-1] - room
        if f_lo > 0.0:
            break
        a_hi, f_hi = a_lo, f_lo
    else:
        return a_hi
    side = 0
    for _ in range(100):
        if a_hi - a_lo <= 1e-9 * A_top:
            break
        a = (a_lo * f_hi - a_hi * f_lo) / (f_hi - f_lo)
        if not a_lo < a < a_hi:
            a = 0.5 * (a_lo + a_hi)
        f = _stop_profile(u, w, a, J)[-1] - room
        if f > 0.0:
            a_lo, f_lo = a, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            a_hi, f_hi = a, f
            if side == 1:
                f_lo *= 0.5
            side = 1
    return a_hi


def _stop_profile(u: float, w: float, A: float, J: float) -> tuple[float, ...]:
    """The jerk-limited stop of one joint from velocity u, acceleration w (toward the limit: +) at
    deceleration level A, jerk J: three phases (duration, start velocity, start acceleration, jerk)
    and the farthest position toward the limit (from the start). The middle acceleration a_m = ∓A_m:
    ramp w → a_m at ±J, hold, ramp a_m → 0 at ±J to land at rest; A_m = min(A, √(J U + W²/2)) (a
    triangle below the level). U, W are u, w mirrored so that the stop brakes (+) when the ramp of w
    to 0 alone would leave the velocity u + w|w|/2J ≥ 0; otherwise (strong deceleration left at a
    low speed) the velocity turns and the farthest point is where it crosses zero."""
    ur = u + w * abs(w) / (2.0 * J)
    sg = 1.0 if ur >= 0.0 else -1.0
    U, W = sg * u, sg * w
    Ap = math.sqrt(max(J * U + 0.5 * W * W, 0.0))
    Am = min(Ap, A)
    am = -Am
    t1 = abs(am - W) / J
    j1 = J if am > W else -J
    U1 = U + W * t1 + 0.5 * j1 * t1 * t1
    X1 = U * t1 + 0.5 * W * t1 * t1 + j1 * t1 ** 3 / 6.0
    t3 = Am / J
    t2 = max(0.0, (U1 - 0.5 * Am * t3) / Am) if Am > 0.0 else 0.0
    X2 = U1 * t2 - 0.5 * Am * t2 * t2
    U2 = U1 - Am * t2
    X3 = U2 * t3 - 0.5 * Am * t3 * t3 + J * t3 ** 3 / 6.0
    far = max(0.0, sg * (X1 + X2 + X3))
    if sg < 0.0 and u > 0.0:  # turning point in phase 1: u + w t + j t²/2 = 0 (jerk sg·j1 > 0, w < 0)
        jj = sg * j1
        ts = (-w - math.sqrt(max(w * w - 2.0 * jj * u, 0.0))) / jj
        far = max(far, u * ts + 0.5 * w * ts * ts + jj * ts ** 3 / 6.0)
    return (t1, sg * U, sg * W, sg * j1, t2, sg * U1, sg * am, 0.0, t3, sg * U2, sg * am, sg * J, far)


class RateLimiter:
    """The last stage before the wire: a tracker of the stream whose velocity, acceleration and jerk
    (finite differences at the tick, as the robot computes them) stay within the limits.

    Acceleration command a* = a_ff + k_p (p_d − p) + k_v (v_d − v), with a_ff, v_d the finite
    differences of the desired positions: when nothing saturates and the tracker is on the stream,
    it sends the stream's positions exactly (a_ff is what semi-implicit Euler needs to land on the
    next desired position). A spike the limits cut (e.g. an admittance's acceleration step) is
    spread over a few ticks and the tracker returns to the stream with the error dynamics of
    ``bandwidth`` (critically damped). :attr:`deviation` is the distance to the stream (rad).

    The limits, per tick (state v_k, a_k: the finite differences of the last positions sent; the
    next a = a_{k+1} gives v_{k+1} = v_k + a·dt, p_{k+1} = p_k + v_{k+1}·dt):

    1. *Velocity, with the jerk limit.* Clipping v_{k+1} to ±v_max would drop a to 0 in one tick
       (a jerk of a/dt). Instead a is bounded by what the jerk limit can still bring to zero before
       v_max: after a, the fastest way down is a − δ, a − 2δ, … (δ = j_max·dt), so the velocity
       peaks at v_k + dt·F(a), F(a) = Σ_{i≥0} max(a − iδ, 0). With a = (m + f)δ (m integer,
       0 ≤ f < 1), F(a) = (m + 1)(a − mδ/2), convex and piecewise linear; F(a) ≤ R = (v_max − v_k)/dt
       gives m = ⌊(√(1 + 8R/δ) − 1)/2⌋ (F(mδ) = δ·m(m + 1)/2 ≤ R) and
       a ≤ a_v = R/(m + 1) + mδ/2 (the discrete form of a ≤ √(2 j_max (v_max − v))); the
       same with −v_max gives the lower bound. A state that satisfied the bound once satisfies it
       at every later tick with a_{k+1} = a_k − δ still allowed, so the bounds never cross (below).
    2. *Acceleration*: a ∈ [−a_max, a_max] (reachable from any |a_k| ≤ a_max at the jerk limit).
    3. *Jerk, last*: a ∈ [a_k − δ, a_k + δ], always within the jerk limit. With 1 and 2 this
       interval meets theirs (a_k − δ ≤ a_v since F(a_k − δ) ≤ F(a_k) − a_k; −a_max < 0 ≤ a_v): the
       clip in 3 keeps inside 1 and 2 up to rounding.

    After the positions are integrated, v, a, j are recomputed as the finite differences of the
    positions actually sent (the rounding of p included: that is what the robot sees, and the next
    tick's bounds start from it). All buffers are preallocated; no allocation per tick."""

    def __init__(self, v_max: np.ndarray, a_max: np.ndarray, j_max: np.ndarray, dt: float,
                 bandwidth: float = 100.0) -> None:
        self.v_max, self.a_max, self.j_max = (np.asarray(x, dtype=float).copy() for x in (v_max, a_max, j_max))
        self.dt = float(dt)
        self.kp = bandwidth * bandwidth
        self.kv = 2.0 * bandwidth
        n = self.v_max.shape[0]
        self.p = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.j = np.zeros(n)
        self._pd = np.zeros(n)  # the desired position at the present tick
        self._vd = np.zeros(n)  # its finite-difference velocity
        self._t = np.zeros(n)
        self._t2 = np.zeros(n)
        self._abs = np.zeros(n)
        self._lo = np.zeros(n)
        self._hi = np.zeros(n)
        self._m = np.zeros(n)
        self._mask = np.zeros(n, dtype=bool)
        self._delta = self.j_max * self.dt  # the largest change of a in one tick
        self._8_delta = 8.0 / self._delta
        self.deviation = 0.0
        #: ticks on which a limit cut
        self.saturated = 0

    def reset(self, q: np.ndarray) -> None:
        for x in (self.p, self._pd):
            x[:] = q
        for x in (self.v, self.a, self.j, self._vd):
            x[:] = 0.0
        self.deviation = 0.0

    def _a_bound(self, room: np.ndarray, out: np.ndarray) -> None:
        """Into ``out``: the largest a ≥ 0 after which the jerk limit stops the velocity within
        ``room`` (= v_max ∓ v, rad/s; overwritten) — a_v of the class docstring."""
        m, delta = self._m, self._delta
        np.maximum(room, 0.0, out=room)
        room /= self.dt  # R
        np.multiply(room, self._8_delta, out=m)
        m += 1.0
        np.sqrt(m, out=m)
        m -= 1.0
        m *= 0.5
        np.floor(m, out=m)
        np.add(m, 1.0, out=out)
        np.divide(room, out, out=out)  # R/(m+1)
        m *= delta
        m *= 0.5
        out += m  # + mδ/2

    def _cut(self, t: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Clip ``t`` into [lo, hi] in place; True when that changed it."""
        mask = self._mask
        np.greater(t, hi, out=mask)
        hit = bool(mask.any())
        np.less(t, lo, out=mask)
        hit = hit or bool(mask.any())
        np.maximum(t, lo, out=t)
        np.minimum(t, hi, out=t)
        return hit

    def step(self, p_next: np.ndarray) -> None:
        """The next command toward the stream's next sample ``p_next`` (into p, v, a, j)."""
        dt, t, t2, lo, hi = self.dt, self._t, self._t2, self._lo, self._hi
        # v_d' = (p_next − p_d)/dt, a_ff = (v_d' − v_d)/dt
        np.subtract(p_next, self._pd, out=t2)
        t2 /= dt
        np.subtract(t2, self._vd, out=t)
        t /= dt
        # + k_p (p_d − p) + k_v (v_d − v)
        np.subtract(self._pd, self.p, out=self._abs)
        self._abs *= self.kp
        t += self._abs
        np.subtract(self._vd, self.v, out=self._abs)
        self._abs *= self.kv
        t += self._abs
        self._pd[:] = p_next
        self._vd[:] = t2
        # 1, 2: the velocity limit as a bound on a (reachable with the jerk limit), the acceleration limit
        np.subtract(self.v_max, self.v, out=t2)
        self._a_bound(t2, hi)
        np.minimum(hi, self.a_max, out=hi)
        np.add(self.v_max, self.v, out=t2)
        self._a_bound(t2, lo)
        np.minimum(lo, self.a_max, out=lo)
        np.negative(lo, out=lo)
        hit = self._cut(t, lo, hi)
        # 3: the jerk limit, last
        np.subtract(self.a, self._delta, out=lo)
        np.add(self.a, self._delta, out=hi)
        hit = self._cut(t, lo, hi) or hit
        # integrate: v_{k+1} = v_k + a dt, p_{k+1} = p_k + v_{k+1} dt
        t *= dt
        t += self.v
        t *= dt
        t += self.p  # p_{k+1}
        # what the robot sees: finite differences of the positions sent
        np.subtract(t, self.p, out=t2)
        t2 /= dt  # v
        self.p[:] = t
        np.subtract(t2, self.v, out=t)
        t /= dt  # a
        np.subtract(t, self.a, out=self.j)
        self.j /= dt
        self.a[:] = t
        self.v[:] = t2
        np.subtract(p_next, self.p, out=t)
        np.abs(t, out=t)
        self.deviation = float(t.max())
        if hit:
            self.saturated += 1
