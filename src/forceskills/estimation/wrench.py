"""Task wrench from the observer residual, paper eq. (44): µ = (J(q)ᵀ)† r.

J is the controller's stacked task Jacobian (``ReactiveForceController.J``,
m × n, filled by ``evaluate_tasks``), restricted to chosen joint columns.
Because the task Jacobian maps joint velocities to the *task coordinate*
rates (ẋ = J q̇, Euler rates on angular components, see
``docs/conventions.md``), the power balance τ_extᵀ q̇ = µᵀ ẋ makes the
estimate conjugate to the task coordinates: τ_ext = Jᵀ µ. On position
components µ is the force in the task frame, on Euler components the
generalized torque conjugate to the Euler rates (the torque itself for small
angles).

The rows of J are processed in *blocks*: each block (a set of task rows and
the joint columns that estimate them, e.g. the relative task over the
follower arm's joints, as in the paper's leader-follower setup) solves

    µ_b = (A_bᵀ)† ( r_b − Σ_{earlier blocks c} (J_c ᵀ µ_c)|_cols_b ),   A_b = J[rows_b, cols_b]

so that a later block (the leader's absolute pose over the leader's joints)
only sees the part of its joints' residual that the earlier blocks (the
relative wrench, whose reaction the leader also feels) do not explain.

The pseudo-inverse is (Aᵀ)† = (A Aᵀ)⁻¹ A (A of full row rank, more columns
than rows), or, with ``damping`` λ > 0, the damped (A Aᵀ + λ² I)⁻¹ A, which
stays bounded near singular configurations at the price of a bias that grows
as the smallest singular value of A approaches λ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from forceskills.errors import ConfigError

_SOLVE: Any = None  # np.linalg.solve's own kernel, without its wrapper (see WrenchEstimator._factor)
try:
    from numpy.linalg import _umath_linalg

    _SOLVE = _umath_linalg.solve
except (ImportError, AttributeError):  # pragma: no cover - a NumPy that moved it: its public solve then
    pass


@dataclass(frozen=True)
class WrenchBlock:
    """Task rows estimated from a set of joint columns."""

    rows: tuple[int, ...]
    columns: tuple[int, ...]


class WrenchEstimator:
    """µ = (Jᵀ)† r per block (44); rows in no block are reported as NaN."""

    def __init__(self, m: int, n: int, blocks: Sequence[WrenchBlock], damping: float = 0.0) -> None:
        if not damping >= 0:
            raise ConfigError(f"pseudo-inverse damping must be >= 0, got {damping}")
        seen: set[int] = set()
        self._blocks: list[_Block] = []
        for b in blocks:
            for what, idx in (("row", b.rows), ("column", b.columns)):
                if not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) for i in idx):
                    raise ConfigError(f"wrench block {b}: {what} indices must be integers")
                if len(set(idx)) != len(idx):
                    raise ConfigError(f"wrench block {b}: a {what} is named twice")
            rows = np.array(b.rows, dtype=int)
            cols = np.array(b.columns, dtype=int)
            if rows.size == 0 or cols.size == 0:
                raise ConfigError("a wrench block needs rows and columns")
            if rows.min() < 0 or rows.max() >= m or cols.min() < 0 or cols.max() >= n:
                raise ConfigError(f"wrench block {b} is outside a {m} x {n} Jacobian")
            if seen & set(b.rows):
                raise ConfigError("a task row belongs to two wrench blocks")
            if cols.size < rows.size:
                raise ConfigError(
                    f"wrench block with {rows.size} rows needs at least as many joint columns, got {cols.size}")
            seen |= set(b.rows)
            k = rows.size
            # contiguous index sets become slices (views instead of fancy-index copies)
            rsel = slice(int(rows[0]), int(rows[-1]) + 1) if np.all(np.diff(rows) == 1) else rows
            csel = slice(int(cols[0]), int(cols[-1]) + 1) if np.all(np.diff(cols) == 1) else cols
            self._blocks.append(_Block(rsel, csel, k, cols.size))
        self.m, self.n = m, n
        self._last = self._blocks[-1] if self._blocks else None
        self.damping = float(damping)
        self.mu = np.full(m, np.nan)
        self._res = np.zeros(n)
        self._share = np.zeros(n)
        # blocks of one shape are factorized together (stacked A, A Aᵀ, P)
        self._groups: list[_Group] = []
        for shape in dict.fromkeys((b.k, b.c) for b in self._blocks):
            members = [b for b in self._blocks if (b.k, b.c) == shape]
            g = _Group(members, np.zeros((len(members),) + shape), np.zeros((len(members), shape[0], shape[0])),
                       np.zeros((len(members),) + shape), np.eye(shape[0]))
            for i, blk in enumerate(members):
                blk.P = g.P[i]
            self._groups.append(g)
        # the J the pseudo-inverses were formed for (several estimates per J: the
        # observer's wrench and the true one are taken at the same q)
        self._J = np.full((m, n), np.nan)
        self._differs = np.zeros((m, n), dtype=bool)

    @classmethod
    def single(cls, m: int, n: int, columns: Sequence[int] | None = None, damping: float = 0.0) -> "WrenchEstimator":
        """All m rows from the given columns (default: all n joints)."""
        cols = tuple(range(n)) if columns is None else tuple(int(c) for c in columns)
        return cls(m, n, [WrenchBlock(tuple(range(m)), cols)], damping)

    def _factor(self, J: np.ndarray) -> None:
        """P_b = (A_b A_bᵀ + λ² I)⁻¹ A_b per block, so that µ_b = P_b r_b.

        The solve is NumPy's own LAPACK kernel, the one ``np.linalg.solve`` calls, written into
        P: the same bits without the wrapper's checks and allocation. A block whose A Aᵀ is
        exactly singular (a pivot of 0: a Panda at q = 0) gets P = NaN, so its µ is NaN (the
        wrench unknown, which the safety layer acts on), where ``np.linalg.solve`` would raise
        inside the control loop."""
        lam2 = self.damping ** 2
        for g in self._groups:
            for i, b in enumerate(g.blocks):
                g.A[i] = J[b.rows][:, b.cols]
            np.matmul(g.A, g.A.transpose(0, 2, 1), out=g.AAt)
            if lam2 > 0:
                g.AAt += lam2 * g.eye
            if _SOLVE is not None:
                with np.errstate(invalid="ignore", over="ignore", divide="ignore", under="ignore"):
                    _SOLVE(g.AAt, g.A, signature="dd->d", out=g.P)
            else:  # pragma: no cover - see _SOLVE
                for i in range(len(g.blocks)):
                    try:
                        g.P[i] = np.linalg.solve(g.AAt[i], g.A[i])
                    except np.linalg.LinAlgError:
                        g.P[i] = np.nan
        self._J[:, :] = J

    def estimate(self, J: np.ndarray, r: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """µ for the stacked task Jacobian J (m × n) and joint residual r (n,)."""
        if np.count_nonzero(np.not_equal(J, self._J, out=self._differs)):
            self._factor(J)
        mu = self.mu if out is None else out
        mu[:] = np.nan
        res = self._res
        res[:] = r
        last = self._last
        for b in self._blocks:
            np.matmul(b.P, res[b.cols], out=b.mu)
            mu[b.rows] = b.mu
            if b is last:  # no later block reads the residual
                break
            # remove this block's share from every joint's residual
            np.matmul(J[b.rows].T, b.mu, out=self._share)
            res -= self._share
        return mu


class _Block:
    """One block: its index sets (k rows, c columns), P = (A Aᵀ)⁻¹ A (a view of its group's), µ."""

    def __init__(self, rows: slice | np.ndarray, cols: slice | np.ndarray, k: int, c: int) -> None:
        self.rows, self.cols, self.k, self.c = rows, cols, k, c
        self.P = np.zeros((k, c))
        self.mu = np.zeros(k)


@dataclass
class _Group:
    """Blocks of one shape, factorized together: stacked A = J[rows, cols], A Aᵀ, P."""

    blocks: list[_Block]
    A: np.ndarray
    AAt: np.ndarray
    P: np.ndarray
    eye: np.ndarray
