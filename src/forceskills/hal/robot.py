"""Robot, gripper and pose-source ports (the hardware boundary; imports nothing of forceskills).

Timing contract of :class:`RobotInterface`, the same for a simulated plant
and a real robot:

* ``read()`` returns the robot's state at the start of a control period. A
  real robot's driver blocks until the robot's next sample (the robot's clock
  drives the loop); a simulated plant returns at once.
* ``write(q_ref, q̇_ref)`` sends the references for the end of that period.
  A simulated plant advances its physics by one period here.
* One ``write`` follows each ``read``; the caller never writes twice for one
  sample.

The arrays of a :class:`Measurement` belong to the robot and are overwritten
by the next ``read()`` (a driver fills preallocated buffers): copy what you
keep. ``write`` copies what it needs before it returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class Health:
    """What a driver knows of its link and the robot (a simulated plant leaves the defaults).

    Counters are cumulative over the session. ``fault`` names a condition
    that ends motion (``""`` when there is none): e.g. ``"communication"``
    (link lost or too many misses), a robot reflex's name, ``"motors_off"``.
    The runtime ends the program in a failure state named after it.
    """

    connected: bool = True
    motors_on: bool = True
    #: samples (or replies) the link lost, counted by the driver
    packets_lost: int = 0
    #: commands that reached the robot late or not at all
    late: int = 0
    #: share of recent commands the robot received in time (1.0 when unknown)
    command_success_rate: float = 1.0
    fault: str = ""
    detail: str = ""

    def ok(self) -> bool:
        return self.connected and self.motors_on and not self.fault


@dataclass
class Measurement:
    """One sample of the robot's joint state, in the controller's joint order (SI units).

    ``tau``: measured joint torques (N·m) where the robot has them (motor or
    link side, as the driver documents), else None. ``tau_ext``: the robot's
    own estimate of the external joint torques (e.g. Franka's
    ``tau_ext_hat_filtered``), else None. ``time``: the robot's own time
    stamp (s, monotonic over a session).
    """

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray | None = None
    time: float = 0.0
    health: Health = field(default_factory=Health)
    tau_ext: np.ndarray | None = None


class LinkFailure(RuntimeError):
    """A robot could not be reached or its session could not be started (set-up only:
    ``read()``/``write()`` report a lost link through :attr:`Health.fault`, they do not raise)."""


@runtime_checkable
class RobotInterface(Protocol):
    """A robot (simulated or real) seen from the control loop."""

    #: the control period (s): the robot's own cycle, or a multiple of it
    period: float
    #: controlled joints, in the order of q
    joint_names: tuple[str, ...]

    def read(self) -> Measurement:
        """The state at the start of this period (blocks on a real robot until its sample arrives)."""
        ...

    def write(self, q_ref: np.ndarray, v_ref: np.ndarray) -> None:
        """Joint position and velocity references for the end of this period (finite, checked by the caller)."""
        ...

    def close(self) -> None:
        """End the session: the robot holds or stops; safe to call twice."""
        ...


@runtime_checkable
class GripperPort(Protocol):
    """Grippers by name (``"left"``/``"right"``, ``"leader"``/``"follower"``, or a driver's own names).

    A port that knows its names locally may also have ``gripper_refusal(name) -> str | None``
    (why ``name`` is not one of them; None when it is): a program naming another is then refused
    before motion. Without it (a robot that answers for itself) the robot's refusal is a fault.
    A motion that fails (a grasp whose fingers did not settle where asked) or a gripper link that is lost is a
    :class:`LinkFailure` from either method; the cell latches it as the fault ``gripper``."""

    def set_gripper(self, name: str, closed: bool) -> None:
        """Start closing (grasping) or opening a gripper; returns at once."""
        ...

    def gripper_busy(self, name: str) -> bool:
        """True while the gripper is still moving."""
        ...


class PosePending:
    """What a :class:`PoseSource` answers when it has asked for a pose and has no answer yet (a
    look over the network, a camera still looking): the state that needs the pose holds its axes,
    and its program asks again on the next cycle. Use the one instance, :data:`POSE_PENDING`."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "POSE_PENDING"


#: the answer "asked, not here yet: ask again next cycle" (compare with ``is``)
POSE_PENDING = PosePending()


@runtime_checkable
class PoseSource(Protocol):
    """Poses known outside the program (measured in the scene, from a camera's look-and-move)."""

    def named_pose(self, name: str) -> dict[str, float] | None | PosePending:
        """Axis name (``"task.comp"``) -> value in SI units, or None for a name this source does not
        know. A source that cannot answer within a control cycle returns :data:`POSE_PENDING` and is
        asked again, with the same name, every cycle until it answers (it must not block the loop).
        Such a source should also have ``cancel_looks() -> None``: the program left the state that
        asked before the answer came, and a later ask of the same name must be a new look (an answer
        to the old one is stale: the part may have moved since)."""
        ...
