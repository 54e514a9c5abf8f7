"""DAQP's C API on caller-kept buffers (control/daqp_direct.py) against daqp.Model.

The direct path makes the calls ``daqp.Model`` makes, so the test holds it to the Model
bit for bit: the same solution, exit flag and iteration count. It does so cycle after
cycle of warm-started updates, as the controller drives it."""

from __future__ import annotations

import ctypes

import daqp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forceskills.control import daqp_direct, qp
from forceskills.control.daqp_direct import NOT_USABLE, DirectModel, Problem, Result, Workspace

pytestmark = pytest.mark.skipif(not daqp_direct.available(),
                                reason=f"the C API is used only with daqp {daqp_direct.LAYOUT_VERSION}")


def test_the_structs_have_the_c_compiler_s_layout_of_daqp_0_11_0():
    """The sizes and offsets gcc gives for daqp 0.11.0's csrc/include/types.h and api.h (from
    the sdist: sizeof and offsetof printed by a C program that includes them)."""
    assert ctypes.sizeof(Problem) == 80
    assert (Problem.H.offset, Problem.sense.offset, Problem.nh.offset, Problem.problem_type.offset) == (16, 56, 72, 76)
    assert ctypes.sizeof(Result) == 64
    assert (Result.exitflag.offset, Result.iter.offset, Result.nodes.offset, Result.solve_time.offset) == (
        32, 36, 40, 48)
    assert ctypes.sizeof(Workspace) == 328
    assert (Workspace.n.offset, Workspace.m.offset, Workspace.sense.offset, Workspace.settings.offset,
            Workspace.state.offset) == (8, 12, 64, 224, 320)


class _Sequence:
    """A QP in the controller's form that drifts from cycle to cycle: n variables with bounds,
    ``neq`` equality rows then ``nin`` inequality rows (the buffers of qp._Workspace)."""

    def __init__(self, seed: int, n: int, neq: int, nin: int, fixed_h: bool = False) -> None:
        self.rng = np.random.default_rng(seed)
        self.fixed_h = fixed_h
        self.n, self.neq, self.nin = n, neq, nin
        self.J = self.rng.standard_normal((n + 2, n))
        self.A = np.zeros((neq + nin, n))
        self.bu = np.zeros(n + neq + nin)
        self.bl = np.full(n + neq + nin, -1e30)
        self.sense = np.zeros(n + neq + nin, dtype=np.int32)
        self.sense[n:n + neq] = 5
        self.H = np.zeros((n, n))
        self.f = np.zeros(n)
        self.step(0)

    def step(self, k: int) -> None:
        n, neq, rng = self.n, self.neq, self.rng
        self.J += 0.05 * rng.standard_normal(self.J.shape)
        # a fixed cost (stage 2's Q_u) is never updated, so it does not change
        self.H[:] = np.eye(n) if self.fixed_h else self.J.T @ self.J + 1e-3 * np.eye(n)
        self.f[:] = rng.standard_normal(n) * (1.0 + np.sin(0.3 * k))
        self.A[:] = rng.standard_normal(self.A.shape)
        u_eq = rng.uniform(-0.5, 0.5, n)
        self.bu[:n] = rng.uniform(0.2, 1.5, n)
        self.bl[:n] = -rng.uniform(0.2, 1.5, n)
        self.bu[n:n + neq] = self.A[:neq] @ u_eq  # feasible equalities
        self.bl[n:n + neq] = self.bu[n:n + neq]
        self.bu[n + neq:] = rng.uniform(-0.3, 1.0, self.nin)


def _model_solve(m: daqp.Model | None, s: _Sequence, fixed_h: bool) -> tuple[daqp.Model, np.ndarray, int, int]:
    """What qp._Workspace did on daqp.Model: set up once, then update (H unless fixed) and solve."""
    A = s.A
    if m is None:
        m = daqp.Model()
        m.setup(s.H, s.f, A, s.bu, s.bl, s.sense)
    elif fixed_h:
        if A.shape[0]:
            m.update(f=s.f, A=A, bupper=s.bu, blower=s.bl)
        else:
            m.update(f=s.f, bupper=s.bu, blower=s.bl)
    elif A.shape[0]:
        m.update(H=s.H, f=s.f, A=A, bupper=s.bu, blower=s.bl)
    else:
        m.update(H=s.H, f=s.f, bupper=s.bu, blower=s.bl)
    x, _f, flag, info = m.solve()
    return m, x, int(flag), int(info["iterations"])


def _direct_solve(d: DirectModel | None, s: _Sequence, fixed_h: bool) -> tuple[DirectModel, np.ndarray, int, int]:
    if d is None:
        d = DirectModel()
        assert d.setup(s.H, s.f, s.A, s.bu, s.bl, s.sense) >= 0
    else:
        d.update(None if fixed_h else s.H, s.f, s.A if s.A.shape[0] else None, s.bu, s.bl)
    flag, it = d.solve()
    return d, d.x.copy(), flag, it


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 14), neq=st.integers(0, 4), nin=st.integers(0, 6),
       fixed_h=st.booleans())
