"""The boundary between a task program and a robot: a *cell*.

A cell owns the plant (kinematic, MuJoCo, or a real robot through a driver),
the controller and whatever estimates the wrench. The skill executor only
talks to this protocol, so the same program runs on every cell.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from forceskills.control.controller import ReactiveForceController


def with_noise(rng: np.random.Generator, value: np.ndarray, std: float, buf: np.ndarray) -> np.ndarray:
    """A measurement: ``value`` plus white noise N(0, std²) per element, written
    into ``buf`` (``value`` itself when std = 0; nothing allocated)."""
    if not std > 0:
        return value
    rng.standard_normal(out=buf)
    buf *= std
    buf += value
    return buf


class Cell(Protocol):
    """What a program needs from a robot cell."""

    controller: ReactiveForceController
    ts: float
    time: float

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured q, q̇ and the wrench µ per controller axis (estimated or
        simulated; the environment's force on the robot, task frame)."""
        ...

    def write(self, q_next: np.ndarray, v_next: np.ndarray) -> None:
        """Send the joint references and advance one control period."""
        ...

    def set_gripper(self, name: str, closed: bool) -> None:
        """Command a gripper (``name`` like 'left'/'right' or 'follower'/'leader')."""
        ...

    def gripper_busy(self, name: str) -> bool:
        """True while the gripper is still moving."""
        ...

    def named_pose(self, name: str) -> dict[str, float] | None:
        """A pose the cell knows (e.g. measured from the scene), axis -> value, or None."""
        ...
