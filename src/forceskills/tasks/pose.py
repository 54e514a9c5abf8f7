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
import pinocchio as pin

from forceskills.errors import TaskError
from forceskills.robots.model import RobotModel
from forceskills.tasks.euler import (
    SINGULARITY_COS,
    matrix_to_euler,
    rate_matrix_dot,
    rate_matrix_inverse,
)
from forceskills.tasks.pose_kernel import pose_block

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


#: the pose kernel compiled in this process (by the first task built)
_KERNEL_WARM = [False]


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
        if cols.size == 0:
            raise TaskError("follower_joints needs at least one joint (none: the task's Jacobian is zero)")
        if np.unique(cols).size != cols.size:
            twice = next(j for j in cols if np.count_nonzero(cols == j) > 1)
            raise TaskError(f"follower_joints names joint '{self.robot.joint_names[twice]}' twice")
        self.columns = np.sort(cols)
        mask = np.ones(n, dtype=bool)
        mask[self.columns] = False
        self._others = np.flatnonzero(mask)
        if not isinstance(self.name, str) or "." in self.name or any(ch.isspace() for ch in self.name):
            # the axes are named TASK.COMPONENT (``ReactiveForceController.axis``)
            raise TaskError(f"a task name has no dot or space (its axes are named TASK.COMPONENT), got {self.name!r}")
        if not self.name:
            rel = f"{self.follower}/{self.leader}" if self.leader else self.follower
            self.name = f"pose[{rel}]"
        m = len(self.components)
        self.dim = m
        #: all six components over all joints: no row/column selection per cycle
        self._full = m == 6 and self._others.size == 0
        #: the workspace on the robot model's own data (``evaluate`` without ``ws``)
        self.default_workspace = self.workspace(self.robot.data)
        if not _KERNEL_WARM[0]:  # compile the pose kernel before any loop runs (once per process)
            ws, rob = self.workspace(), self.robot
            q0 = np.clip(np.zeros(rob.nq), rob.q_min, rob.q_max)
            rob.update_kinematics(q0, np.zeros(rob.nq), ws.data)
            self._compute(True, ws)
            self._compute(False, ws)
            _KERNEL_WARM[0] = True
        self.state = self.default_workspace.state

    def workspace(self, data: pin.Data | None = None) -> "PoseTaskWorkspace":
        """A workspace for evaluating this task: the Pinocchio ``data`` it reads
        the kinematics from (a new one of the robot's model by default) and the
        task's own buffers. Evaluate the same task at another q (an estimator's,
        the truth's) on another workspace without disturbing the controller's."""
        return PoseTaskWorkspace(self, self.robot.model.createData() if data is None else data)

    @property
    def m(self) -> int:
        return self.dim

    def evaluate(self, q: np.ndarray, v: np.ndarray, update: bool = True,
                 ws: "PoseTaskWorkspace | None" = None) -> TaskState:
        """Value, Jacobian, J̇q̇ and drift at (q, q̇), on workspace ``ws``
        (default: the robot model's own data). With ``update=False`` the
        workspace's data is assumed already filled by
        ``robot.update_kinematics(q, v, ws.data)`` this cycle (several tasks, one FK)."""
        rob = self.robot
        ws = self.default_workspace if ws is None else ws
        if update:
            if q.shape != (rob.nq,) or v.shape != (rob.nq,):
                raise TaskError(f"q and v must have shape ({rob.nq},)")
            rob.update_kinematics(q, v, ws.data)
        self._compute(True, ws)
        st = ws.state
        if not self._full:
            n = rob.nq
            out, rows = ws.out, self._rows
            st.x[:] = ws.x6[rows]
            st.xdot[:] = out[rows, n]
            st.dJdq[:] = out[rows, n + 1]
            Jr = out[rows, :n]
            st.J[:, :] = Jr[:, self.columns]
            if self._others.size:
                np.matmul(Jr[:, self._others], v[self._others], out=st.drift)
        return st

    def evaluate_jacobian(self, q: np.ndarray, update: bool = True,
                          ws: "PoseTaskWorkspace | None" = None) -> TaskState:
        """Value and Jacobian only, at q (the wrench estimators' need).

        ``xdot``, ``dJdq`` and ``drift`` of the returned state are left as they
        were. With ``update=False`` the workspace's data is assumed filled by
        ``robot.update_kinematics(q, data=ws.data)`` (velocities are not read)."""
        rob = self.robot
        ws = self.default_workspace if ws is None else ws
        if update:
            if q.shape != (rob.nq,):
                raise TaskError(f"q must have shape ({rob.nq},)")
            rob.update_kinematics(q, data=ws.data)
        n = rob.nq
        self._compute(False, ws)
        st = ws.state
        if not self._full:
            rows = self._rows
            st.x[:] = ws.x6[rows]
            Jr = ws.out[rows, :n]
            st.J[:, :] = Jr[:, self.columns]
        return st

    def _compute(self, motion: bool, ws: "PoseTaskWorkspace") -> None:
        """Fill x6 and [J6 | ẋ6 | J̇q̇6] (``motion=False``: x6 and J6 only), eq. (3), (45), (46): the
        kinematics' frame data into the compiled :func:`~forceskills.tasks.pose_kernel.pose_block`."""
        rob = self.robot
        RF, pF, JF, tF, aF = rob.frame_data(self._fid, motion, ws.data)
        if self._lid is None:
            RL, pL, JL, tL, aL = RF, pF, JF, tF, aF  # unused by the kernel
        else:
            RL, pL, JL, tL, aL = rob.frame_data(self._lid, motion, ws.data)
        if not motion or tF is None or aF is None or tL is None or aL is None:
            tF = aF = tL = aL = ws.x6  # unused by the kernel
        ct = pose_block(motion, self._lid is not None, RF, pF, JF, tF, aF, RL, pL, JL, tL, aL,
                        ws.B, ws.out, ws.x6)
        st = ws.state
        st.cos_theta = ct
        st.singular = bool(self._needs_inverse and abs(ct) < SINGULARITY_COS)

    def _compute_reference(self, motion: bool, ws: "PoseTaskWorkspace") -> None:
        """:meth:`_compute` in NumPy, eq. (3), (45), (46): the reference the compiled kernel is tested
        against (``tests/tasks/test_pose_kernel.py``)."""
        rob = self.robot
        n = rob.nq
        k = n + 2 if motion else n
        RF, pF, JF, tF, aF = rob.frame_data(self._fid, motion, ws.data)
        out, x6, B, A = ws.out, ws.x6, ws.B, ws.A
        if self._lid is None:
            x6[:3] = pF
            R = RF
            B[:, :n] = JF
            if motion:
                assert tF is not None and aF is not None
                B[:, n] = tF
                B[:, n + 1] = aF
                out[:3] = B[:3]
            else:
                out[:3, :n] = JF[:3]
            A = B[3:]  # the angular rows go through T⁻¹ only
        else:
            RL, pL, JL, tL, aL = rob.frame_data(self._lid, motion, ws.data)
            d = ws.d
            np.subtract(pF, pL, out=d)
            RLt = RL.T
            np.matmul(RLt, d, out=x6[:3])
            R = ws.R
            np.matmul(RLt, RF, out=R)
            # B: linear rows J_vF − J_vL + [d]x J_ωL (the leader's rotation swings
            # the follower's offset), angular rows J_ωF − J_ωL
            Bj = B[:, :n]
            np.subtract(JF, JL, out=Bj)
            d0, d1, d2 = d.tolist()
            S = ws.S
            S[0, 1], S[0, 2], S[1, 0], S[1, 2], S[2, 0], S[2, 1] = -d2, d1, d2, -d0, -d1, d0
            np.matmul(S, JL[3:], out=ws.C)
            Bj[:3] += ws.C
            if motion:
                assert tF is not None and aF is not None and tL is not None and aL is not None
                # twist and J̇q̇ columns (base coordinates), with y = ḋ − ω_L × d:
                # [y | ω_F − ω_L] and [a_F − a_L + d × α_L − ω_L × (ḋ + y) | α_F − α_L − ω_L × (ω_F − ω_L)]
                vf0, vf1, vf2, wf0, wf1, wf2 = tF.tolist()
                vl0, vl1, vl2, w0, w1, w2 = tL.tolist()
                af0, af1, af2, bf0, bf1, bf2 = aF.tolist()
                al0, al1, al2, b0, b1, b2 = aL.tolist()
                dd0, dd1, dd2 = vf0 - vl0, vf1 - vl1, vf2 - vl2
                y0, y1, y2 = dd0 + d1 * w2 - d2 * w1, dd1 + d2 * w0 - d0 * w2, dd2 + d0 * w1 - d1 * w0
                r0, r1, r2 = wf0 - w0, wf1 - w1, wf2 - w2
                u0, u1, u2 = dd0 + y0, dd1 + y1, dd2 + y2
                B[:, n] = (y0, y1, y2, r0, r1, r2)
                B[:, n + 1] = (af0 - al0 + (d1 * b2 - d2 * b1) - (w1 * u2 - w2 * u1),
                               af1 - al1 + (d2 * b0 - d0 * b2) - (w2 * u0 - w0 * u2),
                               af2 - al2 + (d0 * b1 - d1 * b0) - (w0 * u1 - w1 * u0),
                               bf0 - b0 - (w1 * r2 - w2 * r1),
                               bf1 - b1 - (w2 * r0 - w0 * r2),
                               bf2 - b2 - (w0 * r1 - w1 * r0))
            Bk = B if motion else Bj
            np.matmul(RLt, Bk[:3], out=out[:3, :k])
            np.matmul(RLt, Bk[3:], out=A[:, :k])
        # Euler part: angles, rates and their J̇q̇
        matrix_to_euler(R, x6[3:])
        phi, theta = float(x6[3]), float(x6[4])
        ct = math.cos(theta)
        Tinv = rate_matrix_inverse(phi, theta, ws.Tinv)
        if motion:
            e = ws.e
            np.matmul(Tinv, A[:, n], out=e)
            e0, e1 = e.tolist()[:2]
            Tdot = rate_matrix_dot(phi, theta, e0, e1, ws.Tdot)
            np.matmul(Tdot, e, out=ws.Te)
            A[:, n + 1] -= ws.Te
            np.matmul(Tinv, A, out=out[3:])
        else:
            np.matmul(Tinv, A[:, :n], out=out[3:, :n])
        st = ws.state
        st.cos_theta = ct
        st.singular = bool(self._needs_inverse and abs(ct) < SINGULARITY_COS)


