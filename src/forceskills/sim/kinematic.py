"""Kinematic plant (tracks q_{k+1}, q̇_{k+1} exactly) with virtual spring environments.

Used by the controller scenarios of the issue tracker (``force-bound``,
``joint-limits``, ``admittance-1dof``) and by the executor tests: no physics
engine, the environment is a set of springs acting on task axes of the
controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from forceskills.control.controller import ReactiveForceController


@dataclass
class SpringContact:
    """One-sided spring surface on one controller axis (16).

    Contact force F = K·max(0, s·(x − x0)) + D_env·s·ẋ (only in contact, and
    never pulling); the wrench on the robot is −s·F along the axis.
    ``two_sided`` makes it a Kelvin-Voigt element (A.1) that also pulls.
    """

    axis: int
    x0: float
    stiffness: float
    direction: int = 1
    damping: float = 0.0
    two_sided: bool = False

    def force(self, x: float, xdot: float) -> float:
        pen = self.direction * (x - self.x0)
        if self.two_sided:
            return self.stiffness * pen + self.damping * self.direction * xdot
        if pen <= 0.0:
            return 0.0
        return max(0.0, self.stiffness * pen + self.damping * self.direction * xdot)


@dataclass
class KinematicCell:
    """A cell whose plant is the double integrator itself (q, q̇ := q_{k+1}, q̇_{k+1}).

    ``force_noise``: standard deviation of the white measurement noise added
    to the wrench on every axis that has a contact (``noise_bound`` clips it,
    for the bounded-noise box of Remark 1).
    """

    controller: ReactiveForceController
    q: np.ndarray
    v: np.ndarray = field(default=None)  # type: ignore[assignment]
    contacts: list[SpringContact] = field(default_factory=list)
    force_noise: float = 0.0
    noise_bound: float = math.inf
    seed: int = 0
    time: float = 0.0

    def __post_init__(self) -> None:
        self.ts = self.controller.ts
        self.q = np.array(self.q, dtype=float)
        self.v = np.zeros_like(self.q) if self.v is None else np.array(self.v, dtype=float)
        self.rng = np.random.default_rng(self.seed)
        self.grippers: dict[str, bool] = {}
        self.poses: dict[str, dict[str, float]] = {}
        self._true = np.zeros(self.controller.m)
        self._meas = np.zeros(self.controller.m)
        self.contact_forces = np.zeros(len(self.contacts))

    def true_wrench(self) -> np.ndarray:
        """Wrench of the springs on the robot at the current state (axis order)."""
        c = self.controller
        c.evaluate_tasks(self.q, self.v)
        self._true[:] = 0.0
        for k, sp in enumerate(self.contacts):
            F = sp.force(c.x[sp.axis], c.xdot[sp.axis])
            self.contact_forces[k] = F
            self._true[sp.axis] += -sp.direction * F
        return self._true

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = self.true_wrench()
        self._meas[:] = w
        if self.force_noise > 0:
            for sp in self.contacts:
                n = self.rng.normal(0.0, self.force_noise)
                self._meas[sp.axis] += float(np.clip(n, -self.noise_bound, self.noise_bound))
        return self.q, self.v, self._meas

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        self.q[:] = q_next
        self.v[:] = v_next
        self.time += self.ts

    def set_gripper(self, name: str, closed: bool) -> None:
        self.grippers[name] = closed

    def gripper_busy(self, name: str) -> bool:
        return False

    def named_pose(self, name: str) -> dict[str, float] | None:
        return self.poses.get(name)
