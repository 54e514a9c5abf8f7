"""The hardware boundary: what a robot, a gripper and a pose source are to the rest of forceskills.

This package imports nothing of the project (only NumPy), so a driver for a
real robot depends on it and on nothing else of forceskills. A robot is a
:class:`RobotInterface`: it has a period, ``read()`` gives a
:class:`Measurement`, ``write(q_ref, q̇_ref)`` sends joint references, and
``close()`` ends the session. Grippers (:class:`GripperPort`) and pose sources
(:class:`PoseSource`: named poses, a camera's look-and-move) are separate
small ports; none may block the control loop (a look not answered within a
cycle is :data:`POSE_PENDING`, asked again next cycle). ``forceskills.runtime``
composes them with the controller.
"""

from forceskills.hal.robot import (
    POSE_PENDING,
    GripperPort,
    Health,
    LinkFailure,
    Measurement,
    PosePending,
    PoseSource,
    RobotInterface,
)

__all__ = ["POSE_PENDING", "GripperPort", "Health", "LinkFailure", "Measurement", "PosePending", "PoseSource",
           "RobotInterface"]