class PoseTaskWorkspace:
    """The buffers of one :class:`PoseTask` evaluation and the Pinocchio data it reads.

    The pre-rotation block B = [J | twist | J̇q̇] (6 × (n+2)) of the follower
    relative to the leader, its rotation by R_Lᵀ (linear rows into ``out``,
    angular rows into ``A``), then T⁻¹ on the angular rows; ``state`` holds the
    task's value, Jacobian, J̇q̇ and drift after an evaluation (views of ``out``
    when the task is all six components over every joint)."""

    def __init__(self, task: PoseTask, data: pin.Data) -> None:
        n = task.robot.nq
        m = task.dim
        k = n + 2
        self.data = data
        self.B = np.zeros((6, k))
        self.A = np.zeros((3, k))
        self.C = np.zeros((3, n))
        self.d = np.zeros(3)
        self.R = np.zeros((3, 3))
        self.out = np.zeros((6, k))  # the task's [J6 | ẋ6 | J̇q̇6] before row/column selection
        self.x6 = np.zeros(6)
        self.e = np.zeros(3)
        self.Te = np.zeros(3)
        self.Tinv = np.zeros((3, 3))
        self.Tdot = np.zeros((3, 3))
        self.S = np.zeros((3, 3))
        if task._full:  # the state is a view of the workspace: no copies per cycle
            self.state = TaskState(x=self.x6, xdot=self.out[:, n], J=self.out[:, :n], dJdq=self.out[:, n + 1],
                                   drift=np.zeros(m), columns=task.columns)
        else:
            self.state = TaskState(x=np.zeros(m), xdot=np.zeros(m), J=np.zeros((m, len(task.columns))),
                                   dJdq=np.zeros(m), drift=np.zeros(m), columns=task.columns)
