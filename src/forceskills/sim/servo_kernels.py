"""Compiled element-wise kernels of the plant's servo loop (speed only, ``sim/mujoco_plant.py``).

Each kernel does, in one call, what the NumPy code of :class:`~forceskills.sim.mujoco_plant.MujocoArmPlant`
did in five to fifteen calls of 0.3-1 µs each, with the same floating-point operations in the same
order, so the plant's state and measurement are bit-identical (``tests/sim/test_servo_kernels.py``
holds every kernel to its NumPy reference). Matrix products (the Hermite path) and transcendental
functions (the smoothed Coulomb term's tanh) stay NumPy's. The kernels write into the caller's
buffers (or MuJoCo's own arrays) and allocate nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def gather_state(qpos: np.ndarray, qvel: np.ndarray, qadr: np.ndarray, dadr: np.ndarray, q_ref: np.ndarray,
                 v_ref: np.ndarray, Q: np.ndarray) -> None:  # pragma: no cover - compiled
    """Q = [q; q̇; q_ref; q̇_ref] (4 × n): the Hermite segment's end conditions, q and q̇ measured."""
    for i in range(qadr.shape[0]):
        Q[0, i] = qpos[qadr[i]]
        Q[1, i] = qvel[dadr[i]]
        Q[2, i] = q_ref[i]
        Q[3, i] = v_ref[i]


@njit(cache=True, nogil=True)
def hermite_terms(v0: np.ndarray, v_ref: np.ndarray, period: float, dadr: np.ndarray, a_ff: np.ndarray,
                  a_nv: np.ndarray, VS: np.ndarray) -> None:  # pragma: no cover - compiled
    """a_ff = (q̇_ref − q̇0)/T, a_nv[dadr] = a_ff, VS[0] = q̇0 (the period's start)."""
    for i in range(v0.shape[0]):
        a = v_ref[i] - v0[i]
        a /= period
        a_ff[i] = a
        a_nv[dadr[i]] = a
        VS[0, i] = v0[i]


@njit(cache=True, nogil=True)
def double_integrator_terms(q0: np.ndarray, v0: np.ndarray, v_ref: np.ndarray, period: float, s0: np.ndarray,
                            half_s0sq: np.ndarray, s1: np.ndarray, qvel: np.ndarray, dadr: np.ndarray,
                            a_ff: np.ndarray, a_nv: np.ndarray, qr: np.ndarray, vr: np.ndarray,
                            VS: np.ndarray) -> None:  # pragma: no cover - compiled
    """a_ff = (q̇_ref − q̇0)/T; per step j: q_r = q̇0 s0 + ½ a s0² + q0, q̇_r = a s1 + q̇0; a_nv[dadr] = a_ff;
    VS[0] = the measured q̇ (``s0``, ``half_s0sq``, ``s1``: N × 1)."""
    n = v0.shape[0]
    for i in range(n):
        a = v_ref[i] - v0[i]
        a /= period
        a_ff[i] = a
        a_nv[dadr[i]] = a
        VS[0, i] = qvel[dadr[i]]
    for j in range(qr.shape[0]):
        for i in range(n):
            x = s0[j, 0] * v0[i]
            x += half_s0sq[j, 0] * a_ff[i]
            x += q0[i]
            qr[j, i] = x
            w = s1[j, 0] * a_ff[i]
            w += v0[i]
            vr[j, i] = w


@njit(cache=True, nogil=True)
def motor_base(vr: np.ndarray, kd: np.ndarray, feedforward: bool, bias: np.ndarray, gravcomp: np.ndarray,
               Ma: np.ndarray, dadr: np.ndarray, friction: bool, tanh_v: np.ndarray, fl: np.ndarray,
               damp: np.ndarray, tff: np.ndarray, base: np.ndarray) -> None:  # pragma: no cover - compiled
    """The motor command per step before the integral action: base = Kd q̇_r [+ (qfrc_bias − qfrc_gravcomp
    + M a_ff)[dadr] [+ F_c tanh(q̇_r/0.01) + D q̇_r]] (``tanh_v``: tanh(q̇_r/0.01), NumPy's)."""
    n = kd.shape[0]
    if feedforward:
        for i in range(n):
            t = bias[dadr[i]] - gravcomp[dadr[i]]
            t += Ma[dadr[i]]
            tff[i] = t
    for j in range(vr.shape[0]):
        for i in range(n):
            b = vr[j, i] * kd[i]
            if feedforward:
                b += tff[i]
                if friction:
                    b += tanh_v[j, i] * fl[i]
                    b += vr[j, i] * damp[i]
            base[j, i] = b


