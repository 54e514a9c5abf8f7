"""Inverse kinematics by damped least squares on a task variable (set-up only, not the control loop)."""

from __future__ import annotations

import numpy as np

from forceskills.errors import TaskError
from forceskills.tasks.pose import PoseTask


def solve_ik(task: PoseTask, target: np.ndarray, q0: np.ndarray, iterations: int = 200,
             damping: float = 1e-3, tol: float = 1e-10, margin: float = 0.05) -> np.ndarray:
    """A configuration with task value ``target`` (the task's components), near
    ``q0`` and ``margin`` inside the joint limits. Raises TaskError when the
    target is not reached to 1e-6."""
    robot = task.robot
    q = np.array(q0, dtype=float)
    lo, hi = robot.q_min + margin, robot.q_max - margin
    zero = np.zeros(robot.nq)
    err = np.full(task.dim, np.inf)
    for _ in range(iterations):
        st = task.evaluate(q, zero)
        err = target - st.x
        ang = task.angular_mask
        err[ang] = np.arctan2(np.sin(err[ang]), np.cos(err[ang]))
        if float(err @ err) < tol * tol:
            break
        J = st.J
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(task.dim), err)
        q[st.columns] = np.clip(q[st.columns] + dq, lo[st.columns], hi[st.columns])
    if not np.all(np.abs(err) < 1e-6):
        raise TaskError(f"inverse kinematics did not converge for {task.name}: residual {np.abs(err).max():.2e}")
    return q
