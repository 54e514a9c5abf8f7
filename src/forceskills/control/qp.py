"""The two-stage QP (9), (33), (11)-(12), (38)-(39), solved by DAQP, and the levels of a strict hierarchy.

Decision vector z = [u; ε]: the joint accelerations and one slack per soft
force-bound row (38). Stage 1 minimises the tracking cost (plus ρ‖ε‖², (39))
under the joint bounds lo ≤ u ≤ hi and the force rows G u − ε ≤ h. Stage 2
keeps the stage-1 task accelerations, J u = J u⁰ (11), keeps the stage-1
slacks fixed, and minimises ½uᵀQ_u u + g_uᵀu (12). Each stage keeps its own
DAQP workspace, so the active set of the previous cycle warm-starts the
next solve; the workspace is rebuilt only when the problem's shape changes.

With priority levels (``docs/controller.md``, "Priorities") stage 1 becomes
a lexicographic sequence: the first level is stage 1 on its own axes; every
further level minimises its own axes' cost with the task accelerations of the
levels above kept as equality rows, exactly the form of stage 2
(:meth:`TwoStageQP.constrained`), each level on its own DAQP workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from forceskills.control import daqp_direct
from forceskills.control.daqp_direct import NOT_USABLE
from forceskills.control.kernels import all_finite

_INF = 1e30
EXIT_OK = (1, 2)  # optimal, soft-optimal


@dataclass
class QPResult:
    ok: bool
    exitflag: int
    iterations: int


class _Workspace:
    """A DAQP model that is set up again only when the dimensions change."""

    def __init__(self) -> None:
        self.model: daqp.Model | None = None
        #: the same workspace on DAQP's C API (used instead of ``model`` where it is available)
        self.direct: daqp_direct.DirectModel | None = None
        #: the model's problem shape: variables, rows, the row layout's key
        self._nv, self._nr, self._key = -1, -1, -1
        #: this workspace's result, filled by every solve (read it before the next solve on it)
        self.result = QPResult(False, 0, 0)
        #: a cost matrix that never changes (stage 2's Q_u): not sent again on update
        self.fixed_H: np.ndarray | None = None
        #: per (equality rows, inequality rows): the constraint matrix, bounds and senses, reused
        self.bufs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def buffers(self, n: int, m: int, r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, b_upper, b_lower, sense) for n variables, m equality rows then r inequality rows
        (the bounds' n entries first; ``sense`` marks the equalities, 5)."""
        b = self.bufs.get((m, r))
        if b is None:
            sense = np.zeros(n + m + r, dtype=np.int32)
            sense[n:n + m] = 5
            b = self.bufs[(m, r)] = (np.zeros((m + r, n)), np.zeros(n + m + r), np.full(n + m + r, -_INF), sense)
        return b

    def solve(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
              sense: np.ndarray, key: int) -> tuple[np.ndarray, int, int]:
        """Set up (a new shape) or update, then solve: (x, exitflag, iterations). On DAQP's C API
        (:mod:`~forceskills.control.daqp_direct`) x is the workspace's own buffer, valid until its
        next solve."""
        nv, nr = H.shape[0], A.shape[0]
        d = self.direct
        if (d is None and self.model is None) or nv != self._nv or nr != self._nr or key != self._key:
            return self._setup_and_solve(H, f, A, bu, bl, sense, key)
        if d is not None:  # the same calls as daqp.Model's below, without its wrapper
            if self.fixed_H is H:
                flag = d.update(None, f, A if nr else None, bu, bl)
            else:
                flag = d.update(H, f, A if nr else None, bu, bl)
            if flag == NOT_USABLE:  # an array it cannot point at: this cycle on daqp.Model
                return self._setup_and_solve(H, f, A, bu, bl, sense, key)
            exitflag, iterations = d.solve()
            return d.x, exitflag, iterations
        model = self.model
        assert model is not None
        if self.fixed_H is H:  # stage 2's Q_u: the model keeps it (and its factorisation), ~1 µs less
            if A.shape[0]:
                model.update(f=f, A=A, bupper=bu, blower=bl)
            else:
                model.update(f=f, bupper=bu, blower=bl)
        elif A.shape[0]:  # the senses stay the model's own: its last active set warm-starts the solve
            model.update(H=H, f=f, A=A, bupper=bu, blower=bl)
        else:
            model.update(H=H, f=f, bupper=bu, blower=bl)
        return self._model_solve(model, nv)

    def _model_solve(self, model: daqp.Model, n: int) -> tuple[np.ndarray, int, int]:
        """``daqp.Model.solve``: (x, exitflag, iterations)."""
        try:
            x, _fval, exitflag, info = model.solve()
        except RuntimeError:  # the model lost its set-up: solve afresh next time
            self.model = None
            return _NAN_X(n), -100, 0
        return x, int(exitflag), int(info["iterations"])

    def _setup_and_solve(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                         sense: np.ndarray, key: int) -> tuple[np.ndarray, int, int]:
        """A new model for this shape (DAQP's C API when its arrays allow it), then its first solve."""
        self.model = self.direct = None
        self._nv = -1
        if daqp_direct.available() and daqp_direct.pointable(H, f, A, bu, bl) and \
                daqp_direct.pointable(sense, dtype=np.int32):
            d = daqp_direct.DirectModel()
            flag = d.setup(H, f, A, bu, bl, sense)
            if flag < 0:  # e.g. a cost that is not positive definite: no model to solve (never raises)
                return _NAN_X(H.shape[0]), flag, 0
            self.direct = d
            self._nv, self._nr, self._key = H.shape[0], A.shape[0], key
            exitflag, iterations = d.solve()
            return d.x, exitflag, iterations
        model = daqp.Model()
        flag = model.setup(H, f, A, bu, bl, sense)
        flag = int(flag[0] if isinstance(flag, tuple) else flag)
        if flag < 0:
            return _NAN_X(H.shape[0]), flag, 0
        self.model = model
        self._nv, self._nr, self._key = H.shape[0], A.shape[0], key
        return self._model_solve(model, H.shape[0])

    def set_result(self, ok: bool, exitflag: int, iterations: int) -> QPResult:
        r = self.result
        r.ok, r.exitflag, r.iterations = ok, exitflag, iterations
        return r

    def reset(self) -> None:
        self.model = self.direct = None


