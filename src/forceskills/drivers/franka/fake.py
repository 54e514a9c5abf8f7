"""A stand-in for pylibfranka (tests, and trying the driver without a simulator).

``FrankaConfig(backend="forceskills.drivers.franka.fake")`` makes the I/O
process use it. The robot is ideal: its state is the last command, at 1 kHz
of the wall clock (``readOnce`` sleeps to the next millisecond). The host
string selects what goes wrong::

    "fake"                  a robot that follows
    "fake:refuse"           the connection is refused (NetworkException)
    "fake:reflex@N"         ControlException naming a reflex at tick N
    "fake:silent@N"         the robot stops sending states at tick N
    "fake:rate@N"           control_command_success_rate drops to 0.5 at tick N
    "fake:dip@N"            ... and is back to 1.0 50 ticks later
    "fake:nan_qd"           the first state's q_d is NaN (a garbled packet)

``writeOnce`` refuses a non-finite command as libfranka does (``ValueError``).
"""

from __future__ import annotations

import math
import time
from typing import Any


class NetworkException(RuntimeError):
    pass


class ControlException(RuntimeError):
    pass


class RealtimeConfig:
    kEnforce = 0
    kIgnore = 1


class ControllerMode:
    JointImpedance = 0
    CartesianImpedance = 1


class _Mode:
    def __init__(self, value: int) -> None:
        self.value = value


class Duration:
    def __init__(self, s: float) -> None:
        self._s = s

    def to_sec(self) -> float:
        return self._s


class RobotState:
    def __init__(self, q: list[float], t: float, rate: float) -> None:
        self.q = list(q)
        self.q_d = list(q)
        self.dq = [0.0] * 7
        self.tau_J = [0.0, -30.0, 0.0, 22.0, 0.0, 2.0, 0.0]
        self.tau_ext_hat_filtered = [0.0] * 7
        self.control_command_success_rate = rate
        self.time = Duration(t)
        self.robot_mode = _Mode(2)


class JointPositions:
    def __init__(self, q: list[float]) -> None:
        self.q = list(q)
        self.motion_finished = False


Q0 = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]


class _Control:
    def __init__(self, scenario: str, at: int) -> None:
        self.scenario, self.at = scenario, at
        self.q = list(Q0)
        self.v = [0.0] * 7
        self.tick = 0
        self.t_next = time.monotonic()
        self.commands: list[list[float]] = []

    def readOnce(self) -> tuple[RobotState, Duration]:  # noqa: N802 - libfranka's name
        self.t_next += 1e-3
        dt = self.t_next - time.monotonic()
        if dt > 0:
            time.sleep(dt)
        self.tick += 1
        if self.scenario == "reflex" and self.tick >= self.at:
            raise ControlException('libfranka: Move command aborted: motion aborted by reflex! '
                                   '["cartesian_reflex"]\ncontrol_command_success_rate: 1.00')
        if self.scenario == "silent" and self.tick >= self.at:
            time.sleep(1.0)
            raise NetworkException("libfranka: UDP receive: Timeout")
        rate = 0.5 if self.scenario == "rate" and self.tick >= self.at else 1.0
        if self.scenario == "dip" and self.at <= self.tick < self.at + 50:
            rate = 0.5
        st = RobotState(self.q, self.tick * 1e-3, rate)
        st.dq = list(self.v)
        if self.scenario == "nan_qd" and self.tick == 1:
            st.q_d = [math.nan] * 7
        return st, Duration(1e-3)

    def writeOnce(self, cmd: JointPositions) -> None:  # noqa: N802
        if not all(math.isfinite(x) for x in cmd.q):  # libfranka's own check
            raise ValueError("Commanding value is infinite or NaN.")
        self.v = [(a - b) / 1e-3 for a, b in zip(cmd.q, self.q)]
        self.q = list(cmd.q)
        self.commands.append(list(cmd.q))


class Robot:
    def __init__(self, host: str, realtime: Any = None) -> None:
        name, _, arg = str(host).partition(":")
        scenario, _, at = arg.partition("@")
        if scenario == "refuse":
            raise NetworkException("libfranka: Connection to FCI refused. Please install FCI feature or "
                                   "enable FCI mode in Desk.")
        self.scenario, self.at = scenario, int(at or 0)

    def set_collision_behavior(self, *a: Any) -> None:
        pass

    def set_joint_impedance(self, k: Any) -> None:
        pass

    def start_joint_position_control(self, mode: Any) -> _Control:
        return _Control(self.scenario, self.at)

    def read_once(self) -> RobotState:
        return RobotState(Q0, 0.0, 1.0)


class GripperState:
    def __init__(self, width: float) -> None:
        self.width = width
        self.max_width = 0.08
        self.is_grasped = False


class Gripper:
    def __init__(self, host: str) -> None:
        if "refuse" in str(host):
            raise NetworkException("libfranka gripper: Connection refused")
        self.width = 0.04

    def move(self, width: float, speed: float) -> bool:
        time.sleep(abs(width - self.width) / max(speed, 1e-3))
        self.width = width
        return True

    def grasp(self, width: float, speed: float, force: float, eps_in: float = 0.005, eps_out: float = 0.005) -> bool:
        return self.move(width, speed)

    def read_once(self) -> GripperState:
        return GripperState(self.width)
