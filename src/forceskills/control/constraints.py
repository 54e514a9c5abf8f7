"""Constraints as objects: each one writes its rows of the stage-1/stage-2 QP into a preallocated block.

A constraint acts on the joint accelerations u of one cycle. It may tighten
the simple bounds lo ≤ u ≤ hi (joint limits, (5)-(7)) and/or add rows
G u ≤ h, hard or soft with a slack weight ρ (38)-(39), each with a label for
the infeasibility diagnosis. The controller calls every constraint once per
cycle, in order, with the cycle's state (:class:`CycleState`); a constraint
writes into the arrays it is handed and allocates nothing.

Shipped constraints:

* :class:`JointLimitConstraint`: invariance control of the joint limits
  (5)-(7), simple bounds (always first: its bounds are also the fallback's);
* :class:`ForceBoundConstraint`: robust force bounds (16)-(32), (37) on the
  axes whose command carries a :class:`~forceskills.control.commands.ForceBound`;
* :class:`WorkspaceBox`: task positions kept inside [lo, hi] per component
  by the same discrete-time invariance reasoning as the joint limits.

Writing one's own: implement :class:`Constraint` (``max_rows``, ``bind``,
``write``) and pass it to :meth:`ReactiveForceController.add_constraint`
(``docs/architecture.md``, ``examples/03_custom_constraint.py``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol, Sequence, runtime_checkable

import numpy as np

from forceskills.control.commands import ForceBound
from forceskills.control.force_bounds import ROW_MARGIN, vertices
from forceskills.control.joint_limits import JointAccelerationBounds, max_next_rate_scalar
from forceskills.control.kernels import robust_bounds
from forceskills.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from forceskills.control.controller import ReactiveForceController


class CycleState:
    """What a constraint sees in one cycle: the controller's own arrays (read only).

    ``q``, ``v``: the joint state the controller integrates from; ``x``,
    ``xdot``, ``J``, ``dJdq``: the stacked task state (3), (4); ``mu``: the
    wrench per axis (zero where unknown; ``wrench_known`` False when the cell judged it
    implausible this cycle); ``a_prev``, ``u_prev``: the task
    acceleration J u + J̇q̇ and the joint acceleration u the previous cycle
    commanded (what (4) predicted the robot would do); ``ts``: the sampling time."""

    __slots__ = ("q", "v", "x", "xdot", "J", "dJdq", "mu", "a_prev", "u_prev", "ts", "wrench_known")

    def __init__(self, x: np.ndarray, xdot: np.ndarray, J: np.ndarray, dJdq: np.ndarray, mu: np.ndarray,
                 ts: float, a_prev: np.ndarray | None = None, u_prev: np.ndarray | None = None) -> None:
        n = J.shape[1]
        self.q = np.zeros(n)
        self.v = np.zeros(n)
        self.x, self.xdot, self.J, self.dJdq, self.mu = x, xdot, J, dJdq, mu
        self.a_prev = np.zeros(x.shape[0]) if a_prev is None else a_prev
        self.u_prev = np.zeros(n) if u_prev is None else u_prev
        self.ts = float(ts)
        #: False when the cell judged this cycle's wrench implausible (force rows are then left out)
        self.wrench_known = True


class RowBlock:
    """Preallocated rows G u ≤ h of one cycle (soft rows: G u − ε ≤ h with slack weight ρ)."""

    def __init__(self, n: int, capacity: int) -> None:
        self.n = n
        self.capacity = capacity
        self.G = np.zeros((capacity, n))
        self.h = np.zeros(capacity)
        self.soft = np.zeros(capacity, dtype=bool)
        self.rho = np.zeros(capacity)
        self.labels: list[str] = []
        self.count = 0
        self._views: tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None = None

    def clear(self) -> None:
        self.count = 0
        self.labels.clear()

    def add(self, label: str, soft: bool = False, rho: float = 0.0) -> int:
        """Reserve the next row (its G row and h are the caller's to fill); returns its index."""
        r = self.count
        if r >= self.capacity:  # pragma: no cover - max_rows is a constraint's contract
            raise ConfigError(f"constraint rows exceed the block's capacity {self.capacity} (at '{label}')")
        self.soft[r] = soft
        self.rho[r] = rho
        self.labels.append(label)
        self.count = r + 1
        return r

    def views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(G, h, soft, ρ) of the rows added since :meth:`clear` (views, made again only when the
        count changes)."""
        k = self.count
        v = self._views
        if v is None or v[0] != k:
            v = self._views = (k, (self.G[:k], self.h[:k], self.soft[:k], self.rho[:k]))
        return v[1]


@runtime_checkable
class Constraint(Protocol):
    """A constraint on the joint accelerations of one cycle."""

    #: the most rows :meth:`write` adds in one cycle
    max_rows: int

    def bind(self, controller: "ReactiveForceController") -> None:
        """Resolve names (axes, joints) against the controller, once, when added."""
        ...

    def write(self, s: CycleState, lo: np.ndarray, hi: np.ndarray, block: RowBlock) -> None:
        """Tighten ``lo``/``hi`` in place and/or add rows to ``block``."""
        ...


class JointLimitConstraint:
    """Joint position, velocity and acceleration limits by invariance control (5)-(7): simple bounds."""

    max_rows = 0

    def __init__(self, q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                 ts: float) -> None:
        self.bounds = JointAccelerationBounds(q_min, q_max, v_max, a_max, ts)

    def bind(self, controller: "ReactiveForceController") -> None:
        return None

    def write(self, s: CycleState, lo: np.ndarray, hi: np.ndarray, block: RowBlock) -> None:
        self.bounds.compute(s.q, s.v, lo, hi)


class ForceBoundConstraint:
    """Robust force bounds (16)-(32), (37): one upper row per force-bounded axis, and a lower row
    once the force is certainly above F_min (every vertex of the noise and model-error box).

    Along an axis with direction s: F = −s·µ (pressing positive), ξ̇ = s·ẋ, and
    the rows bound s·(J̇q̇ + J u) (33g-h). Soft bounds get a slack (38)-(39)."""

    def __init__(self, m: int) -> None:
        self.max_rows = 2 * m
        self.m = m
        self._bounds: list[ForceBound | None] = [None] * m
        #: the uncertainty box's vertices per bounded axis (computed when the bound is set)
        self._vertices: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None] = [None] * m
        self._axes: list[int] = []
        self._fmin_active = np.zeros(m, dtype=bool)
        #: the measured contact force per axis this cycle (NaN on axes without a bound)
        self.contact_force = np.full(m, np.nan)
        self._labels: list[tuple[str, str]] = [("", "")] * m

    def bind(self, controller: "ReactiveForceController") -> None:
        self._labels = [(f"force_max[{a}]", f"force_min[{a}]") for a in controller.axis_names]

    def configure(self, axis: int, bound: ForceBound | None) -> None:
        """The force bound of one axis from the next cycle on (None: unbounded); F_min re-arms."""
        self._bounds[axis] = bound
        self._vertices[axis] = vertices(bound) if bound is not None else None
        self._fmin_active[axis] = False
        self._axes = [k for k in range(self.m) if self._bounds[k] is not None]

    @property
    def axes(self) -> list[int]:
        return self._axes

    def write(self, s: CycleState, lo: np.ndarray, hi: np.ndarray, block: RowBlock) -> None:
        self.contact_force[:] = np.nan
        if not s.wrench_known:  # no force is known: the axes are brought to rest by the controller instead
            return
        G, h = block.G, block.h
        for i in self._axes:
            fb = self._bounds[i]
            assert fb is not None
            sgn = fb.direction
            F = -sgn * s.mu[i]
            self.contact_force[i] = F
            # F_min is enforced once the force is certainly above it (every
            # vertex of the noise and model-error box), never before contact: strictly
            # above, so F = 0 in free space does not switch on F_min = 0 without a noise box
            if F - fb.noise - fb.model_error[0] > fb.f_min:
                self._fmin_active[i] = True
            xi_dot = sgn * s.xdot[i]
            # robust_acceleration_bounds (29)-(32), compiled
            vx = self._vertices[i]
            assert vx is not None
            K, dF, v1, v2 = vx
            a_lo, a_hi = robust_bounds(F, xi_dot, s.ts, K, dF, v1, v2, fb.f_min, fb.f_max, fb.gamma,
                                       bool(self._fmin_active[i]), ROW_MARGIN)
            Ji = s.J[i]
            is_soft, weight = fb.soft is not None, fb.soft or 0.0
            # upper bound: s (J̇q̇ + J u) ≤ a_hi      (33g), (37)
            r = block.add(self._labels[i][0], is_soft, weight)
            np.multiply(sgn, Ji, out=G[r])
            h[r] = a_hi - sgn * s.dJdq[i]
            if math.isfinite(a_lo):
                # lower bound: −s (J̇q̇ + J u) ≤ −a_lo   (33h), (37)
                r = block.add(self._labels[i][1], is_soft, weight)
                np.multiply(-sgn, Ji, out=G[r])
                h[r] = -a_lo + sgn * s.dJdq[i]


class WorkspaceBox:
    """Task positions kept inside [lo, hi] per component, braking in time: it never crosses a wall.

    For each listed axis the task position x is treated as the double
    integrator of (4) (x_{k+1} = x + Ts ẋ + ½ Ts² ẍ, ẍ = J̇q̇ + J u) and kept in
    the set from which it can still stop before the wall braking at
    ``brake`` (m/s²): the same closed-form one-step viability bound as the
    joint limits (:func:`~forceskills.control.joint_limits.max_next_rate_scalar`),
    as rows  J_i u ≤ a_hi − J̇q̇_i  and  −J_i u ≤ −a_lo + J̇q̇_i. On the wall
    the bound is u ≤ −brake (the paper's I-O linearised constraint, (32)
    with γ = brake); inside it is looser and inactive. A state outside the
    box is brought back braking at ``brake``. ``brake`` must be within what
    the joints can deliver along the axis, or the rows conflict with the
    joint bounds (the controller then names ``workspace[...]`` as the
    infeasible group and brakes the joints).

    The prediction (4) is exact to second order in Ts for the position and to
    first order for the velocity: along a curved joint-space path the task
    velocity after a step differs from ẋ + Ts·ẍ by O(Ts²) (Ts²·J̇·q̈ and
    ½Ts²·J̈·q̇²: an acceleration error of a few 10⁻² m/s² while the joints
    move at their limits), so a set viable for braking at exactly ``brake``
    drifts out and then needs more. Two protections, as the force bounds
    carry their model-error box v_F (19):

    * the error is measured: every cycle the box compares the measured ẋ and
      x with what the previous cycle's commanded acceleration predicted. The
      error is systematic (it follows the joint motion), so the next rate is
      corrected by the last error (a disturbance estimate) and tightened by
      twice the largest change of it seen, a maximum that decays by
      ``error_decay`` per cycle; the walls are tightened by twice the largest
      position error (at least ``margin``, 1 µm);
    * the set is viable for braking at brake − max(``reserve``·brake,
      ``reserve_abs``) while the rows allow up to ``brake``.

    (``docs/controller.md``, "Workspace box".)
    """

    def __init__(self, axes: Sequence[str], lo: Sequence[float], hi: Sequence[float], brake: float = 0.5,
                 reserve: float = 0.1, reserve_abs: float = 0.02, margin: float = 1e-6,
                 error_decay: float = 0.995, name: str = "workspace") -> None:
        self.axes = tuple(axes)
        self.lo = np.array(lo, dtype=float).reshape(-1)
        self.hi = np.array(hi, dtype=float).reshape(-1)
        if not self.axes:
            raise ConfigError("a workspace box needs at least one axis")
        if self.lo.shape != (len(self.axes),) or self.hi.shape != (len(self.axes),):
            raise ConfigError(f"a workspace box needs one lo and one hi per axis ({len(self.axes)} axes)")
        if not (np.all(np.isfinite(self.lo)) and np.all(np.isfinite(self.hi)) and np.all(self.lo < self.hi)):
            raise ConfigError(f"a workspace box needs finite lo < hi per axis, got lo={self.lo}, hi={self.hi}")
        if not (math.isfinite(brake) and brake > 0):
            raise ConfigError(f"a workspace box's braking acceleration must be positive, got {brake}")
        if not 0.0 < reserve < 1.0:
            raise ConfigError(f"a workspace box's braking reserve must be in (0, 1), got {reserve}")
        if not (0.0 <= margin and 2.0 * margin < float(np.min(self.hi - self.lo))):
            raise ConfigError(f"a workspace box's margin must be >= 0 and smaller than half the box, got {margin}")
        self.margin = float(margin)
        if not 0.0 <= error_decay < 1.0:
            raise ConfigError(f"a workspace box's error decay must be in [0, 1), got {error_decay}")
        self.error_decay = float(error_decay)
        k = len(self.axes)
        # the previous cycle's state of each axis (for the measured prediction error)
        self._x_prev = np.full(k, np.nan)
        self._v_prev = np.full(k, np.nan)
        self._bias = np.zeros(k)  # the last ẋ − predicted ẋ (m/s): the disturbance estimate
        self._v_pred_base = np.zeros(k)
        self._J_prev = np.zeros((k, 0))
        self._J_next = np.zeros((k, 0))
        self._ev = np.zeros(k)  # decaying max of its change from cycle to cycle (m/s)
        self._ex = np.zeros(k)  # decaying max of |x − predicted x| (m)
        self.brake = float(brake)
        self.reserve = float(reserve)
        self.reserve_abs = float(reserve_abs)
        self._plan = self.brake - max(self.reserve * self.brake, self.reserve_abs)
        if not self._plan > 0:
            raise ConfigError(f"a workspace box's brake {brake} m/s² leaves nothing after its reserve "
                              f"({max(self.reserve * self.brake, self.reserve_abs):g} m/s²)")
        self.name = name
        self.max_rows = 2 * len(self.axes)
        self._idx = np.zeros(len(self.axes), dtype=int)
        self._labels: list[tuple[str, str]] = []

    def bind(self, controller: "ReactiveForceController") -> None:
        self._idx = np.array([controller.axis(a) for a in self.axes], dtype=int)
        for a in self._idx:
            if controller.axis_angular(int(a)):
                raise ConfigError(f"a workspace box bounds positions; '{controller.axis_names[a]}' is an angle")
        self._labels = [(f"{self.name}_max[{a}]", f"{self.name}_min[{a}]") for a in self.axes]

    def reset(self) -> None:
        """Forget the previous cycle (the controller's ``reset``): no error is measured on the next one."""
        self._x_prev[:] = np.nan
        self._v_prev[:] = np.nan
        self._bias[:] = 0.0
        self._ev[:] = 0.0
        self._ex[:] = 0.0

    def write(self, s: CycleState, lo: np.ndarray, hi: np.ndarray, block: RowBlock) -> None:
        ts, b, bp, decay = s.ts, self.brake, self._plan, self.error_decay
        G, h = block.G, block.h
        if self._J_prev.shape[1] != s.J.shape[1]:
            self._J_prev = np.zeros((len(self.axes), s.J.shape[1]))
            self._J_next = np.zeros_like(self._J_prev)
        for k in range(len(self.axes)):
            i = int(self._idx[k])
            x, xd = float(s.x[i]), float(s.xdot[i])
            Ji = s.J[i]
            # the prediction error of the last step: measured now against what the rows predicted
            xp, vp = float(self._x_prev[k]), float(self._v_prev[k])
            first = not math.isfinite(vp)
            Jn = self._J_next[k]
            if not first:
                a = float(s.a_prev[i])
                e = xd - (float(self._v_pred_base[k]) + ts * float(Jn @ s.u_prev))
                self._ev[k] = max(abs(e - float(self._bias[k])), decay * float(self._ev[k]))
                self._bias[k] = e
                self._ex[k] = max(abs(x - (xp + ts * vp + 0.5 * ts * ts * a)), decay * float(self._ex[k]))
            # the next velocity ẋ_{k+1} = J_{k+1} q̇_{k+1}, with J_{k+1} ≈ 2 J_k − J_{k−1} (the J̇ u Ts² term of
            # a curved path, which (4) leaves out, is linear in u): J_ext q̇ + Ts J_ext u + bias
            if first:
                Jn[:] = Ji
            else:
                np.multiply(2.0, Ji, out=Jn)
                Jn -= self._J_prev[k]
            self._J_prev[k] = Ji
            self._x_prev[k], self._v_prev[k] = x, xd
            v_ext = float(Jn @ s.v) + float(self._bias[k])
            ev = 2.0 * float(self._ev[k])
            mx = max(self.margin, 2.0 * float(self._ex[k]))
            # distances to the walls after half a step at the current rate (the joint-limit form)
            up = float(self.hi[k]) - mx - x - 0.5 * ts * xd
            dn = x - float(self.lo[k]) - mx + 0.5 * ts * xd
            w_up = max_next_rate_scalar(up, bp, ts) - ev
            w_dn = max_next_rate_scalar(dn, bp, ts) - ev
            # rows on Ts J_ext u: −w_dn ≤ v_ext + Ts J_ext u ≤ w_up, braking at most at ``brake``
            u_hi = max((w_up - v_ext) / ts, (-b * ts + xd - v_ext) / ts) - ROW_MARGIN
            u_lo = min((-w_dn - v_ext) / ts, (b * ts + xd - v_ext) / ts) + ROW_MARGIN
            r = block.add(self._labels[k][0])
            G[r] = Jn
            h[r] = u_hi
            r = block.add(self._labels[k][1])
            np.negative(Jn, out=G[r])
            h[r] = -u_lo
            # the next velocity this cycle predicts, but for the u the QP chooses (checked next cycle)
            self._v_pred_base[k] = v_ext - float(self._bias[k])