_EMPTY = np.zeros(0)
#: a level's (or stage 2's) kept rows J u = J u⁰ are met by the u⁰ of the level above, so the problem is
#: feasible; with the rows nearly dependent and bounds active at u⁰ the feasible set can be a sliver, and
#: DAQP called it infeasible (exitflag −1) in 5 of the solves of 200 random three-level states (an audit at
#: issue 15's stop 30): the level then got nothing for the cycle. Its failure path solves once more with
#: those rows relaxed by this, relative: 1e-9 rescued 2 of 5, 1e-8 4 of 5, 1e-6 all 5
RELAX_KEPT = 1e-6


def _NAN_X(n: int) -> np.ndarray:
    """The solution of a solve that did not happen (failure path only)."""
    return np.full(n, np.nan)


class TwoStageQP:
    """Stage 1 (tracking) and stage 2 (null space) for ``n`` joints."""

    def __init__(self, n: int) -> None:
        self.n = n
        #: level and stage-2 solves that failed and were tried again relaxed, and how many of those solved
        self.relaxed_retries = 0
        self.relaxed_rescued = 0
        daqp_direct.available()  # DAQP's library located and its version read here, not in the first solve
        self._ws1 = _Workspace()
        self._ws2 = _Workspace()
        self._levels: dict[int, _Workspace] = {}

    def reset(self) -> None:
        self._ws1.reset()
        self._ws2.reset()
        for ws in self._levels.values():
            ws.reset()

    def stage1(self, H: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               G: np.ndarray, h: np.ndarray, soft: np.ndarray, rho: np.ndarray,
               key: int = 0) -> tuple[np.ndarray, np.ndarray, QPResult]:
        """min ½uᵀHu + fᵀu + Σρ_i ε_i²  s.t. lo ≤ u ≤ hi, G u − S ε ≤ h, ε ≥ 0.

        ``soft`` is a boolean per row of G; each soft row gets its own slack.
        Returns (u, ε, result)."""
        n = self.n
        ns = np.count_nonzero(soft) if soft.size else 0  # (a bool sum costs ~1 µs more per call)
        if ns == 0:  # no slacks: the problem as it stands
            r = G.shape[0]
            _, bu, bl, sense = self._ws1.buffers(n, 0, r)
            bu[:n] = hi
            bu[n:] = h
            bl[:n] = lo
            ws = self._ws1
            z, flag, it = ws.solve(H, f, G, bu, bl, sense, key)
            ok = flag in EXIT_OK and all_finite(z)
            if not ok:
                ws.reset()
            return z, _EMPTY, ws.set_result(ok, flag, it)
        nz = n + ns
        Hz = np.zeros((nz, nz))
        Hz[:n, :n] = H
        fz = np.zeros(nz)
        fz[:n] = f
        A = np.zeros((G.shape[0], nz))
        A[:, :n] = G
        if ns:
            idx = np.flatnonzero(soft)
            Hz[n + np.arange(ns), n + np.arange(ns)] = 2.0 * rho[idx]
            A[idx, n + np.arange(ns)] = -1.0
        bu = np.concatenate([hi, np.full(ns, _INF), h])
        bl = np.concatenate([lo, np.zeros(ns), np.full(G.shape[0], -_INF)])
        sense = np.zeros(nz + G.shape[0], dtype=np.int32)
        z, flag, it = self._ws1.solve(Hz, fz, A, bu, bl, sense, key)
        ok = flag in EXIT_OK and bool(np.all(np.isfinite(z)))
        if not ok:
            self._ws1.reset()
        return z[:n].copy(), z[n:].copy(), QPResult(ok, flag, it)

    def fix_stage2_cost(self, Qu: np.ndarray) -> None:
        """Stage 2's Q_u never changes (the caller's promise: DAQP's setup takes no read-only array):
        its model keeps it between updates."""
        self._ws2.fixed_H = Qu

    def stage2(self, Qu: np.ndarray, gu: np.ndarray, J: np.ndarray, Ju0: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, G: np.ndarray, h_eff: np.ndarray, key: int = 0) -> tuple[np.ndarray, QPResult]:
        """min ½uᵀQ_u u + g_uᵀu  s.t. J u = J u⁰, lo ≤ u ≤ hi, G u ≤ h + ε⁰ (12)."""
        return self.constrained(self._ws2, Qu, gu, J, Ju0, lo, hi, G, h_eff, key)

    def level(self, index: int, H: np.ndarray, f: np.ndarray, E: np.ndarray, e: np.ndarray, lo: np.ndarray,
              hi: np.ndarray, G: np.ndarray, h_eff: np.ndarray, key: int = 0) -> tuple[np.ndarray, QPResult]:
        """Level ``index`` (≥ 1) of the hierarchy: min ½uᵀHu + fᵀu s.t. E u = e (the levels above),
        lo ≤ u ≤ hi, G u ≤ h + ε⁰; on the level's own workspace (its own warm start)."""
        ws = self._levels.get(index)
        if ws is None:
            ws = self._levels[index] = _Workspace()
        return self.constrained(ws, H, f, E, e, lo, hi, G, h_eff, key)

    def constrained(self, ws: "_Workspace", Qu: np.ndarray, gu: np.ndarray, J: np.ndarray,
                    Ju0: np.ndarray, lo: np.ndarray, hi: np.ndarray, G: np.ndarray, h_eff: np.ndarray,
                    key: int = 0) -> tuple[np.ndarray, QPResult]:
        """min ½uᵀQ_u u + g_uᵀu  s.t. J u = J u⁰ (equality rows), lo ≤ u ≤ hi, G u ≤ h_eff."""
        n, m, r = self.n, J.shape[0], G.shape[0]
        A, bu, bl, sense = ws.buffers(n, m, r)  # J u = J u⁰ as equality rows
        A[:m] = J  # (into the workspace's own rows also without G: the solver keeps pointing at them)
        if r:
            A[m:] = G
        bu[:n] = hi
        bu[n:n + m] = Ju0
        bu[n + m:] = h_eff
        bl[:n] = lo
        bl[n:n + m] = Ju0
        u, flag, it = ws.solve(Qu, gu, A, bu, bl, sense, key)
        ok = flag in EXIT_OK and all_finite(u)
        if not ok:
            ws.reset()
            if m:  # the failure path only: once more with the kept rows relaxed (see RELAX_KEPT)
                u, flag, it2 = self._relaxed(ws, Qu, gu, A, bu, bl, sense, n, m, key)
                it += it2
                ok = flag in EXIT_OK and all_finite(u)
                self.relaxed_retries += 1
                self.relaxed_rescued += ok
        return u, ws.set_result(ok, flag, it)

    @staticmethod
    def _relaxed(ws: "_Workspace", Qu: np.ndarray, gu: np.ndarray, A: np.ndarray, bu: np.ndarray,
                 bl: np.ndarray, sense: np.ndarray, n: int, m: int, key: int) -> tuple[np.ndarray, int, int]:
        """The problem with its m equality rows as inequalities ±RELAX_KEPT·(1 + |e|) around e, on a model
        set up for it and dropped after (the next cycle's solve sets up its equalities again)."""
        bu2, bl2, sense2 = bu.copy(), bl.copy(), sense.copy()
        e = bu[n:n + m]
        d = RELAX_KEPT * (1.0 + np.abs(e))
        bu2[n:n + m] = e + d
        bl2[n:n + m] = e - d
        sense2[n:n + m] = 0
        x, flag, it = ws._setup_and_solve(Qu, gu, A, bu2, bl2, sense2, key)
        x = np.array(x, copy=True)  # the model's own buffer goes with it
        ws.reset()
        return x, flag, it