@njit(cache=True, nogil=True)
def servo_command(j: int, ki_on: bool, qpos: np.ndarray, qadr: np.ndarray, qr: np.ndarray, base: np.ndarray,
                  kidt: np.ndarray, integ: np.ndarray, nilim: np.ndarray, ilim: np.ndarray, ctrl: np.ndarray,
                  servo0: int, ff0: int) -> None:  # pragma: no cover - compiled
    """Step j's actuator commands: ctrl[servo] = q_r[j]; ctrl[ff] = base[j] (+ Ki∫e, the integral of
    e = q_r[j] − q clamped to ±limit, when ``ki_on``)."""
    for i in range(qadr.shape[0]):
        ctrl[servo0 + i] = qr[j, i]
        if ki_on:
            e = qr[j, i] - qpos[qadr[i]]
            e *= kidt[i]
            x = integ[i] + e
            if x < nilim[i]:  # np.maximum / np.minimum (a NaN stays NaN)
                x = nilim[i]
            if x > ilim[i]:
                x = ilim[i]
            integ[i] = x
            ctrl[ff0 + i] = base[j, i] + x
        else:
            ctrl[ff0 + i] = base[j, i]


@njit(cache=True, nogil=True)
def after_step(j: int, qfrc_actuator: np.ndarray, qvel: np.ndarray, dadr: np.ndarray, TS: np.ndarray,
               VS: np.ndarray) -> None:  # pragma: no cover - compiled
    """After step j: the torque it applied (TS[j]) and the velocity it reached (VS[j + 1])."""
    for i in range(dadr.shape[0]):
        TS[j, i] = qfrc_actuator[dadr[i]]
        VS[j + 1, i] = qvel[dadr[i]]


@njit(cache=True, nogil=True)
def mean_torque(TS: np.ndarray, VS: np.ndarray, kd: np.ndarray, sat: np.ndarray, sat_corr: np.ndarray,
                out: np.ndarray) -> None:  # pragma: no cover - compiled
    """The torque applied over the period (:meth:`MujocoArmPlant._measure_torque`): the mean of TS,
    less the implicit damping's telescoped −Kd (q̇_end − q̇_start), except on the steps a joint was at
    its torque limit (|τ| ≥ ``sat``)."""
    N, n = TS.shape
    any_sat = False
    for j in range(N):
        for i in range(n):
            if abs(TS[j, i]) >= sat[i]:
                any_sat = True
    for i in range(n):
        s = TS[0, i]
        for j in range(1, N):
            s += TS[j, i]
        d = VS[N, i] - VS[0, i]
        d *= kd[i]
        s -= d
        if any_sat:
            c = 0.0
            for j in range(N):
                row = False
                for k in range(n):
                    if abs(TS[j, k]) >= sat[k]:
                        row = True
                if row:
                    if abs(TS[j, i]) >= sat[i]:
                        c -= kd[i] * (VS[j, i] - VS[j + 1, i])
                    else:
                        c -= 0.0
            sat_corr[i] = c
            s += c
        out[i] = s / N


# ---------------------------------------------------------------- the truth's accumulation (sim/mujoco_truth.py)
@njit(cache=True, nogil=True)
def truth_begin(qc_sum: np.ndarray, internal_sum: np.ndarray, qx_sum: np.ndarray, fr_sum: np.ndarray,
                xfrc_applied: np.ndarray) -> bool:  # pragma: no cover - compiled
    """A period starts: the sums zeroed; True when a test force is applied (``xfrc_applied`` ≠ 0)."""
    qc_sum[:] = 0.0
    internal_sum[:] = 0.0
    qx_sum[:] = 0.0
    fr_sum[:] = 0.0
    for b in range(xfrc_applied.shape[0]):
        for k in range(6):
            if xfrc_applied[b, k] != 0.0:
                return True
    return False


@njit(cache=True, nogil=True)
def truth_accumulate(qc: np.ndarray, qc_sum: np.ndarray, efc_force: np.ndarray, start: int, count: int,
                     fr_sum: np.ndarray) -> None:  # pragma: no cover - compiled
    """After a step: qc_sum += qfrc_constraint; fr_sum[:count] += efc_force[start:start + count]."""
    for i in range(qc.shape[0]):
        qc_sum[i] += qc[i]
    for i in range(count):
        fr_sum[i] += efc_force[start + i]


@njit(cache=True, nogil=True)
def truth_end(qc_sum: np.ndarray, internal_sum: np.ndarray, xf_any: bool, qx_sum: np.ndarray, dadr: np.ndarray,
              fr_sum: np.ndarray, substeps: int, qfrc_applied: np.ndarray,
              tau_ext: np.ndarray) -> None:  # pragma: no cover - compiled
    """τ_ext = ((qc_sum − internal_sum [+ qx_sum])[dadr] − fr_sum) / substeps + qfrc_applied[dadr]."""
    for i in range(dadr.shape[0]):
        j = dadr[i]
        x = qc_sum[j] - internal_sum[j]
        if xf_any:
            x += qx_sum[j]
        x -= fr_sum[i]
        x /= substeps
        x += qfrc_applied[j]
        tau_ext[i] = x
