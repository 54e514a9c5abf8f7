"""Task variables: absolute and relative (leader-follower) frame poses, eq. (3), (45), (46).

A task vector is a chosen subset of ``[x, y, z, φ, θ, ψ]``: the position of
the follower frame and its intrinsic XYZ Euler angles (``tasks/euler.py``),
relative to the leader frame (or to the robot base for an absolute task).
For each, per cycle: the value x = f(q), the analytic Jacobian J with
ẋ = J q̇ (Euler *rates*, not angular velocity), and J̇q̇, so that the
prediction (4) ẍ = J̇q̇ + J q̈ holds exactly.

Relative kinematics, with d = p_F − p_L, all vectors in base coordinates and
R_L the leader's rotation:

    p    = R_Lᵀ d
    ṗ    = R_Lᵀ (ḋ − ω_L × d)
    ω_r  = R_Lᵀ (ω_F − ω_L)                     (relative angular velocity, leader frame)
    ė    = T(φ, θ)⁻¹ ω_r                        (Euler rates)
    p̈|q̈=0 = R_Lᵀ (d̈ − ω̇_L × d − ω_L × ḋ − ω_L × (ḋ − ω_L × d))
    ω̇_r|q̈=0 = R_Lᵀ (ω̇_F − ω̇_L − ω_L × (ω_F − ω_L))
    ë|q̈=0 = T⁻¹ (ω̇_r − Ṫ ė)

The relative task spans the joints of both arms by default. With
``follower_joints`` given (leader-follower, section 6.1) the Jacobian keeps
only the follower's columns and the leader's motion enters as the
feed-forward velocity ``drift = J_leader · q̇_leader``; the leader's joint
acceleration is assumed zero over one cycle (it is not the follower
controller's to choose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from forceskills.errors import TaskError
from forceskills.robots.model import RobotModel
from forceskills.tasks.euler import (
    SINGULARITY_COS,
    matrix_to_euler,
    rate_matrix_dot,
    rate_matrix_inverse,
)

COMPONENTS: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi")
_ALIASES = {"φ": "phi", "θ": "theta", "ψ": "psi", "rx": "phi", "ry": "theta", "rz": "psi"}
#: components that are angles (wrapped when errors are formed)
ANGULAR = frozenset({"phi", "theta", "psi"})


def normalize_components(components: Sequence[str] | str) -> tuple[str, ...]:
    """Canonical component names, in task-vector order; a TaskError for bad input."""
    if isinstance(components, str):
        components = [c for c in components.replace(",", " ").split() if c]
    out = []
    for c in components:
        c2 = _ALIASES.get(c, c.lower() if isinstance(c, str) else c)
        if c2 not in COMPONENTS:
            raise TaskError(f"unknown task component '{c}'; valid: {', '.join(COMPONENTS)}")
        if c2 in out:
            raise TaskError(f"task component '{c}' given twice")
        out.append(c2)
    if not out:
        raise TaskError("a task needs at least one component")
    return tuple(sorted(out, key=COMPONENTS.index))


def _skew(a: np.ndarray, out: np.ndarray) -> np.ndarray:
    """[a]x, so that [a]x b = a × b (filled in place)."""
    out[0, 1], out[0, 2] = -a[2], a[1]
    out[1, 0], out[1, 2] = a[2], -a[0]
    out[2, 0], out[2, 1] = -a[1], a[0]
    return out


@dataclass
class TaskState:
    """One evaluation of a task variable (all arrays preallocated, reused)."""

    x: np.ndarray  # (m,) value
    xdot: np.ndarray  # (m,) ẋ = J q̇_cols + drift
    J: np.ndarray  # (m, len(columns))
    dJdq: np.ndarray  # (m,) J̇ q̇ (with the full q̇, leader motion included)
    drift: np.ndarray  # (m,) velocity not produced by the columns (leader feed-forward)
    columns: np.ndarray  # indices into q of the Jacobian's columns
    singular: bool = False  # Euler singularity: rates are not trustworthy
    cos_theta: float = 1.0


@dataclass
class PoseTask:
    """Pose of ``follower`` relative to ``leader`` (or to the base), as a
    subset of [x y z φ θ ψ].

    ``follower_joints`` (a group name like ``"right"`` or a list of joint
    names) restricts the Jacobian to those columns (leader-follower).
    """

    robot: RobotModel
    follower: str
    leader: str | None = None
    components: Sequence[str] | str = COMPONENTS
    follower_joints: str | Sequence[str] | None = None
    name: str = ""
    _rows: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.components = normalize_components(self.components)
        self._fid = self.robot.frame_id(self.follower)
        self._lid = self.robot.frame_id(self.leader) if self.leader is not None else None
        if self.leader is not None and self.leader == self.follower:
            raise TaskError("leader and follower frames must differ")
        self._rows = np.array([COMPONENTS.index(c) for c in self.components], dtype=int)
        self._euler_rows = self._rows[self._rows >= 3] - 3
        self._needs_inverse = any(c in ("phi", "psi") for c in self.components)
        self.angular_mask = np.array([c in ANGULAR for c in self.components])
        n = self.robot.nq
        if self.follower_joints is None:
            cols = np.arange(n)
        elif isinstance(self.follower_joints, str):
            if self.follower_joints not in self.robot.groups:
                raise TaskError(
                    f"robot '{self.robot.name}' has no joint group '{self.follower_joints}'; "
                    f"groups: {', '.join(self.robot.groups) or 'none'}"
                )
            cols = self.robot.joint_indices(self.robot.groups[self.follower_joints].joint_names)
        else:
            cols = self.robot.joint_indices(list(self.follower_joints))
        self.columns = np.sort(cols)
        mask = np.ones(n, dtype=bool)
        mask[self.columns] = False
        self._others = np.flatnonzero(mask)
        if not self.name:
            rel = f"{self.follower}/{self.leader}" if self.leader else self.follower
            self.name = f"pose[{rel}]"
        m = len(self.components)
        self.dim = m
        #: all six components over all joints: no row/column selection per cycle
        self._full = m == 6 and self._others.size == 0
        # workspace
        self._poseF = np.eye(4)
        self._poseL = np.eye(4)
        self._JF = np.zeros((6, n))
        self._JL = np.zeros((6, n))
        self._tF = np.zeros(6)
        self._tL = np.zeros(6)
        self._aF = np.zeros(6)
        self._aL = np.zeros(6)
        self._J6 = np.zeros((6, n))
        self._x6 = np.zeros(6)
        self._xd6 = np.zeros(6)
        self._dd6 = np.zeros(6)
        self._Tinv = np.zeros((3, 3))
        self._Tdot = np.zeros((3, 3))
        self._R = np.eye(3)
        self._S1 = np.zeros((3, 3))
        self._S2 = np.zeros((3, 3))
        self.state = TaskState(
            x=np.zeros(m), xdot=np.zeros(m), J=np.zeros((m, len(self.columns))),
            dJdq=np.zeros(m), drift=np.zeros(m), columns=self.columns,
        )

    @property
    def m(self) -> int:
        return self.dim

    def evaluate(self, q: np.ndarray, v: np.ndarray, update: bool = True) -> TaskState:
        """Value, Jacobian, J̇q̇ and drift at (q, q̇). With ``update=False`` the
        robot workspace is assumed already filled by
        ``robot.update_kinematics(q, v)`` this cycle (several tasks, one FK)."""
        rob = self.robot
        if update:
            if q.shape != (rob.nq,) or v.shape != (rob.nq,):
                raise TaskError(f"q and v must have shape ({rob.nq},)")
            rob.update_kinematics(q, v)
        rob.read_frame(self._fid, self._poseF, self._JF, self._tF, self._aF)
        RF = self._poseF[:3, :3]
        pF = self._poseF[:3, 3]
        vF, wF = self._tF[:3], self._tF[3:]
        aF, alF = self._aF[:3], self._aF[3:]
        J6, x6, xd6, dd6 = self._J6, self._x6, self._xd6, self._dd6
        if self._lid is None:
            x6[:3] = pF
            self._R[:, :] = RF
            J6[:, :] = self._JF
            xd6[:] = self._tF
            dd6[:] = self._aF
        else:
            rob.read_frame(self._lid, self._poseL, self._JL, self._tL, self._aL)
            RL = self._poseL[:3, :3]
            pL = self._poseL[:3, 3]
            vL, wL = self._tL[:3], self._tL[3:]
            aL, alL = self._aL[:3], self._aL[3:]
            d = pF - pL
            dd = vF - vL
            RLt = RL.T
            x6[:3] = RLt @ d
            np.matmul(RLt, RF, out=self._R)
            Sd = _skew(d, self._S1)
            Sw = _skew(wL, self._S2)
            JwL = self._JL[3:]
            # [d]x J_wL: the leader's rotation swings the follower's offset
            J6[:3] = RLt @ (self._JF[:3] - self._JL[:3] + Sd @ JwL)
            J6[3:] = RLt @ (self._JF[3:] - JwL)
            y = dd - Sw @ d
            xd6[:3] = RLt @ y
            wr = wF - wL
            xd6[3:] = RLt @ wr
            dd6[:3] = RLt @ ((aF - aL) + Sd @ alL - Sw @ (dd + y))
            dd6[3:] = RLt @ ((alF - alL) - Sw @ wr)
        # Euler part: angles, rates and their J̇q̇
        matrix_to_euler(self._R, x6[3:])
        phi, theta = x6[3], x6[4]
        ct = math.cos(theta)
        Tinv = rate_matrix_inverse(phi, theta, self._Tinv)
        edot = Tinv @ xd6[3:]
        Tdot = rate_matrix_dot(phi, theta, edot[0], edot[1], self._Tdot)
        J6[3:] = Tinv @ J6[3:]
        dd6[3:] = Tinv @ (dd6[3:] - Tdot @ edot)
        xd6[3:] = edot
        st = self.state
        if self._full:
            st.x[:] = x6
            st.dJdq[:] = dd6
            st.xdot[:] = xd6
            st.J[:, :] = J6
        else:
            rows = self._rows
            st.x[:] = x6[rows]
            st.dJdq[:] = dd6[rows]
            st.xdot[:] = xd6[rows]
            Jr = J6[rows]
            st.J[:, :] = Jr[:, self.columns]
            if self._others.size:
                st.drift[:] = Jr[:, self._others] @ v[self._others]
        st.cos_theta = ct
        st.singular = bool(self._needs_inverse and abs(ct) < SINGULARITY_COS)
        return st
