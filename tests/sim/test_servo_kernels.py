"""The plant's compiled servo kernels (sim/servo_kernels.py) against the NumPy code they replace:
the same element-wise operations in the same order, so they must agree bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.sim import servo_kernels as k


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def _setup(seed: int, n: int = 7, N: int = 4, nv: int = 12) -> tuple[np.random.Generator, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    adr = np.sort(rng.choice(nv, n, replace=False)).astype(np.int64)
    return rng, {"adr": adr, "qpos": rng.normal(size=nv), "qvel": rng.normal(size=nv),
                 "q_ref": rng.normal(size=n), "v_ref": rng.normal(size=n), "kd": rng.uniform(0.1, 50, n),
                 "vr": rng.normal(size=(N, n)), "bias": rng.normal(size=nv), "grav": rng.normal(size=nv),
                 "Ma": rng.normal(size=nv), "fl": rng.uniform(0, 2, n), "damp": rng.uniform(0, 2, n)}


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_period_terms_bit_identical(seed: int) -> None:
    rng, a = _setup(seed)
    n, N, adr, T = 7, 4, a["adr"], 0.004
    # Hermite: Q, a_ff, a_nv, VS[0]
    Q, a_ff, a_nv, VS = np.zeros((4, n)), np.zeros(n), np.zeros(12), np.zeros((N + 1, n))
    k.gather_state(a["qpos"], a["qvel"], adr, adr, a["q_ref"], a["v_ref"], Q)
    Q_ref = np.stack([a["qpos"][adr], a["qvel"][adr], a["q_ref"], a["v_ref"]])
    assert _same(Q, Q_ref)
    k.hermite_terms(Q[1], a["v_ref"], T, adr, a_ff, a_nv, VS)
    aff_ref = np.subtract(a["v_ref"], Q[1])
    aff_ref /= T
    assert _same(a_ff, aff_ref) and _same(a_nv[adr], aff_ref) and _same(VS[0], Q[1])
    # the double integrator from the previous reference
    q0, v0 = rng.normal(size=n), rng.normal(size=n)
    s0 = (np.arange(N) * 0.001)[:, None]
    s1, h = s0 + 0.001, 0.5 * s0 * s0
    qr, vr = np.zeros((N, n)), np.zeros((N, n))
    k.double_integrator_terms(q0, v0, a["v_ref"], T, s0, h, s1, a["qvel"], adr, a_ff, a_nv, qr, vr, VS)
    aff_ref = np.subtract(a["v_ref"], v0)
    aff_ref /= T
    qr_ref = np.multiply(s0, v0)
    qr_ref += np.multiply(h, aff_ref)
    qr_ref += q0
    vr_ref = np.multiply(s1, aff_ref)
    vr_ref += v0
    assert _same(a_ff, aff_ref) and _same(qr, qr_ref) and _same(vr, vr_ref) and _same(VS[0], a["qvel"][adr])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans(), st.booleans())
def test_motor_base_bit_identical(seed: int, feedforward: bool, friction: bool) -> None:
    _, a = _setup(seed)
    adr, vr, kd = a["adr"], a["vr"], a["kd"]
    tanh_v = np.tanh(np.divide(vr, 0.01))
    base, tff = np.zeros_like(vr), np.zeros(7)
    k.motor_base(vr, kd, feedforward, a["bias"], a["grav"], a["Ma"], adr, friction, tanh_v, a["fl"], a["damp"],
                 tff, base)
    ref = np.multiply(vr, kd)
    if feedforward:
        t = a["bias"][adr].copy()
        t -= a["grav"][adr]
        t += a["Ma"][adr]
        ref += t
        if friction:
            fr = tanh_v * a["fl"]
            ref += fr
            ref += np.multiply(vr, a["damp"])
    assert _same(base, ref)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans())
def test_servo_command_and_after_step_bit_identical(seed: int, ki_on: bool) -> None:
    rng, a = _setup(seed)
    n, N, adr = 7, 4, a["adr"]
    qr, base = rng.normal(size=(N, n)), rng.normal(size=(N, n))
    kidt, ilim = rng.uniform(0, 2, n), rng.uniform(0, 0.5, n)
    integ = rng.normal(scale=0.5, size=n)
    integ[0] = np.nan  # a NaN stays NaN, as through np.maximum / np.minimum
    integ_ref = integ.copy()
    ctrl = np.zeros(2 * n + 3)
    for j in range(N):
        k.servo_command(j, ki_on, a["qpos"], adr, qr, base, kidt, integ, -ilim, ilim, ctrl, 1, 1 + n)
        if ki_on:
            e = qr[j] - a["qpos"][adr]
            e *= kidt
            integ_ref += e
            np.maximum(integ_ref, -ilim, out=integ_ref)
            np.minimum(integ_ref, ilim, out=integ_ref)
            ff = base[j] + integ_ref
        else:
            ff = base[j]
        assert _same(ctrl[1:1 + n], qr[j]) and _same(ctrl[1 + n:1 + 2 * n], ff) and _same(integ, integ_ref)
    TS, VS = np.zeros((N, n)), np.zeros((N + 1, n))
    k.after_step(2, a["qpos"], a["qvel"], adr, TS, VS)
    assert _same(TS[2], a["qpos"][adr]) and _same(VS[3], a["qvel"][adr])


def _mean_torque_reference(TS: np.ndarray, VS: np.ndarray, kd: np.ndarray, sat: np.ndarray) -> np.ndarray:
    """The plant's NumPy code before the kernel."""
    N = TS.shape[0]
    tau_sum = TS[0].copy()
    for j in range(1, N):
        tau_sum += TS[j]
    S = np.abs(TS) >= sat
    if np.count_nonzero(S):
        corr = np.zeros_like(tau_sum)
        for j in range(N):
            if S[j].any():
                corr -= np.where(S[j], kd * (VS[j] - VS[j + 1]), 0.0)
        tau_sum -= (VS[N] - VS[0]) * kd
        tau_sum += corr
    else:
        tau_sum -= (VS[N] - VS[0]) * kd
    return np.divide(tau_sum, N)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 3))
