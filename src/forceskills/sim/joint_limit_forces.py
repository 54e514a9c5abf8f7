"""The joints' own limit forces in MuJoCo's constraint forces (for the cells' truth).

``qfrc_constraint`` holds every constraint force in joint space: contacts and
welds (external to the arm) but also the joints' limit constraints (internal).
The true external torque of a cell is the former, so the limit forces are
taken out; this module finds them in the active ``efc`` rows.
"""

from __future__ import annotations

import mujoco
import numpy as np

_LIMIT_JOINT = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)


def add_joint_limit_forces(m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray, scale: float = 1.0) -> None:
    """out[dof] += scale · (the generalized force of each active joint-limit row).

    A limit row's force is positive along its normal: +q̇ at the lower limit,
    −q̇ at the upper one (the side is the nearer end of ``jnt_range``)."""
    start = d.ne + d.nf
    for i in range(start, start + d.nl):
        if d.efc_type[i] != _LIMIT_JOINT:
            continue
        jid = int(d.efc_id[i])
        lo, hi = m.jnt_range[jid]
        sgn = 1.0 if d.qpos[m.jnt_qposadr[jid]] < 0.5 * (lo + hi) else -1.0
        out[m.jnt_dofadr[jid]] += scale * sgn * d.efc_force[i]
