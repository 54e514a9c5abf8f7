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
from typing import Sequence

import numpy as np

from forceskills.errors import ConfigError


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
        self._blocks = []
        for b in blocks:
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
            self._blocks.append((rsel, csel, k, np.zeros((k, cols.size)), np.zeros((k, k)), np.zeros(k)))
        self.m, self.n = m, n
        self.damping = float(damping)
        self.mu = np.full(m, np.nan)
        self._res = np.zeros(n)
        self._eye = {k: np.eye(k) for k in {b[2] for b in self._blocks}}
        self._share = np.zeros(n)

    @classmethod
    def single(cls, m: int, n: int, columns: Sequence[int] | None = None, damping: float = 0.0) -> "WrenchEstimator":
        """All m rows from the given columns (default: all n joints)."""
        cols = tuple(range(n)) if columns is None else tuple(int(c) for c in columns)
        return cls(m, n, [WrenchBlock(tuple(range(m)), cols)], damping)

    def estimate(self, J: np.ndarray, r: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """µ for the stacked task Jacobian J (m × n) and joint residual r (n,)."""
        mu = self.mu if out is None else out
        mu[:] = np.nan
        res = self._res
        res[:] = r
        lam2 = self.damping ** 2
        for rows, cols, k, A, AAt, rhs in self._blocks:
            Jr = J[rows]
            A[:, :] = Jr[:, cols]
            np.matmul(A, A.T, out=AAt)
            if lam2 > 0:
                AAt += lam2 * self._eye[k]
            np.matmul(A, res[cols], out=rhs)
            mub = np.linalg.solve(AAt, rhs)
            mu[rows] = mub
            # remove this block's share from every joint's residual
            np.matmul(Jr.T, mub, out=self._share)
            res -= self._share
        return mu