def test_mean_torque_bit_identical(seed: int, saturated: int) -> None:
    rng = np.random.default_rng(seed)
    n, N = 7, 4
    TS, VS, kd = rng.normal(scale=5, size=(N, n)), rng.normal(size=(N + 1, n)), rng.uniform(0.1, 50, n)
    sat = np.full(n, 100.0)
    for _ in range(saturated):  # some joints at their torque limit on some steps
        TS[rng.integers(N), rng.integers(n)] = 100.0 * rng.choice([-1.0, 1.0])
    out, corr = np.zeros(n), np.zeros(n)
    k.mean_torque(TS, VS, kd, sat, corr, out)
    assert _same(out, _mean_torque_reference(TS, VS, kd, sat))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans(), st.integers(0, 7))
def test_truth_kernels_bit_identical(seed: int, xf_any: bool, nf: int) -> None:
    rng, a = _setup(seed)
    n, nv, adr = 7, 12, a["adr"]
    sums = [rng.normal(size=nv) for _ in range(3)] + [rng.normal(size=n)]
    xfrc = np.zeros((5, 6))
    if xf_any:
        xfrc[rng.integers(5), rng.integers(6)] = rng.normal()
    assert k.truth_begin(*sums, xfrc) == bool(np.count_nonzero(xfrc))
    assert all(not s.any() for s in sums)
    qc_sum, internal_sum, qx_sum, fr_sum = (rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=nv),
                                            rng.normal(size=n))
    qc, efc = rng.normal(size=nv), rng.normal(size=20)
    qc_ref, fr_ref = qc_sum + qc, fr_sum.copy()
    fr_ref[:nf] += efc[3:3 + nf]
    k.truth_accumulate(qc, qc_sum, efc, 3, nf, fr_sum)
    assert _same(qc_sum, qc_ref) and _same(fr_sum, fr_ref)
    qa, tau = rng.normal(size=nv), np.zeros(n)
    k.truth_end(qc_sum, internal_sum, xf_any, qx_sum, adr, fr_sum, 4, qa, tau)
    internal = np.subtract(qc_sum, internal_sum)
    if xf_any:
        internal += qx_sum
    ref = internal[adr]
    ref -= fr_sum
    ref /= 4
    ref += qa[adr]
    assert _same(tau, ref)