def test_the_c_api_gives_the_model_s_solutions_bit_for_bit_over_warm_started_cycles(seed, n, neq, nin, fixed_h):
    neq = min(neq, n - 1)
    a, b = _Sequence(seed, n, neq, nin, fixed_h), _Sequence(seed, n, neq, nin, fixed_h)
    m = d = None
    flags = set()
    for k in range(25):
        m, xm, fm, im = _model_solve(m, a, fixed_h)
        d, xd, fd, idd = _direct_solve(d, b, fixed_h)
        assert (fd, idd) == (fm, im), f"cycle {k}"
        np.testing.assert_array_equal(xd, xm, err_msg=f"cycle {k}")
        flags.add(fm)
        a.step(k + 1)
        b.step(k + 1)
    assert flags  # (infeasible draws have their own exit flags: they must agree too)


def _two_stage(n: int = 7) -> list[tuple[np.ndarray, int]]:
    """Stage 1 and stage 2 of qp.TwoStageQP over 30 drifting cycles: (u, iterations) per solve."""
    rng = np.random.default_rng(3)
    tq = qp.TwoStageQP(n)
    eye = np.eye(n)
    tq.fix_stage2_cost(eye)
    J = rng.standard_normal((6, n))
    G = np.zeros((2, n))
    h = np.zeros(2)
    soft = np.zeros(2, dtype=bool)
    rho = np.zeros(2)
    H = np.zeros((n, n))
    f = np.zeros(n)
    Ju0 = np.zeros(6)
    gu = np.zeros(n)
    out = []
    for _k in range(30):
        J += 0.02 * rng.standard_normal(J.shape)
        H[:] = J.T @ J + 1e-6 * eye
        f[:] = J.T @ rng.standard_normal(6)
        G[:] = rng.standard_normal((2, n))
        h[:] = rng.uniform(-0.2, 0.5, 2)
        lo, hi = -rng.uniform(0.5, 2, n), rng.uniform(0.5, 2, n)
        u0, _eps, r1 = tq.stage1(H, f, lo, hi, G, h, soft, rho, key=1)
        out.append((u0.copy(), r1.iterations))
        np.matmul(J, u0, out=Ju0)
        gu[:] = rng.standard_normal(n)
        u2, r2 = tq.stage2(eye, gu, J, Ju0, lo, hi, G, h, key=1)
        out.append((u2.copy(), r2.iterations))
    return out


def test_the_two_stage_qp_is_the_same_on_the_c_api_and_on_daqp_model(monkeypatch):
    direct = _two_stage()
    monkeypatch.setattr(daqp_direct, "available", lambda: False)  # another DAQP release: daqp.Model
    model = _two_stage()
    assert len(direct) == len(model) == 60
    for (ud, itd), (um, itm) in zip(direct, model):
        np.testing.assert_array_equal(ud, um)
        assert itd == itm


def test_an_array_the_c_api_cannot_point_at_is_solved_on_daqp_model():
    s = _Sequence(5, 6, 1, 2)
    ws = qp._Workspace()
    x, flag, _ = ws.solve(s.H, s.f, s.A, s.bu, s.bl, s.sense, 0)
    assert ws.direct is not None and flag in qp.EXIT_OK
    assert ws.direct.update(None, s.f, np.asfortranarray(np.vstack([s.A, s.A]))[:3], s.bu, s.bl) == NOT_USABLE
    assert ws.direct.update(None, np.zeros(s.n + 1), None, s.bu, s.bl) == NOT_USABLE  # another shape
    A_f = np.asfortranarray(s.A)  # the same rows, not C-contiguous
    x2, flag2, _ = ws.solve(s.H, s.f, A_f, s.bu, s.bl, s.sense, 0)
    assert ws.direct is None and ws.model is not None  # this shape now on the Model
    m = daqp.Model()
    m.setup(s.H, s.f, np.ascontiguousarray(A_f), s.bu, s.bl, s.sense)
    xm, _f, fm, _i = m.solve()
    assert flag2 == fm
    np.testing.assert_array_equal(x2, xm)


def test_a_cost_that_is_not_positive_definite_fails_to_set_up_and_the_next_problem_solves():
    s = _Sequence(7, 5, 0, 2)
    ws = qp._Workspace()
    bad = -np.eye(5)
    x, flag, _ = ws.solve(bad, s.f, s.A, s.bu, s.bl, s.sense, 0)
    assert flag < 0 and np.isnan(x).all()
    assert ws.direct is None and ws.model is None
    x, flag, _ = ws.solve(s.H, s.f, s.A, s.bu, s.bl, s.sense, 0)
    assert flag in qp.EXIT_OK and np.isfinite(x).all()
