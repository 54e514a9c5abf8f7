"""What the fake controller moves: any :class:`~forceskills.hal.RobotInterface` (the plant interface).

The fake's robot-side law turns the EGM references into joint position and
speed commands once per tick and writes them to the plant; the plant's
``read()`` gives the positions the fake streams back (and its torques, the
torque stream's content). A plant's optional ``grippers``
(:class:`~forceskills.hal.GripperPort`) and ``poses``
(:class:`~forceskills.hal.PoseSource`) are served over the side channel.

:class:`KinematicYuMi` is the plant of the tests: it takes each command
exactly (q ← q_cmd, q̇ ← q̇_cmd), and its torques are the rigid-body inverse
dynamics of that motion, τ = M(q) q̈ + C(q, q̇) q̇ + g(q), with q̈ from the
speed difference (the torques an ideal joint-torque sensor would report in
free motion: the momentum observer then reads no external torque).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forceskills.drivers.abb_egm.config import ROBOT_PERIOD
from forceskills.hal import Measurement


class TrivialGrippers:
    """Named grippers that take a fixed number of plant ticks to open or close."""

    def __init__(self, names: tuple[str, ...] = ("left", "right"), ticks: int = 25) -> None:
        self.ticks = int(ticks)
        self.closed = {n: False for n in names}
        self._left = {n: 0 for n in names}
        self.commands: list[tuple[str, bool]] = []

    def set_gripper(self, name: str, closed: bool) -> None:
        if name not in self.closed:
            raise KeyError(f"no gripper '{name}'; grippers: {', '.join(self.closed)}")
        self.commands.append((name, bool(closed)))
        if self.closed[name] != bool(closed):
            self.closed[name] = bool(closed)
            self._left[name] = self.ticks

    def gripper_refusal(self, name: str) -> str | None:
        """Why ``name`` is not one of these grippers (None when it is)."""
        return None if name in self.closed else f"no gripper '{name}'; grippers: {', '.join(self.closed)}"

    def gripper_busy(self, name: str) -> bool:
        if name not in self._left:
            raise KeyError(f"no gripper '{name}'; grippers: {', '.join(self._left)}")
        return self._left[name] > 0

    def tick(self) -> None:
        for n in self._left:
            if self._left[n] > 0:
                self._left[n] -= 1


class DictPoses:
    """Named poses from a dict (``{"hole": {"tcp.x": 0.4, ...}}``)."""

    def __init__(self, poses: dict[str, dict[str, float]] | None = None) -> None:
        self.poses = dict(poses or {})

    def named_pose(self, name: str) -> dict[str, float] | None:
        p = self.poses.get(name)
        return None if p is None else dict(p)


class KinematicYuMi:
    """A YuMi that follows every command exactly; torques from the model's inverse dynamics."""

    def __init__(self, q0: np.ndarray | None = None, period: float = ROBOT_PERIOD, robot_model=None,
                 poses: dict[str, dict[str, float]] | None = None, gripper_ticks: int = 25) -> None:
        if robot_model is None:
            from forceskills.robots import load_robot

            robot_model = load_robot("yumi")
        self.model = robot_model
        self.period = float(period)
        self.joint_names = tuple(robot_model.joint_names)
        n = len(self.joint_names)
        self._data = robot_model.model.createData()
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        if self.q.shape != (n,):
            raise ValueError(f"q0 must have {n} values, got {self.q.shape}")
        self.v = np.zeros(n)
        self._a = np.zeros(n)
        self.tau = np.zeros(n)
        self.k = 0
        self.grippers = TrivialGrippers(ticks=gripper_ticks)
        self.poses = DictPoses(poses)
        self._m = Measurement(q=np.zeros(n), v=np.zeros(n), tau=np.zeros(n))
        self._update_tau()

    def _update_tau(self) -> None:
        self.tau[:] = pin.rnea(self.model.model, self._data, self.q, self.v, self._a)

    def read(self) -> Measurement:
        m = self._m
        m.q[:] = self.q
        m.v[:] = self.v
        assert m.tau is not None
        m.tau[:] = self.tau
        m.time = self.k * self.period
        return m

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        np.subtract(v_ref, self.v, out=self._a)
        self._a /= self.period
        self.q[:] = q_ref
        self.v[:] = v_ref
        self.k += 1
        self.grippers.tick()
        self._update_tau()

    def close(self) -> None:
        pass
