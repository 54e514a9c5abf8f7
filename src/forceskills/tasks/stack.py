"""A private copy of a controller's stacked task Jacobian, for estimators.

The momentum observer's wrench (44) needs the task Jacobian at the measured
q, and an evaluation of the true wrench needs it at the true q. Both must
not disturb the controller's own workspace, so this evaluates the same
:class:`~forceskills.tasks.pose.PoseTask` definitions on a separate Pinocchio
data of the same model (no second implementation of the kinematics).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from forceskills.robots.model import RobotModel
from forceskills.tasks.pose import PoseTask

if TYPE_CHECKING:  # pragma: no cover
    from forceskills.control.controller import ReactiveForceController


class TaskJacobianStack:
    """J (m × n) of the controller's tasks, stacked like ``controller.J``."""

    def __init__(self, controller: "ReactiveForceController") -> None:
        rob = controller.robot
        self.robot = RobotModel(name=rob.name, model=rob.model, v_max=rob.v_max, a_max=rob.a_max,
                                mjcf_path=rob.mjcf_path, urdf_path=rob.urdf_path, groups=dict(rob.groups))
        self.model = self.robot.model
        self.data = self.robot.data
        self.n = rob.nq
        self.m = controller.m
        self.J = np.zeros((self.m, self.n))
        # J is kept for the q it was evaluated at: the cell asks for it at the
        # measured q (the observer's wrench) and at the true q (the evaluation's
        # true wrench), the same q unless the measurement is noisy
        self._q = np.full(self.n, np.nan)
        self._differs = np.zeros(self.n, dtype=bool)
        self.evaluations = 0
        #: (rows, twin task, whether it spans every joint); the blocks outside a task's columns stay zero
        self._tasks: list[tuple[slice, PoseTask, bool]] = []
        r = 0
        for t in controller.tasks:
            twin = PoseTask(self.robot, t.follower, t.leader, t.components, follower_joints=t.follower_joints,
                            name=t.name)
            self._tasks.append((slice(r, r + t.dim), twin, twin.columns.size == self.n))
            r += t.dim

    def evaluate(self, q: np.ndarray) -> np.ndarray:
        """The stacked Jacobian at q (zero outside each task's columns).

        Returns the stack's own array (read it, do not write to it); a call at
        the q of the previous one returns it unchanged without a kinematics pass."""
        if not np.count_nonzero(np.not_equal(q, self._q, out=self._differs)):
            return self.J
        self.robot.update_kinematics(q)
        for rows, task, all_columns in self._tasks:
            st = task.evaluate_jacobian(q, update=False)
            if all_columns:
                self.J[rows] = st.J
            else:
                self.J[rows, st.columns] = st.J
        self._q[:] = q
        self.evaluations += 1
        return self.J
