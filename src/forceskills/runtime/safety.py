"""Fail safe on bad data: a measurement is checked where it enters the loop, a command before it leaves.

:class:`MeasurementCheck` judges every sample of the robot: q and q̇ finite,
q within the joint limits plus ``q_margin_rad``, |q̇| within (1 + ``v_margin``)·q̇_max,
q̇ consistent with the change of q over the period, τ finite where the robot
has it and |τ| within (1 + ``tau_margin``)·τ_max (and ``tau_abs_max``). A bad
sample is never integrated from: the cell holds (brakes from the last valid
command within the acceleration bounds), and ``max_bad_samples``
bad samples in a row end the program in the failure state ``measurement``,
with the joint and the value named.

:class:`WrenchCheck` judges the wrench µ: finite, within ``force_max_N`` /
``torque_max_Nm`` per axis, and no jump beyond ``force_jump_N`` /
``torque_jump_Nm`` in one cycle. An implausible wrench is *unknown*: compliant
and force-bounded axes hold (no motion into the unknown), guards do not fire
on it; ``max_unknown_wrench_s`` of it in a row ends the program
(``wrench_unknown``).

:class:`CommandCheck` judges the command (q_{k+1}, q̇_{k+1}) before it is sent:
finite, within the position limits (or no farther outside than the state it
was integrated from, for a robot that starts outside), |q̇| ≤ q̇_max and
|q̇_{k+1} − q̇_k| ≤ Ts·q̈_max. A command that fails is not sent; the braking
fallback computed from the last valid state is (:func:`braking_from`: finite
by construction).

Everything here is preallocated; nothing raises or allocates per cycle.
``docs/safety.md`` has the table of what the loop does on each fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from forceskills.compiled import prepare
from forceskills.errors import ConfigError
from forceskills.runtime import safety_kernels as _k


class FaultKind(str, Enum):
    """Why a program was ended by the cell (the named failure reasons)."""

    NONE = ""
    #: too many bad joint samples in a row (non-finite, beyond the limits, inconsistent)
    MEASUREMENT = "measurement"
    #: the wrench was unknown (non-finite, implausible, a jump) for too long
    WRENCH_UNKNOWN = "wrench_unknown"
    #: the robot link: lost connection, too many late or missing packets
    COMMUNICATION = "communication"
    #: the robot itself stopped (a reflex, motors off): ``fault_detail`` names it
    ROBOT = "robot"
    #: a gripper's motion failed (a grasp whose fingers did not settle where asked) or its link was lost
    GRIPPER = "gripper"


@dataclass(frozen=True)
class SafetyLimits:
    """Plausibility limits of the loop (SI units; defaults documented in ``docs/safety.md``)."""

    #: a measured q this far beyond a joint limit is implausible (rad or m)
    q_margin_rad: float = 0.05
    #: a measured |q̇| above (1 + v_margin)·q̇_max is implausible
    v_margin: float = 0.5
    #: |Δq/Ts − ½(q̇_k + q̇_{k−1})| above this share of q̇_max is an inconsistent sample
    v_consistency: float = 0.5
    #: a measured |τ| above (1 + tau_margin)·τ_max (the model's effort, where it has one) is implausible
    tau_margin: float = 1.0
    #: and above this on any joint (N·m or N; a robot file without efforts): no arm this drives measures
    #: more, and a finite absurd torque (a float32 3e38 from a garbled datagram) fed to the momentum
    #: observer poisoned its estimate for over a second
    tau_abs_max: float = 1.0e4
    #: consecutive bad joint samples that end the program (``measurement``)
    max_bad_samples: int = 5
    #: largest plausible |µ| on a linear axis (N) and on an angular one (N·m)
    force_max_N: float = 300.0
    torque_max_Nm: float = 30.0
    #: largest plausible change of µ in one cycle (N, N·m)
    force_jump_N: float = 100.0
    torque_jump_Nm: float = 10.0
    #: how long the wrench may be unknown in a row before the program ends (``wrench_unknown``)
    max_unknown_wrench_s: float = 0.2
    #: relative slack of the command checks (the solver meets bounds to ~1e-9)
    command_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        for k in ("q_margin_rad", "v_margin", "v_consistency", "tau_margin", "tau_abs_max", "force_max_N",
                  "torque_max_Nm", "force_jump_N", "torque_jump_Nm", "max_unknown_wrench_s", "command_tolerance"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"safety limit {k} must be a positive number, got {v!r}")
        if not (isinstance(self.max_bad_samples, int) and self.max_bad_samples >= 1):
            raise ConfigError(f"safety limit max_bad_samples must be an integer >= 1, got {self.max_bad_samples!r}")


class MeasurementCheck:
    """Is a joint sample plausible? (preallocated; the names of the joints for the messages)."""

    def __init__(self, joint_names: tuple[str, ...], q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray,
                 ts: float, limits: SafetyLimits, tau_max: np.ndarray | None = None) -> None:
        self.names = joint_names
        n = len(joint_names)
        self.ts = float(ts)
        effort = np.full(n, np.inf) if tau_max is None else np.asarray(tau_max, dtype=float)
        #: the largest plausible |τ| per joint
        self.tau_hi = np.minimum(effort * (1.0 + limits.tau_margin), limits.tau_abs_max)
        self.lo = np.asarray(q_min, dtype=float) - limits.q_margin_rad
        self.hi = np.asarray(q_max, dtype=float) + limits.q_margin_rad
        self.v_hi = np.asarray(v_max, dtype=float) * (1.0 + limits.v_margin)
        self.v_cons = np.asarray(v_max, dtype=float) * limits.v_consistency
        self._q_prev = np.zeros(n)
        self._v_prev = np.zeros(n)
        self._have_prev = False
        #: periods since the last good sample (a bad run is judged against the sample before it)
        self._gap = 0
        #: the time of the last good sample: a sample must be newer (a stale or repeated one is bad)
        self._t_prev = -math.inf
        self._b = np.zeros(n)
        self._c = np.zeros(n)
        self._bad = np.zeros(n, dtype=bool)
        self._no_tau = np.zeros(0)
        self._shape = (n,)
        self._f64 = np.dtype(np.float64)
        #: the arrays last found contiguous float64 (a driver's preallocated ones: checked once)
        self._typed: tuple[object, object, object] = (None, None, None)
        #: what the last bad sample was (joint, what, value), for the failure message
        self.problem = ""
        # the kernel compiled before any loop (a sample's arrays: float64, contiguous, as the boundary's)
        prepare(_k.measurement_ok, self._b, self._c, self._no_tau, False, self.tau_hi, self.lo, self.hi, self.v_hi,
                self.v_cons, self._q_prev, self._v_prev, False, self.ts)

    def forget(self) -> None:
        """The next sample has no predecessor (a new program: no consistency test across the pause)."""
        self._have_prev = False
        self._gap = 0
        self._t_prev = -math.inf

    def check(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray | None, t: float | None = None) -> bool:
        """True when (q, q̇, τ) at time ``t`` is plausible; else False and :attr:`problem` says why.

        ``t`` (the sample's ``Measurement.time``; None: not judged) must be finite and later than the
        last good sample's: a driver that hands the same sample again, or a clock that runs back,
        is a bad sample. After bad samples the next one is judged against the last good one over the
        periods between (a lasting jump of q is a bad run, not one bad sample)."""
        shape, f64 = self._shape, self._f64
        if (getattr(q, "shape", None) != shape or getattr(v, "shape", None) != shape
                or (tau is not None and getattr(tau, "shape", None) != shape)):  # a driver's bug: not read
            self.problem = (f"a sample of the wrong shape (q {np.shape(q)}, q̇ {np.shape(v)}, τ "
                            f"{'none' if tau is None else np.shape(tau)}; {shape} expected)")
            self._gap += 1
            return False
        typed = self._typed
        if q is not typed[0] or v is not typed[1] or tau is not typed[2]:  # new arrays: their type once
            if (q.dtype is not f64 or v.dtype is not f64 or (tau is not None and tau.dtype is not f64)
                    or q.strides != (8,) or v.strides != (8,) or (tau is not None and tau.strides != (8,))):
                # float64, contiguous (hal.Measurement): anything else would compile the kernel in the loop
                self.problem = (f"a sample of the wrong type (q {q.dtype}, q̇ {v.dtype}; contiguous float64 "
                                f"arrays expected)")
                self._gap += 1
                return False
            self._typed = (q, v, tau)
        if t is not None and not t > self._t_prev:  # NaN too
            self.problem = (f"a stale sample: its time {t:.6g} s is not after the last good one's "
                            f"({self._t_prev:.6g} s)")
            self._gap += 1
            return False
        ts = self.ts * (self._gap + 1)
        if _k.measurement_ok(q, v, self._no_tau if tau is None else tau, tau is not None, self.tau_hi, self.lo,
                             self.hi, self.v_hi, self.v_cons, self._q_prev, self._v_prev, self._have_prev, ts):
            self._have_prev = True  # the kernel kept (q, q̇) as the previous sample
            self._gap = 0
            if t is not None:
                self._t_prev = t
            return True
        if self._check_reference(q, v, tau, ts):
            self._gap = 0
            if t is not None:
                self._t_prev = t
            return True
        self._gap += 1
        return False

    def _check_reference(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray | None, ts: float) -> bool:
        """:meth:`check` in NumPy: the verdict and, for a bad sample, what was wrong."""
        if not np.isfinite(q).all():
            return self._fail(q, ~np.isfinite(q), "q")
        if not np.isfinite(v).all():
            return self._fail(v, ~np.isfinite(v), "q̇")
        if tau is not None and not np.isfinite(tau).all():
            return self._fail(tau, ~np.isfinite(tau), "τ")
        bad = self._bad
        if tau is not None:
            np.abs(tau, out=self._b)
            np.greater(self._b, self.tau_hi, out=bad)
            if bad.any():
                return self._fail(tau, bad, "|τ| implausibly large")
        np.less(q, self.lo, out=bad)
        if bad.any():
            return self._fail(q, bad, "q beyond its lower limit")
        np.greater(q, self.hi, out=bad)
        if bad.any():
            return self._fail(q, bad, "q beyond its upper limit")
        np.abs(v, out=self._b)
        np.greater(self._b, self.v_hi, out=bad)
        if bad.any():
            return self._fail(v, bad, "|q̇| above its speed limit")
        if self._have_prev:
            # Δq/Ts against the trapezoid of the two velocity samples
            b, c = self._b, self._c
            np.subtract(q, self._q_prev, out=b)
            b /= ts
            np.add(v, self._v_prev, out=c)
            c *= 0.5
            b -= c
            np.abs(b, out=b)
            np.greater(b, self.v_cons, out=bad)
            if bad.any():
                return self._fail(v, bad, "q̇ inconsistent with the change of q")
        self._q_prev[:] = q
        self._v_prev[:] = v
        self._have_prev = True
        return True

    def _fail(self, values: np.ndarray, bad: np.ndarray, what: str) -> bool:
        j = int(np.flatnonzero(bad)[0])
        self.problem = f"joint {self.names[j]}: {what} ({float(values[j]):.6g})"
        return False  # the last good sample stays the reference of the next one


class WrenchCheck:
    """Is the wrench µ plausible? ``angular``: which axes are angles (torque limits apply)."""

    def __init__(self, axis_names: list[str], angular: np.ndarray, limits: SafetyLimits) -> None:
        self.names = list(axis_names)
        ang = np.asarray(angular, dtype=bool)
        self.mag = np.where(ang, limits.torque_max_Nm, limits.force_max_N)
        self.jump = np.where(ang, limits.torque_jump_Nm, limits.force_jump_N)
        m = len(self.names)
        self._prev = np.zeros(m)
        self._have_prev = False
        self._b = np.zeros(m)
        self._bad = np.zeros(m, dtype=bool)
        self.problem = ""
        prepare(_k.wrench_ok, self._b, self.mag, self.jump, self._prev, False)

    def forget(self) -> None:
        self._have_prev = False

    def check(self, mu: np.ndarray) -> bool:
        """True when µ is plausible; else False and :attr:`problem` says why."""
        if _k.wrench_ok(mu, self.mag, self.jump, self._prev, self._have_prev):
            self._have_prev = True  # the kernel kept µ as the previous one
            return True
        return self._check_reference(mu)

    def _check_reference(self, mu: np.ndarray) -> bool:
        """:meth:`check` in NumPy: the verdict and, for an implausible µ, what was wrong."""
        bad = self._bad
        np.isfinite(mu, out=bad)
        if not bad.all():
            np.logical_not(bad, out=bad)
            return self._fail(mu, bad, "not a number")
        np.abs(mu, out=self._b)
        np.greater(self._b, self.mag, out=bad)
        if bad.any():
            return self._fail(mu, bad, "implausibly large")
        if self._have_prev:
            np.subtract(mu, self._prev, out=self._b)
            np.abs(self._b, out=self._b)
            np.greater(self._b, self.jump, out=bad)
            if bad.any():
                return self._fail(mu, bad, "a jump faster than a contact can make")
        self._prev[:] = mu
        self._have_prev = True
        return True

    def _fail(self, values: np.ndarray, bad: np.ndarray, what: str) -> bool:
        i = int(np.flatnonzero(bad)[0])
        self.problem = f"µ on {self.names[i]}: {what} ({float(values[i]):.6g})"
        self._have_prev = False
        return False


class CommandCheck:
    """Is a command (q_{k+1}, q̇_{k+1}) within the robot's limits, reached from (q_k, q̇_k)?"""

    def __init__(self, q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, ts: float,
                 limits: SafetyLimits) -> None:
        tol = limits.command_tolerance
        self.q_min = np.asarray(q_min, dtype=float)
        self.q_max = np.asarray(q_max, dtype=float)
        self.v_hi = np.asarray(v_max, dtype=float) * (1.0 + tol) + 1e-9
        self.dv_hi = np.asarray(a_max, dtype=float) * float(ts) * (1.0 + tol) + 1e-9
        self.q_tol = tol * np.maximum(1.0, np.abs(self.q_max - self.q_min)) + 1e-9
        n = self.q_min.shape[0]
        self._b = np.zeros(n)
        self._c = np.zeros(n)
        self._bad = np.zeros(n, dtype=bool)
        self.problem = ""
        b = self._b
        prepare(_k.command_ok, b, b, b, b, self.q_min, self.q_max, self.q_tol, self.v_hi, self.dv_hi)

    def check(self, q_next: np.ndarray, v_next: np.ndarray, q_from: np.ndarray, v_from: np.ndarray) -> bool:
        """True when the command may be sent (the state it leaves from is (q_from, q̇_from))."""
        if _k.command_ok(q_next, v_next, q_from, v_from, self.q_min, self.q_max, self.q_tol, self.v_hi, self.dv_hi):
            return True
        return self._check_reference(q_next, v_next, q_from, v_from)

    def _check_reference(self, q_next: np.ndarray, v_next: np.ndarray, q_from: np.ndarray,
                         v_from: np.ndarray) -> bool:
        """:meth:`check` in NumPy: the verdict and, for a command that fails, what was wrong."""
        if not (np.isfinite(q_next).all() and np.isfinite(v_next).all()):
            self.problem = "non-finite"
            return False
        b, c, bad = self._b, self._c, self._bad
        # position: inside the limits, or no farther outside than where it comes from
        np.maximum(self.q_max, q_from, out=c)
        c += self.q_tol
        np.greater(q_next, c, out=bad)
        if bad.any():
            self.problem = "beyond a position limit"
            return False
        np.minimum(self.q_min, q_from, out=c)
        c -= self.q_tol
        np.less(q_next, c, out=bad)
        if bad.any():
            self.problem = "beyond a position limit"
            return False
        np.abs(v_next, out=b)
        np.greater(b, self.v_hi, out=bad)
        if bad.any():
            self.problem = "above a speed limit"
            return False
        np.subtract(v_next, v_from, out=b)
        np.abs(b, out=b)
        np.greater(b, self.dv_hi, out=bad)
        if bad.any():
            self.problem = "above an acceleration limit"
            return False
        return True


def braking_from(q: np.ndarray, v: np.ndarray, dv_max: np.ndarray, ts: float, q_out: np.ndarray,
                 v_out: np.ndarray) -> None:
    """The hold: from a valid state (q, q̇), decelerate every joint toward rest by at most
    ``dv_max`` = q̈_max·Ts: q̇' = q̇ − clip(q̇, ±dv_max), q' = q + Ts·(q̇ + q̇')/2. Finite whenever
    (q, q̇) is: it is only ever called with a checked state. ``q_out``/``v_out`` must not alias
    the inputs."""
    np.minimum(v, dv_max, out=v_out)
    np.negative(dv_max, out=q_out)
    np.maximum(v_out, q_out, out=v_out)  # clip(q̇, ±dv_max)
    np.subtract(v, v_out, out=v_out)
    np.add(v, v_out, out=q_out)
    q_out *= 0.5 * ts
    q_out += q
