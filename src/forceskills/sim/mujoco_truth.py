"""The true external joint torque of a MuJoCo arm, for evaluation only (it never reaches the controller).

τ_ext on the arm joints, the mean over a control period: what the welds
(grasped parts) and the contacts on the robot exert, from MuJoCo's own
constraint forces, minus the joints' own friction-loss and limit forces,
plus applied test forces. Two accumulators, one per plant family (their
sums are taken in the order each plant's evaluation was validated with):

* :class:`ConstraintTorqueTruth` (the YuMi cell): the constraint forces of
  every step minus the friction-loss rows of the arm joints and the joint
  limit forces, plus ``xfrc_applied`` on robot bodies and ``qfrc_applied``;
* :class:`WeldTorqueTruth` (the peg cells, arms without friction loss): per
  step the constraint forces minus the limit forces plus ``qfrc_applied``.

Both are :class:`~forceskills.sim.mujoco_plant.StepHook`s of the plant's servo loop.
"""

from __future__ import annotations

from typing import Sequence

import mujoco
import numpy as np

from forceskills.compiled import prepare
from forceskills.sim import servo_kernels as _k
from forceskills.sim.joint_limit_forces import add_joint_limit_forces

_FRICTION_DOF = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)


class ConstraintTorqueTruth:
    """τ_ext per arm joint from constraint forces, friction-loss and limit rows removed."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, dadr: np.ndarray,
                 robot_bodies: Sequence[int], substeps: int, enabled: bool = True) -> None:
        m = model
        self.model, self.data = model, data
        self.dadr = np.asarray(dadr)
        self.n = len(self.dadr)
        self.substeps = substeps
        self.enabled = enabled
        self._robot_bodies = np.asarray(robot_bodies, dtype=int)
        self._qfrc_x = np.zeros(m.nv)
        self._qc = data.qfrc_constraint  # a view of MjData's own (fixed) buffer
        self._qc_sum = np.zeros(m.nv)
        self._internal_sum = np.zeros(m.nv)
        self._qx_sum = np.zeros(m.nv)
        self._xfrc, self._qfrc_applied = data.xfrc_applied, data.qfrc_applied  # MjData's own buffers
        self._tendon_friction = bool(m.ntendon) and bool(np.any(m.tendon_frictionloss > 0))
        # when exactly the arm joints have friction loss (in dof order), the friction
        # rows of an awake arm are the arm joints' in the order of the controller
        self._arm_friction_rows = (not self._tendon_friction and bool(np.all(np.diff(self.dadr) > 0))
                                   and set(np.flatnonzero(m.dof_frictionloss > 0)) == set(self.dadr.tolist()))
        self._fr_arm_sum = np.zeros(self.n)
        self._xf_any = False
        #: the mean τ_ext on the arm joints over the last period (N·m)
        self.tau_ext = np.zeros(self.n)
        #: increments every period (consumers cache on it)
        self.version = 0
        if enabled:  # the hooks' kernels, compiled for their arguments before any loop
            prepare(_k.truth_begin, self._qc_sum, self._internal_sum, self._qx_sum, self._fr_arm_sum, self._xfrc)
            prepare(_k.truth_accumulate, self._qc, self._qc_sum, data.efc_force, data.ne, data.nf, self._fr_arm_sum)
            prepare(_k.truth_end, self._qc_sum, self._internal_sum, self._xf_any, self._qx_sum, self.dadr,
                    self._fr_arm_sum, self.substeps, self._qfrc_applied, self.tau_ext)

    def begin_period(self) -> None:
        if not self.enabled:
            return
        self._xf_any = _k.truth_begin(self._qc_sum, self._internal_sum, self._qx_sum, self._fr_arm_sum, self._xfrc)

    def before_step(self, dt: float) -> None:
        return None

    def after_step(self) -> None:
        """Sum, over the steps of a period, the constraint forces and the arm
        joints' own friction-loss and limit forces (MuJoCo orders the
        constraint rows: equality, friction, limit, contact), and the test
        forces applied to robot bodies (``xfrc_applied``)."""
        if not self.enabled:
            return
        d = self.data
        nf = d.nf
        arm_rows = nf == self.n and self._arm_friction_rows
        _k.truth_accumulate(self._qc, self._qc_sum, d.efc_force, d.ne, nf if arm_rows else 0, self._fr_arm_sum)
        if nf and not arm_rows:
            ne = d.ne
            ids = d.efc_id[ne:ne + nf]
            f = d.efc_force[ne:ne + nf]
            if self._tendon_friction:
                sel = d.efc_type[ne:ne + nf] == _FRICTION_DOF
                ids, f = ids[sel], f[sel]
            self._internal_sum[ids] += f  # one row per dof: no repeated index
        if d.nl:
            add_joint_limit_forces(self.model, d, self._internal_sum)
        if self._xf_any:
            m = self.model
            xf = d.xfrc_applied
            qx = self._qfrc_x
            for b in self._robot_bodies:
                if xf[b].any():
                    qx[:] = 0.0
                    mujoco.mj_applyFT(m, d, xf[b, :3], xf[b, 3:], d.xipos[b], int(b), qx)
                    self._qx_sum += qx

    def end_period(self) -> None:
        """τ_ext on the arm joints, the mean over the period just run: all
        constraint forces minus the joints' own friction-loss and limit forces,
        plus the applied ones (``qfrc_applied`` is constant over the period)."""
        if not self.enabled:
            return
        _k.truth_end(self._qc_sum, self._internal_sum, self._xf_any, self._qx_sum, self.dadr, self._fr_arm_sum,
                     self.substeps, self._qfrc_applied, self.tau_ext)
        self.version += 1


class WeldTorqueTruth:
    """τ_ext per arm joint, per step: constraint forces (the grasp weld, contacts on the arm)
    minus the joints' own limit forces, plus any torque a test applies (``qfrc_applied``)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, dadr: np.ndarray, substeps: int) -> None:
        self.model, self.data = model, data
        self.dadr = np.asarray(dadr)
        self.substeps = substeps
        self._internal = np.zeros(model.nv)
        self._sum = np.zeros(len(self.dadr))
        self.tau_ext = np.zeros(len(self.dadr))
        self.version = 0
        self.enabled = True

    def begin_period(self) -> None:
        self._sum[:] = 0.0

    def before_step(self, dt: float) -> None:
        return None

    def after_step(self) -> None:
        d, m = self.data, self.model
        internal = self._internal
        np.copyto(internal, d.qfrc_constraint)
        add_joint_limit_forces(m, d, internal, -1.0)
        internal += d.qfrc_applied
        self._sum += internal[self.dadr]

    def end_period(self) -> None:
        np.divide(self._sum, self.substeps, out=self.tau_ext)
        self.version += 1
